"""``gsparse report`` on a tiny synthetic dataset whose numbers are known."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from graphsparse_cli.cli.common import UsageError
from graphsparse_cli.cli.report import report_command
from graphsparse_cli.config import make_sim_config
from graphsparse_cli.experiments import plots
from graphsparse_cli.experiments import report as rep
from graphsparse_cli.experiments.dataset import PRUNER_COLORS, RULE_COLUMNS, RULE_MIGRATION
from graphsparse_cli.experiments.decomposition import PATCH_RANDOM as PATCH_RULES
from graphsparse_cli.experiments.decomposition import decomposition_frame
from graphsparse_cli.experiments.report import build_report
from graphsparse_cli.experiments.results import EPISODE_SCHEMA, TRACE_SCHEMA, ResultsError
from graphsparse_cli.experiments.summary import label_checkpoints, summarize
from graphsparse_cli.experiments.table1 import figure3, table1_frame
from graphsparse_cli.experiments.time_split import time_split_figure, time_split_frame

# (density, max_moves) -> base coverage (%) and wall time of none (s)
CONFIGS = {("sparse", 100): (70.0, 2.0), ("dense", 100): (15.0, 3.0), ("dense", 1000): (30.0, 12.0)}
OFFSET = {"none": 0.0, "random": -8.0, "sticky": -5.0, "learned": -3.0}  # coverage offset, pp
WALL_FACTOR = {"none": 1.0, "random": 0.7, "sticky": 0.6, "learned": 0.5}  # learned: speedup 2
NODES = {"none": 1000.0, "random": 50.0, "sticky": 45.0, "learned": 40.0}  # nodes_mean per episode
SEEDS = [0, 1, 2, 3]
#: The rule columns every row carries (rules label and fields): the v1 rules, as these rows ran.
CLEAN_RULE_COLUMNS = make_sim_config(rules="clean").rule_columns()


def episode_row(density: str, moves: int, pruner: str, seed: int) -> dict:
    base, wall = CONFIGS[(density, moves)]
    # Coverage depends on the seed (the world) and the pruner; the per-seed term cancels in pairs
    # except for the pruner-dependent 0.5 * seed * (pruner != none), so the SE is not zero.
    coverage = base + 3.0 * seed + OFFSET[pruner] + (0.5 * seed if pruner != "none" else 0.0)
    return {
        "run_id": f"run-{density}-{moves}", "timestamp": "2026-01-01T00:00:00+00:00", "version": "0.1.0",
        "pruner": pruner, "checkpoint": "ckpt/learned.pt" if pruner == "learned" else None,
        "density": density, "max_moves": moves, "max_growth_attempts": moves, "prune_frac": 0.96,
        "time_limit_s": None, "config_hash": f"h{density}{moves}", "episode": seed, "seed": seed,
        "coverage_pct": coverage, "moves": moves, "growth_attempts": moves, "timesteps": 10,
        "end_reason": "moves", "nodes_end": int(2 * NODES[pruner]), "nodes_peak": int(2 * NODES[pruner]),
        "nodes_mean": NODES[pruner] + seed, "nodes_grown": 5000, "nodes_pruned": 0, "nodes_invalidated": 0,
        "growth_failures": 0, "collisions": 0, "distance_px": 100.0, "wall_s": wall * WALL_FACTOR[pruner] + 0.01 * seed,
        "sim_s": wall, "pruner_s": 0.0, **CLEAN_RULE_COLUMNS,
    }  # fmt: skip


def trace_rows(row: dict, steps: int = 10) -> list[dict]:
    """Timesteps with moves rising to max_moves and nodes = slope * moves."""
    slope = NODES[row["pruner"]] / row["max_moves"]
    out = []
    for t in range(steps + 1):
        moves = round(row["max_moves"] * t / steps)
        out.append({
            "run_id": row["run_id"], "config_hash": row["config_hash"], "pruner": row["pruner"],
            "density": row["density"], "max_moves": row["max_moves"],
            "episode": row["episode"], "seed": row["seed"], "timestep": t, "moves": moves, "growth_attempts": moves,
            "coverage_pct": row["coverage_pct"] * t / steps, "nodes": int(slope * moves), "pruned": 0,
        })  # fmt: skip
    return out


def write_dataset(folder: Path, rows: list[dict]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    traces = [t for r in rows for t in trace_rows(r)]
    pq.write_table(pa.Table.from_pylist(rows, schema=EPISODE_SCHEMA), folder / "episodes-test-part0000.parquet")
    pq.write_table(pa.Table.from_pylist(traces, schema=TRACE_SCHEMA), folder / "traces-test-part0000.parquet")
    return folder


def synthetic_rows(pruners=("none", "random", "learned")) -> list[dict]:
    rows = []
    for (density, moves) in CONFIGS:
        for pruner in pruners:
            # learned at dense 1000 has a single episode: a cell with too few episodes.
            seeds = SEEDS[:1] if (pruner, density, moves) == ("learned", "dense", 1000) else SEEDS
            rows += [episode_row(density, moves, pruner, s) for s in seeds]
    return rows


def figure_names(*stems: str) -> set[str]:
    """Every file of these figures, in every format."""
    return {f"{stem}.{fmt}" for stem in stems for fmt in plots.FORMATS}


@pytest.fixture
def dataset(tmp_path) -> Path:
    return write_dataset(tmp_path / "results", synthetic_rows())


def test_report_writes_every_file(dataset, tmp_path):
    out = tmp_path / "report"
    outcome = build_report(dataset, out)
    names = {p.name for p in outcome.files}
    optional = {rep.ABLATION_MD, rep.DECOMPOSITION_MD,
                *figure_names(rep.ABLATION_NONE, rep.ABLATION_GAP, rep.DECOMPOSITION_FIG, rep.ES_CURVE)}  # fmt: skip
    assert names == set(rep.targets_of(plots.FORMATS)) - optional
    assert all(p.is_file() and p.stat().st_size > 0 for p in outcome.files)
    assert outcome.skipped == {} and outcome.speedup_written
    assert outcome.configs == ("sparse 100", "dense 100", "dense 1000")
    assert outcome.missing_pruners == {}
    text = (out / "report.md").read_text()
    assert "`ckpt/learned.pt`" in text and "Wall-clock limit: off" in text
    assert "![Fig. 4](fig4_speedup.png)" in text


def test_table1_csv_equals_polars(dataset, tmp_path):
    out = tmp_path / "report"
    build_report(dataset, out)
    table = pl.read_csv(out / "table1.csv")
    direct = (
        pl.read_parquet(dataset / "episodes-*.parquet")
        .group_by("density", "max_moves", "pruner")
        .agg(pl.len().alias("n_d"), pl.col("coverage_pct").mean().alias("mean_d"), pl.col("coverage_pct").std().alias("std_d"))
    )
    joined = table.join(direct, on=["density", "max_moves", "pruner"], how="inner")
    assert joined.height == 9 == table.height
    assert (joined["n"] == joined["n_d"]).all()
    assert np.allclose(joined["coverage_mean"].to_numpy(), joined["mean_d"].to_numpy())
    std = joined.filter(pl.col("n_d") >= 2)
    assert np.allclose(std["coverage_std"].to_numpy(), std["std_d"].to_numpy())
    # Known numbers: none at sparse 100 covers 70 + 3 * mean(seed) = 74.5; the paper's cell beside it.
    cell = table.filter((pl.col("density") == "sparse") & (pl.col("pruner") == "none")).row(0, named=True)
    assert cell["coverage_mean"] == pytest.approx(74.5)
    assert (cell["paper_mean"], cell["paper_std"], cell["paper_n"]) == (68.94, 14.38, 500)
    assert cell["vs_paper_pp"] == pytest.approx(74.5 - 68.94)
    # random - none per seed = -8 + 0.5 * seed: mean -7.25, SE std([0, .5, 1, 1.5]) / 2.
    diff = table.filter((pl.col("density") == "dense") & (pl.col("max_moves") == 100) & (pl.col("pruner") == "random"))
    assert diff["diff_pp"][0] == pytest.approx(-7.25)
    assert diff["diff_se"][0] == pytest.approx(np.std([0, 0.5, 1, 1.5], ddof=1) / 2)
    few = table.filter((pl.col("pruner") == "learned") & (pl.col("max_moves") == 1000)).row(0, named=True)
    assert few["n"] == 1 and few["coverage_std"] is None and "too few episodes" in few["note"]
    md = (out / "table1.md").read_text()
    assert "| dense 1000 | learned | 1 | 27.00 | 31.13 +- 8.65 | 100 | -4.13 | too few episodes (n=1) |" in md


def test_figures_decode_and_pdfs_are_pdfs(dataset, tmp_path):
    out = tmp_path / "report"
    build_report(dataset, out)
    images = [cv2.imread(str(out / f"{stem}.png")) for stem in (rep.FIG3, rep.FIG4, rep.GRAPH_SIZE, rep.TIME_SPLIT)]
    for img in images:
        assert img is not None and img.dtype == np.uint8 and img.shape[0] > 300 and img.shape[1] > 600
        assert (img < 250).any(axis=2).mean() > 0.01  # something is drawn
    # The learned bars are drawn in the learned colour.
    assert (np.abs(images[0].astype(int) - PRUNER_COLORS["learned"]).sum(axis=2) == 0).sum() > 100
    for stem in (rep.FIG3, rep.FIG4, rep.GRAPH_SIZE, rep.TIME_SPLIT):
        pdf = (out / f"{stem}.pdf").read_bytes()
        assert pdf[:7] == b"%PDF-1." and pdf.rstrip().endswith(b"%%EOF") and len(pdf) > 2000
        assert b"/FontFile2" in pdf and b"/Type3" not in pdf  # TrueType embedded, as paper venues ask


def test_fig3_draws_the_paired_means_and_ses_of_the_rows(dataset):
    """Each bar of Fig. 3 is the mean over seeds of (pruner - none) and its error bar the SE,
    both computed here from the rows by hand."""
    rows = pl.read_parquet(dataset / "episodes-*.parquet")
    episodes, _ = rep.load_dataset(dataset)
    configs = rep.config_frame(episodes)
    pruners = rep.ordered_pruners(episodes["pruner"].unique().to_list())
    fig = figure3(table1_frame(summarize(episodes), configs, pruners))
    bars = {c.get_label(): c for c in fig.axes[0].containers if hasattr(c, "patches")}
    assert set(bars) == {"random", "learned"}
    for pruner, bar in bars.items():
        segments = bar.errorbar.lines[2][0].get_segments()
        assert len(bar.patches) == len(segments) == len(CONFIGS)  # one bar (and error bar) per config
        for rect, segment, (density, moves) in zip(bar.patches, segments, CONFIGS):
            cell = rows.filter((pl.col("density") == density) & (pl.col("max_moves") == moves))
            base = dict(cell.filter(pl.col("pruner") == "none").select("seed", "coverage_pct").iter_rows())
            mine = cell.filter(pl.col("pruner") == pruner).select("seed", "coverage_pct")
            d = np.array([c - base[s] for s, c in mine.iter_rows()])
            assert rect.get_height() == pytest.approx(d.mean())
            if len(d) < 2:  # one pair: no SE, no error bar
                assert segment.size == 0
                continue
            se = d.std(ddof=1) / np.sqrt(len(d))
            (_, lo), (_, hi) = segment
            assert (lo, hi) == (pytest.approx(d.mean() - se), pytest.approx(d.mean() + se))


@pytest.mark.parametrize("bad", ["svg,bmp", "png,svg"])
def test_gsparse_report_bad_format_is_one_line_exit_2_and_writes_nothing(dataset, tmp_path, capsys, bad):
    from graphsparse_cli.cli.app import main

    out = tmp_path / "report"
    with pytest.raises(SystemExit) as exit_info:
        main(["report", "--results", str(dataset), "--out", str(out), "--format", bad])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_info.value.code == 2 and len(err) == 1 and "png, pdf" in err[0] and bad in err[0]
    assert not out.exists()


def test_one_config_draws_one_panel_that_keeps_its_title(tmp_path):
    rows = [r for r in synthetic_rows() if (r["density"], r["max_moves"]) == ("dense", 100)]
    episodes, _ = rep.load_dataset(write_dataset(tmp_path / "one", rows))
    configs = rep.config_frame(episodes)
    fig = time_split_figure(time_split_frame(episodes, configs), rep.ordered_pruners(episodes["pruner"].unique().to_list()))
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(fig.axes) == 1 and [ax.get_title() for ax in panels] == ["dense 100"]
    assert "summed over episodes" in fig.get_suptitle()  # the subtitle goes over the figure, not the panel


def test_format_chooses_the_figure_files(dataset, tmp_path):
    outcome = build_report(dataset, tmp_path / "pdf", formats=("pdf",))
    names = {p.name for p in outcome.files}
    assert f"{rep.FIG3}.pdf" in names and not any(n.endswith(".png") for n in names)
    assert f"[Fig. 3 (PDF)]({rep.FIG3}.pdf)" in (tmp_path / "pdf" / rep.REPORT_MD).read_text()
    assert rep.parse_formats(" PNG, pdf,png ") == ("png", "pdf")


@pytest.mark.parametrize("bad", ["svg,bmp", "png,svg", "", ","])
def test_cli_bad_format_exits_2_and_writes_nothing(dataset, tmp_path, bad):
    with pytest.raises(UsageError) as info:
        report_command(results=dataset, out=tmp_path / "report", format=bad)
    message = info.value.format_message()
    assert info.value.exit_code == 2 and "png, pdf" in message and "\n" not in message
    assert not (tmp_path / "report").exists()


def test_speedup_values(dataset):
    grid = rep.speedup_grid(pl.read_parquet(dataset / "episodes-*.parquet"))
    assert grid.densities == ["sparse", "dense"] and grid.horizons == [100, 1000]
    # wall: none = w + 0.01 s, learned = w / 2 + 0.01 s, means over the worlds both ran in one run.
    expect_sparse_100 = (2.0 + 0.015) / (1.0 + 0.015)
    assert grid.speedup[0, 0] == pytest.approx(expect_sparse_100)
    assert math.isnan(grid.speedup[0, 1])  # no sparse 1000
    assert grid.speedup[1, 1] == pytest.approx(12.0 / 6.0)  # learned: seed 0 only, so none's seed 0 only
    assert grid.n_pairs[1, 1] == 1 and grid.unpaired == 3  # none's seeds 1-3 at dense 1000 have no partner


def test_graph_size_curves_carry_ended_episodes(tmp_path):
    rows = [episode_row("dense", 100, "none", s) for s in (0, 1)]
    traces = [t for t in trace_rows(rows[0])] + [t for t in trace_rows(rows[1]) if t["moves"] <= 50]
    curves = rep.graph_size_curves(pl.DataFrame(traces, schema=pl.Schema(TRACE_SCHEMA)), pl.DataFrame(rows))
    by_bin = dict(zip(curves["move_bin"].to_list(), curves["nodes"].to_list()))
    assert by_bin[50] == pytest.approx(500)  # both at 10 nodes per move
    assert by_bin[100] == pytest.approx((1000 + 500) / 2)  # episode 1 ended at 50 moves, 500 nodes
    assert set(curves["n"].to_list()) == {2}


def test_graph_size_reduction_in_report(dataset, tmp_path):
    out = tmp_path / "report"
    build_report(dataset, out)
    text = (out / "report.md").read_text()
    # nodes_mean: none 1000 + mean(seed) = 1001.5, random 51.5 -> 1 - 51.5 / 1001.5.
    assert f"| dense 100 | random | 4 | 52 | 100 | {100 * (1 - 51.5 / 1001.5):.1f} % |" in text


def test_no_learned_rows_means_no_fig4(tmp_path):
    results = write_dataset(tmp_path / "results", synthetic_rows(pruners=("none", "random")))
    out = tmp_path / "report"
    outcome = build_report(results, out)
    assert not any(out.glob(f"{rep.FIG4}.*"))
    assert not outcome.speedup_written and "no learned rows" in outcome.skipped[rep.FIG4]
    text = (out / "report.md").read_text()
    assert "Fig. 4 not drawn: the dataset has no learned rows" in text
    assert f"`{rep.FIG4}`: not drawn (the dataset has no learned rows)" in text
    assert "sparse 100: learned" in text and outcome.missing_pruners["dense 1000"] == ("learned",)
    assert "Checkpoints: none" in text
    absent = {rep.ABLATION_MD, rep.DECOMPOSITION_MD}
    absent |= figure_names(rep.FIG4, rep.ABLATION_NONE, rep.ABLATION_GAP, rep.DECOMPOSITION_FIG, rep.ES_CURVE)
    assert {p.name for p in outcome.files} == set(rep.targets_of(plots.FORMATS)) - absent


def test_missing_dataset_is_an_error(tmp_path):
    out = tmp_path / "report"
    with pytest.raises(ResultsError, match="does not exist"):
        build_report(tmp_path / "nowhere", out)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ResultsError, match=r"no episodes-\*\.parquet"):
        build_report(empty, out)
    assert not out.exists()


def test_missing_traces_or_columns_or_rows_is_an_error(tmp_path):
    rows = synthetic_rows()
    only_episodes = tmp_path / "a"
    only_episodes.mkdir()
    pq.write_table(pa.Table.from_pylist(rows, schema=EPISODE_SCHEMA), only_episodes / "episodes-x.parquet")
    with pytest.raises(ResultsError, match=r"no traces-\*\.parquet"):
        build_report(only_episodes, tmp_path / "out")
    no_wall = write_dataset(tmp_path / "b", rows)
    table = pq.read_table(no_wall / "episodes-test-part0000.parquet").drop_columns(["wall_s"])
    pq.write_table(table, no_wall / "episodes-test-part0000.parquet")
    with pytest.raises(ResultsError, match="lacks column.*wall_s"):
        build_report(no_wall, tmp_path / "out")
    no_rows = write_dataset(tmp_path / "c", rows)
    pq.write_table(EPISODE_SCHEMA.empty_table(), no_rows / "episodes-test-part0000.parquet")
    with pytest.raises(ResultsError, match="no rows"):
        build_report(no_rows, tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("lacks", [RULE_COLUMNS, ["rule_patch_count", "rule_tie_order"]], ids=["profiles", "patch-rules"])
def test_a_file_without_the_rule_columns_is_a_one_line_error_naming_it_and_its_migration(tmp_path, lacks):
    """Files written before the rule profiles (or before the patch count and tie order) are
    not filled in when read: the error names the file and the script that migrates it."""
    folder = write_dataset(tmp_path / "res", synthetic_rows())
    current = pq.read_table(folder / "episodes-test-part0000.parquet")
    old = folder / "episodes-old-part0000.parquet"
    pq.write_table(current.drop_columns(lacks), old)
    for read in (lambda: rep.load_dataset(folder), lambda: rep.read_kind(folder, "episodes", rep.EPISODE_REQUIRED)):
        with pytest.raises(ResultsError) as info:
            read()
        said = str(info.value)
        assert "\n" not in said and said.startswith(f"{old} lacks rule column(s) {lacks[0]}")
        assert f"python {RULE_MIGRATION} {folder}" in said and str(folder / "episodes-test-part0000.parquet") not in said
    with pytest.raises(UsageError) as info:
        report_command(results=folder, out=tmp_path / "report")
    said = info.value.format_message()
    assert len(said.splitlines()) == 1 and str(old) in said and RULE_MIGRATION in said
    assert not (tmp_path / "report").exists()
    with pytest.raises(ResultsError, match="lacks rule column"):  # the --ablation and --decomposition folders too
        build_report(write_dataset(tmp_path / "main", synthetic_rows()), tmp_path / "out", ablation_dir=folder)


def test_rows_without_their_rules_are_an_error(tmp_path):
    rows = [dict(r, rules=None) if r["pruner"] == "random" else r for r in synthetic_rows()]
    folder = write_dataset(tmp_path / "res", rows)
    with pytest.raises(ResultsError, match=r"episodes-test-part0000\.parquet has rows without their rules: null in rules$"):
        rep.load_dataset(folder)


def test_existing_target_is_refused_before_writing(dataset, tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    (out / "graph_size.pdf").write_bytes(b"keep")
    with pytest.raises(FileExistsError, match="graph_size.pdf exists") as info:
        build_report(dataset, out)
    assert info.value.filename == str(out / "graph_size.pdf")
    assert sorted(p.name for p in out.iterdir()) == ["graph_size.pdf"]
    assert (out / "graph_size.pdf").read_bytes() == b"keep"
    build_report(dataset, out, formats=("png",))  # a PNG-only report does not touch the PDF
    assert (out / "graph_size.pdf").read_bytes() == b"keep" and (out / "graph_size.png").exists()


def test_second_report_into_same_folder_is_refused(dataset, tmp_path):
    out = tmp_path / "report"
    build_report(dataset, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(FileExistsError):
        build_report(dataset, out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_cli_prints_table(dataset, tmp_path, capsys):
    assert report_command(results=dataset, out=tmp_path / "report") == 0
    printed = capsys.readouterr().out
    assert "dense 1000" in printed and "68.94 +- 14.38" in printed and "too few episodes (n=1)" in printed
    assert f"wrote {tmp_path / 'report' / rep.REPORT_MD}" in printed


@pytest.mark.parametrize("make, says", [
    (lambda tmp: tmp / "nowhere", "does not exist"),
    (lambda tmp: (tmp / "empty").mkdir() or tmp / "empty", "no episodes-*.parquet"),
])  # fmt: skip
def test_cli_missing_dataset_is_a_usage_error(tmp_path, make, says):
    with pytest.raises(UsageError) as info:
        report_command(results=make(tmp_path), out=tmp_path / "report")
    assert info.value.exit_code == 2 and says in info.value.format_message()
    assert "\n" not in info.value.format_message()
    assert not (tmp_path / "report").exists()


def test_cli_existing_target_is_a_usage_error(dataset, tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    (out / rep.REPORT_MD).write_text("old")
    with pytest.raises(UsageError, match="report.md exists") as info:
        report_command(results=dataset, out=out)
    assert info.value.exit_code == 2
    assert (out / rep.REPORT_MD).read_text() == "old"


def test_repeated_runs_count_each_world_once(tmp_path):
    rows = [r for r in synthetic_rows(("none", "random")) if (r["density"], r["max_moves"]) == ("dense", 100)]
    again = [{**r, "run_id": "run-later", "coverage_pct": r["coverage_pct"] + 50.0} for r in rows]
    folder = write_dataset(tmp_path / "res", rows + again)
    build_report(folder, tmp_path / "out")
    table = pl.read_csv(tmp_path / "out" / "table1.csv").filter(pl.col("pruner") == "random")
    assert table["n"].to_list() == [len(SEEDS)]  # the later run's copies were dropped
    diffs = [b["coverage_pct"] - a["coverage_pct"] for a, b in zip(rows[: len(SEEDS)], rows[len(SEEDS):])]
    mean = sum(diffs) / len(diffs)
    se = math.sqrt(sum((d - mean) ** 2 for d in diffs) / (len(diffs) - 1) / len(diffs))
    assert math.isclose(table["diff_pp"][0], mean) and math.isclose(table["diff_se"][0], se)
    assert "repeated episode rows" in (tmp_path / "out" / "report.md").read_text()


def test_paper_numbers_only_for_the_papers_setup(tmp_path):
    rows = [r for r in synthetic_rows(("none",)) if (r["density"], r["max_moves"]) == ("dense", 100)]
    other = [{**r, "max_growth_attempts": 500, "config_hash": "other", "run_id": "run-other"} for r in rows]
    build_report(write_dataset(tmp_path / "res", rows + other), tmp_path / "out")
    table = pl.read_csv(tmp_path / "out" / "table1.csv").filter(pl.col("pruner") == "none").sort("max_growth_attempts")
    assert table["paper_mean"].to_list() == [13.49, None]


def test_report_with_an_ablation_dataset(dataset, tmp_path):
    rows = []
    for rules, shift in (("paper", 0.0), ("paper+walk_off=false", 4.0)):
        for pruner in ("none", "random"):
            for seed in SEEDS:
                row = episode_row("sparse", 100, pruner, seed)
                row.update(rules=rules, coverage_pct=row["coverage_pct"] + (shift if pruner == "none" else 0.0))
                rows.append(row)
    ablation = write_dataset(tmp_path / "ablation", rows)
    out = tmp_path / "report"
    outcome = build_report(dataset, out, ablation)
    assert {rep.ABLATION_MD, *figure_names(rep.ABLATION_NONE, rep.ABLATION_GAP)} <= {p.name for p in outcome.files}
    text = (out / rep.ABLATION_MD).read_text()
    assert "| `walk_off=false` | +4.0 +- 0.0 / -4.0 +- 0.0 |" in text
    assert "## Rule ablation" in (out / "report.md").read_text()
    with pytest.raises(ResultsError, match="no ablation rows"):
        build_report(dataset, tmp_path / "r2", dataset)  # no paper-profile variants there


def test_time_split_is_ms_per_timestep_of_each_part(tmp_path):
    rows = synthetic_rows()
    for r in rows:
        if r["pruner"] == "learned":
            r["pruner_s"], r["decide_s"] = 0.5, 0.4  # 0.4 s deciding, 0.1 s pruning, over 10 timesteps
    folder = write_dataset(tmp_path / "data", rows)
    episodes, _ = rep.load_dataset(folder)
    split = rep.time_split_frame(episodes, rep.config_frame(episodes))
    learned = split.filter((pl.col("pruner") == "learned") & (pl.col("density") == "dense") & (pl.col("max_moves") == 100))
    assert learned["sim_ms"].item() == pytest.approx(300.0)  # sim_s 3.0 s / 10 timesteps
    assert learned["decide_ms"].item() == pytest.approx(40.0) and learned["prune_ms"].item() == pytest.approx(10.0)
    none = split.filter((pl.col("pruner") == "none") & (pl.col("density") == "dense") & (pl.col("max_moves") == 100))
    assert none["decide_ms"].item() == 0.0 and none["prune_ms"].item() == 0.0  # a null decide_s counts as 0
    out = tmp_path / "rep"
    outcome = build_report(folder, out)
    assert (out / f"{rep.TIME_SPLIT}.png") in outcome.files and (out / f"{rep.TIME_SPLIT}.pdf") in outcome.files
    image = cv2.imread(str(out / f"{rep.TIME_SPLIT}.png"))
    assert image is not None and image.shape[0] > 300 and image.shape[1] > 600
    assert "## Time of a timestep" in (out / rep.REPORT_MD).read_text()


def test_pairs_table_has_every_pair_with_rows(tmp_path):
    folder = write_dataset(tmp_path / "data", synthetic_rows())
    episodes, _ = rep.load_dataset(folder)
    pairs = rep.pairs_frame(episodes, rep.config_frame(episodes))
    assert set(pairs["pair"]) == {"learned - none", "learned - random"}  # no frontier rows
    d = pairs.filter((pl.col("pair") == "learned - random") & (pl.col("density") == "sparse"))
    assert d["diff_pp"].item() == pytest.approx(5.0) and d["n_paired"].item() == 4  # -3 - (-8); seed terms cancel
    d = pairs.filter((pl.col("pair") == "learned - none") & (pl.col("density") == "sparse"))
    assert d["diff_pp"].item() == pytest.approx(-3.0 + 0.5 * 1.5)  # plus 0.5 * mean seed


def test_two_checkpoints_in_one_folder_are_two_labelled_arms(tmp_path, capsys):
    """Rows of two checkpoints are never pooled into one learned row (n_paired 4 each, not 8)."""
    rows = synthetic_rows(("none", "random"))
    for ckpt, shift in (("runs/a/untrained.pt", 0.0), ("runs/b/trained.pt", 2.0)):
        for density, moves in CONFIGS:
            for s in SEEDS:
                row = episode_row(density, moves, "learned", s)
                row.update(checkpoint=ckpt, coverage_pct=row["coverage_pct"] + shift, run_id=f"run-{ckpt}")
                rows.append(row)
    folder = write_dataset(tmp_path / "data", rows)
    assert report_command(results=folder, out=tmp_path / "report") == 0
    printed = capsys.readouterr().out
    assert "learned@untrained" in printed and "learned@trained" in printed
    table = pl.read_csv(tmp_path / "report" / rep.TABLE_CSV)
    arms = table.filter(pl.col("pruner").str.starts_with("learned") & (pl.col("density") == "sparse"))
    assert sorted(arms["pruner"]) == ["learned@trained", "learned@untrained"]
    assert arms["n"].to_list() == [4, 4] and arms["n_paired"].to_list() == [4, 4]
    diffs = dict(zip(arms["pruner"], arms["diff_pp"]))
    assert diffs["learned@trained"] - diffs["learned@untrained"] == pytest.approx(2.0)
    assert arms["paper_mean"].to_list() == [64.64, 64.64]  # each arm beside the paper's learned row
    text = (tmp_path / "report" / rep.REPORT_MD).read_text()
    assert "learned@trained - random" in text and "learned@untrained - random" in text
    assert "several learned checkpoints" in text  # Fig. 4 takes one checkpoint: said, not pooled
    assert not any((tmp_path / "report").glob(f"{rep.FIG4}.*"))
    assert (tmp_path / "report" / f"{rep.GRAPH_SIZE}.png").exists()
    names = ["none", "random", "learned@trained", "learned@untrained"]
    colors = rep.pruner_colors(names)
    assert len({colors[p] for p in names}) == 4  # every arm its own colour in every figure
    assert colors["learned@trained"] == PRUNER_COLORS["learned"] and colors["random"] == PRUNER_COLORS["random"]


def test_a_folder_of_datasets_names_them_and_writes_nothing(tmp_path):
    write_dataset(tmp_path / "results" / "sweep", synthetic_rows())
    write_dataset(tmp_path / "results" / "eval", synthetic_rows())
    with pytest.raises(UsageError) as info:
        report_command(results=tmp_path / "results", out=tmp_path / "report")
    said = info.value.format_message()
    assert "datasets below it" in said
    assert str(tmp_path / "results" / "sweep") in said and str(tmp_path / "results" / "eval") in said
    assert info.value.exit_code == 2 and not (tmp_path / "report").exists()


def test_decomposition_splits_learned_minus_random_into_three_effects(tmp_path):
    """count = patch random - random, tie = sticky - patch random, policy = learned - sticky,
    paired by seed over the seeds all four arms share; the three sum to learned - random."""
    shifts = {"random": lambda s: 0.0, "patch": lambda s: 2.0 + 0.1 * s, "sticky": lambda s: 3.0 + 0.1 * s,
              "learned": lambda s: 3.5 + 0.4 * s}  # fmt: skip
    main, patch = [], []
    for density, moves in (("sparse", 100), ("dense", 1000)):
        for arm, f in shifts.items():
            for seed in SEEDS + ([9] if arm == "learned" else []):  # seed 9: learned only, not shared
                row = episode_row(density, moves, "random" if arm == "patch" else arm, seed)
                row.update(rules=PATCH_RULES if arm == "patch" else "paper", coverage_pct=40.0 + seed + f(seed))
                (patch if arm == "patch" else main).append(row)
    main += [dict(episode_row("sparse", 100, "none", s), rules="paper") for s in SEEDS]
    out = tmp_path / "report"
    patch_dir = write_dataset(tmp_path / "patch", patch)
    outcome = build_report(write_dataset(tmp_path / "main", main), out, decomposition_dir=patch_dir)
    assert {rep.DECOMPOSITION_MD, *figure_names(rep.DECOMPOSITION_FIG)} <= {p.name for p in outcome.files}
    frame = decomposition_frame(label_checkpoints(rep.load_dataset(tmp_path / "main")[0]),
                                rep.load_dataset(tmp_path / "patch")[0])  # fmt: skip
    assert frame.height == 2 and frame["n"].to_list() == [4, 4]
    mean_s = sum(SEEDS) / len(SEEDS)
    r = frame.row(0, named=True)
    assert r["count_pp"] == pytest.approx(2.0 + 0.1 * mean_s) and r["tie_pp"] == pytest.approx(1.0)
    assert r["policy_pp"] == pytest.approx(0.5 + 0.3 * mean_s)
    assert r["count_pp"] + r["tie_pp"] + r["policy_pp"] == pytest.approx(r["total_pp"])
    assert r["tie_se"] == pytest.approx(0.0, abs=1e-12) and r["policy_se"] > 0
    text = (out / rep.DECOMPOSITION_MD).read_text()
    # by hand over seeds 0..3: count 2 + 0.1 s (SE 0.1 * std(s) / 2 = 0.065), policy 0.5 + 0.3 s (SE 0.19)
    assert "| sparse 100 | 4 | +2.15 +- 0.06 | +1.00 +- 0.00 | +0.95 +- 0.19 | +4.10 | +4.10 +- 0.26 | +4.12 |" in text
    img = cv2.imread(str(out / f"{rep.DECOMPOSITION_FIG}.png"))
    assert img is not None and img.shape[2] == 3
    with pytest.raises(ResultsError, match="decomposition needs all four"):
        build_report(write_dataset(tmp_path / "main2", main), tmp_path / "r2", decomposition_dir=tmp_path / "main")


def test_pruned_per_budget_in_the_report(tmp_path):
    rows = []
    for pruner, pruned, budget in (("none", 0, 0), ("random", 90, 90), ("learned", 80, 90)):
        for seed in SEEDS:
            rows.append(dict(episode_row("dense", 100, pruner, seed), nodes_pruned=pruned, budget_sum=budget))
    out = tmp_path / "report"
    build_report(write_dataset(tmp_path / "res", rows), out)
    lines = [line for line in (out / "report.md").read_text().splitlines() if line.startswith("| dense 100 | ")]
    by_pruner = {line.split(" | ")[1]: line.rstrip(" |").split(" | ")[-1] for line in lines
                 if line.count("|") == 8 and line.split(" | ")[1] in ("none", "random", "learned")}  # fmt: skip
    assert by_pruner == {"none": "-", "random": "1.000", "learned": "0.889"}


def test_fig4_takes_the_checkpoint_the_rows_rules_default_to(tmp_path):
    """Under fair rows with the paper and the fair shipped checkpoints, Fig. 4 is the fair one's;
    under paper rows, the paper one's."""
    from graphsparse_cli.experiments.speedup import speedup_arm
    from graphsparse_cli.experiments.summary import label_checkpoints

    rows = []
    for rules in ("fair", "paper"):
        for ckpt in ("shipped:learned-dense-paper-authors-cpu.pt", "shipped:learned-fair-es.pt"):
            row = episode_row("dense", 100, "learned", 0)
            row.update(checkpoint=ckpt, rules=rules)
            rows.append(row)
    episodes = label_checkpoints(pl.from_dicts(rows))
    pruners = episodes["pruner"].unique().to_list()
    assert speedup_arm(episodes.filter(pl.col("rules") == "fair"), pruners) == "learned@learned-fair-es"
    assert speedup_arm(episodes.filter(pl.col("rules") == "paper"), pruners) == "learned@learned-dense-paper-authors-cpu"
    assert speedup_arm(episodes, pruners) is None  # two defaults in one dataset: no single arm
