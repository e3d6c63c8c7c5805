"""Invariants that hold under every rule: ``paper`` with each field at its ``clean`` value and
``clean`` with each field at its ``paper`` value, a few short episodes each (issue 20).

After every timestep: the robot's recorded node is within 1.5 px of the robot, or there is none;
the tree's structure is sound (alive parents, no cycle, counts and indexes in step). Every row
fits the schema exactly, with no null outside the columns that may be null.
"""

from __future__ import annotations

import math

import pytest
from naive import check_tree

from graphsparse_cli.config import PROFILES, field_changes, make_sim_config
from graphsparse_cli.episode import run_episode
from graphsparse_cli.experiments.evaluate import trace_rows
from graphsparse_cli.experiments.pruners import make_pruner
from graphsparse_cli.experiments.results import (
    EPISODE_SCHEMA,
    NULLABLE_EPISODE_COLUMNS,
    TRACE_SCHEMA,
    ResultsWriter,
    SchemaMismatch,
    check_rows,
)
from graphsparse_cli.explore.travel import ARRIVAL_PX, R_X, R_Y
from graphsparse_cli.explore.tree import NONE

COMBINATIONS = [(p, k, v) for p, q in (("paper", "clean"), ("clean", "paper")) for k, v in field_changes(p, q)]


def check_timestep(ep) -> None:
    ex = ep.explorer
    if ex.node != NONE and ex.tree.alive[ex.node]:
        d = math.hypot(ex.robot[R_X] - ex.tree.xy[ex.node, 0], ex.robot[R_Y] - ex.tree.xy[ex.node, 1])
        assert d <= ARRIVAL_PX, f"robot {d:.1f} px from its recorded node {ex.node}"
    check_tree(ex.tree)


@pytest.mark.parametrize("profile, field, value", COMBINATIONS, ids=[f"{p}+{k}" for p, k, _ in COMBINATIONS])
def test_invariants_hold_under_every_single_field_change(profile, field, value):
    rules = PROFILES[profile].override({field: value})
    same = [name for name, bundle in PROFILES.items() if bundle == rules]  # paper + the exact count is fair
    assert rules.label() == (same[0] if same else f"{profile}+{field}={str(value).lower() if isinstance(value, bool) else value}")
    # random (global under paper) and sticky (patch-wise, so the patch count and tie order act)
    for density, seed, pruner in (("sparse", 1, "random"), ("dense", 2, "random"), ("dense", 3, "sticky")):
        config = make_sim_config(density, 15, rules=rules)
        result = run_episode(config, make_pruner(pruner), seed, on_timestep=check_timestep)
        row = {"run_id": "r", "timestamp": "t", **result.row}
        check_rows([row], EPISODE_SCHEMA, NULLABLE_EPISODE_COLUMNS)
        check_rows(trace_rows(row, result), TRACE_SCHEMA, frozenset())
        assert row["nodes_pruned"] > 0 and row["timesteps"] > 0


def _row() -> dict:
    result = run_episode(make_sim_config("dense", 5), make_pruner("random"), 0)
    return {"run_id": "r", "timestamp": "t", **result.row}


@pytest.mark.parametrize("change", ["rename", "drop", "extra", "null"])
def test_a_row_that_does_not_fit_the_schema_is_an_error_and_nothing_is_written(tmp_path, change):
    row = _row()
    if change == "rename":
        row["pruned_nodes"] = row.pop("nodes_pruned")
    elif change == "drop":
        del row["coverage_pct"]
    elif change == "extra":
        row["budget_total"] = 1
    else:
        row["coverage_pct"] = None
    writer = ResultsWriter(tmp_path, "run")
    with pytest.raises(SchemaMismatch):
        writer.add(row, [])
    writer.flush()
    assert list(tmp_path.iterdir()) == []


def test_a_fitting_row_is_written():
    check_rows([_row()], EPISODE_SCHEMA, NULLABLE_EPISODE_COLUMNS)  # the real row fits: the check is not vacuous
