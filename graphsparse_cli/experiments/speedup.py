"""Fig. 4: the wall-clock speedup of learned pruning over none, densities x horizons, with its
Markdown; which learned arm it shows when a dataset holds several.

A ratio compares only none and learned episodes of the same world timed in the same run (the
``fig4`` grid of :mod:`.sweep` makes such runs); the figure and its section name the machine and
the workers from the runs' sidecars (:func:`~.results.read_run_infos`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
from matplotlib.figure import Figure

from graphsparse_cli.agent.shipped import default_label
from graphsparse_cli.config import DENSITY_ORDER
from graphsparse_cli.experiments import plots
from graphsparse_cli.experiments.dataset import BASELINE
from graphsparse_cli.experiments.summary import CONFIG_KEYS, base_pruner, md_table

#: What makes a none row and a learned row one pair: the same world of the same config, timed in the same run.
PAIR_KEYS = [*CONFIG_KEYS, "seed", "run_id"]


@dataclass(frozen=True)
class SpeedupGrid:
    """Wall-clock speedup none / learned over densities (rows) x horizons (columns), from pairs:
    a world (seed) of one config whose none and learned episodes ran in the same run."""

    densities: list[str]
    horizons: list[int]
    speedup: np.ndarray  # (R, C) float, nan where no world has both arms in one run
    n_pairs: np.ndarray  # (R, C) int, worlds behind each ratio
    runs: tuple[str, ...]  # run ids of the pairs, sorted
    unpaired: int  # rows of none or learned left out: their world's other arm ran in another run, or not at all


def speedup_grid(episodes: pl.DataFrame, pruner: str = "learned") -> SpeedupGrid | None:
    """Speedup = mean ``wall_s`` of none / mean ``wall_s`` of ``pruner`` per (density, lambda_M),
    both over the same pairs (:data:`PAIR_KEYS`): rows of a world whose other arm ran in another
    run (another session, another load) are left out, so each ratio compares episodes timed
    side by side.

    A (density, lambda_M) cell holding several configs is left empty. Returns None when no
    cell has a pair.
    """
    rows = episodes.filter(pl.col("pruner").is_in([BASELINE, pruner]))
    # A cell is one config: where several configs (other lambda_R, lambda_f or time limit)
    # share a density and horizon, their wall times are not comparable and the cell stays empty.
    single = rows.group_by("density", "max_moves").agg(pl.struct(CONFIG_KEYS).n_unique().alias("k")).filter(pl.col("k") == 1)
    rows = rows.join(single.select("density", "max_moves"), on=["density", "max_moves"])
    arm = {name: rows.filter(pl.col("pruner") == name).select(*PAIR_KEYS, pl.col("wall_s").alias(col))
           for name, col in ((BASELINE, "base"), (pruner, "ours"))}  # fmt: skip
    pairs = arm[BASELINE].join(arm[pruner], on=PAIR_KEYS, nulls_equal=True)
    if pairs.height == 0:
        return None
    means = pairs.group_by("density", "max_moves").agg(pl.col("base").mean(), pl.col("ours").mean(), pl.len().alias("n"))
    cells = {(r["density"], r["max_moves"]): r for r in means.iter_rows(named=True)}
    seen = set(episodes["density"].unique().to_list())
    densities = [d for d in DENSITY_ORDER if d in seen] + sorted(seen - set(DENSITY_ORDER))
    horizons = sorted(episodes["max_moves"].unique().to_list())
    shape = (len(densities), len(horizons))
    speedup, n_pairs = np.full(shape, np.nan), np.zeros(shape, int)
    for i, d in enumerate(densities):
        for j, m in enumerate(horizons):
            if (cell := cells.get((d, m))) is not None:
                n_pairs[i, j] = cell["n"]
                if cell["ours"] > 0:
                    speedup[i, j] = cell["base"] / cell["ours"]
    runs = tuple(sorted(pairs["run_id"].unique().to_list()))
    return SpeedupGrid(densities, horizons, speedup, n_pairs, runs, rows.height - 2 * pairs.height)


def machine_of(info: dict) -> str:
    """One run's machine and workers in words, from its sidecar (:data:`~.results.RUN_INFO_FIELDS`)."""
    cpu = info.get("cpu_model") or "CPU model not recorded"
    where = {"local": "local worker", "ray": "Ray worker"}.get(info.get("executor") or "", "worker")
    n = info.get("workers")
    workers = f"{n} {where}{'s' if n != 1 else ''}" if n is not None else f"{where} count not recorded"
    threads = info.get("torch_threads")
    torch = f", {threads} torch thread{'s' if threads != 1 else ''} each" if threads is not None else ""
    return f"{cpu}, {info.get('logical_cores')} logical cores, host {info.get('host')}; {workers}{torch}"


