"""A linear rule over the node features: the small parametric pruner that ``gsparse evolve``
searches (issue 31, ours).

Each prunable node's retention (higher = kept) is

    retention = GUARD x reparent_blocked + sum_f (w_f + v_f x progress) x f

over the node head's features (:data:`~graphsparse_cli.prune.node_table.NODE_FEATURES`) other
than the guard, with ``progress`` the episode's moves / lambda_M (``PruneView.progress``). The
re-parent guard stays first, as in the ``frontier`` and ``tips`` rules: no weight can outvote
it, since the features are in [0, 1] and :data:`MAX_WEIGHT` bounds the weights. Inside each
patch's share the lowest retention goes (docs/rules.md §5), so only the weights' direction
matters, not their scale.

:data:`TERMS` names the 12 weights in the order of a weight vector: each feature's constant
weight ``w_f``, then each feature's progress weight ``v_f``. :data:`TIPSDEST` is the
``tipsdest`` rule in this space (depth 1, age -1, destination order -0.5, all else 0): the sum
is taken left to right in float64 over the float32 features, so at those weights every score
equals :class:`~graphsparse_cli.prune.tips.TipsPruner`'s to the bit and the same nodes go.
"""

from __future__ import annotations

import numpy as np

from graphsparse_cli.prune.base import Pruner, PruneView
from graphsparse_cli.prune.frontier import GUARD
from graphsparse_cli.prune.node_table import NODE_FEATURES, node_features
from graphsparse_cli.prune.tips import DEPTH_WEIGHT, DEST_WEIGHT

#: The features a weight multiplies: every node feature but the guard.
SCORED = tuple(f for f in NODE_FEATURES if f != "reparent_blocked")
_COLUMNS = np.array([NODE_FEATURES.index(f) for f in SCORED])
_GUARD_COLUMN = NODE_FEATURES.index("reparent_blocked")
#: The weight vector's names: ``<feature>`` (constant), then ``<feature>*progress``.
TERMS = SCORED + tuple(f"{f}*progress" for f in SCORED)
#: The bound on every weight's size, so the guard (1e4 x 0/1) always comes first.
MAX_WEIGHT = 100.0


def weights_of(**named: float) -> np.ndarray:
    """float64[len(TERMS)]: the named weights (``depth=1.0``, ``age_progress=...`` for
    ``age*progress``), 0 for the rest."""
    out = np.zeros(len(TERMS))
    for name, value in named.items():
        term = name.replace("_progress", "*progress")
        if term not in TERMS:
            accepted = ", ".join(t.replace("*progress", "_progress") for t in TERMS)
            raise ValueError(f"unknown weight {name!r}; accepted: {accepted}")
        out[TERMS.index(term)] = value
    return out


#: ``tipsdest`` as a weight vector (:mod:`graphsparse_cli.prune.tips`).
TIPSDEST = weights_of(depth=DEPTH_WEIGHT, age=-1.0, destination_order=-DEST_WEIGHT)


def check_weights(weights: np.ndarray) -> np.ndarray:
    """The weights as float64[len(TERMS)], finite and within :data:`MAX_WEIGHT`; else ValueError."""
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (len(TERMS),):
        raise ValueError(f"a linear rule has {len(TERMS)} weights ({', '.join(TERMS)}), got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(np.abs(w) > MAX_WEIGHT):
        raise ValueError(f"a linear rule's weights must be finite and within +-{MAX_WEIGHT:g}")
    return w


def linear_retention(feats: np.ndarray, weights: np.ndarray, progress: float) -> np.ndarray:
    """float64[n]: the retention of nodes with features ``feats`` float32[n, F] (as
    :data:`NODE_FEATURES`) under ``weights`` (as :data:`TERMS`) at ``progress``."""
    k = len(SCORED)
    coef = weights[:k] + weights[k:] * progress
    score = GUARD * feats[:, _GUARD_COLUMN].astype(np.float64)
    for j, column in enumerate(_COLUMNS):  # left to right, as tips_score adds its terms
        score = score + coef[j] * feats[:, column].astype(np.float64)
    return score


class LinearPruner(Pruner):
    """Keep the guard's nodes, then rank by a weighted sum of the node features: module
    docstring. ``name``/``checkpoint``/``trained_rules`` as the rows should record them (a
    checkpoint of ``gsparse evolve`` loads as ``learned``)."""

    def __init__(self, weights: np.ndarray, name: str = "linear", checkpoint: str | None = None, trained_rules=None) -> None:  # noqa: ANN001
        self.weights = check_weights(weights)
        self.name, self.checkpoint, self.trained_rules = name, checkpoint, trained_rules

    def retention_scores(self, view: PruneView) -> np.ndarray:
        if view.graph is None:
            raise ValueError("the linear pruner needs the known map and the tree (PruneView.graph)")
        if len(view.node_ids) == 0:
            return np.empty(0)
        return linear_retention(node_features(view, view.robot_xy, view.n_total), self.weights, view.progress)
