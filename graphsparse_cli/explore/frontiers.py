"""Frontier nodes and the explorer's destination searches (docs/rules.md §3, §4).

A frontier node has no observed free pixel within the frontier radius. New frontier nodes are
pushed on the tree's frontier stack in birth order, and entries that stopped being alive frontier
nodes are dropped lazily. A destination search returns the first candidate with a clear corridor
from the robot in the ``candidate_order``: the per-episode hash order of the node ids under the
default ``paper`` rules (:func:`hashed_visible_frontier`), the newest first under ``clean``
(:func:`newest_visible_frontier`). The fallback target (:func:`fallback_frontier`) is the
frontier node farthest from (``paper``) or nearest to (``clean``) the robot, no corridor filter.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from graphsparse_cli.explore.tree import M_STACK, NONE, Tree, node_pixel
from graphsparse_cli.sim.collision import corridor_blocked
from graphsparse_cli.sim.geometry import pixel_of
from graphsparse_cli.sim.knownmap import NEAR_FREE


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
