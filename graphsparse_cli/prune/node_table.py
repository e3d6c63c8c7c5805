"""The per-node head's view of a state (issue 18, branch): every prunable node grouped by patch,
with the features of :data:`NODE_FEATURES`, as ``[T, M]`` blocks.

Features, each scaled to about [0, 1]: unknown pixels in the (2 r + 1)^2 box around the node
(r = 4, the frontier pruner's count / 81); whether deleting it would re-parent a child across a
known obstacle (the frontier pruner's guard test, 0 / 1); children (/ 8, capped at 1); depth in
the tree (/ 100, capped); age (nodes grown since it, / nodes grown, so the newest is 0); distance
to the robot (/ the map's diagonal); its place in the explorer's destination order
(``PruneView.destination``: 0 = the explorer's first try, the node the ``persistent`` tie order
keeps longest; 0 in views without it). Reads the known map and the tree (``PruneView.graph``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from graphsparse_cli.explore.tree import NONE
from graphsparse_cli.prune.base import PruneView, patch_of
from graphsparse_cli.prune.frontier import UNKNOWN_RADIUS, reparent_blocked, unknown_near

#: The features of a node, in the order of the table's feature axis.
NODE_FEATURES = ("unknown_near", "reparent_blocked", "children", "depth", "age", "robot_distance", "destination_order")
_F = len(NODE_FEATURES)
#: The scale of the unknown-pixel feature: the pixels of the frontier pruner's box.
UNKNOWN_BOX = (2 * UNKNOWN_RADIUS + 1) ** 2
CHILDREN_SCALE = 8.0
DEPTH_SCALE = 100.0


@njit(cache=True)
def children_and_depth(parent, first_child, next_sibling, ids, depth):
    """(children float64[n], depth float64[n]) of ``ids``; ``depth`` (int64[cap], scratch by node
    id, reset here to -1 = unknown, so any buffer will do) memoises the walks up, so the work is bounded by the tree size."""
    depth[:] = -1
    n = ids.shape[0]
    kids = np.zeros(n)
    out = np.zeros(n)
    for k in range(n):
        c = first_child[ids[k]]
        while c != NONE:
            kids[k] += 1.0
            c = next_sibling[c]
        # walk up to the first node of known depth (or the root), then fill the path back down
        i = ids[k]
        steps = 0
        while depth[i] < 0 and parent[i] != NONE:
            i = parent[i]
            steps += 1
        base = depth[i] if depth[i] >= 0 else 0
        if depth[i] < 0:
            depth[i] = 0
        j = ids[k]
        d = base + steps
        out[k] = d
        while depth[j] < 0:
            depth[j] = d
            d -= 1
            j = parent[j]
    return kids, out


def depth_feature(depth: np.ndarray) -> np.ndarray:
    """The table's depth feature: depth / :data:`DEPTH_SCALE`, capped at 1."""
    return np.minimum(depth / DEPTH_SCALE, 1.0)


def age_feature(ids: np.ndarray, n_total: int) -> np.ndarray:
    """The table's age feature: nodes grown since each of ``ids`` / nodes grown (0 = the newest)."""
    return (n_total - 1 - ids) / max(n_total - 1, 1)


def node_features(view: PruneView, robot_xy: tuple[float, float], n_total: int) -> np.ndarray:
    """float32[n, F]: the :data:`NODE_FEATURES` of each of the view's prunable nodes, in the
    view's (ascending id) order, each scaled as the module docstring says."""
    g = view.graph
    if g is None:
        raise ValueError("the node features need the known map and the tree (PruneView.graph)")
    width, height = view.map_size
    ids = np.asarray(view.node_ids, dtype=np.int64)
    xy = np.asarray(view.node_xy, dtype=np.float64)
    kids, depth = children_and_depth(g.parent, g.first_child, g.next_sibling, ids, np.empty(g.parent.shape[0], np.int64))
    return _scaled(
        ids, unknown_near(g.flags, g.xy, ids, UNKNOWN_RADIUS),
        reparent_blocked(g.parent, g.first_child, g.next_sibling, g.xy, g.flags, g.mode, ids), kids, depth,
        view.destination(ids) if view.destination is not None else np.zeros(len(ids)),
        xy, float(robot_xy[0]), float(robot_xy[1]), math.hypot(width, height), n_total,
    )  # fmt: skip


def node_table(
    view: PruneView, robot_xy: tuple[float, float], patch_size: int, n_total: int
) -> tuple[np.ndarray, np.ndarray]:
    """(ids int64[T, M], feats float32[T, M, F]) of the view's prunable nodes: patch t's nodes
    in ascending id in row t (:func:`~graphsparse_cli.prune.base.patch_of`), :data:`NONE` after
    them; M is the largest patch's count (at least 1)."""
    feats = node_features(view, robot_xy, n_total)
    width, height = view.map_size
    per_row = width // patch_size
    ids = np.asarray(view.node_ids, dtype=np.int64)
    patch = patch_of(np.asarray(view.node_xy, dtype=np.float64), patch_size, per_row)
    return _place(ids, patch, per_row * (height // patch_size), feats)


@njit(cache=True)
def _scaled(ids, unknown, blocked, kids, depth, destination, xy, robot_x, robot_y, diagonal, n_total):
    """The features from each node's raw values, scaled as the module docstring says (in
    float64, then stored as float32)."""
    n = ids.shape[0]
    out = np.zeros((n, _F), np.float32)
    grown = max(n_total - 1, 1)
    for k in range(n):
        out[k, 0] = unknown[k] / UNKNOWN_BOX
        out[k, 1] = 1.0 if blocked[k] else 0.0
        out[k, 2] = min(kids[k] / CHILDREN_SCALE, 1.0)
        out[k, 3] = min(depth[k] / DEPTH_SCALE, 1.0)
        out[k, 4] = (n_total - 1 - ids[k]) / grown
        out[k, 5] = math.hypot(xy[k, 0] - robot_x, xy[k, 1] - robot_y) / diagonal
        out[k, 6] = destination[k]
    return out


@njit(cache=True)
def _place(ids, patch, patches, feats):
    """The node table from each node's patch and features (``ids`` ascending): a counting sort
    by patch that keeps the id order."""
    n = ids.shape[0]
    counts = np.zeros(patches, np.int64)
    for k in range(n):
        counts[patch[k]] += 1
    m = max(counts.max(), 1) if patches else 1
    table = np.full((patches, m), NONE, np.int64)
    out = np.zeros((patches, m, _F), np.float32)
    fill = np.zeros(patches, np.int64)
    for k in range(n):
        p = patch[k]
        s = fill[p]
        fill[p] = s + 1
        table[p, s] = ids[k]
        out[p, s, :] = feats[k, :]
    return table, out


def by_node(node_ids: np.ndarray, table: np.ndarray, values: np.ndarray) -> np.ndarray:
    """float64[n]: the value of each node of ``node_ids`` (ascending, as a view's) from
    ``values`` [T, M], laid out as the node table ``table`` [T, M]."""
    where = table != NONE
    out = np.empty(len(node_ids))
    out[np.searchsorted(node_ids, table[where])] = values[where]
    return out
