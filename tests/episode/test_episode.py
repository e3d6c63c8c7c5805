from __future__ import annotations

import numpy as np
import pytest

from graphsparse_cli.config import make_sim_config
from graphsparse_cli.episode import END_COVERAGE, END_GROWTH, END_MOVES, END_TIME, run_episode
from graphsparse_cli.experiments.evaluate import plan_units
from graphsparse_cli.experiments.pruners import make_pruner
from graphsparse_cli.experiments.results import TIMING_COLUMNS
from graphsparse_cli.prune.base import NonePruner, RandomPruner

TIMINGS = set(TIMING_COLUMNS)


def _strip(row):
    return {k: v for k, v in row.items() if k not in TIMINGS}


@pytest.mark.parametrize("pruner", ["none", "random"])
def test_same_seed_and_config_give_identical_rows(pruner):
    config = make_sim_config("dense", 40)
    a = run_episode(config, make_pruner(pruner), 17)
    b = run_episode(config, make_pruner(pruner), 17)
    assert _strip(a.row) == _strip(b.row)
    assert a.trace == b.trace
    c = run_episode(config, make_pruner(pruner), 18)
    assert _strip(c.row) != _strip(a.row)


@pytest.mark.parametrize("density", ["sparse", "dense"])
def test_coverage_never_decreases_and_stays_at_most_100(density):
    config = make_sim_config(density, 60)
    for pruner in (NonePruner(), RandomPruner()):
        result = run_episode(config, pruner, 3)
        cov = np.array(result.trace.coverage)
        assert np.all(np.diff(cov) >= 0) and cov.max() <= 100.0 and cov.min() > 0
        assert result.row["coverage_final_pct"] == cov[-1]
        # paper rules report the gain over the initial scan's coverage
        assert result.row["coverage_pct"] == cov[-1] - result.row["coverage_initial_pct"]


def test_budgets_end_the_episode():
    """The clean rules' separate budgets (the paper's one counter: tests/episode/test_paper_episode.py)."""
    config = make_sim_config("moderate", 25, rules="clean")
    for seed in range(4):
        row = run_episode(config, NonePruner(), seed).row
        assert row["moves"] <= 25 and row["growth_attempts"] <= 25
        assert row["end_reason"] in (END_MOVES, END_GROWTH, END_COVERAGE)
        if row["end_reason"] == END_MOVES:
            assert row["moves"] == 25
        if row["end_reason"] == END_GROWTH:
            assert row["growth_attempts"] == 25
    apart = make_sim_config("dense", 10, growth_budget=1000, rules="clean")
    row = run_episode(apart, NonePruner(), 0).row
    assert row["max_growth_attempts"] == 1000 and row["moves"] <= 10


def test_time_limit_stops_an_episode():
    config = make_sim_config("dense", 5000, time_limit_s=0.2)
    row = run_episode(config, NonePruner(), 1).row
    assert row["end_reason"] == END_TIME and row["time_limit_s"] == 0.2
    assert row["wall_s"] < 5.0


def test_random_pruning_shrinks_the_graph_and_books_the_nodes():
    config = make_sim_config("dense", 60)
    none = run_episode(config, NonePruner(), 2).row
    rand = run_episode(config, RandomPruner(), 2).row
    assert rand["nodes_pruned"] > 0 and none["nodes_pruned"] == 0
    assert rand["nodes_end"] < 0.2 * none["nodes_end"]
    for row in (none, rand):
        grown_minus_gone = row["nodes_grown"] + 1 - row["nodes_pruned"] - row["nodes_invalidated"]
        assert row["nodes_end"] == grown_minus_gone
        assert row["nodes_peak"] >= row["nodes_end"]


def test_episodes_are_paired_across_pruners():
    config = make_sim_config("dense", 10)
    units = plan_units(config, ["none", "random"], episodes=5, seed=100)
    by_pruner = {p: [(u.episode, u.seed) for u in units if u.pruner == p] for p in ("none", "random")}
    assert by_pruner["none"] == by_pruner["random"] == [(i, 100 + i) for i in range(5)]
