"""The report of a results folder: Table I, Fig. 3, Fig. 4, graph size, and ``report.md``.

Reads the Parquet dataset written by ``gsparse eval`` / ``gsparse sweep`` (schema in
:mod:`graphsparse_cli.experiments.results`) with polars and writes, into an output folder that it
never overwrites:

- ``table1.md``, ``table1.csv``: final explored area, mean +- std per pruner x config, with n,
  beside the paper's Table I (:data:`PAPER_TABLE1`);
- ``fig3_pp_difference.png``: each pruner minus ``none`` in pp per config, +-1 SE of the paired
  difference (the paper's Fig. 3);
- ``fig4_speedup.png``: wall-clock speedup mean ``wall_s`` of none / of learned, densities x
  horizons (the paper's Fig. 4); not written when the dataset has no learned rows;
- ``graph_size.png``: mean alive nodes against moves made, one panel per config;
- ``time_split.png``: the time of a timestep split into simulation (explorer steps), the pruner's
  decision (rendering the state and the policy, for learned) and the prune itself (scoring,
  selection, deletion), per pruner, one panel per config: why Fig. 4 says what it says;
- ``report.md``: the machine, versions, checkpoints, n, the wall-clock limit, missing pruners and
  the graph-size reduction, tying the files together.

A config is one value of :data:`~graphsparse_cli.experiments.summary.CONFIG_KEYS` (density,
lambda_M, lambda_R, lambda_f, time limit), as :func:`~graphsparse_cli.experiments.summary.summarize`
groups them; the paper's numbers are looked up by (density, lambda_M).
"""

from __future__ import annotations

import errno
import math
import os
import platform
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

import graphsparse_cli
from graphsparse_cli.config import BEFORE_FIELDS, DENSITY_ORDER, DENSITY_RANK, PROFILES, rule_types, rules_from_dict
from graphsparse_cli.experiments import figures
from graphsparse_cli.experiments.ablation import ablation_figure, ablation_frame, ablation_markdown
from graphsparse_cli.experiments.decomposition import decomposition_figure, decomposition_frame, decomposition_markdown
from graphsparse_cli.experiments.paper import PAPER_N, PAPER_PRUNE_FRAC, PAPER_TABLE1
from graphsparse_cli.experiments.render import write_png
from graphsparse_cli.experiments.results import ResultsError, prepare_output_dir, write_bytes_new
from graphsparse_cli.experiments.summary import (
    CONFIG_KEYS,
    LABEL_SEP,
    base_pruner,
    base_pruner_expr,
    label_checkpoints,
    md_table,
    signed,
    summarize,
)
from graphsparse_cli.prune.registry import PRUNERS, comparison_pairs
from graphsparse_cli.prune.shipped import SHIPPED_LABEL

BASELINE = "none"
PRUNER_ORDER = tuple(PRUNERS)
PRUNER_COLORS: dict[str, figures.Color] = {name: spec.color for name, spec in PRUNERS.items()}
#: Colours (BGR) for pruners the registry does not know and for further checkpoint arms.
EXTRA_COLORS: tuple[figures.Color, ...] = (
    (189, 103, 148), (75, 86, 140), (194, 119, 227), (34, 189, 188), (207, 190, 23), (127, 127, 127),
)  # fmt: skip
MIN_EPISODES = 2  # a std (and an SE) needs two episodes

EPISODE_REQUIRED = [
    "run_id", "config_hash", "pruner", "checkpoint", *[k for k in CONFIG_KEYS if k != "rules"], "episode", "seed", "version",
    "coverage_pct", "nodes_mean", "nodes_end", "nodes_pruned", "moves", "wall_s",
]  # fmt: skip
TRACE_REQUIRED = ["run_id", "config_hash", "pruner", "density", "max_moves", "episode", "seed", "moves", "nodes"]
#: Columns that attribute a trace row to its episode row (and so to its config).
TRACE_JOIN = ["run_id", "config_hash", "pruner", "density", "max_moves", "episode", "seed"]
#: One episode per key: rows repeated by reruns into the same folder are dropped (earliest kept).
EPISODE_KEY = [*CONFIG_KEYS, "pruner", "checkpoint", "seed"]

TABLE_MD = "table1.md"
TABLE_CSV = "table1.csv"
FIG3 = "fig3_pp_difference.png"
FIG4 = "fig4_speedup.png"
GRAPH_SIZE = "graph_size.png"
TIME_SPLIT = "time_split.png"
REPORT_MD = "report.md"
ABLATION_MD = "ablation.md"
ABLATION_NONE = "ablation_none.png"
ABLATION_GAP = "ablation_gap.png"
DECOMPOSITION_MD = "decomposition.md"
DECOMPOSITION_PNG = "decomposition.png"
TARGETS = (TABLE_MD, TABLE_CSV, FIG3, FIG4, GRAPH_SIZE, TIME_SPLIT, REPORT_MD, ABLATION_MD, ABLATION_NONE, ABLATION_GAP,
           DECOMPOSITION_MD, DECOMPOSITION_PNG)  # fmt: skip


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
        File name -> why it was not written (e.g. ``fig4_speedup.png`` without learned rows).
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
        """Whether ``fig4_speedup.png`` was written."""
        return FIG4 not in self.skipped


# ------------------------------------------------------------------------------------ reading


