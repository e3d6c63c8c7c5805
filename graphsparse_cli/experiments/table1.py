"""Table I (final explored area per pruner and config, beside the paper's) and Fig. 3 (each
pruner's paired difference to none, +-1 SE), with their Markdown."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
from matplotlib.figure import Figure

from graphsparse_cli.experiments import plots
from graphsparse_cli.experiments.dataset import BASELINE, MIN_EPISODES, PRUNER_ORDER, figure_label, pruner_colors
from graphsparse_cli.experiments.paper import PAPER_N, PAPER_PRUNE_FRAC, PAPER_TABLE1
from graphsparse_cli.experiments.summary import CONFIG_KEYS, base_pruner, base_pruner_expr, md_table, signed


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


def figure3(table: pl.DataFrame) -> Figure | None:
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
    return plots.bar_chart(
        [figure_label(c) for c in configs], series, values, errors,
        title=title, subtitle=subtitle, y_label="difference from none (pp)", colors=[colors[p] for p in series],
    )  # fmt: skip


def table1_section(table: pl.DataFrame, table_md: str, table_csv: str) -> list[str]:
    """report.md's Table I section."""
    return [
        "## Table I: final explored area", "",
        f"Mean +- std over episodes, beside the paper's Table I (`{table_md}`, `{table_csv}`).", "",
        table1_markdown(table),
    ]  # fmt: skip


def figure3_section(table: pl.DataFrame, embed: str | None, why_not: str | None) -> list[str]:
    """report.md's Fig. 3 section: the figure (``embed``: the Markdown line that shows it; None: not drawn,
    ``why_not`` says why) and its numbers."""
    lines = ["## Fig. 3: difference from none", ""]
    if embed is None:
        return lines + [f"Fig. 3 not drawn: {why_not}."]
    diffs = table.filter((pl.col("pruner") != BASELINE) & (pl.col("n") > 0))
    lines += [embed, "", "Paired by world seed; +- is 1 SE of the mean paired difference.", ""]
    lines.append(md_table(["config", "pruner", "difference (pp)", "pairs"],
                          [[r["config"], r["pruner"], signed(r["diff_pp"], r["diff_se"]), str(r["n_paired"] or 0)]
                           for r in diffs.iter_rows(named=True)]))  # fmt: skip
    return lines
