"""``results/migrations/add_rule_columns.py``: old episode files get every rule column, the
values the reader filled in before the migration, and nothing else changes."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from graphsparse_cli.config import PROFILES, make_rules, make_sim_config
from graphsparse_cli.experiments.dataset import RULE_COLUMNS, load_dataset
from graphsparse_cli.experiments.results import EPISODE_SCHEMA, TRACE_SCHEMA

SCRIPT = Path(__file__).resolve().parents[2] / "results" / "migrations" / "add_rule_columns.py"


@pytest.fixture(scope="module")
def migration():
    spec = importlib.util.spec_from_file_location("add_rule_columns", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def row(pruner: str, seed: int, rules=None) -> dict:
    """An episode row under ``rules`` (a Rules bundle; None: no rule columns at all)."""
    out = {name: None for name in EPISODE_SCHEMA.names}
    out.update(run_id="run-old", timestamp="2026-01-01T00:00:00+00:00", version="0.1.0", pruner=pruner, density="dense",
               max_moves=100, max_growth_attempts=100, prune_frac=0.96, config_hash="h0", episode=seed, seed=seed,
               coverage_pct=10.0 + seed, moves=30, nodes_mean=50.0, nodes_end=60, nodes_pruned=7, wall_s=1.5)  # fmt: skip
    if rules is not None:
        out.update(make_sim_config(rules=rules).rule_columns())
    return out


def write(path: Path, rows: list[dict], lacks: list[str]) -> pa.Table:
    table = pa.Table.from_pylist(rows, schema=EPISODE_SCHEMA).drop_columns(lacks)
    pq.write_table(table, path)
    return table


def test_old_files_get_the_rule_columns_the_reader_filled_and_a_rerun_changes_nothing(tmp_path, migration, capsys):
    folder = tmp_path / "results" / "old"
    folder.mkdir(parents=True)
    v1 = folder / "episodes-v1-part0000.parquet"  # before the rule profiles: no rule column, and no budget_sum
    v1_table = write(v1, [row(p, s) for p in ("none", "random", "learned") for s in (0, 1)], [*RULE_COLUMNS, "budget_sum"])
    patch = folder / "episodes-v2-part0000.parquet"  # before the patch count and tie order
    walk_off = make_rules("paper", {"walk_off": False})
    scope = make_rules("paper", {"random_scope": "patch"})
    rows = [row("none", 0, walk_off), row("random", 0, PROFILES["paper"]), row("random", 1, scope),
            row("frontier", 0, PROFILES["paper"]), row("learned", 0, PROFILES["clean"])]  # fmt: skip
    patch_table = write(patch, rows, ["rule_patch_count", "rule_tie_order"])
    current = folder / "episodes-new-part0000.parquet"
    write(current, [row("none", 0, PROFILES["fair"])], [])
    trace = {"run_id": "run-old", "config_hash": "h0", "pruner": "none", "density": "dense", "max_moves": 100,
             "episode": 0, "seed": 0, "timestep": 0, "moves": 1, "growth_attempts": 1, "coverage_pct": 1.0, "nodes": 5,
             "pruned": 0}  # fmt: skip
    pq.write_table(pa.Table.from_pylist([trace], schema=TRACE_SCHEMA), folder / "traces-v1-part0000.parquet")
    untouched = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in (current, folder / "traces-v1-part0000.parquet")}

    assert migration.main(["--check", str(tmp_path / "results")]) == 1
    assert migration.main([str(tmp_path / "results")]) == 0
    assert "2 of 3 episode files rewritten" in capsys.readouterr().out
    assert {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in (current, folder / "traces-v1-part0000.parquet")} == untouched
    assert not [p for p in folder.iterdir() if p.name.startswith(".")]  # no temporary file left

    for path, before in ((v1, v1_table), (patch, patch_table)):
        after = pq.read_table(path)
        assert after.schema.names == [n for n in EPISODE_SCHEMA.names if n in after.schema.names]  # the writer's order
        assert all(after.schema.field(n).type == EPISODE_SCHEMA.field(n).type for n in after.schema.names)
        assert set(RULE_COLUMNS) <= set(after.schema.names)
        assert ("budget_sum" in after.schema.names) == (path == patch)  # no other column is added
        for name in before.schema.names:
            if name != "rules" or path == v1:
                assert after.column(name).equals(before.column(name)), name

    old = pq.read_table(v1).to_pylist()
    assert all(r["rules"] == "clean" for r in old)  # v1 rows ran the clean rules: every field clean's
    assert all(r[k] == v for r in old for k, v in make_sim_config(rules="clean").rule_columns().items())
    got = [(r["pruner"], r["rules"], r["rule_patch_count"], r["rule_tie_order"]) for r in pq.read_table(patch).to_pylist()]
    assert got == [
        ("none", "paper+walk_off=false", "floor", "persistent"),  # the patch rules do not act: the profile's values
        ("random", "paper", "floor", "persistent"),  # random over the whole tree: the same
        ("random", "fair+random_scope=patch,tie_order=fresh", "largest_remainder", "fresh"),  # patch-wise: what it ran
        ("frontier", "fair+tie_order=fresh", "largest_remainder", "fresh"),
        ("learned", "clean", "largest_remainder", "fresh"),
    ]

    again = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in folder.iterdir()}
    assert migration.main([str(tmp_path / "results")]) == 0  # idempotent
    assert "0 of 3 episode files rewritten" in capsys.readouterr().out
    assert {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in folder.iterdir()} == again
    assert migration.main(["--check", str(tmp_path / "results")]) == 0
    episodes, _ = load_dataset(folder)  # the reader takes them now
    assert episodes.height == 12 and episodes["rules"].null_count() == 0


def test_an_unknown_layout_is_refused_and_left_alone(tmp_path, migration):
    path = tmp_path / "episodes-odd-part0000.parquet"
    write(path, [row("none", 0, PROFILES["paper"])], ["rule_walk_off"])
    before = path.read_bytes()
    with pytest.raises(SystemExit, match="lacks rule_walk_off; not a layout this migration knows"):
        migration.main([str(tmp_path)])
    assert path.read_bytes() == before
