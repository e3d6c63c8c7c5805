"""Fig. 4 from like-with-like rows: every run writes a sidecar naming its machine and workers,
the speedup pairs none and learned only within one run, and the figure and report say where
the ratios were timed."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

import polars as pl
import pytest
from executors import InterruptAfter

from graphsparse_cli import __version__
from graphsparse_cli.cli.app import main
from graphsparse_cli.config import make_sim_config
from graphsparse_cli.experiments.evaluate import LocalPool, Unit, executor_fields, torch_threads
from graphsparse_cli.experiments.ray_pool import RayPool
from graphsparse_cli.experiments.report import build_report
from graphsparse_cli.experiments.results import (
    RUN_INFO_FIELDS,
    ResultsError,
    ResultsWriter,
    SchemaMismatch,
    cpu_model,
    read_run_infos,
    run_info,
    run_info_path,
)
from graphsparse_cli.experiments.speedup import figure4, speedup_grid, speedup_section, timing_text
from graphsparse_cli.experiments.sweep import GRIDS, Cell, Grid, plan, run_sweep

GRID = Grid("tiny", (Cell("dense", 12, 3),), ("none", "random"), seed=40)
MACHINE = {"host": "bench-1", "cpu_model": "AMD EPYC 7B13", "logical_cores": 16}


def rows_of(folder: Path) -> pl.DataFrame:
    return pl.read_parquet(sorted(folder.glob("episodes-*.parquet")))


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    """A folder of one finished run of :data:`GRID` (read it, never write to it)."""
    out = tmp_path_factory.mktemp("swept") / "res"
    run_sweep(GRID, out, LocalPool(1), progress=False)
    return out


def info(run_id: str, workers: int = 2, **machine) -> dict:
    """A sidecar of a local run on :data:`MACHINE` (``machine`` overrides its fields)."""
    base = run_info(run_id, "2026-01-01T00:00:00+00:00", "sweep", "local", workers, None)
    return {**base, **MACHINE, **machine}


# ------------------------------------------------------------------------------------ sidecars


def test_a_sweep_writes_one_sidecar_naming_its_run_machine_and_workers(tmp_path):
    out = tmp_path / "res"
    outcome = run_sweep(GRID, out, LocalPool(1), progress=False)
    rows = rows_of(out)
    run_id = outcome.run.run_id
    assert outcome.run.rows and not outcome.run.interrupted
    assert sorted(p.name for p in out.glob("run-*.json")) == [f"run-{run_id}.json"]
    sidecar = json.loads(run_info_path(out, run_id).read_text())
    assert list(sidecar) == [name for name, _, _ in RUN_INFO_FIELDS]
    assert sidecar["run_id"] == run_id and rows["run_id"].unique().to_list() == [run_id]
    assert sidecar["timestamp"] == rows["timestamp"][0]
    assert (sidecar["command"], sidecar["executor"], sidecar["workers"]) == ("sweep", "local", 1)
    assert sidecar["host"] == platform.node() and sidecar["logical_cores"] == os.cpu_count()
    assert sidecar["cpu_model"] == cpu_model() and sidecar["version"] == __version__
    assert sidecar["torch_threads"] is None  # no learned pruner ran
    assert read_run_infos(out) == {run_id: sidecar}
    again = run_sweep(GRID, out, LocalPool(1), progress=False)
    assert again.run is None and len(list(out.glob("run-*.json"))) == 1  # nothing ran, nothing written


def test_gsparse_eval_writes_a_sidecar_that_says_eval(tmp_path, capsys):
    out = tmp_path / "ev"
    args = ["eval", "--density", "dense", "--moves", "10", "--episodes", "1", "--pruner", "none,random"]
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--workers", "1", "--out", str(out), "--no-progress"])
    assert exit_info.value.code == 0
    (sidecar,) = read_run_infos(out).values()
    assert (sidecar["command"], sidecar["executor"], sidecar["workers"]) == ("eval", "local", 1)
    assert sidecar["run_id"] == rows_of(out)["run_id"][0]


def test_an_executor_says_its_kind_and_workers_and_learned_its_torch_threads():
    assert executor_fields(LocalPool(3)) == ("local", 3)
    assert executor_fields(LocalPool(0)) == ("local", 1)  # 0 or 1: this process
    assert executor_fields(RayPool(workers=4)) == ("ray", 4)
    assert executor_fields(RayPool(address="10.0.0.5:6379")) == ("ray", None)  # a cluster's CPUs are its own
    assert executor_fields(object()) == (None, None)  # another executor: not recorded
    config = make_sim_config("dense", 10)
    assert torch_threads([Unit(config, "none", None, 0, 0)]) is None
    assert torch_threads([Unit(config, "none", None, 0, 0), Unit(config, "learned", "x", 0, 0)]) == 1


def test_an_existing_sidecar_is_never_overwritten(swept, tmp_path):
    row = rows_of(swept).row(0, named=True)
    run_id = row["run_id"]
    path = run_info_path(tmp_path, run_id)
    path.write_text("theirs")
    writer = ResultsWriter(tmp_path, run_id, info=info(run_id))
    writer.add(row, [])
    with pytest.raises(FileExistsError):  # the sidecar goes first, so no part is written either
        writer.flush()
    assert path.read_text() == "theirs" and not list(tmp_path.glob("*.parquet"))


def test_a_sidecar_with_other_keys_or_nulls_is_refused_before_anything_runs(tmp_path):
    bad = info("r")
    del bad["host"]
    with pytest.raises(SchemaMismatch, match="missing \\['host'\\]"):
        ResultsWriter(tmp_path, "r", info=bad)
    with pytest.raises(SchemaMismatch, match="run_id"):
        ResultsWriter(tmp_path, "r", info={**info("r"), "run_id": None})


def test_a_sidecar_that_is_not_json_is_a_one_line_error_naming_it(tmp_path):
    (tmp_path / "run-x.json").write_text("{not json")
    with pytest.raises(ResultsError, match="run-x.json"):
        read_run_infos(tmp_path)


# ------------------------------------------------------------------------------------ the grid


def test_the_fig4_grid_runs_none_and_learned_of_each_world_one_after_the_other():
    grid = GRIDS["fig4"]
    assert grid.cells == GRIDS["speedup"].cells and grid.pruners == ("none", "learned")
    units, _ = plan(grid, checkpoint="ckpt")
    assert len(units) == 2 * sum(c.episodes for c in grid.cells)
    for none, learned in zip(units[::2], units[1::2]):
        assert (none.pruner, learned.pruner) == ("none", "learned")
        assert (none.config, none.seed) == (learned.config, learned.seed)


# ------------------------------------------------------------------------------------ pairing


def test_pairs_of_different_runs_are_left_out_of_a_cell(tmp_path):
    """An interrupted sweep, resumed: world 41's none ran in the first run, its random arm in the
    second. The cell pairs worlds 40 and 42 only, whatever world 41's wall times are."""
    out = tmp_path / "res"
    first = run_sweep(GRID, out, InterruptAfter(3), progress=False)  # none 40, random 40, none 41
    second = run_sweep(GRID, out, LocalPool(1), progress=False)
    rows = rows_of(out)
    split = rows.filter(pl.col("seed") == 41)
    assert split.sort("pruner")["run_id"].to_list() == [first.run.run_id, second.run.run_id]  # none, random
    # world 41's none made very slow: counted, it would raise the ratio
    rows = rows.with_columns(pl.when(pl.col("seed") == 41).then(1e6).otherwise(pl.col("wall_s")).alias("wall_s"))
    grid = speedup_grid(rows, "random")
    paired = rows.filter(pl.col("seed") != 41)
    wall = {p: paired.filter(pl.col("pruner") == p)["wall_s"].mean() for p in ("none", "random")}
    assert grid.n_pairs.tolist() == [[2]] and grid.unpaired == 2
    assert grid.speedup[0, 0] == pytest.approx(wall["none"] / wall["random"])
    assert grid.runs == tuple(sorted([first.run.run_id, second.run.run_id]))
    alone = speedup_grid(rows.filter(pl.col("seed") == 41), "random")
    assert alone is None  # no world with both arms in one run: nothing to draw