def timing_text(runs: tuple[str, ...], infos: dict[str, dict], code: bool = True) -> str:
    """Where the ratios were timed: the machine and workers of ``runs`` from their sidecars
    (``infos``: run id -> sidecar), said plainly where the runs differ or a sidecar is missing.
    ``code``: run ids in Markdown code spans (False: plain, for a figure)."""
    q = (lambda t: f"`{t}`") if code else (lambda t: t)
    named = ", ".join(q(r) for r in runs)
    runs_word = f"run {named}" if len(runs) == 1 else f"{len(runs)} runs ({named})"
    machines = {r: machine_of(infos[r]) for r in runs if r in infos}
    missing = [r for r in runs if r not in infos]
    if not machines:
        return f"{runs_word}; machine and workers not recorded (no run sidecar)"
    if len(set(machines.values())) == 1 and not missing:
        return f"{runs_word} on {next(iter(machines.values()))}"
    parts = [f"{q(r)}: {m}" for r, m in machines.items()] + [f"{q(r)}: machine not recorded" for r in missing]
    return f"{runs_word}, not all on one recorded machine and worker count: " + "; ".join(parts)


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


def figure4(grid: SpeedupGrid, arm: str = "learned", infos: dict[str, dict] | None = None) -> Figure:
    """Fig. 4: heat map of the speedup with the value and the number of pairs in every cell; the
    subtitle names the machine, the workers and the runs (``infos``: run id -> sidecar)."""
    notes = np.array([[f"n={n}" for n in row] for row in grid.n_pairs])
    timed = timing_text(grid.runs, infos or {}, code=False)
    return plots.heat_map(
        grid.speedup, grid.densities, [str(m) for m in grid.horizons],
        title="Wall-clock speedup of learned pruning over none" + ("" if arm == "learned" else f" ({arm})"),
        subtitle=f"mean wall_s of none / of learned over worlds both ran in one run (n = worlds); {timed}",
        include=(1.0,),
        x_label="horizon lambda_M = lambda_R (moves)", y_label="density", scale_label="speedup (x)",
        cell_fmt="{:.2f}x", notes=notes,
    )  # fmt: skip


def speedup_section(
    grid: SpeedupGrid | None,
    embed: str | None,
    why_not: str | None,
    infos: dict[str, dict] | None = None,
    source: Path | None = None,
) -> list[str]:
    """report.md's Fig. 4 section: the figure (``embed``: the Markdown line that shows it; None: not drawn,
    ``why_not`` says why), its dataset (``source``, when not the report's own), where it was timed
    (``infos``: run id -> sidecar) and the grid's numbers."""
    lines = ["## Fig. 4: wall-clock speedup", ""]
    if embed is None or grid is None:
        return lines + [f"Fig. 4 not drawn: {why_not or 'no speedup to show'}."]
    rows_from = f"Rows from `{source}`; timed" if source is not None else "Timed"
    lines += [embed, "", f"{rows_from} in {timing_text(grid.runs, infos or {})}."]
    if grid.unpaired:
        lines.append(f"{grid.unpaired} rows of none or learned are left out: their world's other arm ran in another run, "
                     "or not at all.")  # fmt: skip
    lines += ["", "Mean wall_s of none / mean wall_s of learned over the worlds both ran in the same run (n worlds):", ""]
    rows = [[d] + [("-" if math.isnan(grid.speedup[i, j]) else f"{grid.speedup[i, j]:.2f}x") + f" ({grid.n_pairs[i, j]})"
                   for j in range(len(grid.horizons))]
            for i, d in enumerate(grid.densities)]  # fmt: skip
    return lines + [md_table(["density"] + [f"{h} moves" for h in grid.horizons], rows)]
