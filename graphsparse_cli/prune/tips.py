"""The ``tips`` pruner: a zero-training rule that keeps the tree's growing tips (issue 18, ours).

Neither the paper nor the authors' code has it. It came out of a probe of hand rules over the
node head's own features (:mod:`graphsparse_cli.prune.node_table`), run on scratch worlds
5000 .. 5000 + n - 1 under ``fair`` (``benchmarks/probe_rules.py``; none of the reported seeds
0 .. n - 1 nor the validation worlds). Inside each patch's share the rule deletes, lowest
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
(:func:`graphsparse_cli.agent.nodes.teacher_keys`), so its clone can reproduce it exactly.
"""

from __future__ import annotations

import numpy as np

from graphsparse_cli.agent.config import NODE_FEATURES
from graphsparse_cli.config import PATCH_SIZE
from graphsparse_cli.prune.base import Pruner, PruneView
from graphsparse_cli.prune.frontier import GUARD
from graphsparse_cli.prune.node_table import by_node, node_table

#: The weight of depth (/ 100, capped at 1) against age (in [0, 1]).
DEPTH_WEIGHT = 1.0


def tips_retention(feats):  # noqa: ANN001, ANN201 - numpy or torch, the same arithmetic
    """The tips rule's retention score of node features ``[..., F]`` (numpy or torch; float64,
    so that the guard's 1e4 does not round the age away): higher = kept."""
    blocked = feats[..., NODE_FEATURES.index("reparent_blocked")]
    depth = feats[..., NODE_FEATURES.index("depth")]
    age = feats[..., NODE_FEATURES.index("age")]
    return GUARD * blocked + DEPTH_WEIGHT * depth - age


class TipsPruner(Pruner):
    """Keep the guard's nodes, then the young and deep ones: module docstring."""

    name = "tips"

    def retention_scores(self, view: PruneView) -> np.ndarray:
        ids = np.asarray(view.node_ids, dtype=np.int64)
        if len(ids) == 0:
            return np.empty(0)
        table, feats = node_table(view, view.robot_xy, PATCH_SIZE, view.n_total)
        return by_node(ids, table, tips_retention(feats.astype(np.float64)))
