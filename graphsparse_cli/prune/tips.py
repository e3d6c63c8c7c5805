"""The ``tips`` pruner: a zero-training rule that keeps the tree's growing tips (issue 18, ours).

Neither the paper nor the authors' code has it. It came out of a probe of hand rules over the
node head's own features (:mod:`graphsparse_cli.prune.node_table`), run on scratch worlds
5000 .. 5000 + n - 1 under ``fair`` (docs/findings.md; none of the reported seeds 0 .. n - 1
nor the validation worlds). Inside each patch's share the rule deletes, lowest
retention first,

    retention = GUARD x reparent_blocked + DEPTH_WEIGHT x depth - age

with the features as the head sees them: the guard test of the ``frontier`` pruner (deleting
the node would re-parent a child across a known obstacle), depth in the tree / 100 (capped at
1) and age (nodes grown since it / nodes grown: 0 for the newest). So the guard goes first, then
the oldest and shallowest nodes go: the part of the tree grown early, near the start, in space
the robot has long seen, which the explorer rarely needs again, while the young deep branches
it is still growing toward the frontier stay. Without the guard the rule is far below random
(the probe: -4.5 pp at dense 1000), since deleting old inner nodes cuts whole subtrees off.

Age is unique per node, so there are no ties and the ``tie_order`` rule does not act. The same
formula, on the same features (float32, as the node table holds them, then float64), is the node head's imitation teacher ``tips``
(:func:`graphsparse_cli.train.imitation.teacher_keys`), so its clone can reproduce it exactly.
"""

from __future__ import annotations

import numpy as np

from graphsparse_cli.prune.base import Pruner, PruneView
from graphsparse_cli.prune.frontier import GUARD, reparent_blocked
from graphsparse_cli.prune.node_table import NODE_FEATURES, age_feature, children_and_depth, depth_feature

#: The weight of depth (/ 100, capped at 1) against age (in [0, 1]).
DEPTH_WEIGHT = 1.0
#: The ``tipsdest`` variant's weight of the node's place in the explorer's destination order
#: (``destination_order`` in [0, 1), 0 = tried first; 0 for ``tips``).
DEST_WEIGHT = 0.5
#: The tips rules by pruner (and imitation teacher) name: the weight of the destination order.
LATER_WEIGHTS = {"tips": 0.0, "tipsdest": DEST_WEIGHT}


def tips_score(blocked, depth, age, later=0.0, later_weight=0.0):  # noqa: ANN001, ANN201 - numpy or torch
    """The tips rule's retention from its features (float64, so that the guard's 1e4 does not
    round the age away): higher = kept. ``later`` (the destination order) counts only with a
    ``later_weight`` (the ``tipsdest`` variant)."""
    return GUARD * blocked + DEPTH_WEIGHT * depth - age - later_weight * later


def tips_retention(feats, later_weight=0.0):  # noqa: ANN001, ANN201 - numpy or torch
    """:func:`tips_score` of node features ``[..., F]`` laid out as :data:`NODE_FEATURES`."""
    names = ("reparent_blocked", "depth", "age", "destination_order")
    return tips_score(*(feats[..., NODE_FEATURES.index(name)] for name in names), later_weight=later_weight)


def _as_table(x: np.ndarray) -> np.ndarray:
    """A feature as the node table holds it (float32), back in float64."""
    return x.astype(np.float32).astype(np.float64)


class TipsPruner(Pruner):
    """Keep the guard's nodes, then the young and deep ones: module docstring. Computes only its
    features (the node table's own functions and float32 rounding, so the scores equal
    :func:`tips_retention` of the table), not the whole table. ``name`` is one of
    :data:`LATER_WEIGHTS`: ``tipsdest`` also deletes first the nodes the explorer would try last
    as destinations."""

    def __init__(self, name: str = "tips") -> None:
        self.name, self.later_weight = name, LATER_WEIGHTS[name]

    def retention_scores(self, view: PruneView) -> np.ndarray:
        g = view.graph
        if g is None:
            raise ValueError("the tips pruner needs the known map and the tree (PruneView.graph)")
        ids = np.asarray(view.node_ids, dtype=np.int64)
        if len(ids) == 0:
            return np.empty(0)
        blocked = reparent_blocked(g.parent, g.first_child, g.next_sibling, g.xy, g.flags, g.mode, ids)
        _, depth = children_and_depth(g.parent, g.first_child, g.next_sibling, ids, np.empty(g.parent.shape[0], np.int64))
        later = 0.0
        if self.later_weight:
            later = _as_table(view.destination(ids)) if view.destination is not None else np.zeros(len(ids))
        return tips_score(blocked.astype(np.float64), _as_table(depth_feature(depth)),
                          _as_table(age_feature(ids, view.n_total)), later, self.later_weight)  # fmt: skip
