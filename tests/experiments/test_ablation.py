"""The rule ablation's paired shifts, on synthetic rows whose numbers are known."""

from __future__ import annotations

import cv2
import numpy as np
import polars as pl
import pytest

from graphsparse_cli.experiments import plots
from graphsparse_cli.experiments.ablation import ablation_figure, ablation_frame, ablation_markdown


def rows() -> pl.DataFrame:
    out = []
    variants = (("paper", 0.0, 0.0), ("paper+walk_off=false", 5.0, 2.0), ("paper+ray=bresenham", -1.0, -1.0))
    for rules, shift_none, shift_random in variants:
        for density, moves in (("sparse", 100), ("dense", 1000)):
            for seed in range(4):
                world = 10.0 * seed  # the world's spread cancels in the pairs
                jitter = 0.5 * seed if rules != "paper" else 0.0  # a non-zero SE
                out.append({"rules": rules, "density": density, "max_moves": moves, "pruner": "none", "seed": seed,
                            "coverage_pct": 60.0 + world + shift_none + jitter})
                out.append({"rules": rules, "density": density, "max_moves": moves, "pruner": "random", "seed": seed,
                            "coverage_pct": 50.0 + world + shift_random})  # fmt: skip
    return pl.DataFrame(out)


def test_paired_shifts_and_gap_against_the_full_profile():
    frame = ablation_frame(rows())
    assert set(frame["rules"]) == {"paper+walk_off=false", "paper+ray=bresenham"}
    walk = frame.filter((pl.col("rules") == "paper+walk_off=false") & (pl.col("density") == "sparse")).row(0, named=True)
    assert walk["n"] == 4 and walk["paper_none"] == pytest.approx(75.0) and walk["paper_gap"] == pytest.approx(-10.0)
    assert walk["none_pp"] == pytest.approx(5.0 + 0.75) and walk["random_pp"] == pytest.approx(2.0)
    assert walk["gap_pp"] == pytest.approx((2.0 - 5.0) - 0.75)  # random - none shifted by -3.75 pp
    assert walk["none_se"] > 0 and walk["random_se"] == pytest.approx(0.0)
    ray = frame.filter(pl.col("rules") == "paper+ray=bresenham").row(0, named=True)
    assert ray["random_pp"] == pytest.approx(-1.0)


def test_no_reference_means_no_ablation():
    assert ablation_frame(rows().filter(pl.col("rules") != "paper")).height == 0


def test_markdown_and_figure(tmp_path):
    frame = ablation_frame(rows())
    text = ablation_markdown(frame)
    assert "| `walk_off=false` |" in text and "sparse 100" in text and "dense 1000" in text
    assert "+5.8 +- 0.3 / -3.8 +- 0.3" in text  # SE = std(0, .5, 1, 1.5) / 2
    fig = ablation_figure(frame, "none_pp", "shift")
    bars = {c.get_label(): c for c in fig.axes[0].containers if hasattr(c, "patches")}
    sparse = frame.filter((pl.col("density") == "sparse") & (pl.col("rules") != "paper"))
    heights = [p.get_height() for p in bars["sparse 100"].patches]  # one group per variant
    assert np.allclose(heights, sparse["none_pp"].to_numpy())
    (tmp_path / "a.png").write_bytes(plots.render(fig, "png"))
    image = cv2.imread(str(tmp_path / "a.png"))
    assert image.ndim == 3 and image.shape[2] == 3 and image.shape[1] >= 1400
