"""The global RRT of the explorer (docs/rules.md §3): its arrays, their indices and capacity.

The tree is a structure of arrays (:class:`Tree`). Node ``i`` is row ``i`` of every per-node
array; ids are never reused, so an id is also the node's birth order (newest = highest id). The
root is node 0 and is never deleted. Children are kept in doubly linked sibling lists so that
deletion re-parents them in O(children); the list operations are here, for growth and deletion.

The kernels over these arrays, one job per module of :mod:`graphsparse_cli.explore`:
``spatial_index`` (the grid of cells, nearest queries), ``growth`` (a new tree, adding nodes,
RRT growth), ``deletion`` (deleting nodes, invalidation), ``frontiers`` (frontier nodes and the
destination searches) and ``paths`` (the fallback paths through the tree).

Kernels are pure functions of the arrays they are given; the Python functions validate and
allocate. Capacity grows by reallocation (:func:`reserve`), which every caller runs before
growing, so kernels never write past the end.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from graphsparse_cli.sim.geometry import pixel_of

ROOT = 0
#: "No node": the one sentinel of every node-id array (a parent, a child list's end, an empty
#: slot of the node table). A draw's rank has its own, ``plackett_luce.NOT_DRAWN``.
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


def reserve(tree: Tree, extra: int) -> Tree:
    """Return ``tree`` with room for ``extra`` more nodes, in the node arrays and in every cell
    bucket (reallocating, doubling, when needed). Kernels that add nodes rely on it.

    The rebinding contract: when it reallocates, the *returned* tree holds the arrays and the
    argument's arrays are stale (their rows past the old capacity do not exist). Every caller
    rebinds (``tree = reserve(tree, k)``) before it calls a kernel that adds nodes, and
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
