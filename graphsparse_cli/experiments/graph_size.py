"""Graph size: mean alive nodes against moves made per config and pruner (the figure), and the
reduction of the mean graph size against none with the pruned / budget ratio (the table)."""

from __future__ import annotations

import polars as pl
from matplotlib.figure import Figure

from graphsparse_cli.experiments import plots
from graphsparse_cli.experiments.dataset import BASELINE, TRACE_JOIN, pruner_colors
from graphsparse_cli.experiments.summary import CONFIG_KEYS, base_pruner_expr, md_table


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
    episodes = episodes.with_columns(pl.col("pruner").alias("_arm"), base_pruner_expr())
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


def graph_size_figure(curves: pl.DataFrame, configs: pl.DataFrame, pruners: list[str]) -> Figure:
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
                series.append(plots.Series(p, rows["move_bin"].to_numpy(), rows["nodes"].to_numpy(), colors[p]))
        panels.append(plots.LinePanel(cfg["config"], series, (0.0, float(cfg["max_moves"]))))
    return plots.line_panels(panels, cols=3, title="Graph size over the episode: mean alive nodes vs moves made",
                             x_label="moves made", y_label="alive nodes")  # fmt: skip


def graph_size_reduction(table_rows: pl.DataFrame) -> pl.DataFrame:
    """Per config x pruner: ``nodes_mean``, ``nodes_end``, ``reduction_pct`` = 1 - nodes_mean / that
    of none, in %, and ``pruned_per_budget`` (nodes deleted / the budgets' sum, :func:`summarize`).

    ``table_rows`` is the output of :func:`summarize` with a ``config`` column joined on.
    """
    base = table_rows.filter(pl.col("pruner") == BASELINE).select(CONFIG_KEYS + [pl.col("nodes_mean").alias("_base_nodes")])
    out = table_rows.join(base, on=CONFIG_KEYS, how="left", nulls_equal=True)
    return out.with_columns((100 * (1 - pl.col("nodes_mean") / pl.col("_base_nodes"))).alias("reduction_pct")).select(
        "config", "pruner", "n", "nodes_mean", "nodes_end", "reduction_pct", "pruned_per_budget"
    )


def graph_size_section(reduction: pl.DataFrame, embed: str | None, why_not: str | None) -> list[str]:
    """report.md's graph-size section: the figure (``embed``: the Markdown line that shows it; None: not drawn,
    ``why_not`` says why) and the reduction table."""
    lines = ["", "## Graph size", ""]
    if embed is None:
        lines.append(f"The graph-size figure was not drawn: {why_not}.")
    else:
        lines += [embed, "",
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
    return lines
