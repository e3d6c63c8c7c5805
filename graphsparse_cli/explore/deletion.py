"""Deleting nodes (docs/rules.md §3): one node, its children re-parented (pruning, and the
``reparent`` invalidation rule of ``clean``); a whole subtree (the ``subtree`` rule of the default
``paper`` rules); and invalidation, which deletes the nodes that newly known obstacles or a
changed parent edge made invalid.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from graphsparse_cli.explore.spatial_index import _cell_index, _cell_remove
from graphsparse_cli.explore.tree import (
    M_ALIVE,
    M_DIRTY,
    M_GRID,
    M_INVALIDATED,
    M_STAMP,
    NONE,
    P_CELL,
    P_EDGE_BOUND,
    ROOT,
    _link_child,
    _note_edge,
    _unlink_child,
    node_pixel,
)
from graphsparse_cli.sim.collision import corridor_blocked
from graphsparse_cli.sim.knownmap import C_NEW_OBSTACLES, NEAR_OBSTACLE

#: Reach of invalidation around a new obstacle pixel, beyond the clearance or the longest edge:
#: a node (or edge point) within r px of the obstacle's *pixel* may lie r + 0.71 px from its
#: centre (half the pixel diagonal, sqrt(2) / 2 rounded up), and a parent edge is blocked by an
#: obstacle up to the corridor's 2 px half width off the segment.
HALF_PIXEL_DIAGONAL = 0.71
CORRIDOR_HALF_WIDTH = 2.0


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
