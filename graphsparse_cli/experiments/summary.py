"""Per-pruner summaries of episode rows, with paired differences to a baseline.

Episodes are paired by world seed: episode ``i`` of every pruner ran on the same world, so the
difference ``d_i = coverage_i(pruner) - coverage_i(baseline)`` removes the (large) spread between
worlds. The standard error of the mean difference is ``std(d, ddof=1) / sqrt(n)``.
"""

from __future__ import annotations

import math
from pathlib import Path

import polars as pl

CONFIG_KEYS = ["rules", "density", "max_moves", "max_growth_attempts", "prune_frac", "time_limit_s"]
#: What tells two arms of one config apart: the pruner and, for a learned one, its checkpoint.
ARM_KEYS = ["pruner", "checkpoint"]
#: Between a pruner's name and its checkpoint's label, where one folder holds several checkpoints.
LABEL_SEP = "@"


def base_pruner(name: str) -> str:
    """``learned@paper-cpu`` -> ``learned`` (see :func:`label_checkpoints`)."""
    return name.split(LABEL_SEP, 1)[0]


def base_pruner_expr(column: str = "pruner") -> pl.Expr:
    """:func:`base_pruner` of a column, as a polars expression (no Python call per row)."""
    return pl.col(column).str.split(LABEL_SEP).list.first()


def label_checkpoints(rows: pl.DataFrame) -> pl.DataFrame:
    """``rows`` with each pruner that appears with more than one checkpoint renamed
    ``<pruner>@<label>``, the label being the checkpoint's file stem (its whole name where two
    stems coincide), so that every table and figure keyed by pruner keeps the checkpoints apart
    and shows which is which. Rows of a pruner with one checkpoint keep their name."""
    if "checkpoint" not in rows.columns:
        return rows
    arms = rows.select(ARM_KEYS).unique().drop_nulls("checkpoint")
    mixed = arms.group_by("pruner").len().filter(pl.col("len") > 1)["pruner"].to_list()
    if not mixed:
        return rows
    names = arms.filter(pl.col("pruner").is_in(mixed))["checkpoint"].unique().to_list()
    stems = [Path(c.removeprefix("shipped:")).stem for c in names]
    labels = {c: (stem if stems.count(stem) == 1 else c) for c, stem in zip(names, stems)}
    return rows.with_columns(
        pl.when(pl.col("pruner").is_in(mixed) & pl.col("checkpoint").is_not_null())
        .then(pl.col("pruner") + LABEL_SEP + pl.col("checkpoint").replace_strict(labels, default=pl.col("checkpoint")))
        .otherwise(pl.col("pruner"))
        .alias("pruner")
    )


def paired_difference(values: list[float], baseline: list[float]) -> tuple[float, float, int]:
    """(mean, standard error, n) of ``values - baseline``, pairwise; SE is nan when n < 2."""
    if len(values) != len(baseline):
        raise ValueError("paired samples must have the same length")
    d = [v - b for v, b in zip(values, baseline)]
    n = len(d)
    if n == 0:
        return math.nan, math.nan, 0
    mean = sum(d) / n
    if n < 2:
        return mean, math.nan, n
    var = sum((x - mean) ** 2 for x in d) / (n - 1)
    return mean, math.sqrt(var / n), n


def _pruned_per_budget(rows: pl.DataFrame) -> pl.Expr:
    """``pruned_per_budget``: nodes deleted / the budgets' sum over the rows that record a budget
    (null for none, whose budget is 0, and for rows from before ``budget_sum``)."""
    if "budget_sum" not in rows.columns:
        return pl.lit(None, dtype=pl.Float64).alias("pruned_per_budget")
    recorded = pl.col("budget_sum").is_not_null()
    budget = pl.col("budget_sum").filter(recorded).sum()
    pruned = pl.col("nodes_pruned").filter(recorded).sum()
    return pl.when(budget > 0).then(pruned / budget).otherwise(None).alias("pruned_per_budget")


