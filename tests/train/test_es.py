"""``gsparse evolve`` (CMA-ES over the linear rule): same seeds same generation, a killed and
resumed search equals an uninterrupted one, a Ray-run generation equals a local one, and its
checkpoint runs as ``--pruner learned``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest

pytest.importorskip("cma")

from executors import InterruptAfter

from graphsparse_cli.agent.checkpoint import CheckpointError, load_agent  # noqa: E402
from graphsparse_cli.agent.pruner import load_pruner  # noqa: E402
from graphsparse_cli.cli.app import main  # noqa: E402
from graphsparse_cli.prune.linear import TIPSDEST, LinearPruner  # noqa: E402
from graphsparse_cli.train.es import (  # noqa: E402
    BEST,
    LOG,
    MEAN,
    Cell,
    ESConfig,
    ESRunError,
    Gains,
    evolve,
    generation_seeds,
    search_state,
)

CFG = ESConfig(generations=3, population=4, cells=(Cell("moderate", 12, 3, 2), Cell("dense", 25, 2, 2)), validate_every=2)
SEARCH = ["generation", "candidates", "fitness", "sigma", "mean"]


def _log(run_dir: Path) -> pl.DataFrame:
    return pl.read_parquet(run_dir / LOG).select(SEARCH)


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("whole")
    result = evolve(CFG, run_dir, progress=False)
    assert not result.interrupted and result.generations == 3
    return run_dir


def test_same_seeds_same_generation(whole, tmp_path):
    evolve(ESConfig(**{**CFG.__dict__, "generations": 1}), tmp_path, progress=False)
    assert _log(tmp_path).row(0) == _log(whole).row(0)
    other = tmp_path / "other"
    evolve(ESConfig(**{**CFG.__dict__, "generations": 1, "seed": 2}), other, progress=False)
    assert _log(other)["candidates"][0].to_list() != _log(whole)["candidates"][0].to_list()
    assert generation_seeds(1, 0, 0, 3) != generation_seeds(1, 1, 0, 3)


def test_a_killed_search_resumes_to_the_uninterrupted_one(whole, tmp_path):
    first = evolve(CFG, tmp_path, InterruptAfter(30), progress=False)  # killed inside generation 1 (25 a generation)
    assert first.interrupted and first.generations == 1
    again = evolve(CFG, tmp_path, InterruptAfter(3), resume=True, progress=False)  # killed once more
    assert again.interrupted
    done = evolve(CFG, tmp_path, resume=True, progress=False)
    assert not done.interrupted and done.generations == 3
    assert _log(tmp_path).equals(_log(whole))
    for name in (BEST, MEAN):
        a, b = load_pruner(tmp_path / name), load_pruner(whole / name)
        assert np.array_equal(a.weights, b.weights)
    assert pl.read_parquet(tmp_path / "es_validation.parquet").equals(pl.read_parquet(whole / "es_validation.parquet"))


def test_the_search_is_mirrored_and_starts_at_tipsdest():
    es = search_state(CFG, [])
    assert np.array_equal(np.array(es.mean), TIPSDEST)
    x = np.array(es.ask())
    assert np.allclose(x[0] + x[1], 2 * TIPSDEST) and np.allclose(x[2] + x[3], 2 * TIPSDEST)


def test_a_log_that_does_not_replay_is_refused(whole):
    rows = pl.read_parquet(whole / LOG).to_dicts()
    rows[0]["candidates"][0][0] += 1e-9
    with pytest.raises(ESRunError, match="does not replay"):
        search_state(CFG, rows)


def test_fitness_is_the_smaller_z():
    g = Gains([np.array([[1.0, 3.0], [0.5, 1.5]]), np.array([[-1.0, 0.0], [1.0, 2.0]])])
    assert np.allclose(g.gain, [[2.0, 1.0], [-0.5, 1.5]])
    assert g.fitness[0] < 0 < g.fitness[1]  # the first gains more, but only in cell 0: it ranks below
    assert np.array_equal(Gains([np.zeros((2, 3))]).fitness, [0.0, 0.0])


def test_the_result_runs_as_learned(whole, tmp_path):
    pruner = load_pruner(whole / BEST)
    assert isinstance(pruner, LinearPruner) and pruner.name == "learned"
    assert pruner.trained_rules.label() == "fair" and pruner.checkpoint == str(whole / BEST)
    with pytest.raises(CheckpointError, match="linear rule"):
        load_agent(whole / BEST)
    out = tmp_path / "eval"
    args = ["eval", "--density", "dense", "--moves", "20", "--episodes", "2", "--pruner", "learned,tipsdest",
            "--rules", "fair", "--checkpoint", str(whole / BEST), "--workers", "1", "--out", str(out), "--no-progress"]
    with pytest.raises(SystemExit) as stop:
        main(args)
    assert stop.value.code == 0
    rows = pl.read_parquet(sorted(out.glob("episodes-*.parquet")))
    learned = rows.filter(pl.col("pruner") == "learned")
    assert learned.height == 2 and learned["checkpoint"].unique().to_list() == [str(whole / BEST)]
    assert learned["rules_mismatch"].to_list() == [False, False]
    training = json.loads(json.dumps(pruner.trained_rules.label()))
    assert training == "fair"


def test_resume_needs_the_same_settings(whole, tmp_path):
    with pytest.raises(ESRunError, match="already holds a search"):
        evolve(CFG, whole, progress=False)
    with pytest.raises(ESRunError, match="other settings"):
        evolve(ESConfig(**{**CFG.__dict__, "population": 6}), whole, resume=True, progress=False)
    with pytest.raises(ESRunError, match="does not exist"):
        evolve(CFG, tmp_path / "none", resume=True, progress=False)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--population", "5"], "even number"),
        (["--cells", "dense"], "density:moves"),
        (["--worlds", "3"], "2 comma-separated"),
        (["--rules", "authors"], "--rules takes"),
        (["--resume"], "does not exist"),
    ],
)
def test_bad_options_are_one_line_and_write_nothing(tmp_path, capsys, args, message):
    run_dir = tmp_path / "run"
    with pytest.raises(SystemExit) as stop:
        main(["evolve", "--run-dir", str(run_dir), "--no-progress", *args])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not run_dir.exists()


def test_a_ray_generation_equals_a_local_one(whole, tmp_path):
    ray = pytest.importorskip("ray")
    from graphsparse_cli.experiments.ray_pool import RayPool

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        evolve(ESConfig(**{**CFG.__dict__, "generations": 1}), tmp_path, RayPool(), progress=False)
    finally:
        ray.shutdown()
    assert _log(tmp_path).row(0) == _log(whole).row(0)


def test_the_report_shows_the_search(whole, tmp_path):
    from graphsparse_cli.experiments.report import build_report

    outcome = build_report(whole / "episodes", tmp_path / "report", evolve_dir=whole, formats=("png",))
    text = (tmp_path / "report" / "report.md").read_text()
    validations = pl.read_parquet(whole / "es_validation.parquet")
    assert "## Learning beyond tipsdest" in text and (tmp_path / "report" / "es_curve.png").is_file()
    for v in validations.iter_rows(named=True):
        assert f"| {v['generation']} | {v['gain_moderate12']:+.2f} +- {v['se_moderate12']:.2f} (n=2)" in text
    assert any(str(p).endswith("es_curve.png") for p in outcome.files)


def _ok(args: list[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        main(args)
    assert stop.value.code == 0


def test_the_report_pairs_other_checkpoints_on_the_validation_worlds(whole, tmp_path):
    """best.pt scored by gsparse eval on the validation worlds, through --validated, gains what
    the search's own validation of that generation gained."""
    rows = tmp_path / "rows"
    for cell in CFG.cells:
        _ok(["eval", "--rules", CFG.rules, "--pruner", "learned", "--checkpoint", str(whole / BEST), "--density",
             cell.density, "--moves", str(cell.moves), "--episodes", str(cell.validation), "--seed", str(1 << 36),
             "--workers", "1", "--out", str(rows), "--no-progress"])  # fmt: skip
    _ok(["report", "--results", str(whole / "episodes"), "--out", str(tmp_path / "report"), "--evolve", str(whole),
         "--validated", str(rows), "--format", "png"])  # fmt: skip
    text = (tmp_path / "report" / "report.md").read_text()
    validations = pl.read_parquet(whole / "es_validation.parquet").to_dicts()
    best = max(validations, key=lambda v: (v["fitness"], -v["generation"]))
    row = next(line for line in text.splitlines() if line.startswith(f"| `{whole / BEST}`"))
    for key in ("moderate12", "dense25"):
        assert f"{best[f'gain_{key}']:+.2f} +- {best[f'se_{key}']:.2f} (n=2)" in row


def test_validated_rows_need_a_search(whole, tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["report", "--results", str(whole / "episodes"), "--out", str(tmp_path / "report"),
              "--validated", str(whole / "episodes")])  # fmt: skip
    assert stop.value.code == 2 and "give its --evolve too" in capsys.readouterr().err
    assert not (tmp_path / "report").exists()


def test_a_moved_search_resumes_without_rerunning(whole, tmp_path):
    import shutil

    moved = tmp_path / "moved"
    shutil.copytree(whole, moved)
    parts = sorted((moved / "episodes").glob("episodes-*.parquet"))
    result = evolve(CFG, moved, InterruptAfter(0), resume=True, progress=False)  # any episode run would interrupt it
    assert not result.interrupted and result.generations == 3
    assert sorted((moved / "episodes").glob("episodes-*.parquet")) == parts