def read_kind(results_dir: Path, prefix: str, required: list[str]) -> pl.DataFrame:
    """All ``<prefix>-*.parquet`` files of ``results_dir`` as one frame.

    Raises
    ------
    ResultsError
        When there are no such files, they cannot be read, hold no rows, or lack a column of ``required``.
    """
    pattern = f"{prefix}-*.parquet"
    files = sorted(results_dir.glob(pattern))
    if not files:
        below = sorted({str(f.parent) for f in results_dir.rglob(pattern)})
        if below:  # a folder of datasets: name them (pooling several datasets would mix their runs)
            shown = ", ".join(below[:6]) + (f" and {len(below) - 6} more" if len(below) > 6 else "")
            raise ResultsError(f"no {pattern} files in {results_dir} itself; datasets below it: {shown}; pass one as --results")
        raise ResultsError(f"no {pattern} files in {results_dir}; run gsparse sweep or gsparse eval with --out {results_dir}")
    for path in files:  # schemas first (metadata only), to name the file that lacks a column
        try:
            names = pq.read_schema(path).names
        except (pa.ArrowException, OSError) as err:
            raise ResultsError(f"cannot read {path}: {first_line(err)}") from None
        missing = [c for c in required if c not in names]
        if missing:
            raise ResultsError(f"{path} lacks column(s) {', '.join(missing)}")
    try:  # file by file: rows from before the rule profiles lack the rule columns
        frame = pl.concat([with_rules(pl.read_parquet(path)) for path in files], how="diagonal_relaxed")
    except (pl.exceptions.PolarsError, OSError) as err:
        raise ResultsError(f"cannot read {results_dir / pattern}: {first_line(err)}") from None
    if frame.height == 0:
        raise ResultsError(f"{results_dir / pattern} hold no rows")
    return frame


