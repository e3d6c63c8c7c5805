"""Slow, obvious oracles for the kernels (pure Python / NumPy, no shared code paths)."""

from __future__ import annotations

import math

import numpy as np

from graphsparse_cli.explore.frontiers import is_frontier
from graphsparse_cli.explore.tree import NONE, ROOT, Tree
from graphsparse_cli.sim.collision import segment_blocked


def line_cells(x0: int, y0: int, x1: int, y1: int) -> list[tuple[int, int]]:
    """Cells of the integer line from (x0, y0) to (x1, y1), both ends included (Bresenham)."""
    cells = []
    dx, dy = abs(x1 - x0), -abs(y1 - y0)
    sx, sy = (1 if x0 < x1 else -1), (1 if y0 < y1 else -1)
    err = dx + dy
    x, y = x0, y0
    while True:
        cells.append((x, y))
        if (x, y) == (x1, y1):
            return cells
        e2 = 2 * err
        if e2 >= dy:
            err += dy
            x += sx
        if e2 <= dx:
            err += dx
            y += sy


def pix(v: float) -> int:
    return int(math.floor(v + 0.5))


def brute_nearest_d2(tree: Tree, qx: float, qy: float) -> float:
    ids = tree.alive_ids()
    d = tree.xy[ids] - np.array([qx, qy])
    return float((d * d).sum(axis=1).min())


def dilate(mask: np.ndarray, radius: float, lopsided: bool = False) -> np.ndarray:
    """Pixels p with a True pixel q = p + d, d within ``radius`` (Euclidean, centres); with
    ``lopsided`` (the authors' disk) d's components also lie in -r .. r - 1."""
    h, w = mask.shape
    out = np.zeros_like(mask, dtype=bool)
    r = int(radius)
    ys, xs = np.nonzero(mask)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dx * dx + dy * dy <= radius * radius and (not lopsided or (dx < r and dy < r)):
                yy, xx = ys - dy, xs - dx  # p = q - d
                ok = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
                out[yy[ok], xx[ok]] = True
    return out


def check_tree(tree: Tree) -> None:
    """Assert the tree's structural invariants: alive root, valid parents, consistent child and
    cell lists, and every node reaches the root (no cycle, no orphan)."""
    n = tree.n_total
    alive = tree.alive[:n].astype(bool)
    ids = np.flatnonzero(alive)
    assert alive[ROOT], "root deleted"
    assert tree.n_alive == len(ids), "alive count out of sync"
    assert tree.parent[ROOT] == NONE
    children_seen = 0
    for i in ids:
        if i != ROOT:
            p = tree.parent[i]
            assert 0 <= p < n and alive[p], f"node {i} has dead or invalid parent {p}"
        c = tree.first_child[i]
        prev = NONE
        while c != NONE:
            assert alive[c], f"dead child {c} listed under {i}"
            assert tree.parent[c] == i, f"child {c} listed under {i} has parent {tree.parent[c]}"
            assert tree.prev_sibling[c] == prev
            children_seen += 1
            assert children_seen < n, "cycle in a sibling list"
            prev, c = c, tree.next_sibling[c]
    assert children_seen == len(ids) - 1, "child lists do not cover every non-root node once"
    for i in ids:  # every node reaches the root: no cycle, no orphan
        u, steps = i, 0
        while u != ROOT:
            u = tree.parent[u]
            steps += 1
            assert steps <= n, f"cycle above node {i}"
    in_cells = []
    for c in range(len(tree.cell_count)):
        for s in range(tree.cell_count[c]):
            i = tree.cell_ids[c, s]
            assert alive[i] and tree.cell_of[i] == c and tree.slot_of[i] == s
            assert tuple(tree.cell_xy[c, s]) == tuple(tree.xy[i]), "stale position in a bucket"
            in_cells.append(i)
    assert sorted(in_cells) == list(ids), "cell buckets differ from the alive set"


def visible_frontier(tree: Tree, flags: np.ndarray, rx: float, ry: float) -> tuple[list[int], list[int]]:
    """(frontier ids, those with a clear corridor from the robot, not on its pixel), by scan."""
    frontier = [int(i) for i in tree.alive_ids() if is_frontier(tree, flags, i)]
    visible = [
        i for i in frontier
        if not segment_blocked(flags, rx, ry, tree.xy[i, 0], tree.xy[i, 1])
        and (pix(tree.xy[i, 0]), pix(tree.xy[i, 1])) != (pix(rx), pix(ry))
    ]
    return frontier, visible


def authors_scores_full(action, node_xy, map_size, threshold):
    """The authors' mixture density at every node over every component (off ones included), in
    float32 as their torch code computes it: the oracle of ``agent.gmm.authors_scores``."""
    import math

    p = np.asarray(action, np.float64).reshape(-1, 5).astype(np.float32)
    w = p[:, 4]
    on = w >= np.float32(threshold)
    logits = np.where(on, w, np.float32(-1e10)).astype(np.float32)
    log_std = np.where(on[:, None], p[:, 2:4], np.float32(13.0)).astype(np.float32)
    shifted = logits - logits.max()
    log_w = shifted - np.log(np.exp(shifted).sum(dtype=np.float32))
    pts = (np.asarray(node_xy, dtype=np.float32) / np.float32(map_size))[:, None, :]
    z = (pts - p[None, :, 0:2]) * np.exp(-log_std)[None]
    log_norm = np.float32(-math.log(2.0 * math.pi)) - log_std.sum(axis=1)
    terms = log_w[None] + log_norm[None] - np.float32(0.5) * (z * z).sum(axis=2, dtype=np.float32)
    top = terms.max(axis=1, keepdims=True)
    log_p = top[:, 0] + np.log(np.exp(terms - top).sum(axis=1, dtype=np.float32))
    return np.exp(log_p.astype(np.float32)).astype(np.float64)
