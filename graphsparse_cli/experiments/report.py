"""The report of a results folder: it assembles the report modules' frames, figures and
Markdown and writes them, with ``report.md`` tying them together.

Reads the Parquet dataset written by ``gsparse eval`` / ``gsparse sweep`` (:mod:`.dataset`;
schema in :mod:`.results`) and writes, into an output folder that it never overwrites:

- ``table1.md``, ``table1.csv``: final explored area, mean +- std per pruner x config, with n,
  beside the paper's Table I (:mod:`.table1`);
- ``fig3_pp_difference``: each pruner minus ``none`` in pp per config, +-1 SE of the paired
  difference (the paper's Fig. 3, :mod:`.table1`); the paired differences between pruners
  (:mod:`.pairs`) go in ``report.md``;
- ``fig4_speedup``: wall-clock speedup, mean ``wall_s`` of none / of learned over the worlds both
  ran in one run, densities x horizons, naming the machine and workers from the runs' sidecars
  (the paper's Fig. 4, :mod:`.speedup`); with ``speedup_dir``, from that dataset (grid ``fig4``);
- ``graph_size``: mean alive nodes against moves made, one panel per config (:mod:`.graph_size`);
- ``time_split``: a timestep's time split into simulation, decision and prune (:mod:`.time_split`);
- with ``ablation_dir``: ``ablation.md``, ``ablation_none``, ``ablation_gap`` (:mod:`.ablation`);
  with ``decomposition_dir``: ``decomposition.md`` and ``decomposition`` (:mod:`.decomposition`);
  with ``evolve_dir`` (a ``gsparse evolve`` search): ``es_curve`` and a section of its
  validations (:mod:`.evolve_report`);
- ``report.md``: the machine, versions, checkpoints, protocol, n, the wall-clock limit, missing
  pruners, every table, tying the files together.

Each figure goes out in every format of ``formats`` (:data:`~.plots.FORMATS`: PNG for the report,
PDF for papers; the same content). A figure without data (Fig. 4 before any learned rows) is not
drawn; the report says why. The fair table is Table I of a ``fair`` dataset
(``gsparse report --results results/sweep-fair``): the same module, the protocol line says so.
"""

from __future__ import annotations

import errno
import os
import platform
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import polars as pl

import graphsparse_cli
from graphsparse_cli.experiments import plots
from graphsparse_cli.experiments.ablation import ablation_figure, ablation_frame, ablation_markdown
from graphsparse_cli.experiments.dataset import (
    BASELINE,
    EPISODE_REQUIRED,
    MIN_EPISODES,
    PRUNER_ORDER,
    config_frame,
    drop_repeats,
    load_dataset,
    ordered_pruners,
    pruner_colors,
    read_kind,
)
from graphsparse_cli.experiments.decomposition import decomposition_figure, decomposition_frame, decomposition_markdown
from graphsparse_cli.experiments.evolve_report import ES_CURVE, curve_figure, read_search, search_section, validated_rows
from graphsparse_cli.experiments.graph_size import graph_size_curves, graph_size_figure, graph_size_reduction, graph_size_section
from graphsparse_cli.experiments.pairs import pairs_frame, pairs_section
from graphsparse_cli.experiments.results import ResultsError, prepare_output_dir, read_run_infos, write_bytes_new
from graphsparse_cli.experiments.speedup import figure4, speedup_arm, speedup_grid, speedup_section
from graphsparse_cli.experiments.summary import CONFIG_KEYS, base_pruner, label_checkpoints, md_table, summarize
from graphsparse_cli.experiments.table1 import (
    figure3,
    figure3_section,
    table1_frame,
    table1_markdown,
    table1_section,
    table1_text,
)
from graphsparse_cli.experiments.time_split import time_split_figure, time_split_frame, time_split_section

