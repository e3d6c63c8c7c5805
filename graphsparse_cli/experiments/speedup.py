"""Fig. 4: the wall-clock speedup of learned pruning over none, densities x horizons, with its
Markdown; which learned arm it shows when a dataset holds several."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import polars as pl
from matplotlib.figure import Figure

from graphsparse_cli.agent.shipped import default_label
from graphsparse_cli.config import DENSITY_ORDER
from graphsparse_cli.experiments import plots
from graphsparse_cli.experiments.dataset import BASELINE
from graphsparse_cli.experiments.summary import CONFIG_KEYS, base_pruner, md_table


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
    the checkpoint a run under the rows' rules takes by default
    (:func:`~graphsparse_cli.agent.shipped.default_label`: under ``fair`` the fair checkpoint);
    None when neither or several."""
    if "learned" in pruners:
        return "learned"
    arms = [p for p in pruners if base_pruner(p) == "learned"]
    rows = episodes.filter(pl.col("pruner").is_in(arms))
    defaults = [default_label(r) for r in rows["rules"].unique().to_list()]
    shipped = rows.filter(pl.col("checkpoint").is_in(defaults))["pruner"].unique()
    return shipped[0] if len(shipped) == 1 else None


def figure4(grid: SpeedupGrid, arm: str = "learned") -> Figure:
    """Fig. 4: heat map of the speedup with the value and the episode counts in every cell."""
    notes = np.array([[f"n={a}/{b}" for a, b in zip(ra, rb)] for ra, rb in zip(grid.n_none, grid.n_learned)])
    return plots.heat_map(
        grid.speedup, grid.densities, [str(m) for m in grid.horizons],
        title="Wall-clock speedup of learned pruning over none" + ("" if arm == "learned" else f" ({arm})"),
        subtitle="mean wall_s of none / mean wall_s of learned per episode; n = episodes of none / learned",
        include=(1.0,),
        x_label="horizon lambda_M = lambda_R (moves)", y_label="density", scale_label="speedup (x)",
        cell_fmt="{:.2f}x", notes=notes,
    )  # fmt: skip


def speedup_section(grid: SpeedupGrid | None, embed: str | None, why_not: str | None) -> list[str]:
    """report.md's Fig. 4 section: the figure (``embed``: the Markdown line that shows it; None: not drawn,
    ``why_not`` says why) and the grid's numbers."""
    lines = ["## Fig. 4: wall-clock speedup", ""]
    if embed is None or grid is None:
        return lines + [f"Fig. 4 not drawn: {why_not or 'no speedup to show'}."]
    lines += [embed, "", "Mean wall_s of none / mean wall_s of learned (n none / n learned):", ""]
    rows = [[d] + [("-" if math.isnan(grid.speedup[i, j]) else f"{grid.speedup[i, j]:.2f}x")
                   + f" ({grid.n_none[i, j]}/{grid.n_learned[i, j]})" for j in range(len(grid.horizons))]
            for i, d in enumerate(grid.densities)]  # fmt: skip
    return lines + [md_table(["density"] + [f"{h} moves" for h in grid.horizons], rows)]
