"""The tree's spatial index (docs/rules.md §3): a uniform grid of ``cell_size`` px cells.

Each cell is a bucket holding its nodes' ids and a contiguous copy of their positions
(swap-remove on deletion), and a count quadtree over the cells (the pyramid) holds the alive
nodes of every block of cells. A nearest query scans the cells around the query, then descends
the quadtree, instead of scanning the tree; invalidation visits only the cells near newly known
obstacles, and re-anchoring (:func:`anchor_node`) only those within its radius.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from graphsparse_cli.explore.tree import M_GRID, M_LEVELS, NONE, P_CELL
from graphsparse_cli.sim.collision import corridor_blocked


@njit(cache=True, inline="always")
def _cell_at(x, y, cs, g):
    """The grid cell of (x, y): cells of edge ``cs``, ``g`` per side, clamped into the grid."""
    # int() truncates toward zero, which the clamp makes a floor.
    return min(max(int(y / cs), 0), g - 1) * g + min(max(int(x / cs), 0), g - 1)


@njit(cache=True, inline="always")
def _cell_index(tree, x, y):
    return _cell_at(x, y, tree.params[P_CELL], tree.meta[M_GRID])


@njit(cache=True, inline="always")
def _level_offset(levels, k):
    """Start of level ``k`` (1..levels) in the pyramid array: sum of 4^(levels - j), j < k."""
    return ((1 << (2 * levels)) - (1 << (2 * (levels - k + 1)))) // 3


@njit(cache=True)
def _pyramid_add(pyramid, levels, g, c, delta):
    cx = c % g
    cy = c // g
    off = 0
    for k in range(1, levels + 1):
        side = 1 << (levels - k)
        pyramid[off + (cy >> k) * side + (cx >> k)] += delta
        off += side * side


@njit(cache=True, inline="always")
def _cell_insert(tree, i):
    c = _cell_index(tree, tree.xy[i, 0], tree.xy[i, 1])
    s = tree.cell_count[c]
    tree.cell_ids[c, s] = i
    tree.cell_xy[c, s, 0] = tree.xy[i, 0]
    tree.cell_xy[c, s, 1] = tree.xy[i, 1]
    tree.cell_of[i] = c
    tree.slot_of[i] = s
    tree.cell_count[c] = s + 1
    _pyramid_add(tree.pyramid, tree.meta[M_LEVELS], tree.meta[M_GRID], c, 1)


@njit(cache=True, inline="always")
def _cell_remove(tree, i):
    """Swap-remove ``i`` from its cell's bucket."""
    c = tree.cell_of[i]
    s = tree.slot_of[i]
    last = tree.cell_count[c] - 1
    if s != last:
        moved = tree.cell_ids[c, last]
        tree.cell_ids[c, s] = moved
        tree.cell_xy[c, s, 0] = tree.cell_xy[c, last, 0]
        tree.cell_xy[c, s, 1] = tree.cell_xy[c, last, 1]
        tree.slot_of[moved] = s
    tree.cell_ids[c, last] = NONE
    tree.cell_count[c] = last
    tree.slot_of[i] = NONE
    _pyramid_add(tree.pyramid, tree.meta[M_LEVELS], tree.meta[M_GRID], c, -1)


@njit(cache=True)
def alive_nodes(tree, out):
    """Write the alive ids into ``out`` (int32[>= n_alive]) by cell; returns how many."""
    n = 0
    for c in range(tree.cell_count.shape[0]):
        for slot in range(tree.cell_count[c]):
            out[n] = tree.cell_ids[c, slot]
            n += 1
    return n


@njit(cache=True, inline="always")
def _inner_bound(q, c, r, size):
    """Distance from coordinate ``q`` (in cell ``c`` of edge ``size``) to the outside of the
    band of cells ``c - r + 1 .. c + r - 1``: no cell of ring ``r`` is nearer along this axis."""
    return min(q - (c - r + 1) * size, (c + r) * size - q)


@njit(cache=True, inline="always")
def _gap(q, i, size):
    """Distance along one axis from coordinate ``q`` to cell ``i`` of edge ``size`` (0 inside)."""
    return max(max(i * size - q, q - (i + 1) * size), 0.0)


@njit(cache=True, inline="always")
def nearest(tree, qx, qy):
    """Id of the alive node nearest to (qx, qy) (lowest id on ties); see :func:`_nearest`."""
    return _nearest(
        tree.cell_count, tree.cell_ids, tree.cell_xy, tree.pyramid, tree.search,
        tree.meta[M_GRID], tree.meta[M_LEVELS], tree.params[P_CELL], qx, qy, NONE, np.inf,
    )  # fmt: skip


