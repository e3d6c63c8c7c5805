"""Paths through the tree for the explorer's fallback (docs/rules.md §4), one per
``fallback_path`` rule: the authors' path (:func:`authors_fallback_path`, the default ``paper``
rule), two half paths to the root joined after their last common node, so mostly via the root;
and the tree path via the lowest common ancestor (:func:`tree_path`, the ``clean`` rule).
Both write node ids into a buffer (``tree.path``) and return how many.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from graphsparse_cli.explore.tree import M_STAMP, M_TOTAL, NONE
from graphsparse_cli.sim.collision import corridor_blocked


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


@njit(cache=True)
def _half_path(tree, flags, mode, start, buf):
    """The authors' half path from node ``start`` up to the root: a node is kept where the line
    of sight from the last kept node breaks (their ``tp`` walk). Writes the kept ids into
    ``buf`` from ``start`` upward (``buf[0] == start``, the last one the root); returns how many."""
    n = 1
    buf[0] = start
    last = start
    while True:
        p = tree.parent[last]
        if p == NONE:
            if buf[n - 1] != last:
                buf[n] = last
                n += 1
            return n
        front = buf[n - 1]
        fx = tree.xy[front, 0]
        fy = tree.xy[front, 1]
        if corridor_blocked(flags, mode, fx, fy, tree.xy[p, 0], tree.xy[p, 1]) and not corridor_blocked(
            flags, mode, fx, fy, tree.xy[last, 0], tree.xy[last, 1]
        ):
            buf[n] = last
            n += 1
        last = p


@njit(cache=True)
def authors_fallback_path(tree, flags, mode, a, b, out):
    """The authors' fallback path from node ``a`` to node ``b`` (docs/rules.md §4, paper rules, their
    ``RrtInc::step``): both half paths to the root (:func:`_half_path`), read root first, are
    joined after their last common entry (compared up to the first difference; the root at
    least, since the kept nodes of the two walks rarely coincide), so the robot mostly travels
    back through the root. Writes the node ids from ``a`` to ``b`` into ``out``; returns how many."""
    depth = tree.meta[M_TOTAL] + 1  # no chain to the root is longer
    hs = np.empty(depth, dtype=np.int32)
    he = np.empty(depth, dtype=np.int32)
    ns = _half_path(tree, flags, mode, a, hs)
    ne = _half_path(tree, flags, mode, b, he)
    com = 0
    for i in range(1, min(ns, ne)):  # root-first index i is entry n - 1 - i
        if hs[ns - 1 - i] != he[ne - 1 - i]:
            break
        com = i
    k = 0
    for i in range(ns - 1 - com + 1):  # a .. hs[root-first com]
        out[k] = hs[i]
        k += 1
    for i in range(com + 1, ne):  # he[root-first com + 1 ..] .. b
        out[k] = he[ne - 1 - i]
        k += 1
    return k