TABLE_MD = "table1.md"
TABLE_CSV = "table1.csv"
REPORT_MD = "report.md"
ABLATION_MD = "ablation.md"
DECOMPOSITION_MD = "decomposition.md"
TEXTS = (TABLE_MD, TABLE_CSV, REPORT_MD, ABLATION_MD, DECOMPOSITION_MD)
#: Figures, by file stem (each written as ``<stem>.<format>``), in the order they are listed.
FIG3 = "fig3_pp_difference"
FIG4 = "fig4_speedup"
GRAPH_SIZE = "graph_size"
TIME_SPLIT = "time_split"
ABLATION_NONE = "ablation_none"
ABLATION_GAP = "ablation_gap"
DECOMPOSITION_FIG = "decomposition"
FIGURES = (FIG3, FIG4, GRAPH_SIZE, TIME_SPLIT, ABLATION_NONE, ABLATION_GAP, DECOMPOSITION_FIG, ES_CURVE)
#: What report.md calls each figure.
FIGURE_TITLES = {FIG3: "Fig. 3", FIG4: "Fig. 4", GRAPH_SIZE: "graph size", TIME_SPLIT: "time split",
                 ABLATION_NONE: "ablation: none", ABLATION_GAP: "ablation: gap", DECOMPOSITION_FIG: "decomposition",
                 ES_CURVE: "CMA-ES curve"}  # fmt: skip


def parse_formats(text: str) -> tuple[str, ...]:
    """``"png,pdf"`` -> ("png", "pdf"); ValueError naming what is accepted otherwise."""
    items = [t.strip().lower() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in plots.FORMATS]
    if not items or bad:
        raise ValueError(f"--format takes a comma list of {', '.join(plots.FORMATS)}, got {text!r}")
    return tuple(dict.fromkeys(items))


def figure_files(stem: str, formats: tuple[str, ...]) -> list[str]:
    return [f"{stem}.{fmt}" for fmt in formats]


def targets_of(formats: tuple[str, ...]) -> tuple[str, ...]:
    """Every file name the report may write with these figure formats."""
    return TEXTS + tuple(name for stem in FIGURES for name in figure_files(stem, formats))


@dataclass(frozen=True)
class ReportOutcome:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    out_dir : Path
        The output folder.
    files : tuple of Path
        Files written, in order.
    skipped : dict of str to str
        Figure stem (e.g. ``fig4_speedup``) -> why it was not drawn (e.g. no learned rows).
    table_text : str
        Table I as aligned plain text, for the terminal.
    n_episodes : int
        Episode rows read.
    configs : tuple of str
        Config labels, in table order.
    missing_pruners : dict of str to tuple of str
        Config label -> pruners of :data:`PRUNER_ORDER` with no rows there (configs missing none are left out).
    """

    out_dir: Path
    files: tuple[Path, ...]
    skipped: dict[str, str]
    table_text: str
    n_episodes: int
    configs: tuple[str, ...]
    missing_pruners: dict[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def speedup_written(self) -> bool:
        """Whether Fig. 4 was written."""
        return FIG4 not in self.skipped


# ------------------------------------------------------------------------------------ report.md


def machine_info() -> dict[str, str]:
    """This machine: host name, processor, logical cores, OS and Python."""
    return {
        "host": platform.node() or "unknown",
        "processor": platform.processor() or platform.machine() or "unknown",
        "machine": platform.machine() or "unknown",
        "cores": str(os.cpu_count() or "unknown"),
        "os": platform.platform(),
        "python": platform.python_version(),
    }


def checkpoints_text(episodes: pl.DataFrame) -> str:
    """Checkpoints seen in the ``checkpoint`` column, per pruner, or ``none``."""
    rows = episodes.filter(pl.col("checkpoint").is_not_null()).group_by("pruner", "checkpoint").len().sort("pruner", "checkpoint")
    if rows.height == 0:
        return "none (no row names a checkpoint)"
    return "; ".join(f"{r['pruner']}: `{r['checkpoint']}` ({r['len']} episodes)" for r in rows.iter_rows(named=True))


def rules_of_checkpoints(episodes: pl.DataFrame) -> str:
    """Which rules each checkpoint of the dataset was trained under, from the rows (rows written
    before ``checkpoint_rules`` existed used ``learned-dense-cpu.pt``, trained under ``clean``)."""
    learned = episodes.filter(pl.col("checkpoint").is_not_null())
    if learned.height == 0:
        return ""
    col = pl.col("checkpoint_rules") if "checkpoint_rules" in learned.columns else pl.lit(None, pl.String)
    pairs = learned.select("checkpoint", col.fill_null("clean").alias("trained")).unique().sort("checkpoint")
    text = "; ".join(f"`{r['checkpoint']}` trained under `{r['trained']}`" for r in pairs.iter_rows(named=True))
    flagged = int(learned["rules_mismatch"].fill_null(False).sum()) if "rules_mismatch" in learned.columns else 0
    return f"Trained under: {text}" + (f"; {flagged} learned rows run under other rules (rules_mismatch)." if flagged else ".")


PROTOCOLS = {
    "paper": "authors' (`paper`): how Table I was made. The learned and the other patch-wise arms delete "
    "floor(pf n_p) per patch (fewer than the budget), the random arm the budget over the whole tree, and "
    "equal scores go by a fixed per-node order; so a difference between arms mixes how many they delete "
    "with which (see pruned / budget below, and `decomposition.md`).",
    "fair": "fair (`fair` = `paper` with the exact count): every pruner deletes exactly the budget each "
    "timestep, so a difference between pruners is a difference of choice.",
}


def protocol_text(episodes: pl.DataFrame) -> str:
    """What the rows' protocols mean, in plain words (docs/rules.md §7)."""
    labels = sorted(episodes["rules"].unique().to_list())
    known = [PROTOCOLS[r] for r in labels if r in PROTOCOLS]
    other = [r for r in labels if r not in PROTOCOLS]
    text = " ".join(known)
    if other:
        text += (" " if text else "") + f"Other rule sets: {', '.join(other)} (docs/rules.md §0)."
    return text


