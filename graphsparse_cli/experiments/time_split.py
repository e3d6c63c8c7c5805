"""Where a timestep's time goes: simulation (explorer steps), the pruner's decision (rendering
the state and the policy, for learned) and the prune itself (scoring, selection, deletion), per
pruner and config; why Fig. 4 says what it says."""

from __future__ import annotations

import numpy as np
import polars as pl
from matplotlib.figure import Figure

from graphsparse_cli.experiments import plots
from graphsparse_cli.experiments.dataset import ordered_pruners, with_config_order
from graphsparse_cli.experiments.summary import CONFIG_KEYS, LABEL_SEP, base_pruner, md_table

#: Parts of a timestep's time (ms), bottom up in the ``time_split`` figure, with their colours (BGR).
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
    rows = episodes.with_columns(decide.alias("_decide"))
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


def time_split_figure(split: pl.DataFrame, pruners: list[str]) -> Figure:
    """One panel per config of stacked bars per pruner: simulation, decision, prune (ms per timestep)."""
    names = short_arm_names(pruners)
    panels = []
    for (label,), part in split.sort("_c").group_by("config", maintain_order=True):
        order = [p for p in pruners if p in part["pruner"].to_list()]
        values = np.array([[part.filter(pl.col("pruner") == p)[c].item() for c in ("sim_ms", "decide_ms", "prune_ms")]
                           for p in order])  # fmt: skip
        panels.append(plots.StackPanel(label, [names[p] for p in order], values))
    key = "; ".join(f"{names[p]} = {p.split(LABEL_SEP, 1)[1]}" for p in pruners if names[p] != p)
    return plots.stacked_panels(
        panels, TIME_PARTS, cols=3, title="Time of a timestep: simulation and pruner", y_label="ms per timestep",
        subtitle="summed over episodes / summed timesteps; total above each bar" + (f"; {key}" if key else ""),
    )  # fmt: skip


def time_split_section(split: pl.DataFrame, embed: str | None) -> list[str]:
    """report.md's time-split section: the figure (``embed``: the Markdown line that shows it) and its numbers."""
    if split.height == 0:
        return []
    lines = ["", "## Time of a timestep", ""]
    if embed is not None:
        lines += [embed, ""]
    lines += ["Milliseconds per timestep (sums over episodes / summed timesteps); wall s per episode (mean):", ""]
    order = {p: i for i, p in enumerate(ordered_pruners(split["pruner"].unique().to_list()))}
    ranked = split.with_columns(pl.col("pruner").replace_strict(order, return_dtype=pl.Int64).alias("_p")).sort("_c", "_p")
    lines.append(md_table(["config", "pruner", "n", "simulation", "decision", "prune", "timesteps", "wall s / episode"],
                          [[r["config"], r["pruner"], str(r["n"]), f"{r['sim_ms']:.2f}", f"{r['decide_ms']:.2f}",
                            f"{r['prune_ms']:.2f}", f"{r['timesteps']:.0f}", f"{r['wall_s']:.2f}"]
                           for r in ranked.iter_rows(named=True)]))  # fmt: skip
    return lines
