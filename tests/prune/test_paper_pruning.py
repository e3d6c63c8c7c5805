"""The paper rules of docs/rules.md §1-5 for pruning: global random pruning, against an oracle
written here."""

from __future__ import annotations

import numpy as np
import pytest

from graphsparse_cli.config import make_sim_config
from graphsparse_cli.episode import Episode
from graphsparse_cli.prune.base import RandomPruner, select_global

# --- 12. global random pruning -------------------------------------------------------------------


@pytest.mark.parametrize("budget", [0, 1, 7, 30, 50])
def test_select_global_prunes_exactly_the_lowest_scores(budget):
    rng = np.random.default_rng(budget)
    ids = np.sort(rng.choice(10_000, size=50, replace=False)).astype(np.int64)
    scores = rng.random(50)
    chosen = select_global(ids, scores, budget)
    expected = np.sort(ids[np.argsort(scores)[:budget]])
    assert np.array_equal(chosen, expected)
    assert len(chosen) == budget
    if 0 < budget < 50:
        kept = np.setdiff1d(ids, chosen)
        score_of = dict(zip(ids.tolist(), scores.tolist()))
        assert max(score_of[i] for i in chosen) < min(score_of[i] for i in kept)


def test_select_global_breaks_ties_oldest_first_and_checks_the_score_count():
    ids = np.array([3, 9, 12, 40, 41], dtype=np.int64)
    scores = np.array([0.5, 0.2, 0.5, 0.5, 0.9])
    assert select_global(ids, scores, 2).tolist() == [3, 9]
    assert select_global(ids, scores, 3).tolist() == [3, 9, 12]
    with pytest.raises(ValueError):
        select_global(ids, scores[:3], 2)


class _Recorder(RandomPruner):
    """Random scores, and what each timestep's view held: (ids, xy, scores, budget)."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]] = []

    def retention_scores(self, view):
        scores = super().retention_scores(view)
        self.calls.append((view.node_ids.copy(), view.node_xy.copy(), np.asarray(scores).copy(), view.budget))
        return scores


@pytest.mark.parametrize("profile", ["paper", "clean"])
def test_random_pruner_scope_follows_the_rules(profile):
    """What was deleted, against an oracle written here: ``global`` (paper) deletes the budget's
    lowest scores over the whole tree (oldest first on ties); ``patch`` (clean) deletes in each
    25 px patch only that patch's lowest scores, so it differs from the global choice."""
    config = make_sim_config("moderate", moves=60, rules=profile)
    ep = Episode(config, 0)
    pruner = _Recorder()
    pruner.reset(0)
    differs = 0
    while not ep.done and len(pruner.calls) < 8:
        alive_before = set(ep.tree.alive_ids().tolist())
        ep.prune(pruner)
        deleted = alive_before - set(ep.tree.alive_ids().tolist())
        ep.advance()
        if not pruner.calls or len(deleted) == 0:
            continue
        ids, xy, scores, budget = pruner.calls[-1]
        assert len(deleted) == budget
        ranked = sorted(range(len(ids)), key=lambda k: (scores[k], ids[k]))
        global_pick = {int(ids[k]) for k in ranked[:budget]}
        if profile == "paper":
            assert deleted == global_pick
            continue
        patch = [(int((x + 0.5) // 25), int((y + 0.5) // 25)) for x, y in xy]
        for p in set(patch):
            mine = [k for k in ranked if patch[k] == p]  # this patch's nodes, lowest score first
            gone = [int(ids[k]) in deleted for k in mine]
            assert gone == sorted(gone, reverse=True), f"patch {p}: a kept node scored below a deleted one"
        differs += deleted != global_pick
    assert len(pruner.calls) >= 3
    assert profile == "paper" or differs > 0