def summarize(rows: pl.DataFrame, baseline: str = "none") -> pl.DataFrame:
    """One row per (config, pruner, checkpoint): coverage mean / std, nodes, pruned (and pruned per
    budget), moves, wall time and the paired coverage difference to ``baseline`` in pp with its SE (null for the
    baseline or when it is missing). Two checkpoints are two arms, never pooled: each pairs
    with the baseline on its own seeds."""
    keys = [k for k in CONFIG_KEYS if k in rows.columns]
    arm = [k for k in ARM_KEYS if k in rows.columns]
    agg = (
        rows.group_by(keys + arm, maintain_order=True)
        .agg(
            pl.len().alias("n"),
            pl.col("coverage_pct").mean().alias("coverage_mean"),
            pl.col("coverage_pct").std().alias("coverage_std"),
            pl.col("nodes_mean").mean().alias("nodes_mean"),
            pl.col("nodes_end").mean().alias("nodes_end"),
            pl.col("nodes_pruned").mean().alias("pruned_mean"),
            _pruned_per_budget(rows),
            pl.col("moves").mean().alias("moves_mean"),
            pl.col("wall_s").mean().alias("wall_s_mean"),
        )
    )
    base = rows.filter(pl.col("pruner") == baseline).select(
        keys + ["seed", pl.col("coverage_pct").alias("_base")]
    )
    paired = (
        rows.join(base, on=keys + ["seed"], how="inner", nulls_equal=True)
        .with_columns((pl.col("coverage_pct") - pl.col("_base")).alias("_d"))
        .group_by(keys + arm, maintain_order=True)
        .agg(
            pl.col("_d").mean().alias("diff_pp"),
            (pl.col("_d").std() / pl.len().sqrt()).alias("diff_se"),
            pl.len().alias("n_paired"),
        )
    )
    out = agg.join(paired, on=keys + arm, how="left", nulls_equal=True)
    return out.with_columns(
        pl.when(pl.col("pruner") == baseline).then(None).otherwise(pl.col(c)).alias(c)
        for c in ("diff_pp", "diff_se")
    )


def format_table(summary: pl.DataFrame) -> str:
    """The summary as an aligned plain-text table (one line per pruner; the first column as wide
    as the longest pruner name, at least 8)."""
    w = max([8, *(len(str(name)) for name in summary["pruner"].to_list())])
    header = (
        f"{'pruner':<{w}} {'n':>4} {'coverage %':>15} {'nodes mean':>11} {'nodes end':>10} "
        f"{'pruned':>8} {'moves':>7} {'wall s':>7} {'vs none (pp)':>16}"
    )
    lines = [header, "-" * len(header)]
    for r in summary.iter_rows(named=True):
        std = r["coverage_std"]
        cov = f"{r['coverage_mean']:6.2f} +- {std:5.2f}" if std is not None else f"{r['coverage_mean']:6.2f}"
        if r["diff_pp"] is None:
            diff = "-"
        elif r["diff_se"] is None or math.isnan(r["diff_se"]):
            diff = f"{r['diff_pp']:+.2f}"
        else:
            diff = f"{r['diff_pp']:+.2f} +- {r['diff_se']:.2f}"
        lines.append(
            f"{r['pruner']:<{w}} {r['n']:>4} {cov:>15} {r['nodes_mean']:>11.0f} {r['nodes_end']:>10.0f} "
            f"{r['pruned_mean']:>8.0f} {r['moves_mean']:>7.1f} {r['wall_s_mean']:>7.2f} {diff:>16}"
        )
    return "\n".join(lines)


def signed(value: float | None, se: float | None = None) -> str:
    """``"+1.23"`` or ``"+1.23 +- 0.45"``; ``"-"`` without a value."""
    if value is None or math.isnan(value):
        return "-"
    if se is None or math.isnan(se):
        return f"{value:+.2f}"
    return f"{value:+.2f} +- {se:.2f}"


def md_table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table of text cells."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])