def time_limit_text(episodes: pl.DataFrame) -> str:
    """Whether a wall-clock limit was on (``time_limit_s`` non-null), and which."""
    limits = episodes["time_limit_s"]
    on = limits.drop_nulls()
    if on.len() == 0:
        return "off (time_limit_s is null in every row)"
    values = ", ".join(f"{v:g} s" for v in sorted(on.unique().to_list()))
    hit = episodes.filter(pl.col("end_reason") == "time_limit").height if "end_reason" in episodes.columns else 0
    scope = "every row" if on.len() == limits.len() else f"{on.len()} of {limits.len()} rows"
    return f"on in {scope}: {values} per episode; {hit} episodes ended on it"


def missing_pruners(table: pl.DataFrame) -> dict[str, tuple[str, ...]]:
    """Config label -> pruners of :data:`PRUNER_ORDER` without rows there."""
    absent = table.filter((pl.col("n") == 0) & pl.col("pruner").is_in(PRUNER_ORDER))
    out: dict[str, tuple[str, ...]] = {}
    for r in absent.iter_rows(named=True):
        out[r["config"]] = out.get(r["config"], ()) + (r["pruner"],)
    return out


def report_markdown(
    results_dir: Path,
    episodes: pl.DataFrame,
    table: pl.DataFrame,
    sections: list[str],
    written: list[str],
    skipped: dict[str, str],
    dropped: int = 0,
) -> str:
    """The text of ``report.md``: the setup, then ``sections`` (the report modules' Markdown
    lines, in order), then the files; ``dropped`` repeated rows are mentioned."""
    m = machine_info()
    versions = ", ".join(sorted(episodes["version"].drop_nulls().unique().to_list())) or "unknown"
    n_cells = table.filter(pl.col("n") > 0)["n"]
    missing = missing_pruners(table)
    lines = [
        "# graphsparse report",
        "",
        f"Generated {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC by graphsparse-cli {graphsparse_cli.__version__} "
        f"from `{results_dir}`: {episodes.height} episode rows from {episodes['run_id'].n_unique()} runs.",
        "",
        "## Setup",
        "",
        f"- Machine (where the report was built): host `{m['host']}`, processor `{m['processor']}` ({m['machine']}), "
        f"{m['cores']} logical cores, {m['os']}, Python {m['python']}.",
        f"- Package version: report by graphsparse-cli {graphsparse_cli.__version__}; rows written by {versions}.",
        f"- Checkpoints: {checkpoints_text(episodes)}.",
        f"- Rules: {', '.join(sorted(episodes['rules'].unique().to_list()))} (docs/rules.md §0; `paper` is the default). "
        + rules_of_checkpoints(episodes),
        f"- Protocol: {protocol_text(episodes)}",
        f"- Wall-clock limit: {time_limit_text(episodes)}.",
        f"- Episodes per cell: n = {n_cells.min()} to {n_cells.max()} (each cell below gives its n); "
        f"the paper used n = 500 at 100 moves and n = 100 at 1000 and 2000 moves.",
    ]
    if missing:
        lines.append("- Missing pruners: " + "; ".join(f"{c}: {', '.join(p)}" for c, p in missing.items()) + ".")
    else:
        present = {base_pruner(arm) for arm in table.filter(pl.col("n") > 0)["pruner"].to_list()}
        shown = [p for p in PRUNER_ORDER if p in present] + sorted(present - set(PRUNER_ORDER))
        lines.append("- Missing pruners: none; every config has rows of " + ", ".join(shown) + ".")
    few = table.filter((pl.col("n") > 0) & (pl.col("n") < MIN_EPISODES))
    if few.height:
        lines.append(f"- Too few episodes (n < {MIN_EPISODES}, no std or SE): "
                     + ", ".join(f"{r['config']} {r['pruner']}" for r in few.iter_rows(named=True)) + ".")  # fmt: skip
    if dropped:
        lines.append(f"- {dropped} repeated episode rows (same config, pruner, checkpoint and seed) were dropped, "
                     "keeping the earliest run's.")  # fmt: skip
    lines += ["", "Configurations:", ""]
    cfg_rows = []
    for cfg in table.unique(subset=["config"], maintain_order=True).iter_rows(named=True):
        mine = table.filter(pl.col("config") == cfg["config"])
        counts = ", ".join(f"{r['pruner']} {r['n']}" for r in mine.iter_rows(named=True))
        limit = "off" if cfg["time_limit_s"] is None else f"{cfg['time_limit_s']:g}"
        cfg_rows.append([cfg["config"], cfg["density"], str(cfg["max_moves"]), str(cfg["max_growth_attempts"]),
                         f"{cfg['prune_frac']:g}", limit, counts])  # fmt: skip
    lines.append(md_table(["config", "density", "lambda_M", "lambda_R", "lambda_f", "time limit (s)", "episodes"], cfg_rows))
    lines += ["", *sections]
    lines += ["", "## Files", ""] + [f"- `{name}`" for name in written]
    lines += [f"- `{stem}`: not drawn ({why})" for stem, why in skipped.items()]  # no data: never drawn empty
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------ build


