"""The rule ablation (docs/rules.md §0, beyond the paper): what each implementation rule does to Table I.

Input: episode rows of ``gsparse sweep --grid ablation``, i.e. the ``paper`` profile and, per rule
field, the profile with that one field at its ``clean`` value (rules label
``paper+<field>=<value>``), on the same cells and world seeds, none and random. Output, per
variant, cell and pruner: the paired shift of coverage against the full profile (pp +- SE over
world seeds), and the shift of the random - none gap, paired the same way
(``d_i = (random_i - none_i)[variant] - (random_i - none_i)[paper]``).
"""

from __future__ import annotations

import numpy as np
import polars as pl
from matplotlib.figure import Figure

from graphsparse_cli.config import DENSITY_RANK
from graphsparse_cli.experiments.plots import bar_chart

REFERENCE = "paper"
CELL_KEYS = ["density", "max_moves"]


def _se(col: str) -> pl.Expr:
    return pl.col(col).std() / pl.len().sqrt()


def ablation_frame(episodes: pl.DataFrame) -> pl.DataFrame:
    """One row per (variant, density, max_moves): n, the none and random shifts vs ``paper``
    (``none_pp``, ``none_se``, ``random_pp``, ``random_se``) and the gap shift (``gap_pp``,
    ``gap_se``); empty when the rows hold no ``paper`` reference."""
    rows = episodes.filter(pl.col("pruner").is_in(["none", "random"])).select(
        "rules", *CELL_KEYS, "pruner", "seed", "coverage_pct"
    )
    ref = rows.filter(pl.col("rules") == REFERENCE).rename({"coverage_pct": "_ref"}).drop("rules")
    if ref.height == 0:
        return pl.DataFrame()
    wide = (
        rows.join(ref, on=[*CELL_KEYS, "pruner", "seed"], how="inner")
        .with_columns((pl.col("coverage_pct") - pl.col("_ref")).alias("_d"))
        .pivot(on="pruner", index=["rules", *CELL_KEYS, "seed"], values=["_d", "coverage_pct", "_ref"])
    )
    need = {"_d_none", "_d_random"}
    if not need <= set(wide.columns):
        return pl.DataFrame()
    wide = wide.drop_nulls(["_d_none", "_d_random"]).with_columns(
        (
            (pl.col("coverage_pct_random") - pl.col("coverage_pct_none")) - (pl.col("_ref_random") - pl.col("_ref_none"))
        ).alias("_g")
    )
    out = (
        wide.group_by("rules", *CELL_KEYS)
        .agg(
            pl.len().alias("n"),
            pl.col("_ref_none").mean().alias("paper_none"),
            (pl.col("_ref_random") - pl.col("_ref_none")).mean().alias("paper_gap"),
            pl.col("_d_none").mean().alias("none_pp"), _se("_d_none").alias("none_se"),
            pl.col("_d_random").mean().alias("random_pp"), _se("_d_random").alias("random_se"),
            pl.col("_g").mean().alias("gap_pp"), _se("_g").alias("gap_se"),
        )  # fmt: skip
        .filter(pl.col("rules") != REFERENCE)
        .with_columns(pl.col("density").replace_strict(DENSITY_RANK, default=9, return_dtype=pl.Int64).alias("_d"))
        .sort("rules", "_d", "max_moves")
        .drop("_d")
    )
    return out


def cell_label(row: dict) -> str:
    return f"{row['density']} {row['max_moves']}"


def variant_label(rules: str) -> str:
    """``paper+walk_off=false`` -> ``walk_off=false``."""
    return rules.split("+", 1)[1] if "+" in rules else rules


def ablation_markdown(frame: pl.DataFrame) -> str:
    """``ablation.md``: the reference, then one table row per variant with every cell's shifts."""
    cells = frame.select(*CELL_KEYS).unique().with_columns(
        pl.col("density").replace_strict(DENSITY_RANK, default=9, return_dtype=pl.Int64).alias("_d")
    ).sort("_d", "max_moves")
    labels = [cell_label(r) for r in cells.iter_rows(named=True)]
    # paper_none / paper_gap are means over each variant's pairs: the reference line takes those
    # of the variant with the most pairs (all of the reference's seeds once the sweep is complete)
    ref = frame.sort("n", descending=True).group_by(*CELL_KEYS, maintain_order=True).first()
    ref_cells = {cell_label(r): r for r in ref.iter_rows(named=True)}
    lines = [
        "# Rule ablation: leave one rule out of the paper profile",
        "",
        "Each variant sets one rule field to its `clean` value and keeps every other rule of `paper`. "
        "Cells: pp shift against the full `paper` profile on the same world seeds (paired, +- 1 SE): "
        "`none` coverage shift / `random - none` gap shift. A shift below about 3 pp at n = 100 is within the "
        "noise of the tree seed (docs/rules.md §8).",
        "",
        "Full profile (`paper`): " + "; ".join(
            f"{c}: none {ref_cells[c]['paper_none']:.1f} %, random - none {ref_cells[c]['paper_gap']:+.1f} pp "
            f"(n = {ref_cells[c]['n']})" for c in labels if c in ref_cells
        ) + ".",
        "",
        "| variant | " + " | ".join(labels) + " |",
        "|---|" + "---|" * len(labels),
    ]
    for rules in frame["rules"].unique(maintain_order=True).to_list():
        mine = {cell_label(r): r for r in frame.filter(pl.col("rules") == rules).iter_rows(named=True)}
        cells_text = []
        for c in labels:
            r = mine.get(c)
            if r is None:
                cells_text.append("-")
                continue
            text = f"{_pm(r['none_pp'], r['none_se'])} / {_pm(r['gap_pp'], r['gap_se'])}"
            if c in ref_cells and r["n"] != ref_cells[c]["n"]:
                text += f" (n = {r['n']})"  # a partial sweep: fewer pairs than the reference
            cells_text.append(text)
        lines.append(f"| `{variant_label(rules)}` | " + " | ".join(cells_text) + " |")
    return "\n".join(lines) + "\n"


def ablation_figure(frame: pl.DataFrame, column: str, title: str) -> Figure:
    """Grouped bars: one group per variant, one bar per cell, ``column`` (pp) +- its SE."""
    variants = frame["rules"].unique(maintain_order=True).to_list()
    cells = frame.select(*CELL_KEYS).unique().with_columns(
        pl.col("density").replace_strict(DENSITY_RANK, default=9, return_dtype=pl.Int64).alias("_d")
    ).sort("_d", "max_moves")
    labels = [cell_label(r) for r in cells.iter_rows(named=True)]
    values = np.full((len(variants), len(labels)), np.nan)
    errors = np.full_like(values, np.nan)
    se = column.replace("_pp", "_se")
    for r in frame.iter_rows(named=True):
        i, j = variants.index(r["rules"]), labels.index(cell_label(r))
        values[i, j], errors[i, j] = r[column], r[se]
    groups = [variant_label(v).replace("=", "=\n") for v in variants]
    return bar_chart(
        groups, labels, values, errors, title=title, y_label="pp vs the paper profile (+- 1 SE)",
        value_fmt="{:+.0f}", width_in=max(14.0, 0.9 * len(variants)),
        subtitle="leave-one-out: one rule field at its clean value, the rest paper; paired by world seed",
    )


def _pm(value: float, se: float | None) -> str:
    """``+1.2 +- 0.3``; a cell of one pair has no SE: ``+1.2 (no SE)``."""
    return f"{value:+.1f} +- {se:.1f}" if se is not None else f"{value:+.1f} (no SE)"
