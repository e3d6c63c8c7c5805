from __future__ import annotations

import fcntl
import multiprocessing
import os
import signal
from pathlib import Path

import polars as pl
import pytest
from executors import InterruptAfter

from graphsparse_cli.experiments.evaluate import LocalPool
from graphsparse_cli.experiments.pruners import PRUNERS
from graphsparse_cli.experiments.results import TIMING_COLUMNS
from graphsparse_cli.experiments.sweep import Cell, Grid, GridError, load_grid, plan, run_sweep

GRID = Grid("tiny", (Cell("sparse", 8, 3), Cell("dense", 12, 2)), ("none", "random"), seed=40)
VOLATILE = ["run_id", "timestamp", *TIMING_COLUMNS]


def _rows(folder: Path) -> pl.DataFrame:
    return pl.read_parquet(sorted(folder.glob("episodes-*.parquet"))).drop(VOLATILE)


def test_every_pruner_of_a_config_sees_the_same_seeds():
    units, missing = plan(GRID)
    assert missing == []
    for cell in GRID.cells:
        seeds = {
            p: sorted(u.seed for u in units if u.pruner == p and u.config.episode.max_moves == cell.moves)
            for p in GRID.pruners
        }
        assert seeds["none"] == seeds["random"] == [40 + i for i in range(cell.episodes)]


def test_a_killed_sweep_resumes_to_exactly_the_uninterrupted_rows(tmp_path):
    whole = tmp_path / "whole"
    run_sweep(GRID, whole, LocalPool(1), progress=False)
    resumed = tmp_path / "resumed"
    first = run_sweep(GRID, resumed, InterruptAfter(4), progress=False)
    assert first.run.interrupted and len(first.run.rows) == 4
    assert _rows(resumed).height == 4  # the finished episodes are on disk
    second = run_sweep(GRID, resumed, LocalPool(1), progress=False)
    assert second.skipped == 4 and len(second.run.rows) == 10 - 4
    keys = ["config_hash", "pruner", "seed"]
    a, b = _rows(whole).sort(keys), _rows(resumed).sort(keys)
    assert a.height == b.height == 10 and b.select(keys).is_duplicated().sum() == 0
    assert a.equals(b)
    third = run_sweep(GRID, resumed, LocalPool(1), progress=False)
    assert third.run is None and third.skipped == 10
    files = sorted(p.name for p in resumed.glob("*.parquet"))
    assert len(set(files)) == len(files) and len(files) == 4  # two runs, one part each, two kinds


def test_scale_and_missing_pruners(monkeypatch):
    monkeypatch.delitem(PRUNERS, "learned", raising=False)  # as before the learned pruner lands
    grid = Grid("g", (Cell("dense", 10, 100),), ("none", "learned"))
    units, missing = plan(grid, scale=0.05)
    assert missing == ["learned"] and len(units) == 5
    with pytest.raises(GridError):
        plan(grid, scale=0)


