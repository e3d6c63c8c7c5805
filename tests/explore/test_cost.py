"""The cost model of the authors' 30 s timeout (explore/cost.py)."""

from __future__ import annotations

from graphsparse_cli.config import make_rules, make_sim_config
from graphsparse_cli.episode import END_TIMEOUT_MODEL, run_episode
from graphsparse_cli.explore import cost
from graphsparse_cli.prune.base import NonePruner


def test_step_cost_prices_each_loop_and_the_stalls():
    assert cost.step_cost_s(0, 100, 1, 0) == 0.0
    one = cost.step_cost_s(1000, 50, 1, 0)
    assert one == (1000 * (cost.NEAREST_NS * 50 + 2 * cost.INVALIDATE_NS + cost.FRONTIER_NS)) * 1e-9
    assert cost.step_cost_s(1000, 50, 1, 2) == one + 2 * cost.STALL_S


def test_times_out_per_step_and_by_whole_seconds():
    assert not cost.times_out(30.0, 0) and cost.times_out(30.5, 0)
    assert not cost.times_out(0.99, 30)  # a sub-second step adds no whole second
    assert cost.times_out(1.2, 30) and not cost.times_out(1.2, 29)


def test_rows_carry_the_model_and_the_opt_in_field_ends_the_episode(monkeypatch):
    config = make_sim_config("dense", 40)
    row = run_episode(config, NonePruner(), 2).row
    assert row["model_whole_s"] == 0 and 0.0 < row["model_max_step_s"] < 1.0 and not row["model_timed_out"]
    monkeypatch.setattr(cost, "NEAREST_NS", 1e9)  # every try costs a second: the model binds at once
    timed = make_sim_config("dense", 40, rules=make_rules("paper", {"timeout_model": "true"}))
    row = run_episode(timed, NonePruner(), 2).row
    assert row["end_reason"] == END_TIMEOUT_MODEL and row["model_timed_out"]
    off = run_episode(config, NonePruner(), 2).row  # without the field it only records
    assert off["model_timed_out"] and off["end_reason"] != END_TIMEOUT_MODEL
