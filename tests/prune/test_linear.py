"""The linear rule of ``gsparse evolve``: at tipsdest's weights it is tipsdest, to the bit."""

from __future__ import annotations

import numpy as np
import pytest

from graphsparse_cli.config import make_sim_config
from graphsparse_cli.episode import Episode, run_episode
from graphsparse_cli.prune.linear import TERMS, TIPSDEST, LinearPruner, check_weights, linear_retention, weights_of
from graphsparse_cli.prune.node_table import NODE_FEATURES
from graphsparse_cli.prune.tips import TipsPruner


class Recorder:
    """Wraps a pruner; records the ids of every timestep's scored nodes and their scores."""

    def __init__(self, inner) -> None:
        self.inner, self.name, self.checkpoint, self.trained_rules = inner, inner.name, None, None
        self.prunes, self.follows_random_scope = True, False
        self.scores: list[np.ndarray] = []

    def reset(self, seed: int) -> None:
        self.inner.reset(seed)

    def observe(self, view) -> None:
        self.inner.observe(view)

    def retention_scores(self, view):
        s = self.inner.retention_scores(view)
        self.scores.append(s.copy())
        return s


@pytest.mark.parametrize("rules", ["fair", "paper"])
def test_at_tipsdest_weights_it_deletes_what_tipsdest_deletes(rules):
    config = make_sim_config("dense", 150, rules=rules)
    for seed in (3, 4):
        a, b = Recorder(TipsPruner("tipsdest")), Recorder(LinearPruner(TIPSDEST))
        ra, rb = run_episode(config, a, seed), run_episode(config, b, seed)
        assert len(a.scores) == len(b.scores) > 5
        for x, y in zip(a.scores, b.scores):
            assert np.array_equal(x, y)  # the same retention, so the same nodes go
        assert ra.trace.pruned == rb.trace.pruned and ra.trace.nodes == rb.trace.nodes
        assert ra.row["coverage_pct"] == rb.row["coverage_pct"] and ra.row["nodes_pruned"] == rb.row["nodes_pruned"]


def test_other_weights_delete_other_nodes():
    config = make_sim_config("dense", 150, rules="fair")
    other = LinearPruner(weights_of(depth=1.0, age=-1.0, destination_order=-0.5, age_progress=2.0))
    a, b = run_episode(config, TipsPruner("tipsdest"), 3), run_episode(config, other, 3)
    assert a.trace.nodes != b.trace.nodes


def test_progress_weights_act_through_the_view_progress():
    feats = np.random.default_rng(0).random((6, len(NODE_FEATURES))).astype(np.float32)
    feats[:, NODE_FEATURES.index("reparent_blocked")] = 0
    w = weights_of(age_progress=-1.0)
    assert np.array_equal(linear_retention(feats, w, 0.0), np.zeros(6))
    assert np.allclose(linear_retention(feats, w, 0.5), -0.5 * feats[:, NODE_FEATURES.index("age")])


def test_the_guard_comes_first():
    feats = np.zeros((2, len(NODE_FEATURES)), np.float32)
    feats[0, NODE_FEATURES.index("reparent_blocked")] = 1
    feats[1, :] = 1
    feats[1, NODE_FEATURES.index("reparent_blocked")] = 0
    w = np.full(len(TERMS), 100.0)  # the largest weights allowed, all for node 1
    s = linear_retention(feats, w, 1.0)
    assert s[0] > s[1]


def test_weights_are_checked():
    with pytest.raises(ValueError, match="12 weights"):
        check_weights(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        check_weights(np.full(len(TERMS), 1e3))
    with pytest.raises(ValueError, match="unknown weight"):
        weights_of(height=1.0)


def test_progress_of_the_view():
    config = make_sim_config("dense", 40, rules="fair")
    ep = Episode(config, 1)
    assert config.rules.budget == "counter"  # fair: the one counter of 1 + attempts per move
    assert ep.decision_view().progress == ep.explorer.counter / 40 < 0.5  # after the pre-loop step
    seen = []
    while not ep.done:
        seen.append(ep.decision_view().progress)
        ep.prune(LinearPruner(TIPSDEST))
        ep.advance()
    assert seen == sorted(seen) and ep.decision_view().progress == min(ep.explorer.counter / 40, 1.0)
