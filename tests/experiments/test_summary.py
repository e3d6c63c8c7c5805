from __future__ import annotations

import math

import polars as pl
import pytest

from graphsparse_cli.experiments.summary import format_table, paired_difference, summarize


def test_paired_difference_hand_case():
    # d = (2, 4, 6, 8): mean 5, sample std sqrt(20/3), SE = std / 2
    mean, se, n = paired_difference([12.0, 14.0, 16.0, 18.0], [10.0, 10.0, 10.0, 10.0])
    assert (mean, n) == (5.0, 4) and math.isclose(se, math.sqrt(20 / 3) / 2)
    assert math.isnan(paired_difference([1.0], [0.0])[1])
    with pytest.raises(ValueError):
        paired_difference([1.0], [])


def _rows(pruner, seeds, cov):
    return [
        {"density": "dense", "max_moves": 100, "max_growth_attempts": 100, "prune_frac": 0.96,
         "time_limit_s": None, "pruner": pruner, "seed": s, "coverage_pct": c, "nodes_mean": 10.0,
         "nodes_end": 20, "nodes_pruned": 0, "moves": 5, "wall_s": 1.0}
        for s, c in zip(seeds, cov)
    ]


def test_summarize_pairs_by_seed():
    rows = pl.DataFrame(
        _rows("none", [1, 2, 3, 4], [10.0, 20.0, 30.0, 40.0])
        + _rows("random", [4, 3, 2, 1], [48.0, 36.0, 24.0, 12.0])  # shuffled seeds: pairing by seed
    )
    s = summarize(rows).sort("pruner")
    rand = s.filter(pl.col("pruner") == "random").row(0, named=True)
    mean, se, n = paired_difference([12.0, 24.0, 36.0, 48.0], [10.0, 20.0, 30.0, 40.0])
    assert math.isclose(rand["diff_pp"], mean) and math.isclose(rand["diff_se"], se)
    assert rand["n"] == 4 and rand["n_paired"] == 4
    none = s.filter(pl.col("pruner") == "none").row(0, named=True)
    assert none["diff_pp"] is None and math.isclose(none["coverage_mean"], 25.0)
    assert "random" in format_table(s)
