from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graphsparse_cli.config import make_rules, make_sim_config
from graphsparse_cli.episode import Episode
from graphsparse_cli.explore.tree import ROOT
from graphsparse_cli.prune.base import (
    Pruner,
    PruneView,
    RandomPruner,
    floor_shares,
    patch_of,
    patch_shares,
    prune_budget,
    select_prune,
)


def test_prune_budget_is_floor_of_lambda_f_times_growth():
    assert prune_budget(1050, 1000, 0.96, 10**6) == 48  # floor(0.96 * 50)
    assert prune_budget(1025, 1000, 0.96, 10**6) == 24  # exactly 24, not 23 by float error
    assert prune_budget(1001, 1000, 0.96, 10**6) == 0
    assert prune_budget(990, 1000, 0.96, 10**6) == 0  # the tree shrank: nothing to prune
    assert prune_budget(1100, 1000, 0.0, 10**6) == 0
    assert prune_budget(60, 1, 0.96, 20) == 20  # never more than the prunable nodes
    for growth in range(0, 400):
        assert prune_budget(1000 + growth, 1000, 0.96, 10**6) == (96 * growth) // 100


def test_patch_shares_hand_case():
    # 4 patches with 10, 5, 3, 2 nodes (N = 20), budget 7: exact shares 3.5, 1.75, 1.05, 0.7
    # floors 3, 1, 1, 0 (sum 5); the 2 left go to the largest remainders: 0.75 and 0.7
    assert patch_shares(np.array([10, 5, 3, 2]), 7).tolist() == [3, 2, 1, 1]
    # ties in the remainder go to the lower patch index
    assert patch_shares(np.array([1, 1, 1, 1]), 2).tolist() == [1, 1, 0, 0]
    assert patch_shares(np.array([0, 4, 0]), 3).tolist() == [0, 3, 0]
    with pytest.raises(ValueError):
        patch_shares(np.array([1, 1]), 3)


@settings(max_examples=200, deadline=None)
@given(counts=st.lists(st.integers(0, 60), min_size=1, max_size=100), frac=st.floats(0, 1))
def test_patch_shares_are_proportional_and_sum_to_the_budget(counts, frac):
    counts = np.array(counts)
    total = int(counts.sum())
    budget = int(frac * total)
    shares = patch_shares(counts, budget)
    assert shares.sum() == budget
    assert np.all(shares <= counts) and np.all(shares >= 0)
    if total:
        exact = budget * counts / total
        assert np.all(np.abs(shares - exact) < 1.0)  # within one node of the exact share


def test_select_prune_takes_each_patch_share_of_lowest_scores():
    rng = np.random.default_rng(0)
    n = 500
    ids = np.arange(10, 10 + n)
    xy = rng.uniform(0, 249, (n, 2))
    scores = rng.random(n)
    budget = 123
    chosen = select_prune(ids, xy, scores, budget, 25, 250)
    assert len(chosen) == budget and len(set(chosen.tolist())) == budget
    patch = patch_of(xy, 25, 10)
    shares = patch_shares(np.bincount(patch, minlength=100), budget)
    chosen_set = set(chosen.tolist())
    for p in range(100):
        members = np.flatnonzero(patch == p)
        gone = [i for i in members if ids[i] in chosen_set]
        assert len(gone) == shares[p]
        kept = [i for i in members if ids[i] not in chosen_set]
        if gone and kept:  # every pruned node scores no higher than every kept one in its patch
            assert max(scores[gone]) <= min(scores[kept])


@pytest.mark.parametrize("count", ["floor", "largest_remainder"])
def test_select_prune_equals_a_per_patch_sort(count):
    """Against a plain per-patch sort by (score, tie key, id), with many equal scores and
    patches of every size, so that under ``floor`` most patches have no share."""
    rng = np.random.default_rng(11)
    for trial in range(30):
        n = int(rng.integers(50, 3000))
        ids = np.sort(rng.choice(20 * n, n, replace=False))
        xy = rng.uniform(0, 249, (n, 2)) ** rng.uniform(0.5, 1.5) % 249
        scores = rng.integers(0, 4, n).astype(float)
        ties = rng.random(n)
        growth = int(rng.integers(1, n))
        budget = int(0.96 * growth)
        chosen = select_prune(ids, xy, scores, budget, 25, 250, count=count, growth=growth, alive=n + 2,
                              prune_frac=0.96, tie_key=ties)  # fmt: skip
        patch = patch_of(xy, 25, 10)
        counts = np.bincount(patch, minlength=100)
        shares = floor_shares(counts, growth, n + 2, 0.96) if count == "floor" else patch_shares(counts, budget)
        expected = []
        for p in range(100):
            members = sorted(np.flatnonzero(patch == p), key=lambda i: (scores[i], ties[i], ids[i]))
            expected += [ids[i] for i in members[: shares[p]]]
        assert chosen.tolist() == sorted(expected), trial


