"""Growing the tree (docs/rules.md §3): a new tree holding its root, a node added under a given
parent, and RRT growth toward uniform samples of the map.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from graphsparse_cli.explore.spatial_index import _cell_at, _cell_insert, _nearest, _pyramid_add
from graphsparse_cli.explore.tree import (
    M_ALIVE,
    M_GRID,
    M_GROWN,
    M_GROWTH_FAILURES,
    M_LEVELS,
    M_STACK,
    M_TOTAL,
    M_TRIES,
    N_META,
    NONE,
    P_BOUNDS,
    P_CELL,
    P_EDGE_BOUND,
    ROOT,
    Tree,
    _link_child,
    _note_edge,
    node_pixel,
)
from graphsparse_cli.sim.knownmap import NEAR_EXPLORED, NEAR_FREE, NEAR_OBSTACLE
from graphsparse_cli.sim.rng import uniform


def new_tree(
    root_xy: tuple[float, float],
    width: int,
    height: int,
    cell_size: int = 5,
    capacity: int = 4096,
    bucket: int = 64,
    authors_bounds: bool = False,
) -> Tree:
    """A tree holding only its root at ``root_xy``; ``authors_bounds`` picks the bounds rule."""
    if cell_size <= 0:
        raise ValueError(f"cell size must be positive, got {cell_size}")
    capacity = max(int(capacity), 16)
    grid = int(math.ceil(max(width, height) / cell_size))
    cells = grid * grid
    levels = max(1, int(math.ceil(math.log2(grid))))
    pyramid_size = sum((2 ** (levels - k)) ** 2 for k in range(1, levels + 1))
    i32 = np.int32
    tree = Tree(
        xy=np.zeros((capacity, 2), dtype=np.float64),
        parent=np.full(capacity, NONE, dtype=i32),
        first_child=np.full(capacity, NONE, dtype=i32),
        next_sibling=np.full(capacity, NONE, dtype=i32),
        prev_sibling=np.full(capacity, NONE, dtype=i32),
        alive=np.zeros(capacity, dtype=np.uint8),
        cell_of=np.full(capacity, NONE, dtype=i32),
        slot_of=np.full(capacity, NONE, dtype=i32),
        cell_count=np.zeros(cells, dtype=i32),
        cell_ids=np.full((cells, bucket), NONE, dtype=i32),
        cell_xy=np.zeros((cells, bucket, 2), dtype=np.float64),
        pyramid=np.zeros(pyramid_size, dtype=i32),
        cell_stamp=np.zeros(cells, dtype=i32),
        search=np.zeros((64, 3), dtype=np.int64),
        frontier_stack=np.zeros(capacity, dtype=i32),
        dirty=np.zeros(capacity, dtype=i32),
        dirty_flag=np.zeros(capacity, dtype=np.uint8),
        check_list=np.zeros(2 * capacity, dtype=i32),
        cell_list=np.zeros(cells, dtype=i32),
        subtree_stack=np.zeros(capacity, dtype=i32),
        near_ids=np.zeros(capacity, dtype=i32),
        path=np.zeros(2 * capacity, dtype=i32),
        stamp=np.zeros(capacity, dtype=i32),
        visited=np.zeros(capacity, dtype=np.uint8),
        meta=np.zeros(N_META, dtype=np.int64),
        params=np.array([cell_size, 0.0, width, height, float(authors_bounds)], dtype=np.float64),
        hint=np.full(cells, NONE, dtype=i32),
    )
    tree.meta[M_GRID] = grid
    tree.meta[M_LEVELS] = levels
    _insert_root(tree, float(root_xy[0]), float(root_xy[1]))
    return tree


@njit(cache=True)
def _insert_root(tree, x, y):
    tree.xy[ROOT, 0] = x
    tree.xy[ROOT, 1] = y
    tree.parent[ROOT] = NONE
    tree.alive[ROOT] = 1
    _cell_insert(tree, ROOT)
    tree.meta[M_TOTAL] = 1
    tree.meta[M_ALIVE] = 1


@njit(cache=True, inline="always")
def add_node(tree, flags, x, y, p):
    """Append a node at (x, y) under parent ``p``; returns its id. Capacity must be reserved."""
    i = tree.meta[M_TOTAL]
    tree.xy[i, 0] = x
    tree.xy[i, 1] = y
    tree.alive[i] = 1
    tree.first_child[i] = NONE
    _link_child(tree, i, p)
    _note_edge(tree, i)
    _cell_insert(tree, i)
    tree.meta[M_TOTAL] = i + 1
    tree.meta[M_ALIVE] += 1
    tree.meta[M_GROWN] += 1
    if not flags[node_pixel(y, flags.shape[0]), node_pixel(x, flags.shape[1])] & NEAR_FREE:
        s = tree.meta[M_STACK]
        tree.frontier_stack[s] = i
        tree.meta[M_STACK] = s + 1
    return i


@njit(cache=True)
def grow(tree, flags, rng, k, step, max_tries, check_reach=True):
    """Grow ``k`` nodes (docs/rules.md §3); returns how many hit the ``max_tries`` bound instead.

    One try: sample a point uniformly over the map, find the nearest alive node, place a node
    ``step`` px from it toward the sample; accept if it lies inside the map and its pixel has no
    known obstacle within the clearance (``NEAR_OBSTACLE``) and, when ``check_reach``, some
    observed free pixel within reach (``NEAR_EXPLORED``). Bounds: samples in ``[0, W - 1)`` and
    nodes in ``[0, W - 1]``, or the authors' samples in ``[0, W)`` and nodes in ``(0, W)``
    (``params[P_BOUNDS]``). Node pixels round in both. ``rng`` (uint64[4]) is advanced.
    """
    h, w = flags.shape
    # Arrays bound once, and the node append as a closure over them: this is the hottest loop
    # of the simulator, and numba counts references to arrays at every call that passes them.
    # `append` does exactly what add_node does (tests hold the two to identical trees).
    xy, parent, alive, meta, params = tree.xy, tree.parent, tree.alive, tree.meta, tree.params
    first_child, next_sibling, prev_sibling = tree.first_child, tree.next_sibling, tree.prev_sibling
    cell_count, cell_ids, cell_xy, cell_of, slot_of = (
        tree.cell_count, tree.cell_ids, tree.cell_xy, tree.cell_of, tree.slot_of
    )
    pyramid, search, frontier_stack, hint = tree.pyramid, tree.search, tree.frontier_stack, tree.hint
    g = meta[M_GRID]
    hinted = hint.shape[0] == cell_count.shape[0]
    levels = meta[M_LEVELS]
    cs = params[P_CELL]

    def append(x, y, p):
        i = meta[M_TOTAL]
        xy[i, 0] = x
        xy[i, 1] = y
        alive[i] = 1
        first_child[i] = NONE
        parent[i] = p  # push to the front of p's child list
        head = first_child[p]
        prev_sibling[i] = NONE
        next_sibling[i] = head
        if head != NONE:
            prev_sibling[head] = i
        first_child[p] = i
        params[P_EDGE_BOUND] = max(params[P_EDGE_BOUND], math.hypot(x - xy[p, 0], y - xy[p, 1]))
        c = _cell_at(x, y, cs, g)
        slot = cell_count[c]
        cell_ids[c, slot] = i
        cell_xy[c, slot, 0] = x
        cell_xy[c, slot, 1] = y
        cell_of[i] = c
        slot_of[i] = slot
        cell_count[c] = slot + 1
        _pyramid_add(pyramid, levels, g, c, 1)
        meta[M_TOTAL] = i + 1
        meta[M_ALIVE] += 1
        meta[M_GROWN] += 1
        if not flags[node_pixel(y, h), node_pixel(x, w)] & NEAR_FREE:
            top = meta[M_STACK]
            frontier_stack[top] = i
            meta[M_STACK] = top + 1

    authors = params[P_BOUNDS] != 0.0
    span_x = w if authors else w - 1
    span_y = h if authors else h - 1
    failures = 0
    tries = 0
    for _ in range(k):
        placed = False
        for _try in range(max_tries):
            tries += 1
            sx = uniform(rng) * span_x
            sy = uniform(rng) * span_y
            # Start from the node nearest to the last sample in this cell: a sample far from a
            # small tree then skips most of the count quadtree (the same answer either way).
            start = NONE
            start_d2 = np.inf
            sc = 0
            if hinted:
                sc = _cell_at(sx, sy, cs, g)
                start = hint[sc]
                if start != NONE and alive[start]:
                    start_d2 = (xy[start, 0] - sx) ** 2 + (xy[start, 1] - sy) ** 2
                else:
                    start = NONE
            near = _nearest(cell_count, cell_ids, cell_xy, pyramid, search, g, levels, cs, sx, sy, start, start_d2)
            if hinted:
                hint[sc] = near
            dx = sx - xy[near, 0]
            dy = sy - xy[near, 1]
            d = math.hypot(dx, dy)
            if d < 1e-12:
                continue
            nx = xy[near, 0] + dx / d * step
            ny = xy[near, 1] + dy / d * step
            # inside the map: within the pixel centres' range, so that every node lies inside
            # its grid cell (the nearest search's distance bounds rely on it)
            if authors:
                if not (0.0 < nx < w and 0.0 < ny < h):
                    continue
            elif not (0.0 <= nx <= w - 1 and 0.0 <= ny <= h - 1):
                continue
            f = flags[node_pixel(ny, h), node_pixel(nx, w)]
            if f & NEAR_OBSTACLE or (check_reach and not f & NEAR_EXPLORED):
                continue
            append(nx, ny, near)
            placed = True
            break
        if not placed:
            failures += 1
    tree.meta[M_GROWTH_FAILURES] += failures
    tree.meta[M_TRIES] += tries
    return failures