def first_line(err: BaseException) -> str:
    """The first line of an exception's message, or its type's name."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def load_dataset(results_dir: Path) -> tuple[pl.DataFrame, pl.DataFrame]:
    """(episodes, traces) of a results folder; :class:`ResultsError` naming what is missing."""
    results_dir = Path(results_dir)
    if not results_dir.exists():
        raise ResultsError(f"results folder {results_dir} does not exist; run gsparse sweep --out {results_dir} first")
    if not results_dir.is_dir():
        raise ResultsError(f"results folder {results_dir} is not a folder")
    episodes = read_kind(results_dir, "episodes", EPISODE_REQUIRED)
    traces = read_kind(results_dir, "traces", TRACE_REQUIRED)
    return episodes, traces


def with_rules(frame: pl.DataFrame) -> pl.DataFrame:
    """Rows labelled with the rules they ran. Rows written before the rule profiles existed ran
    the v1 rules: ``clean``. Rows written before a rule field existed (:data:`BEFORE_FIELDS`:
    the patch count and the tie order) get its column: where the rule does not act (``none``,
    and ``random`` ranking the whole tree) the value of the row's profile, since such rows are
    what the profile gives today (the same rows, checked seed by seed for ``paper``); for a
    patch-wise pruner the value it ran (exact count, fresh ties), and its label is recomputed,
    so e.g. a frontier row labelled ``paper`` before becomes ``fair+tie_order=fresh``."""
    if "rules" in frame.columns:
        frame = frame.with_columns(pl.col("rules").fill_null("clean"))
    else:
        frame = frame.with_columns(pl.lit("clean").alias("rules"))
    missing = [k for k in BEFORE_FIELDS if f"rule_{k}" not in frame.columns]
    if not missing or frame.height == 0:
        return frame
    scope = pl.col("rule_random_scope") if "rule_random_scope" in frame.columns else pl.lit("patch")
    base = base_pruner_expr()
    patchwise = ~((base == "none") | ((base == "random") & (scope == "global")))
    profile = pl.col("rules").str.split("+").list.first()
    frame = frame.with_columns(
        pl.when(patchwise).then(pl.lit(str(BEFORE_FIELDS[k])))
        .otherwise(profile.replace_strict({p: str(getattr(r, k)) for p, r in PROFILES.items()}, default=str(BEFORE_FIELDS[k])))
        .alias(f"rule_{k}")
        for k in missing
    )  # fmt: skip
    rule_cols = [f"rule_{f}" for f in rule_types() if f"rule_{f}" in frame.columns]
    if len(rule_cols) < len(rule_types()):  # rows from before the profiles: clean, which is what they ran
        return frame
    combos = frame.filter(patchwise).select(rule_cols).unique()
    labels = {}
    for row in combos.iter_rows(named=True):
        rules = rules_from_dict({k.removeprefix("rule_"): v for k, v in row.items()})
        labels[tuple(row.values())] = rules.label()
    if not labels:
        return frame
    schema = dict(frame.select(rule_cols).schema)
    keyed = pl.DataFrame([dict(zip(rule_cols, k)) | {"_label": v} for k, v in labels.items()], schema_overrides=schema)
    out = frame.join(keyed, on=rule_cols, how="left", nulls_equal=True, maintain_order="left")
    return out.with_columns(pl.when(patchwise).then(pl.col("_label")).otherwise(pl.col("rules")).alias("rules")).drop("_label")


# ------------------------------------------------------------------------------------ configs


def ordered_pruners(seen: list[str]) -> list[str]:
    """:data:`PRUNER_ORDER` (each replaced by its checkpoint-labelled arms ``learned@<label>``
    where ``seen`` has those, :func:`~graphsparse_cli.experiments.summary.label_checkpoints`),
    followed by any other pruner in ``seen``, sorted."""
    rank = {p: i for i, p in enumerate(PRUNER_ORDER)}
    labelled = {base_pruner(p) for p in seen if p != base_pruner(p)}
    names = [p for p in PRUNER_ORDER if p not in labelled] + [p for p in set(seen) if p not in PRUNER_ORDER]
    return sorted(set(names), key=lambda p: (rank.get(base_pruner(p), len(rank)), p))


def pruner_colors(seen: list[str]) -> dict[str, figures.Color]:
    """A distinct colour for every pruner in ``seen``, the same in every figure: the registry's
    for its names, a pruner's colour for its first checkpoint arm (``learned@a``), the next
    unused extra colour for later arms and unknown pruners."""
    out: dict[str, figures.Color] = {}
    for p in ordered_pruners(seen):
        own = PRUNER_COLORS.get(p, PRUNER_COLORS.get(base_pruner(p)))
        free = [c for c in (own, *EXTRA_COLORS) if c is not None and c not in out.values()]
        out[p] = free[0] if free else EXTRA_COLORS[len(out) % len(EXTRA_COLORS)]
    return out


def config_frame(episodes: pl.DataFrame) -> pl.DataFrame:
    """One row per config (the :data:`CONFIG_KEYS` values), sorted, with a ``config`` label column.

    The label is ``"<density> <lambda_M>"``, followed by ``R<lambda_R>``, ``f<lambda_f>`` or
    ``<limit>s``: lambda_R when some config's differs from its lambda_M, the others when they
    vary between the dataset's configs.
    """
    configs = with_rules(episodes).select(CONFIG_KEYS).unique()
    configs = configs.with_columns(
        pl.col("density").replace_strict(DENSITY_RANK, default=len(DENSITY_RANK), return_dtype=pl.Int64).alias("_rank")
    ).sort(["rules", "_rank", "density", "max_moves", "max_growth_attempts", "prune_frac", "time_limit_s"], nulls_last=False)
    varies = {k: configs[k].n_unique() > 1 for k in ("rules", "prune_frac", "time_limit_s")}
    varies["max_growth_attempts"] = bool((configs["max_growth_attempts"] != configs["max_moves"]).any())
    labels = [config_label(row, varies) for row in configs.iter_rows(named=True)]
    return configs.drop("_rank").with_columns(pl.Series("config", labels, dtype=pl.String))


def config_label(row: dict, varies: dict[str, bool]) -> str:
    """Short label of one config row; see :func:`config_frame`."""
    parts = [f"{row['density']} {row['max_moves']}"]
    if varies.get("rules"):
        parts.append(f"[{row['rules']}]")
    if varies.get("max_growth_attempts"):
        parts.append(f"R{row['max_growth_attempts']}")
    if varies.get("prune_frac"):
        parts.append(f"f{row['prune_frac']:g}")
    if varies.get("time_limit_s"):
        limit = row["time_limit_s"]
        parts.append("no limit" if limit is None else f"{limit:g}s")
    return " ".join(parts)


def figure_label(label: str) -> str:
    """A config label over two lines for figure axes: ``"dense\\n100 moves ..."``."""
    density, rest = label.split(" ", 1)
    moves, _, extra = rest.partition(" ")
    return f"{density}\n{moves} moves" + (f" {extra}" if extra else "")


# ------------------------------------------------------------------------------------ Table I


def paper_frame() -> pl.DataFrame:
    """:data:`PAPER_TABLE1` as rows of (pruner, density, max_moves, paper_mean, paper_std, paper_n)."""
    rows = [
        {"pruner": p, "density": d, "max_moves": m, "paper_mean": mean, "paper_std": std, "paper_n": PAPER_N[m]}
        for p, cells in PAPER_TABLE1.items()
        for (d, m), (mean, std) in cells.items()
    ]
    return pl.DataFrame(rows, schema={"pruner": pl.String, "density": pl.String, "max_moves": pl.Int64,
                                      "paper_mean": pl.Float64, "paper_std": pl.Float64, "paper_n": pl.Int64})  # fmt: skip


def table1_frame(summary: pl.DataFrame, configs: pl.DataFrame, pruners: list[str]) -> pl.DataFrame:
    """Table I in long form: one row per config x pruner that has episodes, plus the empty
    cells the paper has a number for (so that a missing pruner shows where it is missing).

    Columns: the config keys, ``config``, ``pruner``, ``n``, ``coverage_mean``, ``coverage_std``,
    ``paper_mean``, ``paper_std``, ``paper_n``, ``vs_paper_pp`` (ours minus the paper's mean),
    ``diff_pp`` / ``diff_se`` / ``n_paired`` (paired difference to none) and ``note``.
    """
    grid = configs.join(pl.DataFrame({"pruner": pruners}), how="cross")
    stats = summary.select(CONFIG_KEYS + ["pruner", "n", "coverage_mean", "coverage_std", "diff_pp", "diff_se", "n_paired"])
    table = grid.join(stats, on=CONFIG_KEYS + ["pruner"], how="left", nulls_equal=True)
    paper = paper_frame().with_columns(
        pl.col("max_moves").alias("max_growth_attempts"), pl.lit(PAPER_PRUNE_FRAC).alias("prune_frac")
    )
    paper = paper.rename({"pruner": "_base"})
    table = table.with_columns(base_pruner_expr().alias("_base"))
    table = table.join(paper, on=["_base", "density", "max_moves", "max_growth_attempts", "prune_frac"], how="left").drop("_base")
    order = {p: i for i, p in enumerate(pruners)}
    table = table.with_columns(
        pl.col("n").fill_null(0).cast(pl.Int64),
        pl.when(pl.col("pruner") == BASELINE).then(None).otherwise(pl.col("n_paired")).alias("n_paired"),
        (pl.col("coverage_mean") - pl.col("paper_mean")).alias("vs_paper_pp"),
        pl.col("pruner").replace_strict(order, return_dtype=pl.Int64).alias("_p"),
        pl.int_range(pl.len()).alias("_i"),
    )
    table = table.with_columns(
        pl.when(pl.col("n") == 0)
        .then(pl.lit("no episodes"))
        .when(pl.col("n") < MIN_EPISODES)
        .then(pl.format("too few episodes (n={})", pl.col("n")))
        .otherwise(pl.lit(""))
        .alias("note")
    )
    table = table.filter((pl.col("n") > 0) | pl.col("paper_mean").is_not_null())
    # Config order as in `configs`, then pruner order.
    config_order = table.select("config").unique(maintain_order=True).with_row_index("_c")
    table = table.join(config_order, on="config").sort(["_c", "_p"]).drop("_c", "_p", "_i")
    columns = CONFIG_KEYS + ["config", "pruner", "n", "coverage_mean", "coverage_std", "paper_mean", "paper_std",
                             "paper_n", "vs_paper_pp", "diff_pp", "diff_se", "n_paired", "note"]  # fmt: skip
    return table.select(columns)


def mean_std(mean: float | None, std: float | None) -> str:
    """``"12.34 +- 5.67"``, ``"12.34"`` without a std, ``"-"`` without a mean."""
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "-"
    if std is None or (isinstance(std, float) and math.isnan(std)):
        return f"{mean:.2f}"
    return f"{mean:.2f} +- {std:.2f}"


def table1_cells(table: pl.DataFrame) -> tuple[list[str], list[list[str]]]:
    """(header, rows of text cells) shared by the Markdown and the plain-text Table I."""
    header = ["config", "pruner", "n", "reproduced (%)", "paper (%)", "paper n", "reproduced - paper (pp)", "note"]
    rows = []
    for r in table.iter_rows(named=True):
        rows.append([
            r["config"], r["pruner"], str(r["n"]), mean_std(r["coverage_mean"], r["coverage_std"]),
            mean_std(r["paper_mean"], r["paper_std"]), "-" if r["paper_n"] is None else str(r["paper_n"]),
            signed(r["vs_paper_pp"]), r["note"],
        ])  # fmt: skip
    return header, rows


def table1_markdown(table: pl.DataFrame) -> str:
    """Table I as a Markdown table."""
    header, rows = table1_cells(table)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in rows]
    return "\n".join(lines)


def table1_text(table: pl.DataFrame) -> str:
    """Table I as aligned plain text (for the terminal)."""
    header, rows = table1_cells(table)
    widths = [max(len(c) for c in column) for column in zip(header, *rows)]
    fmt = ["<", "<", ">", ">", ">", ">", ">", "<"]
    lines = ["  ".join(f"{c:{a}{w}}" for c, a, w in zip(header, fmt, widths)).rstrip()]
    lines.append("-" * len(lines[0]))
    lines += ["  ".join(f"{c:{a}{w}}" for c, a, w in zip(cells, fmt, widths)).rstrip() for cells in rows]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------ Fig. 3


def figure3(table: pl.DataFrame) -> np.ndarray | None:
    """Fig. 3: each pruner's paired difference to none per config, +-1 SE; None if there is none."""
    diffs = table.filter((pl.col("pruner") != BASELINE) & pl.col("diff_pp").is_not_null())
    if diffs.height == 0:
        return None
    series = diffs["pruner"].unique(maintain_order=True).to_list()
    configs = diffs["config"].unique(maintain_order=True).to_list()
    values = np.full((len(configs), len(series)), np.nan)
    errors = np.full_like(values, np.nan)
    for r in diffs.iter_rows(named=True):
        gi, si = configs.index(r["config"]), series.index(r["pruner"])
        values[gi, si] = r["diff_pp"]
        errors[gi, si] = np.nan if r["diff_se"] is None else r["diff_se"]
    absent = [p for p in PRUNER_ORDER if p != BASELINE and p not in {base_pruner(s) for s in series}]
    colors = pruner_colors(series)
    title = "Final explored area: difference from none (pp)"
    subtitle = "paired by world seed; error bars +-1 SE of the mean paired difference"
    rules = diffs["rules"].unique().to_list()
    if len(rules) == 1:
        subtitle += f"; rules {rules[0]}"
    if absent:
        subtitle += f"; no {', '.join(absent)} rows"
    return figures.bar_chart(
        [figure_label(c) for c in configs], series, values, errors,
        title=title, subtitle=subtitle, y_label="difference from none (pp)",
        colors=[colors[p] for p in series],
        size=(max(900, min(1200, 160 + 110 * len(configs))), 620),
    )  # fmt: skip


# ------------------------------------------------------------------------------------ Fig. 4


@dataclass(frozen=True)
class SpeedupGrid:
    """Wall-clock speedup none / learned over densities (rows) x horizons (columns)."""

    densities: list[str]
    horizons: list[int]
    speedup: np.ndarray  # (R, C) float, nan where none or learned is missing
    n_none: np.ndarray  # (R, C) int, episodes behind each mean
    n_learned: np.ndarray  # (R, C) int


def speedup_grid(episodes: pl.DataFrame, pruner: str = "learned") -> SpeedupGrid | None:
    """Speedup = mean ``wall_s`` of none / mean ``wall_s`` of ``pruner`` per (density, lambda_M).

    A (density, lambda_M) cell holding several configs is left empty. Returns None when no
    cell has rows of both.
    """
    episodes = with_rules(episodes)
    rows = episodes.filter(pl.col("pruner").is_in([BASELINE, pruner]))
    # A cell is one config: where several configs (other lambda_R, lambda_f or time limit)
    # share a density and horizon, their wall times are not comparable and the cell stays empty.
    single = rows.group_by("density", "max_moves").agg(pl.struct(CONFIG_KEYS).n_unique().alias("k")).filter(pl.col("k") == 1)
    means = (
        rows.join(single.select("density", "max_moves"), on=["density", "max_moves"])
        .group_by("density", "max_moves", "pruner")
        .agg(pl.col("wall_s").mean().alias("wall"), pl.len().alias("n"))
    )
    cells = {(r["density"], r["max_moves"], r["pruner"]): (r["wall"], r["n"]) for r in means.iter_rows(named=True)}
    if not any((d, m, BASELINE) in cells for d, m, p in cells if p == pruner):
        return None
    seen = set(episodes["density"].unique().to_list())
    densities = [d for d in DENSITY_ORDER if d in seen] + sorted(seen - set(DENSITY_ORDER))
    horizons = sorted(episodes["max_moves"].unique().to_list())
    shape = (len(densities), len(horizons))
    speedup, n_none, n_learned = np.full(shape, np.nan), np.zeros(shape, int), np.zeros(shape, int)
    for i, d in enumerate(densities):
        for j, m in enumerate(horizons):
            base, ours = cells.get((d, m, BASELINE)), cells.get((d, m, pruner))
            n_none[i, j] = base[1] if base else 0
            n_learned[i, j] = ours[1] if ours else 0
            if base and ours and ours[0] > 0:
                speedup[i, j] = base[0] / ours[0]
    return SpeedupGrid(densities, horizons, speedup, n_none, n_learned)


def speedup_arm(episodes: pl.DataFrame, pruners: list[str]) -> str | None:
    """The learned arm Fig. 4 shows: ``learned`` when there is one checkpoint, else the arm of
    the shipped default checkpoint (:data:`~graphsparse_cli.prune.shipped.SHIPPED_LABEL`); None
    when neither."""
    if "learned" in pruners:
        return "learned"
    arms = [p for p in pruners if base_pruner(p) == "learned"]
    shipped = episodes.filter(pl.col("pruner").is_in(arms) & (pl.col("checkpoint") == SHIPPED_LABEL))["pruner"].unique()
    return shipped[0] if len(shipped) == 1 else None


def figure4(grid: SpeedupGrid, arm: str = "learned") -> np.ndarray:
    """Fig. 4: heat map of the speedup with the value and the episode counts in every cell."""
    notes = np.array([[f"n={a}/{b}" for a, b in zip(ra, rb)] for ra, rb in zip(grid.n_none, grid.n_learned)])
    return figures.heat_map(
        grid.speedup, grid.densities, [str(m) for m in grid.horizons],
        title="Wall-clock speedup of learned pruning over none" + ("" if arm == "learned" else f" ({arm})"),
        subtitle="mean wall_s of none / mean wall_s of learned per episode; n = episodes of none / learned",
        include=(1.0,),
        x_label="horizon lambda_M = lambda_R (moves)", y_label="density", scale_label="speedup (x)",
        cell_fmt="{:.2f}x", notes=notes, size=(max(900, min(1200, 360 + 150 * len(grid.horizons))), 560),
    )  # fmt: skip


# ------------------------------------------------------------------------------------ pairs


def with_config_order(frame: pl.DataFrame, configs: pl.DataFrame) -> pl.DataFrame:
    """``frame`` (keyed by :data:`CONFIG_KEYS`) with each config's label and its rank ``_c`` in
    :func:`config_frame`'s order."""
    return frame.join(configs.select([*CONFIG_KEYS, "config"]).with_row_index("_c"), on=CONFIG_KEYS, nulls_equal=True)


#: (pruner, baseline) pairs of the paired-differences table, when both have rows (the registry's).
PAIRS = tuple(comparison_pairs())


def pairs_frame(episodes: pl.DataFrame, configs: pl.DataFrame) -> pl.DataFrame:
    """Paired coverage differences (pp, SE, pairs) of :data:`PAIRS` per config, config order;
    a pruner with checkpoint-labelled arms pairs each arm."""
    seen = episodes["pruner"].unique().to_list()
    arms = {name: sorted(p for p in seen if base_pruner(p) == name) for name in {n for pair in PAIRS for n in pair}}
    parts = []
    for subject, base in [(s, b) for sub, bas in PAIRS for s in arms[sub] for b in arms[bas]]:
        d = summarize(episodes.filter(pl.col("pruner").is_in([subject, base])), baseline=base)
        d = d.filter((pl.col("pruner") == subject) & pl.col("diff_pp").is_not_null())
        parts.append(d.select([*CONFIG_KEYS, pl.lit(f"{subject} - {base}").alias("pair"), "diff_pp", "diff_se", "n_paired"]))
    frame = pl.concat(parts) if parts else pl.DataFrame()
    if frame.height == 0:
        return frame
    return with_config_order(frame, configs).sort("_c", maintain_order=True)


# ------------------------------------------------------------------------------------ time split

#: Parts of a timestep's time (ms), bottom up in ``time_split.png``, with their colours (BGR).
TIME_PARTS = (
    ("simulation", (180, 119, 31)),
    ("decision (state + policy)", (40, 39, 214)),
    ("prune (score, select, delete)", (14, 127, 255)),
)


def time_split_frame(episodes: pl.DataFrame, configs: pl.DataFrame) -> pl.DataFrame:
    """Per config and pruner: ms per timestep of simulation, decision and prune (sums over
    episodes / summed timesteps), and wall s per episode. Rows written before ``decide_s``
    existed count their decision (none for none and random) in the prune."""
    decide = pl.col("decide_s").fill_null(0.0) if "decide_s" in episodes.columns else pl.lit(0.0)
    rows = with_rules(episodes).with_columns(decide.alias("_decide"))
    per = rows.group_by([*CONFIG_KEYS, "pruner"]).agg(
        (pl.col("sim_s").sum() / pl.col("timesteps").sum() * 1e3).alias("sim_ms"),
        (pl.col("_decide").sum() / pl.col("timesteps").sum() * 1e3).alias("decide_ms"),
        ((pl.col("pruner_s") - pl.col("_decide")).sum() / pl.col("timesteps").sum() * 1e3).alias("prune_ms"),
        pl.col("timesteps").mean().alias("timesteps"),
        pl.col("wall_s").mean().alias("wall_s"),
        pl.len().alias("n"),
    )
    return with_config_order(per, configs)


def short_arm_names(pruners: list[str]) -> dict[str, str]:
    """Bar labels: a checkpoint-labelled arm ``learned@<stem>`` becomes ``learned A``, ``B``, ...
    (long stems under narrow bars overlap); every other pruner keeps its name."""
    labelled = [p for p in pruners if p != base_pruner(p)]
    short = {p: f"{base_pruner(p)} {chr(65 + i)}" for i, p in enumerate(labelled)}
    return {p: short.get(p, p) for p in pruners}


def time_split_figure(split: pl.DataFrame, pruners: list[str]) -> np.ndarray:
    names = short_arm_names(pruners)
    panels = []
    for (label,), part in split.sort("_c").group_by("config", maintain_order=True):
        order = [p for p in pruners if p in part["pruner"].to_list()]
        values = np.array([[part.filter(pl.col("pruner") == p)[c].item() for c in ("sim_ms", "decide_ms", "prune_ms")]
                           for p in order])  # fmt: skip
        panels.append(figures.stacked_bars([names[p] for p in order], values, [c for _, c in TIME_PARTS], title=label,
                                           y_label="ms per timestep"))  # fmt: skip
    key = "; ".join(f"{names[p]} = {p.split(LABEL_SEP, 1)[1]}" for p in pruners if names[p] != p)
    return figures.panel_grid(
        panels, 3, "Time of a timestep: simulation and pruner",
        legend=[(n, c) for n, c in TIME_PARTS], legend_kind="box",
        subtitle="summed over episodes / summed timesteps; total above each bar" + (f"; {key}" if key else ""),
    )  # fmt: skip


# ------------------------------------------------------------------------------------ graph size


def graph_size_curves(traces: pl.DataFrame, episodes: pl.DataFrame, bins: int = 50) -> pl.DataFrame:
    """Mean alive nodes against moves made, per config and pruner.

    Trace rows are attributed to their episode (and so their config) by :data:`TRACE_JOIN`.
    Moves are binned to width ``w = ceil(lambda_M / bins)``, a bin named by its upper edge; an
    episode's value in a bin is the mean of its timesteps there. An episode that ended before
    lambda_M (coverage, growth attempts, time limit) keeps its last value in the later bins, so
    every point of a curve averages the same episodes and no step appears where some end.

    Returns
    -------
    pl.DataFrame
        Columns: the config keys, ``pruner``, ``move_bin``, ``nodes`` (mean), ``n`` (episodes
        averaged), sorted by config, pruner and bin.
    """
    # trace rows name the pruner as run (``learned``); the episode row may carry its arm's label
    episodes = with_rules(episodes).with_columns(
        pl.col("pruner").alias("_arm"), base_pruner_expr()
    )
    episode_keys = CONFIG_KEYS + ["pruner", "run_id", "episode", "seed"]
    keyed = (
        traces.select(TRACE_JOIN + ["moves", "nodes"])
        .join(
            episodes.select(TRACE_JOIN + ["_arm"] + [k for k in CONFIG_KEYS if k not in TRACE_JOIN]), on=TRACE_JOIN, how="inner"
        )
        .drop("pruner")
        .rename({"_arm": "pruner"})
    )
    width = pl.max_horizontal(pl.lit(1), (pl.col("max_moves") / bins).ceil().cast(pl.Int64))
    keyed = keyed.with_columns(((pl.col("moves") / width).ceil().cast(pl.Int64) * width).alias("move_bin"))
    per_episode = keyed.group_by(episode_keys + ["move_bin"]).agg(pl.col("nodes").mean())
    last_bin = ((pl.col("max_moves") / width).ceil().cast(pl.Int64) * width).alias("_last")
    grid = (
        per_episode.select(episode_keys)
        .unique()
        .with_columns(width.alias("_w"), last_bin)
        .with_columns(pl.int_ranges(0, pl.col("_last") + 1, pl.col("_w")).alias("move_bin"))
        .explode("move_bin")
        .drop("_w", "_last")
    )
    filled = (
        grid.join(per_episode, on=episode_keys + ["move_bin"], how="left", nulls_equal=True)
        .sort(episode_keys + ["move_bin"], nulls_last=False)
        .with_columns(pl.col("nodes").forward_fill().over(episode_keys))
    )
    return (
        filled.group_by(CONFIG_KEYS + ["pruner", "move_bin"])
        .agg(pl.col("nodes").mean(), pl.col("nodes").count().alias("n"))
        .filter(pl.col("n") > 0)
        .sort(CONFIG_KEYS + ["pruner", "move_bin"], nulls_last=False)
    )


def graph_size_figure(curves: pl.DataFrame, configs: pl.DataFrame, pruners: list[str]) -> np.ndarray:
    """A grid of small line plots, one per config, one line per pruner, with a shared legend."""
    present = [p for p in pruners if p in set(curves["pruner"].to_list())]
    colors = pruner_colors(present)
    panels = []
    for i_cfg, cfg in enumerate(configs.iter_rows(named=True)):
        key = configs.slice(i_cfg, 1).select(CONFIG_KEYS)
        mine = curves.join(key, on=CONFIG_KEYS, how="semi", nulls_equal=True)
        series = []
        for p in present:
            rows = mine.filter(pl.col("pruner") == p)
            if rows.height:
                series.append(figures.Series(p, rows["move_bin"].to_numpy(), rows["nodes"].to_numpy(), colors[p]))
        title = cfg["config"] + ("" if series else " (no trace rows)")
        panels.append(
            figures.line_plot(
                series, title=title, x_label="moves made", y_label="alive nodes", size=(380, 300),
                legend=False, font=0.8, x_range=(0.0, float(cfg["max_moves"])),
            )
        )  # fmt: skip
    legend = [(p, colors[p]) for p in present]
    title = "Graph size over the episode: mean alive nodes vs moves made"
    return figures.panel_grid(panels, cols=3, title=title, legend=legend)


def graph_size_reduction(table_rows: pl.DataFrame) -> pl.DataFrame:
    """Per config x pruner: ``nodes_mean``, ``nodes_end``, ``reduction_pct`` = 1 - nodes_mean / that
    of none, in %, and ``pruned_per_budget`` (nodes deleted / the budgets' sum, :func:`summarize`).

    ``table_rows`` is the output of :func:`summarize` with a ``config`` column joined on.
    """
    base = table_rows.filter(pl.col("pruner") == BASELINE).select(
        CONFIG_KEYS + [pl.col("nodes_mean").alias("_base_nodes")]
    )
    out = table_rows.join(base, on=CONFIG_KEYS, how="left", nulls_equal=True)
    return out.with_columns((100 * (1 - pl.col("nodes_mean") / pl.col("_base_nodes"))).alias("reduction_pct")).select(
        "config", "pruner", "n", "nodes_mean", "nodes_end", "reduction_pct", "pruned_per_budget"
    )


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


def drop_repeats(episodes: pl.DataFrame) -> tuple[pl.DataFrame, int]:
    """One row per (config, pruner, checkpoint, seed), the earliest run's; and how many were
    dropped. Repeats come from reruns of ``gsparse eval`` into one folder; counting them would
    weigh some worlds twice and pair every copy in the paired difference."""
    unique = episodes.sort("run_id", maintain_order=True).unique(subset=EPISODE_KEY, keep="first", maintain_order=True)
    return unique, episodes.height - unique.height


def report_markdown(
    results_dir: Path,
    episodes: pl.DataFrame,
    table: pl.DataFrame,
    reduction: pl.DataFrame,
    grid: SpeedupGrid | None,
    written: list[str],
    skipped: dict[str, str],
    dropped: int = 0,
    split: pl.DataFrame | None = None,
    pairs: pl.DataFrame | None = None,
) -> str:
    """The text of ``report.md``; ``dropped`` repeated rows are mentioned; ``split`` is
    :func:`time_split_frame`'s table (the time-split section)."""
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
        lines.append("- Missing pruners: none; every config has rows of " + ", ".join(PRUNER_ORDER) + ".")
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
    lines += [
        "",
        "## Table I: final explored area",
        "",
        f"Mean +- std over episodes, beside the paper's Table I (`{TABLE_MD}`, `{TABLE_CSV}`).",
        "",
        table1_markdown(table),
        "",
        "## Fig. 3: difference from none",
        "",
    ]
    diffs = table.filter((pl.col("pruner") != BASELINE) & (pl.col("n") > 0))
    if FIG3 in skipped:
        lines.append(f"`{FIG3}` not written: {skipped[FIG3]}.")
    else:
        lines += [f"![Fig. 3]({FIG3})", "", "Paired by world seed; +- is 1 SE of the mean paired difference.", ""]
        lines.append(md_table(["config", "pruner", "difference (pp)", "pairs"],
                              [[r["config"], r["pruner"], signed(r["diff_pp"], r["diff_se"]), str(r["n_paired"] or 0)]
                               for r in diffs.iter_rows(named=True)]))  # fmt: skip
    if pairs is not None and pairs.height:
        lines += ["", "Paired differences between pruners (pp +- 1 SE, pairs):", ""]
        lines.append(md_table(["config", "pair", "difference (pp)", "pairs"],
                              [[r["config"], r["pair"], signed(r["diff_pp"], r["diff_se"]), str(r["n_paired"])]
                               for r in pairs.iter_rows(named=True)]))  # fmt: skip
    lines += ["", "## Fig. 4: wall-clock speedup", ""]
    if FIG4 in skipped or grid is None:
        lines.append(f"`{FIG4}` not written: {skipped.get(FIG4, 'no speedup to show')}.")
    else:
        lines += [f"![Fig. 4]({FIG4})", "", "Mean wall_s of none / mean wall_s of learned (n none / n learned):", ""]
        rows = [[d] + [("-" if math.isnan(grid.speedup[i, j]) else f"{grid.speedup[i, j]:.2f}x")
                       + f" ({grid.n_none[i, j]}/{grid.n_learned[i, j]})" for j in range(len(grid.horizons))]
                for i, d in enumerate(grid.densities)]  # fmt: skip
        lines.append(md_table(["density"] + [f"{h} moves" for h in grid.horizons], rows))
    lines += ["", "## Graph size", ""]
    if GRAPH_SIZE in skipped:
        lines.append(f"`{GRAPH_SIZE}` not written: {skipped[GRAPH_SIZE]}.")
    else:
        lines += [f"![graph size]({GRAPH_SIZE})", "",
                  "Mean alive nodes over episodes against moves made; an episode that ended early (under the paper "
                  "rules' one counter, growth attempts spend the budget too, so an episode makes about a third of "
                  "lambda in moves) counts with its final graph size after it ended.",
                  ""]  # fmt: skip
    lines += ["Reduction = 1 - nodes_mean(pruner) / nodes_mean(none), nodes_mean being alive nodes averaged over "
              "an episode's timesteps, then over episodes. Pruned / budget = nodes deleted / the sum of the "
              "timesteps' budgets floor(0.96 g): 1 when a pruner deletes exactly the budget (every pruner under "
              "`fair`, the global random arm), below 1 under the `floor` count of `paper` (the authors' learned "
              "arm deleted 83-94 % of it); - for none and for rows written before budget_sum existed.", ""]  # fmt: skip
    header = ["config", "pruner", "n", "alive nodes (mean)", "alive nodes (end)", "reduction vs none", "pruned / budget"]
    lines.append(md_table(header,
                          [[r["config"], r["pruner"], str(r["n"]), f"{r['nodes_mean']:.0f}", f"{r['nodes_end']:.0f}",
                            "-" if r["reduction_pct"] is None or r["pruner"] == BASELINE else f"{r['reduction_pct']:.1f} %",
                            "-" if r["pruned_per_budget"] is None else f"{r['pruned_per_budget']:.3f}"]
                           for r in reduction.iter_rows(named=True)]))  # fmt: skip
    if split is not None and split.height:
        lines += ["", "## Time of a timestep", "", f"![time split]({TIME_SPLIT})", "",
                  "Milliseconds per timestep (sums over episodes / summed timesteps); wall s per episode (mean):", ""]
        order = {p: i for i, p in enumerate(ordered_pruners(split["pruner"].unique().to_list()))}
        ranked = split.with_columns(pl.col("pruner").replace_strict(order, return_dtype=pl.Int64).alias("_p")).sort("_c", "_p")
        lines.append(md_table(["config", "pruner", "n", "simulation", "decision", "prune", "timesteps", "wall s / episode"],
                              [[r["config"], r["pruner"], str(r["n"]), f"{r['sim_ms']:.2f}", f"{r['decide_ms']:.2f}",
                                f"{r['prune_ms']:.2f}", f"{r['timesteps']:.0f}", f"{r['wall_s']:.2f}"]
                               for r in ranked.iter_rows(named=True)]))  # fmt: skip
    lines += ["", "## Files", ""] + [f"- `{name}`" for name in written]
    lines += [f"- `{name}`: not written ({why})" for name, why in skipped.items()]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------ build


def check_targets(out_dir: Path) -> dict[str, Path]:
    """Paths of every file the report may write; FileExistsError naming the first that exists."""
    targets = {name: Path(out_dir) / name for name in TARGETS}
    for path in targets.values():
        if path.exists():
            message = f"{path} exists; the report never overwrites, choose another out folder"
            raise FileExistsError(errno.EEXIST, message, str(path))
    return targets


def build_report(
    results_dir: Path, out_dir: Path, ablation_dir: Path | None = None, decomposition_dir: Path | None = None
) -> ReportOutcome:
    """Read the dataset in ``results_dir`` and write the report files into ``out_dir``.

    Everything is computed before anything is written, and nothing is written if any target
    file exists already.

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
        ``table1-count-effect``): adds ``decomposition.md`` and ``decomposition.png``
        (:mod:`graphsparse_cli.experiments.decomposition`).

    Returns
    -------
    ReportOutcome

    Raises
    ------
    ResultsError
        The dataset is missing, empty or lacks required columns, or ``out_dir`` is unusable.
    FileExistsError
        A target file exists in ``out_dir`` (``filename`` names it); nothing was written.
    """
    results_dir, out_dir = Path(results_dir), Path(out_dir)
    targets = check_targets(out_dir)
    episodes, traces = load_dataset(results_dir)
    episodes, dropped = drop_repeats(episodes)
    episodes = label_checkpoints(episodes)  # two checkpoints are two arms, each labelled
    pruners = ordered_pruners(episodes["pruner"].unique().to_list())
    configs = config_frame(episodes)
    summary = summarize(episodes, baseline=BASELINE)
    table = table1_frame(summary, configs, pruners)
    reduction = graph_size_reduction(summary.join(configs, on=CONFIG_KEYS, nulls_equal=True).join(
        table.select("config", "pruner").with_row_index("_o"), on=["config", "pruner"]).sort("_o"))  # fmt: skip

    images: dict[str, np.ndarray] = {}
    skipped: dict[str, str] = {}
    fig3 = figure3(table)
    if fig3 is None:
        skipped[FIG3] = "no config has rows of both none and another pruner"
    else:
        images[FIG3] = fig3
    speed_arm = speedup_arm(episodes, pruners)
    grid = speedup_grid(episodes, speed_arm) if speed_arm is not None else None
    if grid is not None:
        images[FIG4] = figure4(grid, speed_arm)
    elif speed_arm is None and any(base_pruner(p) == "learned" for p in pruners):
        skipped[FIG4] = ("the dataset holds several learned checkpoints, none of them the shipped default; Fig. 4 takes "
                         "one (report each checkpoint's rows apart)")  # fmt: skip
    elif "learned" not in pruners or table.filter((pl.col("pruner") == "learned") & (pl.col("n") > 0)).height == 0:
        skipped[FIG4] = "the dataset has no learned rows"
    else:
        skipped[FIG4] = "no (density, moves) has rows of both none and learned"
    curves = graph_size_curves(traces, episodes)
    if curves.height == 0:
        skipped[GRAPH_SIZE] = "no trace row matches an episode row"
    else:
        images[GRAPH_SIZE] = graph_size_figure(curves, configs, pruners)

    split = time_split_frame(episodes, configs)
    images[TIME_SPLIT] = time_split_figure(split, pruners)

    ablation_text = None
    if ablation_dir is not None:
        ablation_rows, _ = drop_repeats(read_kind(Path(ablation_dir), "episodes", EPISODE_REQUIRED))
        frame = ablation_frame(ablation_rows)
        if frame.height == 0:
            raise ResultsError(f"{ablation_dir} holds no ablation rows (paper profile and its variants, none and random)")
        ablation_text = ablation_markdown(frame)
        images[ABLATION_NONE] = ablation_figure(frame, "none_pp", "Rule ablation: unpruned (none) coverage shift")
        images[ABLATION_GAP] = ablation_figure(frame, "gap_pp", "Rule ablation: shift of the random - none gap")
    decomposition_text = None
    if decomposition_dir is not None:
        patch_rows, _ = drop_repeats(read_kind(Path(decomposition_dir), "episodes", EPISODE_REQUIRED))
        frame = decomposition_frame(episodes, patch_rows)
        if frame.height == 0:
            raise ResultsError(
                f"no cell has rows of random ({decomposition_dir}: paper+random_scope=patch; {results_dir}: paper), "
                "sticky and learned under paper on shared seeds; the decomposition needs all four"
            )
        decomposition_text = decomposition_markdown(frame, DECOMPOSITION_PNG)
        images[DECOMPOSITION_PNG] = decomposition_figure(frame, pruner_colors(pruners))
    figures = (FIG3, FIG4, GRAPH_SIZE, TIME_SPLIT, ABLATION_NONE, ABLATION_GAP, DECOMPOSITION_PNG)
    written = [TABLE_MD, TABLE_CSV, *[n for n in figures if n in images], REPORT_MD]
    if ablation_text is not None:
        written.insert(-1, ABLATION_MD)
    if decomposition_text is not None:
        written.insert(-1, DECOMPOSITION_MD)
    texts = {
        TABLE_MD: "# Table I: final explored area (%, mean +- std)\n\n" + table1_markdown(table) + "\n",
        TABLE_CSV: table.write_csv(),
        REPORT_MD: report_markdown(
            results_dir, episodes, table, reduction, grid, written, skipped, dropped, split, pairs_frame(episodes, configs)
        ),
    }
    if decomposition_text is not None:
        texts[DECOMPOSITION_MD] = decomposition_text
        texts[REPORT_MD] += (
            f"\n## What learned - random is made of\n\nThe count, tie and policy effects under the authors' protocol, "
            f"with the patch-wise random rows of `{decomposition_dir}`: see `{DECOMPOSITION_MD}`, `{DECOMPOSITION_PNG}`.\n"
        )
    if ablation_text is not None:
        texts[ABLATION_MD] = ablation_text
        texts[REPORT_MD] += (
            f"\n## Rule ablation\n\nFrom `{ablation_dir}`: see `{ABLATION_MD}`, `{ABLATION_NONE}`, `{ABLATION_GAP}`.\n"
        )
    prepare_output_dir(out_dir)
    files = []
    for name in written:
        if name in images:
            write_png(images[name], targets[name])
        else:
            write_bytes_new(texts[name].encode(), targets[name])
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