@njit(cache=True)
def _nearest(cell_count, cell_ids, cell_xy, pyramid, stack, g, levels, cs, qx, qy, best, best_d2):
    """Nearest alive node to (qx, qy) in the grid index (lowest id on ties).

    ``best``, ``best_d2``: an alive node and its squared distance to the query to start from
    (NONE, inf: none). Any alive node bounds the answer from above, so the result is the same
    whatever it is; a near one lets the search skip more blocks.

    Two levels of the grid index. First the query's cell, then those of its 8 neighbours that
    come nearer than the best found are scanned; that settles most queries, since no farther
    cell can be nearer once the distance to the outside of the 3 x 3 cells exceeds the best.
    Otherwise a count quadtree over the cells is descended best-first, nearest child first,
    skipping empty blocks and every block or cell whose nearest point is farther than the best
    found: far queries cost O(log G) blocks instead of rings of empty cells.
    """
    def scan(c, best, best_d2):
        # A closure, not a function of the arrays: numba would count references to every
        # array argument at each call, once per scanned cell.
        for s in range(cell_count[c]):
            dx = cell_xy[c, s, 0] - qx
            dy = cell_xy[c, s, 1] - qy
            d2 = dx * dx + dy * dy
            if d2 <= best_d2:
                i = cell_ids[c, s]
                if d2 < best_d2 or i < best:
                    best = i
                    best_d2 = d2
        return best, best_d2

    cx = min(max(int(qx / cs), 0), g - 1)  # a floor, once clamped (see _cell_at)
    cy = min(max(int(qy / cs), 0), g - 1)
    c0 = cy * g + cx
    if cell_count[c0]:
        best, best_d2 = scan(c0, best, best_d2)
    inner = min(_inner_bound(qx, cx, 1, cs), _inner_bound(qy, cy, 1, cs))
    if best != NONE and inner > 0.0 and inner * inner > best_d2:
        return best
    for iy in range(max(cy - 1, 0), min(cy + 1, g - 1) + 1):
        dy = _gap(qy, iy, cs)
        for ix in range(max(cx - 1, 0), min(cx + 1, g - 1) + 1):
            c = iy * g + ix
            if c == c0 or cell_count[c] == 0:
                continue
            dx = _gap(qx, ix, cs)
            if dx * dx + dy * dy <= best_d2:
                best, best_d2 = scan(c, best, best_d2)
    inner = min(_inner_bound(qx, cx, 2, cs), _inner_bound(qy, cy, 2, cs))
    if best != NONE and inner > 0.0 and inner * inner > best_d2:
        return best
    # Best-first descent of the count quadtree; stack entries are (level, bx, by).
    stack[0, 0] = levels
    stack[0, 1] = 0
    stack[0, 2] = 0
    top = 1
    while top > 0:
        top -= 1
        k = stack[top, 0]
        bx = stack[top, 1]
        by = stack[top, 2]
        size = cs * (1 << k)
        gx = _gap(qx, bx, size)
        gy = _gap(qy, by, size)
        if gx * gx + gy * gy > best_d2:
            continue
        if k == 1:
            for iy in range(2 * by, min(2 * by + 2, g)):
                for ix in range(2 * bx, min(2 * bx + 2, g)):
                    c = iy * g + ix
                    if cell_count[c] == 0 or (abs(ix - cx) <= 1 and abs(iy - cy) <= 1):
                        continue
                    dx = _gap(qx, ix, cs)
                    dy = _gap(qy, iy, cs)
                    if dx * dx + dy * dy <= best_d2:
                        best, best_d2 = scan(c, best, best_d2)
            continue
        # children, pushed farthest first so that the one nearest the query pops first: the
        # diagonal opposite, then the two beside, then the quadrant toward the query
        child_off = _level_offset(levels, k - 1)
        child_side = 1 << (levels - k + 1)
        ax = 1 if qx >= (bx + 0.5) * size else 0
        ay = 1 if qy >= (by + 0.5) * size else 0
        for j in range(4):
            kx = 2 * bx + (ax ^ (1 - (j >> 1)))  # j: 0 flips both, 1 flips x, 2 flips y
            ky = 2 * by + (ay ^ (1 - (j & 1)))
            if kx << (k - 1) >= g or ky << (k - 1) >= g:
                continue
            if pyramid[child_off + ky * child_side + kx] == 0:
                continue
            stack[top, 0] = k - 1
            stack[top, 1] = kx
            stack[top, 2] = ky
            top += 1
    return best


@njit(cache=True)
def anchor_node(tree, flags, mode, rx, ry, radius):
    """The node nearest to (rx, ry) at distance < ``radius`` with a clear corridor to it (the
    authors' re-anchoring, docs/rules.md §4, paper rules); NONE if none. Scans the grid cells in range."""
    g = tree.meta[M_GRID]
    cs = tree.params[P_CELL]
    cr = int(math.ceil(radius / cs))
    cx0 = min(max(int(rx / cs), 0), g - 1)
    cy0 = min(max(int(ry / cs), 0), g - 1)
    n = 0
    near = tree.near_ids  # alive nodes, each once: <= cap
    for cy in range(max(cy0 - cr, 0), min(cy0 + cr, g - 1) + 1):
        for cx in range(max(cx0 - cr, 0), min(cx0 + cr, g - 1) + 1):
            c = cy * g + cx
            for slot in range(tree.cell_count[c]):
                i = tree.cell_ids[c, slot]
                if (tree.xy[i, 0] - rx) ** 2 + (tree.xy[i, 1] - ry) ** 2 < radius * radius:
                    near[n] = i
                    n += 1
    if n == 0:
        return NONE
    d2 = np.empty(n)
    for k in range(n):
        i = near[k]
        d2[k] = (tree.xy[i, 0] - rx) ** 2 + (tree.xy[i, 1] - ry) ** 2
    order = np.argsort(d2, kind="mergesort")
    for k in range(n):
        i = near[order[k]]
        if not corridor_blocked(flags, mode, rx, ry, tree.xy[i, 0], tree.xy[i, 1]):
            return i
    return NONE