def check_targets(out_dir: Path, formats: tuple[str, ...] = plots.FORMATS) -> dict[str, Path]:
    """Paths of every file the report may write; FileExistsError naming the first that exists."""
    targets = {name: Path(out_dir) / name for name in targets_of(formats)}
    for path in targets.values():
        if path.exists():
            message = f"{path} exists; the report never overwrites, choose another out folder"
            raise FileExistsError(errno.EEXIST, message, str(path))
    return targets


def fig4_reason(episodes: pl.DataFrame, arm: str | None) -> str:
    """Why Fig. 4 has nothing to show."""
    learned = [p for p in episodes["pruner"].unique().to_list() if base_pruner(p) == "learned"]
    if arm is None and learned:
        return ("the dataset holds several learned checkpoints, none of them the default of its rules; Fig. 4 takes "
                "one (report each checkpoint's rows apart)")  # fmt: skip
    if not learned:
        return "the dataset has no learned rows"
    return "no (density, moves) has none and learned rows of one world from the same run (grid fig4 makes them)"


def build_report(
    results_dir: Path,
    out_dir: Path,
    ablation_dir: Path | None = None,
    decomposition_dir: Path | None = None,
    formats: tuple[str, ...] = plots.FORMATS,
    speedup_dir: Path | None = None,
    evolve_dir: Path | None = None,
    validated_dirs: tuple[Path, ...] = (),
) -> ReportOutcome:
    """Read the dataset in ``results_dir`` and write the report files into ``out_dir``.

    Everything is computed (every figure rendered in every format) before anything is written,
    and nothing is written if any target file exists already.

    Parameters
    ----------
    results_dir : Path
        Folder of ``episodes-*.parquet`` and ``traces-*.parquet`` files.
    out_dir : Path
        Folder for the report (created if missing).
    ablation_dir : Path, optional
        Dataset of ``gsparse sweep --grid ablation``: adds ``ablation.md`` and its two figures.
    decomposition_dir : Path, optional
        Dataset of the random pruner under ``paper+random_scope=patch`` (grid
        ``table1-count-effect``): adds ``decomposition.md`` and its figure
        (:mod:`graphsparse_cli.experiments.decomposition`).
    formats : tuple of str
        Figure formats, of :data:`~graphsparse_cli.experiments.plots.FORMATS` (default both).
    speedup_dir : Path, optional
        Dataset of ``gsparse sweep --grid fig4``: Fig. 4 is drawn from its rows and sidecars
        instead of ``results_dir``'s.
    evolve_dir : Path, optional
        The ``--run-dir`` of a ``gsparse evolve`` search: adds its learning curve and the table
        of its validations (:mod:`graphsparse_cli.experiments.evolve_report`).
    validated_dirs : tuple of Path
        With ``evolve_dir``: datasets of ``gsparse eval`` of other learned checkpoints on the
        search's validation worlds, shown in its section paired with its tipsdest episodes there.

    Raises
    ------
    ResultsError
        The dataset is missing, empty or lacks required columns, or ``out_dir`` is unusable.
    FileExistsError
        A target file exists in ``out_dir`` (``filename`` names it); nothing was written.
    ValueError
        A format is not one of :data:`~graphsparse_cli.experiments.plots.FORMATS`.
    """
    formats = parse_formats(",".join(formats))
    results_dir, out_dir = Path(results_dir), Path(out_dir)
    targets = check_targets(out_dir, formats)
    episodes, traces = load_dataset(results_dir)
    episodes, dropped = drop_repeats(episodes)
    episodes = label_checkpoints(episodes)  # two checkpoints are two arms, each labelled
    pruners = ordered_pruners(episodes["pruner"].unique().to_list())
    configs = config_frame(episodes)
    summary = summarize(episodes, baseline=BASELINE)
    table = table1_frame(summary, configs, pruners)
    reduction = graph_size_reduction(summary.join(configs, on=CONFIG_KEYS, nulls_equal=True).join(
        table.select("config", "pruner").with_row_index("_o"), on=["config", "pruner"]).sort("_o"))  # fmt: skip

    drawn: dict[str, object] = {}  # figure stem -> matplotlib Figure
    skipped: dict[str, str] = {}

    def add(stem: str, fig, why_not: str) -> None:
        if fig is None:
            skipped[stem] = why_not
        else:
            drawn[stem] = fig

    add(FIG3, figure3(table), "no config has rows of both none and another pruner")
    speed_dir = Path(speedup_dir) if speedup_dir is not None else results_dir
    speed_rows = episodes
    if speedup_dir is not None:
        speed_rows = label_checkpoints(drop_repeats(read_kind(speed_dir, "episodes", EPISODE_REQUIRED))[0])
    speed_arm = speedup_arm(speed_rows, ordered_pruners(speed_rows["pruner"].unique().to_list()))
    grid = speedup_grid(speed_rows, speed_arm) if speed_arm is not None else None
    infos = read_run_infos(speed_dir)
    add(FIG4, None if grid is None else figure4(grid, speed_arm, infos), fig4_reason(speed_rows, speed_arm))
    curves = graph_size_curves(traces, episodes)
    add(GRAPH_SIZE, graph_size_figure(curves, configs, pruners) if curves.height else None, "no trace row matches an episode row")
    split = time_split_frame(episodes, configs)
    add(TIME_SPLIT, time_split_figure(split, pruners) if split.height else None, "no episode rows")

    texts: dict[str, str] = {}
    extra_sections: list[str] = []
    decomp = None  # the decomposition's frame, with --decomposition
    if ablation_dir is not None:
        ablation_rows, _ = drop_repeats(read_kind(Path(ablation_dir), "episodes", EPISODE_REQUIRED))
        frame = ablation_frame(ablation_rows)
        if frame.height == 0:
            raise ResultsError(f"{ablation_dir} holds no ablation rows (paper profile and its variants, none and random)")
        texts[ABLATION_MD] = ablation_markdown(frame)
        drawn[ABLATION_NONE] = ablation_figure(frame, "none_pp", "Rule ablation: unpruned (none) coverage shift")
        drawn[ABLATION_GAP] = ablation_figure(frame, "gap_pp", "Rule ablation: shift of the random - none gap")
    search = None
    if validated_dirs and evolve_dir is None:
        raise ResultsError("--validated compares checkpoints on the validation worlds of a search: give its --evolve too")
    if evolve_dir is not None:
        search = read_search(Path(evolve_dir))
        validated = validated_rows(Path(evolve_dir), search[0], list(validated_dirs))
        drawn[ES_CURVE] = curve_figure(*search[1:], search[0])
    if decomposition_dir is not None:
        patch_rows, _ = drop_repeats(read_kind(Path(decomposition_dir), "episodes", EPISODE_REQUIRED))
        frame = decomposition_frame(episodes, patch_rows)
        if frame.height == 0:
            raise ResultsError(
                f"no cell has rows of random ({decomposition_dir}: paper+random_scope=patch; {results_dir}: paper), "
                "sticky and learned under paper on shared seeds; the decomposition needs all four"
            )
        drawn[DECOMPOSITION_FIG] = decomposition_figure(frame, pruner_colors(pruners))
        decomp = frame
    images = {name: plots.render(fig, fmt) for stem, fig in drawn.items()
              for name, fmt in zip(figure_files(stem, formats), formats)}  # fmt: skip

    def embed(stem: str) -> str | None:
        """The Markdown line that shows a drawn figure: the PNG as an image, else a link to its PDF."""
        if stem not in drawn:
            return None
        title = FIGURE_TITLES[stem]
        return f"![{title}]({stem}.png)" if "png" in formats else f"[{title} (PDF)]({stem}.{formats[0]})"

    if decomp is not None:
        texts[DECOMPOSITION_MD] = decomposition_markdown(decomp, embed(DECOMPOSITION_FIG))
        extra_sections += ["", "## What learned - random is made of", "",
                           f"The count, tie and tie-order effects under the authors' protocol, with the patch-wise random "
                           f"rows of `{decomposition_dir}`: see `{DECOMPOSITION_MD}`, "
                           + ", ".join(f"`{n}`" for n in figure_files(DECOMPOSITION_FIG, formats)) + "."]  # fmt: skip
    if search is not None:
        extra_sections += ["", *search_section(Path(evolve_dir), *search, embed(ES_CURVE), validated)]
    if ablation_dir is not None:
        names = ", ".join(f"`{n}`" for s in (ABLATION_NONE, ABLATION_GAP) for n in figure_files(s, formats))
        extra_sections += ["", "## Rule ablation", "", f"From `{ablation_dir}`: see `{ABLATION_MD}`, {names}."]
    sections = [
        *table1_section(table, TABLE_MD, TABLE_CSV), "",
        *figure3_section(table, embed(FIG3), skipped.get(FIG3)),
        *pairs_section(pairs_frame(episodes, configs)),
        "", *speedup_section(grid, embed(FIG4), skipped.get(FIG4), infos, speedup_dir),
        *graph_size_section(reduction, embed(GRAPH_SIZE), skipped.get(GRAPH_SIZE)),
        *time_split_section(split, embed(TIME_SPLIT)),
        *extra_sections,
    ]  # fmt: skip
    written = [TABLE_MD, TABLE_CSV, *images, *[n for n in (ABLATION_MD, DECOMPOSITION_MD) if n in texts], REPORT_MD]
    texts[TABLE_MD] = "# Table I: final explored area (%, mean +- std)\n\n" + table1_markdown(table) + "\n"
    texts[TABLE_CSV] = table.write_csv()
    texts[REPORT_MD] = report_markdown(results_dir, episodes, table, sections, written, skipped, dropped)
    prepare_output_dir(out_dir)
    files = []
    for name in written:
        write_bytes_new(images[name] if name in images else texts[name].encode(), targets[name])
        files.append(targets[name])
    return ReportOutcome(
        out_dir=out_dir,
        files=tuple(files),
        skipped=skipped,
        table_text=table1_text(table),
        n_episodes=episodes.height,
        configs=tuple(configs["config"].to_list()),
        missing_pruners=missing_pruners(table),
    )