# ------------------------------------------------------------------------------------ naming the machine


def test_the_figure_and_section_name_the_machine_the_workers_and_the_run(swept):
    rows = rows_of(swept)
    run_id = rows["run_id"][0]
    grid = speedup_grid(rows, "random")
    infos = {run_id: {**info(run_id, workers=2), "torch_threads": 1}}
    subtitle = " ".join(figure4(grid, "learned", infos).axes[0].get_title().split())
    assert f"run {run_id} on AMD EPYC 7B13, 16 logical cores, host bench-1; 2 local workers, 1 torch thread each" in subtitle
    text = "\n".join(speedup_section(grid, "![Fig. 4](fig4_speedup.png)", None, infos))
    assert f"Timed in run `{run_id}` on AMD EPYC 7B13, 16 logical cores, host bench-1; 2 local workers" in text
    assert "| dense |" in text and "(3)" in text  # the cell's ratio and its 3 pairs


def test_runs_on_other_machines_or_worker_counts_or_unrecorded_are_said_plainly():
    infos = {"a": info("a", workers=1), "b": info("b", workers=2)}
    text = timing_text(("a", "b"), infos)
    assert text.startswith("2 runs (`a`, `b`), not all on one recorded machine and worker count:")
    assert "`a`: AMD EPYC 7B13, 16 logical cores, host bench-1; 1 local worker" in text and "2 local workers" in text
    assert "`c`: machine not recorded" in timing_text(("a", "c"), infos)
    assert timing_text(("a", "b"), {**infos, "b": info("b", workers=1)}).startswith("2 runs (`a`, `b`) on AMD EPYC 7B13")
    assert timing_text(("x",), {}, code=False) == "run x; machine and workers not recorded (no run sidecar)"
    cluster = {**info("r"), "executor": "ray", "workers": None, "cpu_model": None}
    assert "CPU model not recorded" in timing_text(("r",), {"r": cluster}) and "Ray worker count not recorded" in timing_text(
        ("r",), {"r": cluster}
    )


