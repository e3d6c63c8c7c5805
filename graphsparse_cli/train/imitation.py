"""The node head's imitation teachers (``run.imitate_teacher``): the zero-training rules whose
choice the training loop hands to the environments as node-head keys during the imitation warm
start (``run.imitate_updates``, :mod:`graphsparse_cli.train.loop`)."""

from __future__ import annotations

import torch

from graphsparse_cli.prune.frontier import GUARD
from graphsparse_cli.prune.node_table import NODE_FEATURES, UNKNOWN_BOX
from graphsparse_cli.prune.tips import LATER_WEIGHTS, tips_retention
from graphsparse_cli.train.config import IMITATION_TEACHERS


def frontier_keys(feats: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """The ``frontier`` pruner's choice as node-head keys [..., T, M] from the node features
    [..., T, M, F] (the imitation warm start, ``run.imitate_updates``): minus its retention
    score (unknown pixels + :data:`GUARD` x the guard test; integers) plus half the node's
    place in the explorer's destination order (< 0.5: it only orders equal scores, the
    explorer's last try first, which is the ``persistent`` tie order), 0 on empty slots. Handed
    to the environment they delete what the frontier pruner deletes (under ``fresh`` ties its
    ties are random draws instead), in the order the teacher's draw is scored."""
    unknown = feats[..., NODE_FEATURES.index("unknown_near")] * UNKNOWN_BOX
    guard = feats[..., NODE_FEATURES.index("reparent_blocked")]
    later = feats[..., NODE_FEATURES.index("destination_order")]
    return torch.where(valid, -(unknown.round() + GUARD * guard) + 0.5 * later, torch.zeros_like(unknown))


def teacher_keys(teacher: str, feats: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """The choice of the pruner ``teacher`` (one of
    :data:`IMITATION_TEACHERS`) as node-head keys
    [..., T, M] (higher = deleted first), 0 on empty slots: :func:`frontier_keys`, or minus the
    ``tips`` (or ``tipsdest``) rule's retention (:func:`~graphsparse_cli.prune.tips.tips_retention`,
    in float64; age makes every key distinct, so the keys delete exactly what that pruner deletes)."""
    if teacher == "frontier":
        return frontier_keys(feats, valid)
    if teacher in LATER_WEIGHTS:
        retention = tips_retention(feats.double(), LATER_WEIGHTS[teacher])
        return torch.where(valid, -retention, torch.zeros_like(feats[..., 0].double()))
    raise ValueError(f"the imitation teacher takes one of {', '.join(IMITATION_TEACHERS)}, got {teacher!r}")
