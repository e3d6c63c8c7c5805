"""The ``frontier`` pruner: a zero-training rule that keeps the nodes the explorer still needs.

Neither the paper nor the authors' code has one; it is what the headroom study (docs/findings.md)
found best among rules with no learned parameter. Under the patch-wise rule (docs/rules.md §5) a pruner only chooses
*which* nodes of a patch go, so the score ranks nodes inside a patch:

1. **frontier**: the node's unknown pixels, counted in the (2 r + 1)^2 box around its pixel
   (r = 4 px; outside the map counts as known). A node poking into unknown space is where the
   next frontier target and the next growth come from.
2. **guard** (``guard=True``, on): a node is kept first (score + ``GUARD``) when deleting it
   would re-parent a child across a known obstacle (the corridor test of docs/rules.md §3 between the
   node's parent and the child): the explorer would invalidate that child, with its subtree under
   the ``subtree`` rule, at its next step. The test takes one deletion at a time (the node's
   own parent), as if the node went alone; a parent pruned in the same timestep is not foreseen.
3. **ancestors** (``ancestors=True``, off): every node scores at least the frontier score of its
   best descendant, so the tree paths that lead to the frontier survive. Off by default: on the
   headroom study's scratch worlds (paper rules) it added nothing to the guard at moderate and
   dense 100 and cost 3.1 pp at dense 1000 (docs/findings.md, "Headroom").

Ties (e.g. a patch with no frontier at all) go by the patch rule's ``tie_order`` (docs/rules.md
§5): a fresh uniform draw at every decision (``clean``: in such a patch the rule is the random
pruner) or the fixed per-node order of the episode (``paper``, ``fair``: the sticky pruner). It reads the known map and the tree
(:class:`~graphsparse_cli.prune.base.MapGraph`), not the rendered frame, so it works the same
with RGB or grayscale states.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from graphsparse_cli.explore.tree import NONE
from graphsparse_cli.prune.base import Pruner, PruneView
from graphsparse_cli.sim.collision import corridor_blocked
from graphsparse_cli.sim.geometry import pixel_of
from graphsparse_cli.sim.knownmap import FREE_SEEN, OBSTACLE_KNOWN

#: Added to the score of a node whose deletion would re-parent a child across a known obstacle:
#: above any frontier count ((2 r + 1)^2 <= 81 for r = 4).
GUARD = 1.0e4
#: The half-width r of the box whose unknown pixels a node's score counts (px). Not the
#: explorer's frontier radius (docs/rules.md §4), which decides what a frontier node is.
UNKNOWN_RADIUS = 4
KNOWN = FREE_SEEN | OBSTACLE_KNOWN


@njit(cache=True)
def unknown_near(flags, xy, ids, radius):
    """float64[n]: unknown pixels in the (2 radius + 1)^2 box around each node's pixel (clipped
    to the map). Where the boxes hold more pixels than the map, the counts come from a
    summed-area table of the unknown pixels (four reads a node) instead of every box's pixels."""
    h, w = flags.shape
    n = ids.shape[0]
    out = np.zeros(n)
    side = 2 * radius + 1
    if n * side * side <= h * w:
        for k in range(n):
            cx = pixel_of(xy[ids[k], 0])
            cy = pixel_of(xy[ids[k], 1])
            c = 0
            for y in range(max(cy - radius, 0), min(cy + radius + 1, h)):
                for x in range(max(cx - radius, 0), min(cx + radius + 1, w)):
                    if flags[y, x] & KNOWN == 0:
                        c += 1
            out[k] = c
        return out
    table = np.zeros((h + 1, w + 1), dtype=np.int32)  # table[y, x]: unknown pixels above and left of (x, y)
    for y in range(h):
        row = 0
        for x in range(w):
            if flags[y, x] & KNOWN == 0:
                row += 1
            table[y + 1, x + 1] = table[y, x + 1] + row
    for k in range(n):
        cx = pixel_of(xy[ids[k], 0])
        cy = pixel_of(xy[ids[k], 1])
        x0 = min(max(cx - radius, 0), w)
        y0 = min(max(cy - radius, 0), h)
        x1 = max(min(cx + radius + 1, w), x0)
        y1 = max(min(cy + radius + 1, h), y0)
        out[k] = table[y1, x1] - table[y0, x1] - table[y1, x0] + table[y0, x0]
    return out


@njit(cache=True)
def lift_to_ancestors(parent, ids, own, value):
    """``value`` (float64[cap], scratch indexed by node id, cleared here) := max of ``own`` over
    each node's subtree, restricted to the nodes of ``ids``; returns it gathered at ``ids``. Each
    upward walk stops at the first ancestor already as high, so the work is bounded by the tree
    size times the number of distinct levels, not nodes x depth."""
    value[:] = 0.0  # nodes outside ``ids`` (root, robot node) must not stop a walk with old values
    for k in range(ids.shape[0]):
        value[ids[k]] = own[k]
    for k in range(ids.shape[0]):
        v = own[k]
        if v <= 0.0:
            continue
        p = parent[ids[k]]
        while p != NONE and value[p] < v:
            value[p] = v
            p = parent[p]
    out = np.empty(ids.shape[0])
    for k in range(ids.shape[0]):
        out[k] = value[ids[k]]
    return out


@njit(cache=True)
def reparent_blocked(parent, first_child, next_sibling, xy, flags, mode, ids):
    """bool[n]: deleting node ``ids[k]`` would hang one of its children on its parent across a
    known obstacle (the corridor rule of ``mode``)."""
    out = np.zeros(ids.shape[0], dtype=np.bool_)
    for k in range(ids.shape[0]):
        i = ids[k]
        p = parent[i]
        if p == NONE:
            continue
        c = first_child[i]
        while c != NONE:
            if corridor_blocked(flags, mode, xy[c, 0], xy[c, 1], xy[p, 0], xy[p, 1]):  # as node_invalid
                out[k] = True
                break
            c = next_sibling[c]
    return out


class FrontierPruner(Pruner):
    """Keep the nodes whose deletion would cut a child off across a known obstacle, then the nodes
    that border unknown space (and, with ``ancestors``, their ancestors): module docstring."""

    name = "frontier"

    def __init__(self, radius: int = UNKNOWN_RADIUS, ancestors: bool = False, guard: bool = True) -> None:
        if radius < 1:
            raise ValueError(f"frontier radius must be >= 1 px, got {radius}")
        self.radius = radius
        self.ancestors = ancestors
        self.guard = guard
        self._value = np.zeros(0)

    def retention_scores(self, view: PruneView) -> np.ndarray:
        g = view.graph
        if g is None:
            raise ValueError("the frontier pruner needs the known map and the tree (PruneView.graph)")
        ids = np.asarray(view.node_ids, dtype=np.int64)
        score = unknown_near(g.flags, g.xy, ids, self.radius)
        if self.ancestors:
            if self._value.shape[0] < g.parent.shape[0]:
                self._value = np.zeros(g.parent.shape[0])
            score = lift_to_ancestors(g.parent, ids, score, self._value)
        if self.guard:
            blocked = reparent_blocked(g.parent, g.first_child, g.next_sibling, g.xy, g.flags, g.mode, ids)
            score = score + GUARD * blocked
        return score
