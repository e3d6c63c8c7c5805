"""What Table I's learned - random gap is made of, under the authors' protocol (docs/rules.md §7).

Under the ``paper`` rules the authors' learned arm differs from their random arm in three ways,
and four arms on the same worlds (paired by seed) take them apart, each step changing one thing:

- **count effect** = (random, ``random_scope=patch``) - random: the patch-wise ``floor`` count
  deletes fewer nodes than the global floor(B) (both random scores);
- **tie effect** = sticky - (random, ``random_scope=patch``): a fixed per-node order instead of
  a fresh draw at every decision (both patch-wise with the ``floor`` count);
- **tie-order effect** (hash order vs. an independent persistent draw) = learned - sticky. A
  GMM checkpoint with every component off (w < 0.5 everywhere) scores every node the same, so
  the patch rule's ``persistent`` tie order decides which go: the explorer's hash order, its last
  try first. The effect is then that order against sticky's independent persistent draw, not
  a policy's choice. Only a checkpoint that switches components on adds its choices to it.

The three sum to learned - random exactly, seed by seed: every mean and SE below is over the
seeds all four arms share. The ``random_scope=patch`` rows come from their own dataset (the
report's ``--decomposition`` folder, grid ``table1-count-effect``), so Table I keeps one config
per cell; the others from the main dataset.
"""

from __future__ import annotations

import numpy as np
import polars as pl
from matplotlib.figure import Figure

from graphsparse_cli.config import DENSITY_RANK
from graphsparse_cli.experiments import plots
from graphsparse_cli.experiments.paper import PAPER_TABLE1
from graphsparse_cli.experiments.summary import CONFIG_KEYS, base_pruner_expr, md_table, signed

#: The rules label of each arm.
PAPER = "paper"
PATCH_RANDOM = "paper+random_scope=patch"
#: A cell: a config but its rules (the four arms' rules labels differ).
CELL_KEYS = [k for k in CONFIG_KEYS if k != "rules"]
#: The frame's effect keys (``count_pp``, ...). ``policy`` is learned - sticky, shown as the tie-order
#: effect: with every GMM component off it measures the hash order, not a policy (module docstring).
EFFECTS = ("count", "tie", "policy")


def _arm(rows: pl.DataFrame, name: str, pruner: str, rules: str) -> pl.DataFrame:
    return rows.filter((pl.col("pruner") == pruner) & (pl.col("rules") == rules)).select(
        CELL_KEYS + ["seed", pl.col("coverage_pct").alias(name)]
    )


def decomposition_frame(main: pl.DataFrame, patch_rows: pl.DataFrame) -> pl.DataFrame:
    """One row per cell x learned arm of ``main`` under ``paper``: ``n`` (shared seeds), each
    effect's mean and SE (``count_pp``, ``count_se``, ...), ``total_pp`` / ``total_se``
    (learned - random measured) and ``paper_pp`` (the paper's learned - random, or null).
    ``patch_rows`` holds the random arm under ``paper+random_scope=patch``. Empty when an arm
    is missing everywhere."""
    learned_arms = main.filter((base_pruner_expr() == "learned") & (pl.col("rules") == PAPER))["pruner"].unique().sort()
    shared = _arm(main, "random", "random", PAPER).join(
        _arm(patch_rows, "patch", "random", PATCH_RANDOM), on=CELL_KEYS + ["seed"], nulls_equal=True
    ).join(_arm(main, "sticky", "sticky", PAPER), on=CELL_KEYS + ["seed"], nulls_equal=True)
    parts = []
    for arm in learned_arms.to_list():
        paired = shared.join(_arm(main, "learned", arm, PAPER), on=CELL_KEYS + ["seed"], nulls_equal=True)
        d = paired.with_columns(
            (pl.col("patch") - pl.col("random")).alias("count"),
            (pl.col("sticky") - pl.col("patch")).alias("tie"),
            (pl.col("learned") - pl.col("sticky")).alias("policy"),
            (pl.col("learned") - pl.col("random")).alias("total"),
        )
        stats = [pl.len().alias("n")]
        for e in (*EFFECTS, "total"):
            stats += [pl.col(e).mean().alias(f"{e}_pp"), (pl.col(e).std() / pl.len().sqrt()).alias(f"{e}_se")]
        parts.append(d.group_by(CELL_KEYS, maintain_order=True).agg(stats).with_columns(pl.lit(arm).alias("arm")))
    if not parts:
        return pl.DataFrame()
    out = pl.concat(parts)
    learned, random = PAPER_TABLE1["learned"], PAPER_TABLE1["random"]
    paper = [learned[c][0] - random[c][0] if c in learned else None for c in zip(out["density"], out["max_moves"])]
    out = out.with_columns(pl.Series("paper_pp", paper, dtype=pl.Float64))
    rank = pl.col("density").replace_strict(DENSITY_RANK, default=len(DENSITY_RANK), return_dtype=pl.Int64)
    return out.with_columns(rank.alias("_r")).sort("arm", "_r", "max_moves").drop("_r")