#: The random arm, relabelled as a learned arm: Fig. 4 needs one; the times are real.
RELABELLED = pl.col("pruner") == "random"


def as_learned(frame: pl.DataFrame) -> pl.DataFrame:
    return frame.with_columns(pl.when(RELABELLED).then(pl.lit("learned")).otherwise(pl.col("pruner")).alias("pruner"))


def copy_dataset(source: Path, folder: Path, sidecars: bool) -> Path:
    """``source``'s rows with random relabelled as learned, with or without its sidecars."""
    folder.mkdir(parents=True)
    episodes = rows_of(source).with_columns(
        pl.when(RELABELLED).then(pl.lit("ckpt/learned.pt")).otherwise(pl.col("checkpoint")).alias("checkpoint")
    )
    as_learned(episodes).write_parquet(folder / "episodes-copy-part0000.parquet")
    as_learned(pl.read_parquet(sorted(source.glob("traces-*.parquet")))).write_parquet(folder / "traces-copy-part0000.parquet")
    if sidecars:
        for path in source.glob("run-*.json"):
            (folder / path.name).write_text(path.read_text())
    return folder


def test_a_report_names_the_machine_from_the_sidecars_or_says_it_was_not_recorded(swept, tmp_path):
    source = swept
    (run_id,) = read_run_infos(source)
    with_info = build_report(copy_dataset(source, tmp_path / "with", True), tmp_path / "out-with", formats=("png",))
    assert with_info.speedup_written
    text = (tmp_path / "out-with" / "report.md").read_text()
    assert (
        f"Timed in run `{run_id}` on {cpu_model()}, {os.cpu_count()} logical cores, host {platform.node()}; 1 local worker"
        in text
    )
    old = build_report(copy_dataset(source, tmp_path / "without", False), tmp_path / "out-without", formats=("png",))
    assert old.speedup_written  # a dataset written before sidecars existed still reports
    text = (tmp_path / "out-without" / "report.md").read_text()
    assert f"Timed in run `{run_id}`; machine and workers not recorded (no run sidecar)." in text


def test_a_report_takes_fig4_from_a_speedup_dataset_of_its_own(swept, tmp_path):
    source = swept
    main_rows = copy_dataset(source, tmp_path / "main", False)
    # the main dataset's none and learned of each world in different runs: no like-with-like pair
    mixed = rows_of(main_rows).with_columns(
        pl.when(pl.col("pruner") == "learned").then(pl.lit("other-run")).otherwise(pl.col("run_id")).alias("run_id")
    )
    mixed.write_parquet(main_rows / "episodes-copy-part0000.parquet")
    alone = build_report(main_rows, tmp_path / "alone", formats=("png",))
    assert not alone.speedup_written and "of one world from the same run" in alone.skipped["fig4_speedup"]
    fig4 = copy_dataset(source, tmp_path / "fig4", True)
    both = build_report(main_rows, tmp_path / "both", formats=("png",), speedup_dir=fig4)
    assert both.speedup_written
    text = (tmp_path / "both" / "report.md").read_text()
    assert f"Rows from `{fig4}`; timed in run `" in text and "1 local worker" in text
