"""The patch rule's count (floor | largest_remainder) and tie order (persistent | fresh), the
sticky pruner, and old checkpoints scoring as before (docs/rules.md §5-6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graphsparse_cli.config import PROFILES, make_rules, make_sim_config
from graphsparse_cli.episode import Episode, run_episode
from graphsparse_cli.prune.base import PruneView, StickyPruner, floor_shares, patch_of, select_prune

SIZE, PATCH = 250, 25


def hand_made(counts: dict[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Node ids and positions: ``counts[p]`` nodes inside patch ``p`` (row-major 10 x 10)."""
    xy = []
    for p, c in counts.items():
        row, col = divmod(p, SIZE // PATCH)
        for k in range(c):
            xy.append([col * PATCH + 2 + (k % 20), row * PATCH + 2 + (k // 20)])
    return np.arange(1, len(xy) + 1, dtype=np.int64), np.array(xy, dtype=np.float64)


COUNTS = {0: 7, 1: 13, 12: 1, 45: 29, 99: 50}


def per_patch(chosen: np.ndarray, ids: np.ndarray, xy: np.ndarray) -> dict[int, int]:
    patch = patch_of(xy[np.isin(ids, chosen)], PATCH, SIZE // PATCH)
    return {int(p): int(c) for p, c in zip(*np.unique(patch, return_counts=True))}


def test_floor_deletes_floor_of_pf_times_n_p_per_patch():
    ids, xy = hand_made(COUNTS)
    growth, alive = 37, len(ids) + 2  # alive counts the root and the robot's node too
    budget = math.floor(0.96 * growth)
    chosen = select_prune(ids, xy, np.zeros(len(ids)), budget, PATCH, SIZE, count="floor", growth=growth, alive=alive,
                          prune_frac=0.96)  # fmt: skip
    pf = np.float32(np.float32(0.96) * np.float32(growth)) / np.float32(alive)
    want = {p: int(np.floor(pf * np.float32(c))) for p, c in COUNTS.items()}
    assert per_patch(chosen, ids, xy) == {p: c for p, c in want.items() if c > 0}
    assert want == {0: 2, 1: 4, 12: 0, 45: 10, 99: 17}  # by hand: pf = 35.52 / 102 = 0.348
    assert len(chosen) == 33 < budget == 35  # remainders are dropped


def test_largest_remainder_deletes_exactly_the_budget():
    ids, xy = hand_made(COUNTS)
    for budget in (1, 35, 57, len(ids)):
        chosen = select_prune(ids, xy, np.zeros(len(ids)), budget, PATCH, SIZE, count="largest_remainder")
        assert len(chosen) == budget
    got = per_patch(select_prune(ids, xy, np.zeros(len(ids)), 35, PATCH, SIZE), ids, xy)
    assert got == {0: 2, 1: 5, 45: 10, 99: 18}  # shares 2.45, 4.55, 0.35, 10.15, 17.5 by largest remainder


def test_floor_shares_in_float32():
    assert floor_shares(np.array([10, 0, 3]), 0, 50, 0.96).tolist() == [0, 0, 0]
    assert floor_shares(np.array([100]), 25, 100, 0.96).tolist() == [24]  # 0.96 * 25 = 24 exactly in float32


def test_lowest_scores_go_and_ties_follow_the_tie_key():
    ids, xy = hand_made({3: 6})
    scores = np.array([0.5, 0.1, 0.5, 0.5, 0.9, 0.5])
    key = np.array([5, 0, 1, 4, 0, 2])  # among the 0.5s: id 3 (key 1), then id 6 (key 2)
    chosen = select_prune(ids, xy, scores, 3, PATCH, SIZE, tie_key=key)
    assert chosen.tolist() == [2, 3, 6]


def _two_decisions(profile: str) -> tuple[np.ndarray, np.ndarray]:
    """Two decisions with equal scores on the same nodes of a grown episode."""
    ep = Episode(make_sim_config("dense", 100, rules=make_rules(profile)), 4)
    while ep.tree.n_alive < 200:
        ep.advance()
    ids, xy = ep.prunable_nodes()
    chosen = []
    for _ in range(2):
        chosen.append(select_prune(ids, xy, np.zeros(len(ids)), 60, PATCH, SIZE, tie_key=ep.tie_key(ids)))
    return chosen[0], chosen[1]


def test_persistent_keeps_the_same_survivors_and_fresh_does_not():
    first, second = _two_decisions("paper")
    assert len(first) == 60 and np.array_equal(first, second)
    first, second = _two_decisions("clean")
    assert len(first) == 60 and not np.array_equal(first, second)


def test_persistent_prunes_the_explorers_last_try_first():
    """Among equal scores the node with the highest hash priority (the explorer tries it last) goes first."""
    from graphsparse_cli.explore.frontiers import hash_priorities

    ep = Episode(make_sim_config("dense", 100, rules=make_rules("paper")), 9)
    ep.advance()
    ids, xy = ep.prunable_nodes()
    key = ep.tie_key(ids)
    assert np.array_equal(np.argsort(key), np.argsort(hash_priorities(ids, ep.explorer.salt))[::-1])


def test_sticky_scores_are_drawn_once_per_node_in_birth_order():
    a, b = StickyPruner(), StickyPruner()
    a.reset(3), b.reset(3)

    def view(ids):
        ids = np.asarray(ids, dtype=np.int64)
        return PruneView(ids, np.zeros((len(ids), 2)), (SIZE, SIZE), 1, lambda **_: None)

    first = a.retention_scores(view([1, 2, 5]))
    later = a.retention_scores(view([2, 5, 9]))
    assert later[:2].tolist() == first[1:].tolist()  # kept
    assert b.retention_scores(view([9]))[0] == later[2]  # node 9's draw does not depend on when it is seen
    b.reset(4)
    assert b.retention_scores(view([9]))[0] != later[2]


def test_fair_is_paper_with_the_exact_count():
    fair, paper = PROFILES["fair"], PROFILES["paper"]
    assert fair.patch_count == "largest_remainder" and paper.patch_count == "floor"
    assert [k for k in fair.__dataclass_fields__ if getattr(fair, k) != getattr(paper, k)] == ["patch_count"]
    assert fair.label() == "fair" and make_rules("paper", {"patch_count": "largest_remainder"}).label() == "fair"


@pytest.mark.parametrize(
    "profile, seed, coverage, pruned, end",
    [
        ("paper", 0, 7.331287151792999, 2591, 373),
        ("paper", 2, 5.15300117693213, 2483, 499),
        ("fair", 0, 7.704262014841291, 2617, 337),
        ("fair", 2, 7.722636327971754, 2652, 360),
    ],
)
def test_the_shipped_checkpoints_score_as_before(profile, seed, coverage, pruned, end):
    """Each profile's shipped network (under fair the node head's, no longer its default
    pruner), under its own rules, gives the rows the release before the action-head interface
    wrote (eac30ec; the v1 checkpoint this test pinned before was retired with the v1 actor)."""
    from graphsparse_cli.agent.pruner import LearnedPruner

    pruner = LearnedPruner(rules=PROFILES[profile])
    row = run_episode(make_sim_config("dense", 100, rules=PROFILES[profile]), pruner, seed).row
    assert (row["coverage_pct"], row["nodes_pruned"], row["nodes_end"], row["rules_mismatch"]) == (coverage, pruned, end, False)


@pytest.mark.parametrize("change", [{"patch_count": "largest_remainder"}, {"tie_order": "fresh"}])
def test_the_patch_rules_do_not_act_on_none_or_the_global_random_arm(change):
    """Their ablation rows equal paper's row by row: only patch-wise pruners read them."""
    from graphsparse_cli.experiments.pruners import make_pruner

    for pruner in ("none", "random"):
        for seed in (0, 5):
            rows = [run_episode(make_sim_config("dense", 30, rules=make_rules("paper", sets)), make_pruner(pruner), seed).row
                    for sets in ({}, change)]  # fmt: skip
            keys = ("coverage_pct", "nodes_end", "nodes_pruned", "budget_sum", "moves", "growth_attempts")
            assert [rows[0][k] for k in keys] == [rows[1][k] for k in keys]
            assert rows[0]["rules"] == "paper" and rows[1]["rules"] != "paper"


def test_tips_keeps_the_guard_then_deletes_the_oldest_and_shallowest_first():
    from graphsparse_cli.prune.node_table import NODE_FEATURES
    from graphsparse_cli.prune.tips import tips_retention

    f = np.zeros((1, 4, len(NODE_FEATURES)))
    col = {name: i for i, name in enumerate(NODE_FEATURES)}
    # node: 0 old and shallow, 1 old but deep, 2 the newest, 3 the oldest but guarded
    f[0, :, col["age"]] = [0.9, 0.9, 0.0, 1.0]
    f[0, :, col["depth"]] = [0.1, 0.8, 0.1, 0.1]
    f[0, :, col["reparent_blocked"]] = [0, 0, 0, 1]
    f[0, :, col["unknown_near"]] = [1.0, 0.0, 0.0, 0.0]  # the tips rule does not look at it
    order = np.argsort(tips_retention(f)[0])  # lowest retention: deleted first
    assert order.tolist() == [0, 1, 2, 3]


def test_tipsdest_also_deletes_the_explorer_s_last_destination_tries_first():
    from graphsparse_cli.prune.node_table import NODE_FEATURES
    from graphsparse_cli.prune.tips import DEST_WEIGHT, tips_retention

    f = np.zeros((1, 3, len(NODE_FEATURES)))
    col = {name: i for i, name in enumerate(NODE_FEATURES)}
    # equal depth; node 0 a little older, node 1 the explorer's last try, node 2 its first
    f[0, :, col["age"]] = [0.5, 0.4, 0.4]
    f[0, :, col["destination_order"]] = [0.0, 0.9, 0.05]
    assert np.argsort(tips_retention(f)[0]).tolist()[0] == 0  # tips: the oldest goes first
    assert np.argsort(tips_retention(f, DEST_WEIGHT)[0]).tolist() == [1, 0, 2]


def test_tips_under_fair_deletes_exactly_the_budget_and_the_same_seed_gives_the_same_row():
    from graphsparse_cli.prune.tips import TipsPruner

    sim = make_sim_config("moderate", 40, rules="fair")
    row = run_episode(sim, TipsPruner(), 3).row
    assert row["nodes_pruned"] == row["budget_sum"] > 0
    again = run_episode(sim, TipsPruner(), 3).row
    assert (again["coverage_pct"], again["nodes_end"]) == (row["coverage_pct"], row["nodes_end"])