def test_select_prune_rejects_bad_scores():
    ids = np.arange(3)
    xy = np.zeros((3, 2))
    with pytest.raises(ValueError, match="non-finite"):
        select_prune(ids, xy, np.array([0.1, np.nan, 0.2]), 1, 25, 250)
    with pytest.raises(ValueError, match="scores for 3 nodes"):
        select_prune(ids, xy, np.array([0.1, 0.2]), 1, 25, 250)


class _Recorder(Pruner):
    """Scores like random, and records what it was shown."""

    name = "recorder"

    def __init__(self):
        self.inner = RandomPruner()
        self.views: list[tuple[np.ndarray, int]] = []

    def reset(self, seed):
        self.inner.reset(seed)

    def retention_scores(self, view: PruneView):
        self.views.append((view.node_ids.copy(), view.budget))
        return self.inner.retention_scores(view)


@pytest.mark.parametrize("profile", ["fair", "paper"])
def test_episode_prunes_the_budget_and_never_the_root_or_the_robot_node(profile):
    """Exactly the budget under fair (the exact count); at most it under paper (the floor count)."""
    config = make_sim_config("moderate", 40, rules=make_rules(profile))
    ep = Episode(config, seed=5)
    total_pruned = total_budget = 0
    pruner = _Recorder()
    pruner.reset(5)
    steps = 0
    while not ep.done:
        size_before = ep.tree.n_alive
        robot_node = ep.explorer.robot_node()
        expected = prune_budget(size_before, ep.size_after_prune, 0.96, 10**9)
        budget, pruned = ep.prune(pruner)
        assert budget == min(expected, max(size_before - 2, 0))
        assert pruned == budget if profile == "fair" else pruned <= budget
        total_pruned, total_budget = total_pruned + pruned, total_budget + budget
        assert ep.tree.alive[ROOT] and ep.tree.alive[robot_node]
        assert ep.tree.n_alive == size_before - pruned
        ep.advance()
        steps += 1
    assert steps > 5 and pruner.views
    assert (total_pruned == total_budget) if profile == "fair" else (0 < total_pruned < total_budget)
    for ids, _ in pruner.views:
        assert ROOT not in ids


def test_patch_of_hand_cases():
    xy = np.array([[0.0, 0.0], [24.4, 0.0], [24.6, 0.0], [0.0, 24.6], [249.0, 249.0], [130.0, 60.0]])
    # column = pixel x // 25, row = pixel y // 25, patch = row * 10 + column
    assert patch_of(xy, 25, 10).tolist() == [0, 0, 1, 10, 99, 2 * 10 + 5]


class _Peeker(RandomPruner):
    """Random scores, and a copy of every map a pruner is shown."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[np.ndarray] = []

    def observe(self, view: PruneView) -> None:
        self.seen.append(view.graph.flags.copy())
        view.graph.flags[:] = 0  # scribbling on the view changes nothing in the simulation


def test_a_pruner_cannot_see_an_obstacle_the_robot_has_not_seen():
    from graphsparse_cli.sim.knownmap import OBSTACLE, OBSTACLE_KNOWN

    ep = Episode(make_sim_config("dense", 20), seed=3)
    pruner = _Peeker()
    pruner.reset(3)
    while not ep.done:
        ep.prune(pruner)
        ep.advance()
    km = ep.explorer.km
    truth = (km.flags & OBSTACLE) != 0
    unseen = truth & ((km.flags & OBSTACLE_KNOWN) == 0)
    assert unseen.sum() > 1000, "most obstacles are still unseen (the check is not vacuous)"
    assert len(pruner.seen) > 3
    for flags in pruner.seen:
        assert not (flags & OBSTACLE).any(), "the ground-truth bit reached a pruner"
    last = pruner.seen[-1]
    assert (last & OBSTACLE_KNOWN).any(), "known obstacles are still shown"
    assert truth.sum() == (ep.world.obstacles > 0).sum()  # the scribble did not reach the simulation