def decomposition_markdown(frame: pl.DataFrame, embed: str) -> str:
    """The text of ``decomposition.md``."""
    lines = [
        "# What learned - random is made of (authors' protocol, `paper` rules)",
        "",
        __doc__.split("\n\n", 1)[1].split("The three sum")[0].strip().replace("``", "`"),
        "",
        "The three sum to learned - random exactly, seed by seed (the `sum` column equals `learned - random`); "
        "mean +- 1 SE in pp over the seeds all four arms share (n).",
        "",
        embed,
        "",
    ]
    header = ["cell", "n", "count effect", "tie effect", "tie-order effect", "sum", "learned - random", "paper"]
    for arm in frame["arm"].unique(maintain_order=True).to_list():
        rows = []
        for r in frame.filter(pl.col("arm") == arm).iter_rows(named=True):
            total = sum(r[f"{e}_pp"] for e in EFFECTS)
            rows.append([f"{r['density']} {r['max_moves']}", str(r["n"]), *[signed(r[f"{e}_pp"], r[f"{e}_se"]) for e in EFFECTS],
                         f"{total:+.2f}", signed(r["total_pp"], r["total_se"]), signed(r["paper_pp"])])  # fmt: skip
        lines += [f"## {arm}", "", md_table(header, rows), ""]
    return "\n".join(lines)


def decomposition_figure(frame: pl.DataFrame, colors: dict[str, plots.Color]) -> Figure:
    """Grouped bars per cell: the three effects of every learned arm, its measured learned -
    random and the paper's, +-1 SE."""
    arms = frame["arm"].unique(maintain_order=True).to_list()
    cells = frame.select("density", "max_moves").unique(maintain_order=True)
    groups = [f"{d}\n{m} moves" for d, m in cells.iter_rows()]
    series = ["count effect", "tie effect"]
    palette = [(180, 180, 180), (120, 120, 120)]
    totals = [(40, 40, 200), (60, 140, 250), (120, 60, 160)]  # BGR: red, orange, purple
    for i, arm in enumerate(arms):
        label = arm if len(arms) > 1 else "learned"
        series += [f"tie-order effect ({label})", f"{label} - random"]
        palette += [colors.get(arm, plots.PALETTE[0]), totals[i % len(totals)]]
    series.append("paper: learned - random")
    palette.append((0, 0, 0))
    values = np.full((len(groups), len(series)), np.nan)
    errors = np.full_like(values, np.nan)
    for gi, (d, m) in enumerate(cells.iter_rows()):
        for ai, arm in enumerate(arms):
            r = frame.filter((pl.col("arm") == arm) & (pl.col("density") == d) & (pl.col("max_moves") == m))
            if r.height == 0:
                continue
            r = r.row(0, named=True)
            if ai == 0:  # the count and tie effects do not depend on the learned arm (its seeds aside)
                values[gi, 0], errors[gi, 0] = r["count_pp"], r["count_se"]
                values[gi, 1], errors[gi, 1] = r["tie_pp"], r["tie_se"]
                values[gi, -1] = np.nan if r["paper_pp"] is None else r["paper_pp"]
            values[gi, 2 + 2 * ai], errors[gi, 2 + 2 * ai] = r["policy_pp"], r["policy_se"]
            values[gi, 3 + 2 * ai], errors[gi, 3 + 2 * ai] = r["total_pp"], r["total_se"]
    return plots.bar_chart(
        groups, series, values, np.where(np.isfinite(errors), errors, np.nan),
        title="Learned - random under the authors' protocol, by effect (pp)",
        subtitle="count = patch random - random; tie = sticky - patch random; tie order = learned - sticky; paired, +-1 SE",
        y_label="coverage difference (pp)", colors=palette, value_fmt="{:+.1f}",
    )  # fmt: skip
