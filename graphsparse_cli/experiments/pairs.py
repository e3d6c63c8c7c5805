"""The paired coverage differences between pruners (the registry's comparison pairs, e.g.
learned - random, learned - sticky), per config, with their Markdown."""

from __future__ import annotations

import polars as pl

from graphsparse_cli.experiments.dataset import with_config_order
from graphsparse_cli.experiments.pruners import comparison_pairs
from graphsparse_cli.experiments.summary import CONFIG_KEYS, base_pruner, md_table, signed, summarize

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


def pairs_section(pairs: pl.DataFrame) -> list[str]:
    """report.md's table of paired differences (nothing when no pair has rows)."""
    if pairs.height == 0:
        return []
    return ["", "Paired differences between pruners (pp +- 1 SE, pairs):", "",
            md_table(["config", "pair", "difference (pp)", "pairs"],
                     [[r["config"], r["pair"], signed(r["diff_pp"], r["diff_se"]), str(r["n_paired"])]
                      for r in pairs.iter_rows(named=True)])]  # fmt: skip
