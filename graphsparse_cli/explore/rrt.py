"""The global RRT of the explorer (docs/rules.md §3) as a structure of arrays with a uniform-grid index.

Node ``i`` is row ``i`` of every per-node array; ids are never reused, so an id is also the
node's birth order (newest = highest id). The root is node 0 and is never deleted. Children are
kept in doubly linked sibling lists so that deletion re-parents them in O(children). The spatial
index is a uniform grid of ``cell_size`` px cells, each a bucket holding its nodes' ids and a
contiguous copy of their positions (swap-remove on deletion): a nearest query scans rings of
cells outward from the query instead of the tree, and invalidation visits only the cells near
newly known obstacles.

Kernels here are pure functions of the arrays they are given; the Python functions validate and
allocate. Capacity grows by reallocation (:func:`reserve`), which every caller runs before
growing, so kernels never write past the end.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from graphsparse_cli.sim.knownmap import (
    C_NEW_OBSTACLES,
    NEAR_EXPLORED,
    NEAR_FREE,
    NEAR_OBSTACLE,
    corridor_blocked,
    pixel_of,
)
from graphsparse_cli.sim.rng import uniform

ROOT = 0
NONE = -1


@njit(cache=True, inline="always")
def node_pixel(v, size):
    """A node's pixel index along an axis of ``size`` px: rounded, and at most ``size - 1`` (the
    authors' bounds admit nodes in (size - 0.5, size), whose rounded pixel their buffer
    arithmetic aliases into the next row; our rule takes the last column / row)."""
    return min(pixel_of(v), size - 1)

# Indices of Tree.meta.
M_TOTAL, M_ALIVE, M_STACK, M_DIRTY, M_STAMP, M_GRID, M_GROWN, M_INVALIDATED = range(8)
M_PRUNED, M_GROWTH_FAILURES, M_LEVELS, M_TRIES = 8, 9, 10, 11
N_META = 12


#: The ``hint`` of a tree saved before hints existed: empty, so :func:`grow` searches without one.
NO_HINT = np.zeros(0, dtype=np.int32)


class Tree(NamedTuple):
    """Arrays of the tree: ``cap`` rows per node array, ``C = G * G`` grid cells of ``B`` slots.

    xy : float64[cap, 2]         node position (x, y) in px
    parent : int32[cap]          parent id (NONE for the root and dead nodes)
    first_child, next_sibling, prev_sibling : int32[cap]   child lists
    alive : uint8[cap]           1 while the node is in the tree
    cell_of : int32[cap]         grid cell of the node
    slot_of : int32[cap]         its slot in that cell's bucket
    cell_count : int32[C]        alive nodes per cell
    cell_ids : int32[C, B]       ids of each cell's nodes (first ``cell_count`` slots)
    cell_xy : float64[C, B, 2]   their positions, stored contiguously for nearest queries
    pyramid : int32[...]         count quadtree over the cells: level k (1..L) holds the alive
                                 nodes of each 2^k x 2^k block of cells, levels stored one after
                                 the other, (2^L / 2^k)^2 entries each, 2^L >= G
    cell_stamp : int32[C]        scratch marks for invalidation
    search : int64[64, 3]        scratch stack of the quadtree descent
    frontier_stack : int32[cap]  candidate frontier ids in birth order (stale ones removed lazily)
    dirty : int32[cap], dirty_flag : uint8[cap]  nodes whose parent edge changed (re-check)
    Scratch arrays, each owned by one kernel (none holds state between calls):
    check_list : int32[2 * cap]  invalidation's nodes to re-check (alive nodes near new
                                 obstacles, at most cap, plus the dirty list, at most cap)
    cell_list : int32[C]         invalidation's cells holding new obstacles (each once)
    subtree_stack : int32[cap]   the depth-first stack of subtree deletion (each node once)
    near_ids : int32[cap]        re-anchoring's candidate nodes within the radius
    path : int32[2 * cap]        a path's node ids: :func:`tree_path` (at most cap) and the
                                 authors' fallback path (two half paths, at most cap each)
    stamp : int32[cap]           scratch marks for path search
    visited : uint8[cap]         1 on nodes the robot ended a move on (docs/rules.md §4, paper rules)
    hint : int32[C]              per grid cell, the nearest node :func:`grow` last found for a
                                 sample in it (NONE: none yet); a search starts from it when
                                 it is alive. Any alive node bounds the nearest distance, so a
                                 stale hint costs time, never the answer. Trees pickled before
                                 it existed hold ``NO_HINT`` (empty: no hints, the same trees).
    meta : int64[N_META]         counters, see the M_* indices
    params : float64[5]          cell size, edge-length upper bound, map width, map height,
                                 bounds rule (1: the authors', samples in [0, W) and nodes
                                 strictly inside; 0: within the pixel centres' range)
    """

    xy: np.ndarray
    parent: np.ndarray
    first_child: np.ndarray
    next_sibling: np.ndarray
    prev_sibling: np.ndarray
    alive: np.ndarray
    cell_of: np.ndarray
    slot_of: np.ndarray
    cell_count: np.ndarray
    cell_ids: np.ndarray
    cell_xy: np.ndarray
    pyramid: np.ndarray
    cell_stamp: np.ndarray
    search: np.ndarray
    frontier_stack: np.ndarray
    dirty: np.ndarray
    dirty_flag: np.ndarray
    check_list: np.ndarray
    cell_list: np.ndarray
    subtree_stack: np.ndarray
    near_ids: np.ndarray
    path: np.ndarray
    stamp: np.ndarray
    visited: np.ndarray
    meta: np.ndarray
    params: np.ndarray
    hint: np.ndarray = NO_HINT

    @property
    def capacity(self) -> int:
        return int(self.xy.shape[0])

    @property
    def n_total(self) -> int:
        """Nodes ever added (alive or not)."""
        return int(self.meta[M_TOTAL])

    @property
    def n_alive(self) -> int:
        return int(self.meta[M_ALIVE])

    def alive_ids(self) -> np.ndarray:
        """int64[n]: ids of the alive nodes, ascending (O(n_total); for tests and checks)."""
        return np.flatnonzero(self.alive[: self.n_total])


P_CELL, P_EDGE_BOUND, P_WIDTH, P_HEIGHT, P_BOUNDS = 0, 1, 2, 3, 4

# Per-node arrays and the value their new rows start with when capacity grows.
_PER_NODE = {
    "xy": 0, "parent": NONE, "first_child": NONE, "next_sibling": NONE, "prev_sibling": NONE,
    "alive": 0, "cell_of": NONE, "slot_of": NONE, "frontier_stack": 0, "dirty": 0,
    "dirty_flag": 0, "stamp": 0, "visited": 0,
}  # fmt: skip
# Scratch arrays sized by capacity: name -> rows per node of capacity (reallocated, zeroed).
_SCRATCH = {"check_list": 2, "subtree_stack": 1, "near_ids": 1, "path": 2}
#: Reach of invalidation around a new obstacle pixel, beyond the clearance or the longest edge:
#: a node (or edge point) within r px of the obstacle's *pixel* may lie r + 0.71 px from its
#: centre (half the pixel diagonal, sqrt(2) / 2 rounded up), and a parent edge is blocked by an
#: obstacle up to the corridor's 2 px half width off the segment.
HALF_PIXEL_DIAGONAL = 0.71
CORRIDOR_HALF_WIDTH = 2.0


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


def reserve(tree: Tree, extra: int) -> Tree:
    """Return ``tree`` with room for ``extra`` more nodes, in the node arrays and in every cell
    bucket (reallocating, doubling, when needed). Kernels that add nodes rely on it.

    The rebinding contract: when it reallocates, the *returned* tree holds the arrays and the
    argument's arrays are stale (their rows past the old capacity do not exist). Every caller
    rebinds (``tree = rrt.reserve(tree, k)``) before it calls a kernel that adds nodes, and
    holds no array of the old tree (a path buffer, an id list) across the call."""
    extra = int(extra)
    need = tree.n_total + extra
    fields: dict[str, np.ndarray] = {}
    if need > tree.capacity:
        cap = tree.capacity
        while cap < need:
            cap *= 2
        for name, fill in _PER_NODE.items():
            old = getattr(tree, name)
            new = np.full((cap,) + old.shape[1:], fill, dtype=old.dtype)
            new[: old.shape[0]] = old
            fields[name] = new
        for name, rows in _SCRATCH.items():
            fields[name] = np.zeros(rows * cap, dtype=np.int32)
    bucket = tree.cell_ids.shape[1]
    need_slots = int(tree.cell_count.max()) + extra
    if need_slots > bucket:
        while bucket < need_slots:
            bucket *= 2
        cells = tree.cell_ids.shape[0]
        ids = np.full((cells, bucket), NONE, dtype=np.int32)
        ids[:, : tree.cell_ids.shape[1]] = tree.cell_ids
        xy = np.zeros((cells, bucket, 2), dtype=np.float64)
        xy[:, : tree.cell_xy.shape[1]] = tree.cell_xy
        fields["cell_ids"], fields["cell_xy"] = ids, xy
    return tree._replace(**fields) if fields else tree


@njit(cache=True, inline="always")
def _cell_at(x, y, cs, g):
    """The grid cell of (x, y): cells of edge ``cs``, ``g`` per side, clamped into the grid."""
    # int() truncates toward zero, which the clamp makes a floor; float // is far slower.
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
def _link_child(tree, c, p):
    """Push ``c`` to the front of ``p``'s child list and set its parent."""
    tree.parent[c] = p
    head = tree.first_child[p]
    tree.prev_sibling[c] = NONE
    tree.next_sibling[c] = head
    if head != NONE:
        tree.prev_sibling[head] = c
    tree.first_child[p] = c


@njit(cache=True, inline="always")
def _unlink_child(tree, c):
    p = tree.parent[c]
    prv = tree.prev_sibling[c]
    nxt = tree.next_sibling[c]
    if prv != NONE:
        tree.next_sibling[prv] = nxt
    else:
        tree.first_child[p] = nxt
    if nxt != NONE:
        tree.prev_sibling[nxt] = prv
    tree.prev_sibling[c] = NONE
    tree.next_sibling[c] = NONE


@njit(cache=True, inline="always")
def _note_edge(tree, c):
    p = tree.parent[c]
    length = math.hypot(tree.xy[c, 0] - tree.xy[p, 0], tree.xy[c, 1] - tree.xy[p, 1])
    if length > tree.params[P_EDGE_BOUND]:
        tree.params[P_EDGE_BOUND] = length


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
def delete_node(tree, i):
    """Delete node ``i`` (not the root): its children are re-parented to its parent and queued
    as dirty, since their new edge has not been checked against the map."""
    p = tree.parent[i]
    _unlink_child(tree, i)
    c = tree.first_child[i]
    while c != NONE:
        nxt = tree.next_sibling[c]
        _link_child(tree, c, p)
        _note_edge(tree, c)
        if tree.dirty_flag[c] == 0:
            tree.dirty_flag[c] = 1
            d = tree.meta[M_DIRTY]
            tree.dirty[d] = c
            tree.meta[M_DIRTY] = d + 1
        c = nxt
    tree.first_child[i] = NONE
    tree.parent[i] = NONE
    _cell_remove(tree, i)
    tree.alive[i] = 0
    tree.meta[M_ALIVE] -= 1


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
        # array argument at each call, which costs more than scanning a cell.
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


@njit(cache=True)
def node_invalid(tree, flags, mode, i):
    """docs/rules.md §3 invalidation test: known obstacle within the clearance, or parent edge blocked
    (the corridor rule of ``mode``, km.mode)."""
    x = tree.xy[i, 0]
    y = tree.xy[i, 1]
    if flags[node_pixel(y, flags.shape[0]), node_pixel(x, flags.shape[1])] & NEAR_OBSTACLE:
        return True
    p = tree.parent[i]
    return corridor_blocked(flags, mode, x, y, tree.xy[p, 0], tree.xy[p, 1])


@njit(cache=True)
def delete_subtree(tree, i):
    """Delete node ``i`` (not the root) and every descendant; returns how many went."""
    _unlink_child(tree, i)
    tree.parent[i] = NONE
    # depth-first over the child lists; each node is pushed once, so the stack holds <= cap
    stack = tree.subtree_stack
    top = 0
    stack[top] = i
    top += 1
    deleted = 0
    while top > 0:
        top -= 1
        u = stack[top]
        c = tree.first_child[u]
        while c != NONE:
            stack[top] = c
            top += 1
            c = tree.next_sibling[c]
        tree.first_child[u] = NONE
        tree.parent[u] = NONE
        _cell_remove(tree, u)
        tree.alive[u] = 0
        tree.meta[M_ALIVE] -= 1
        deleted += 1
    return deleted


@njit(cache=True)
def _drain_dirty(tree, top):
    for d in range(tree.meta[M_DIRTY]):
        c = tree.dirty[d]
        tree.dirty_flag[c] = 0
        tree.check_list[top] = c
        top += 1
    tree.meta[M_DIRTY] = 0
    return top


@njit(cache=True)
def invalidate(tree, km, clearance, subtree):
    """Delete every node that the map made invalid since the last call; returns how many.

    Candidates are the nodes of the cells within ``max(clearance, edge bound + 2)`` px (+ pixel
    rounding) of an obstacle made known since the last call, plus every node whose parent edge
    changed by re-parenting (the dirty list). ``subtree``: an invalid node goes with its whole
    subtree (docs/rules.md §3, paper rules); otherwise its children are re-parented and checked in turn. On
    return no alive node violates the rule. Consumes ``km.new_obstacles``.
    """
    flags = km.flags
    g = tree.meta[M_GRID]
    cs = tree.params[P_CELL]
    n_new = km.counters[C_NEW_OBSTACLES]
    top = 0
    if n_new > 0:
        tree.meta[M_STAMP] += 1
        s_obst = np.int32(tree.meta[M_STAMP])
        # 1. unique cells holding new obstacles, each listed once (cell_stamp)
        cells = tree.cell_list
        check = tree.check_list
        n_cells = 0
        for k in range(n_new):
            c = _cell_index(tree, km.new_obstacles[k, 0], km.new_obstacles[k, 1])
            if tree.cell_stamp[c] != s_obst:
                tree.cell_stamp[c] = s_obst
                cells[n_cells] = c
                n_cells += 1
        reach = max(clearance, tree.params[P_EDGE_BOUND] + CORRIDOR_HALF_WIDTH) + HALF_PIXEL_DIAGONAL
        cr = int(math.ceil(reach / cs))
        tree.meta[M_STAMP] += 1
        s_cand = np.int32(tree.meta[M_STAMP])
        all_cells = n_cells * (2 * cr + 1) ** 2 >= g * g
        # 2. every node of the cells within cr of those cells is a candidate, each once (<= cap)
        if all_cells:
            for c in range(g * g):
                for slot in range(tree.cell_count[c]):
                    check[top] = tree.cell_ids[c, slot]
                    top += 1
        else:
            for j in range(n_cells):
                c0 = cells[j]
                cx0 = c0 % g
                cy0 = c0 // g
                for cy in range(max(cy0 - cr, 0), min(cy0 + cr, g - 1) + 1):
                    for cx in range(max(cx0 - cr, 0), min(cx0 + cr, g - 1) + 1):
                        c = cy * g + cx
                        if tree.cell_stamp[c] == s_cand:
                            continue
                        tree.cell_stamp[c] = s_cand
                        for slot in range(tree.cell_count[c]):
                            check[top] = tree.cell_ids[c, slot]
                            top += 1
        km.counters[C_NEW_OBSTACLES] = 0
    top = _drain_dirty(tree, top)
    deleted = 0
    while top > 0:
        while top > 0:
            top -= 1
            i = tree.check_list[top]
            if i != ROOT and tree.alive[i] and node_invalid(tree, flags, km.mode, i):
                if subtree:
                    deleted += delete_subtree(tree, i)
                else:
                    delete_node(tree, i)
                    deleted += 1
        top = _drain_dirty(tree, 0)
    tree.meta[M_INVALIDATED] += deleted
    return deleted


@njit(cache=True)
def is_frontier(tree, flags, i):
    """A frontier node has no observed free pixel within the frontier radius (docs/rules.md §3)."""
    return not flags[node_pixel(tree.xy[i, 1], flags.shape[0]), node_pixel(tree.xy[i, 0], flags.shape[1])] & NEAR_FREE


@njit(cache=True)
def _frontier_live(tree, flags, i):
    return tree.alive[i] == 1 and is_frontier(tree, flags, i)


@njit(cache=True, inline="always")
def _candidate(tree, i, rpx, rpy, robot_node, skip_visited):
    """Not the robot's node (nor on its pixel), and, with ``skip_visited``, never visited."""
    if i == robot_node or (skip_visited and tree.visited[i]):
        return False
    return not (pixel_of(tree.xy[i, 0]) == rpx and pixel_of(tree.xy[i, 1]) == rpy)


@njit(cache=True)
def compact_frontier(tree, flags):
    """Drop the stack entries that are no longer alive frontier nodes (order kept); returns
    how many are left. Frontier status only ever goes away, so the stack stays a superset."""
    stack = tree.frontier_stack
    kept = 0
    for r in range(tree.meta[M_STACK]):
        i = stack[r]
        if _frontier_live(tree, flags, i):
            stack[kept] = i
            kept += 1
    tree.meta[M_STACK] = kept
    return kept


@njit(cache=True)
def newest_visible_frontier(tree, flags, mode, rx, ry, robot_node=-1, skip_visited=False):
    """Newest frontier node with a clear corridor (``mode``'s rule) from the robot at (rx, ry)
    that is a candidate (:func:`_candidate`); NONE if there is none. Stale stack entries seen on
    the way are dropped."""
    stack = tree.frontier_stack
    top = tree.meta[M_STACK]
    write = top
    r = top - 1
    found = NONE
    rpx = pixel_of(rx)
    rpy = pixel_of(ry)
    while r >= 0:
        i = stack[r]
        r -= 1
        if not _frontier_live(tree, flags, i):
            continue
        write -= 1
        stack[write] = i
        if not _candidate(tree, i, rpx, rpy, robot_node, skip_visited):
            continue
        if not corridor_blocked(flags, mode, rx, ry, tree.xy[i, 0], tree.xy[i, 1]):
            found = i
            break
    kept = top - write
    for j in range(kept):  # close the gap left by dropped entries, order preserved
        stack[r + 1 + j] = stack[write + j]
    tree.meta[M_STACK] = r + 1 + kept
    return found


@njit(cache=True, inline="always")
def hash_priority(i, salt):
    """A fixed pseudo-random priority of node id ``i`` (splitmix64 of ``i ^ salt``)."""
    z = (np.uint64(i) ^ salt) + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def hash_priorities(ids, salt):
    """uint64[n]: :func:`hash_priority` of each id of ``ids`` (int64[n]): the order in which the
    explorer tries nodes as destinations (lowest first), which the ``persistent`` tie order of
    the patch rule reads (docs/rules.md §5)."""
    out = np.empty(ids.shape[0], dtype=np.uint64)
    for k in range(ids.shape[0]):
        out[k] = hash_priority(ids[k], salt)
    return out


@njit(cache=True)
def hashed_visible_frontier(tree, flags, mode, rx, ry, robot_node, skip_visited, salt):
    """The first frontier node in the hash order (:func:`hash_priority` with the episode's
    ``salt``, uint64) that is a candidate and has a clear corridor; NONE if none. Emulates the
    authors' iteration over a hash map (docs/rules.md §4, paper rules); O(F log F) in the frontier size F."""
    n = compact_frontier(tree, flags)
    if n == 0:
        return NONE
    keys = np.empty(n, dtype=np.uint64)
    for k in range(n):
        keys[k] = hash_priority(tree.frontier_stack[k], salt)
    order = np.argsort(keys)
    rpx = pixel_of(rx)
    rpy = pixel_of(ry)
    for k in range(n):
        i = tree.frontier_stack[order[k]]
        if not _candidate(tree, i, rpx, rpy, robot_node, skip_visited):
            continue
        if not corridor_blocked(flags, mode, rx, ry, tree.xy[i, 0], tree.xy[i, 1]):
            return i
    return NONE


@njit(cache=True)
def fallback_frontier(tree, flags, rx, ry, robot_node, skip_visited, farthest):
    """The candidate frontier node nearest to (or, with ``farthest``, farthest from) (rx, ry),
    no corridor filter; NONE if none. Newest wins ties. Compacts the frontier stack."""
    n = compact_frontier(tree, flags)
    best = NONE
    best_d2 = -1.0 if farthest else np.inf
    rpx = pixel_of(rx)
    rpy = pixel_of(ry)
    for r in range(n):
        i = tree.frontier_stack[r]
        if not _candidate(tree, i, rpx, rpy, robot_node, skip_visited):
            continue
        d2 = (tree.xy[i, 0] - rx) ** 2 + (tree.xy[i, 1] - ry) ** 2
        if (d2 >= best_d2) if farthest else (d2 <= best_d2):
            best = i
            best_d2 = d2
    return best


def nearest_frontier(tree: "Tree", flags: np.ndarray, rx: float, ry: float) -> int:
    """Frontier node nearest to (rx, ry), not on the robot's own pixel; NONE if none."""
    return int(fallback_frontier(tree, flags, rx, ry, NONE, False, False))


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


@njit(cache=True)
def tree_path(tree, a, b, out):
    """Write the node ids of the tree path from ``a`` to ``b`` (both ends included) into
    ``out`` (int32[>= cap], mutated); returns its length."""
    tree.meta[M_STAMP] += 1
    s = np.int32(tree.meta[M_STAMP])
    u = a
    while u != NONE:
        tree.stamp[u] = s
        u = tree.parent[u]
    v = b
    nb = 0
    while tree.stamp[v] != s:
        v = tree.parent[v]
        nb += 1
    lca = v
    k = 0
    u = a
    while u != lca:
        out[k] = u
        k += 1
        u = tree.parent[u]
    out[k] = lca
    k += 1
    v = b
    for j in range(nb):
        out[k + nb - 1 - j] = v
        v = tree.parent[v]
    return k + nb