def test_toml_grid(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('pruners = ["none"]\nseed = 7\n[[config]]\ndensity = "moderate"\nmoves = 9\nepisodes = 2\n')
    grid = load_grid(str(path))
    assert grid == Grid("mine", (Cell("moderate", 9, 2),), ("none",), 7)
    bad = tmp_path / "bad.toml"
    bad.write_text("pruners = ['none']\n")
    with pytest.raises(GridError, match="config"):
        load_grid(str(bad))
    with pytest.raises(GridError, match="accepted: table1, speedup"):
        load_grid("no-such-grid")


@pytest.mark.parametrize(
    "text, says",
    [
        ('pruners = "none"\n[[config]]\ndensity = "dense"\nmoves = 9\nepisodes = 2\n', "pruners"),
        ('pruners = ["rnadom"]\n[[config]]\ndensity = "dense"\nmoves = 9\nepisodes = 2\n', "pruners"),
        ('pruners = ["none"]\n[[config]]\ndensity = "dense"\nmoves = 8.7\nepisodes = 2\n', "moves must be an integer"),
        ('pruners = ["none"]\n[[config]]\ndensity = "dense"\nmoves = 9\nepisodes = 2\ngrowth_budget = "x"\n', "growth_budget"),
        ('pruners = ["none"]\n[[config]]\ndensity = "dense"\nmoves = 9\nepisodes = 2\ngrowth_budjet = 3\n', "keys must be"),
        ('pruners = ["none"]\nsede = 3\n[[config]]\ndensity = "dense"\nmoves = 9\nepisodes = 2\n', "unknown keys"),
        ('pruners = ["none"]\n[[config]]\ndensity = "dense"\nmoves = 9\nepisodes = 2', None),
    ],
)
def test_toml_values_are_checked(tmp_path, text, says):
    path = tmp_path / "g.toml"
    path.write_text(text)
    if says is None:
        assert load_grid(str(path)).cells == (Cell("dense", 9, 2),)
    else:
        with pytest.raises(GridError, match=says):
            load_grid(str(path))


def test_bad_seeds_and_configs_fail_before_running():
    with pytest.raises(GridError, match="seed"):
        plan(Grid("g", (Cell("dense", 9, 2),), ("none",), seed=-1))
    with pytest.raises(GridError, match="seed"):
        plan(Grid("g", (Cell("dense", 9, 2),), ("none",), seed=2**63 - 1))
    with pytest.raises(GridError, match="density"):
        plan(Grid("g", (Cell("foggy", 9, 2),), ("none",)))


@pytest.mark.parametrize(
    "cell, says",
    [
        ('density = "foggy"\nmoves = 9\nepisodes = 2\n', "unknown density 'foggy'; accepted: sparse"),
        ('density = "dense"\nmoves = 9\nepisodes = 0\n', "episodes must be positive, got 0"),
        ('density = "dense"\nmoves = 9\nepisodes = 2\nrules = "fancy"\n', "unknown rules profile 'fancy'; accepted: paper"),
        ('density = "dense"\nmoves = 9\nepisodes = 2\nset = { node_clearance = 99 }\n', "sim.node_clearance takes an integer"),
    ],
)
def test_an_error_in_a_cell_names_it_as_the_user_wrote_it_once(tmp_path, cell, says):
    path = tmp_path / "grid.toml"
    path.write_text('pruners = ["none"]\n[[config]]\ndensity = "dense"\nmoves = 9\nepisodes = 2\n[[config]]\n' + cell)
    with pytest.raises(GridError) as info:
        plan(load_grid(str(path)))
    said = str(info.value)
    assert said.startswith(f"config 2 of {path}: {says}") and "Cell(" not in said and said.count("config 2") == 1
    builtin = Grid("tiny", (Cell("dense", 9, 2), Cell("dense", 9, 2, rules="fancy")), ("none",))
    with pytest.raises(GridError, match=r"^config 2 of grid tiny: unknown rules profile 'fancy'; accepted: [a-z, ]+$"):
        plan(builtin)


def test_a_second_sweep_into_a_busy_folder_is_refused(tmp_path):
    tmp_path.mkdir(exist_ok=True)
    with open(tmp_path / ".sweep.lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        with pytest.raises(GridError, match="another sweep"):
            run_sweep(GRID, tmp_path, LocalPool(1), progress=False)
    assert not list(tmp_path.glob("*.parquet"))


def test_learned_rows_carry_their_checkpoint_and_resume_by_it(tmp_path):
    import torch

    from graphsparse_cli.agent.checkpoint import model_checkpoint, save_atomic
    from graphsparse_cli.agent.policy import Agent
    from graphsparse_cli.train.config import PRESETS

    torch.manual_seed(0)
    ckpt = tmp_path / "m.pt"
    save_atomic(model_checkpoint(Agent(PRESETS["tiny"].agent), PRESETS["tiny"].to_json(), {}), ckpt)
    grid = Grid("g", (Cell("dense", 8, 2),), ("none", "learned"), seed=3)
    assert plan(grid)[1] == ["learned"]  # no checkpoint: left out, and said so
    units, missing = plan(grid, checkpoint=str(ckpt))
    assert missing == [] and [u.checkpoint for u in units if u.pruner == "learned"] == [str(ckpt)] * 2
    out = tmp_path / "out"
    run_sweep(grid, out, LocalPool(1), progress=False, checkpoint=str(ckpt))
    rows = _rows(out)
    assert rows.filter(pl.col("pruner") == "learned")["checkpoint"].to_list() == [str(ckpt)] * 2
    again = run_sweep(grid, out, LocalPool(1), progress=False, checkpoint=str(ckpt))
    assert again.run is None and again.skipped == 4
    other = tmp_path / "other.pt"
    other.write_bytes(ckpt.read_bytes())
    third = run_sweep(grid, out, LocalPool(1), progress=False, checkpoint=str(other))
    assert third.skipped == 2 and len(third.run.rows) == 2  # another checkpoint: its own rows


def test_toml_cells_take_rules_and_rule_fields(tmp_path):
    from graphsparse_cli.experiments.sweep import load_grid, plan

    grid_file = tmp_path / "g.toml"
    grid_file.write_text(
        'pruners = ["none"]\n[[config]]\ndensity = "dense"\nmoves = 5\nepisodes = 1\nrules = "clean"\n'
        '[[config]]\ndensity = "dense"\nmoves = 5\nepisodes = 1\nset = { walk_off = false }\n'
    )
    units, _ = plan(load_grid(str(grid_file)))
    assert [u.config.rules.label() for u in units] == ["clean", "paper+walk_off=false"]
    grid_file.write_text('pruners = ["none"]\n[[config]]\ndensity = "dense"\nmoves = 5\nepisodes = 1\nset = { warp = 1 }\n')
    with pytest.raises(GridError, match="unknown setting sim.warp"):
        plan(load_grid(str(grid_file)))


def test_ablation_grid_is_leave_one_out_from_paper():
    from dataclasses import asdict

    from graphsparse_cli.config import PROFILES
    from graphsparse_cli.experiments.sweep import GRIDS, cell_rules

    grid = GRIDS["ablation"]
    paper = PROFILES["paper"]
    labels = {cell_rules(c, paper).label() for c in grid.cells}
    differing = [k for k, v in asdict(PROFILES["clean"]).items() if v != getattr(paper, k)]
    assert "paper" in labels and len(labels) == 1 + len(differing)
    for cell in grid.cells:
        rules = cell_rules(cell, paper)
        changed = [k for k in asdict(rules) if getattr(rules, k) != getattr(paper, k)]
        assert len(changed) <= 1 and all(getattr(rules, k) == getattr(PROFILES["clean"], k) for k in changed)
    assert grid.pruners == ("none", "random")
    assert {(c.density, c.moves, c.episodes) for c in grid.cells} == {
        ("sparse", 100, 100), ("moderate", 100, 100), ("dense", 100, 100), ("dense", 1000, 30)}


class KillALocalWorker:
    """LocalPool(2), but after the first finished episode one worker process is SIGKILLed."""

    def __init__(self) -> None:
        self.killed: list[int] = []

    def run(self, units):
        for k, result in enumerate(LocalPool(2).run(units)):
            if k == 0:
                victim = multiprocessing.active_children()[0]
                os.kill(victim.pid, signal.SIGKILL)
                self.killed.append(victim.pid)
            yield result


def test_a_killed_local_worker_loses_no_row_and_duplicates_none(tmp_path):
    grid = Grid("kill", (Cell("dense", 60, 6),), ("none", "random"), seed=21)
    whole = tmp_path / "whole"
    run_sweep(grid, whole, LocalPool(1), progress=False)
    executor = KillALocalWorker()
    outcome = run_sweep(grid, tmp_path / "killed", executor, progress=False)
    assert executor.killed and not outcome.run.interrupted and len(outcome.run.rows) == 12
    keys = ["config_hash", "pruner", "seed"]
    rows = _rows(tmp_path / "killed").sort(keys)
    assert rows.select(keys).is_duplicated().sum() == 0
    assert rows.equals(_rows(whole).sort(keys))  # the units in flight on the broken pool were rerun


def test_rows_of_other_configs_are_counted_before_anything_runs(tmp_path):
    """A folder may hold rows of other grids (or rules): the sweep counts them once it has read
    the folder and before any unit runs, keeps them and never reruns them."""
    out = tmp_path / "res"
    run_sweep(GRID, out, LocalPool(1), progress=False)  # 10 rows
    before = sorted(out.glob("episodes-*.parquet"))
    other = Grid("other", (Cell("sparse", 9, 2),), ("none",), seed=40)
    seen = []

    def on_plan(planned):
        seen.append((planned.other_rows, planned.skipped, planned.run, sorted(out.glob("episodes-*.parquet"))))

    outcome = run_sweep(other, out, LocalPool(1), progress=False, on_plan=on_plan)
    assert seen == [(10, 0, None, before)]  # nothing of this sweep was written yet
    assert outcome.other_rows == 10 and len(outcome.run.rows) == 2
    again = run_sweep(GRID, out, LocalPool(1), progress=False)  # the first grid: its 10 done, 2 others
    assert again.other_rows == 2 and again.skipped == 10 and again.run is None


def test_the_sweep_command_says_how_many_rows_are_of_other_configs(tmp_path, capsys):
    from graphsparse_cli.cli.app import main

    out = tmp_path / "res"

    def sweep(moves: int) -> tuple[int, str, str]:
        grid = tmp_path / f"grid{moves}.toml"
        grid.write_text(f'pruners = ["none"]\n[[config]]\ndensity = "sparse"\nmoves = {moves}\nepisodes = 2\n')
        with pytest.raises(SystemExit) as exit_info:
            main(["sweep", "--grid", str(grid), "--out", str(out), "--workers", "1", "--no-progress"])
        return exit_info.value.code, *capsys.readouterr()

    code, _, err = sweep(8)
    assert code == 0 and "other configs" not in err  # an empty folder
    code, _, err = sweep(9)
    assert code == 0
    assert f"{out} holds 2 rows of other configs (config hashes not in this grid); they are kept and not rerun" in err
    code, _, err = sweep(9)  # rerun: its own rows are skipped, the other config's still counted
    assert code == 0 and f"{out} holds 2 rows of other configs" in err
