"""Pick a checkpoint on validation worlds only: each candidate against ``sticky`` (and ``random``,
``frontier``, ``tips``, ``tipsdest``), paired on the same worlds, in the cells the fair bar names.

A training run keeps ``best.pt`` by its validation coverage on 24 worlds (``VALIDATION_SEED_BASE
+ i``, i < ``run.eval_episodes``), which is noisy (a paired SE of about 2.5 pp at moderate 100)
and, being a maximum over many evaluations, biased upward. This script is the second stage: more
validation worlds, ``VALIDATION_SEED_BASE + 1000 + i`` at moderate 100 and ``+ 2000 + i`` at
dense 1000 (above the loop's 24, far from the reported seeds 0..n-1 and from the training
worlds >= 2^40), under ``--rules`` (fair). The criterion (our rule, ``--criterion``), fixed
before looking at the candidates it picks among: ``min-z`` (the default since 2026-12-18, when
the bar's two cells pulled apart: it needs both) the smallest over the cells of the paired
learned - sticky difference in units of its SE; ``mean`` (the rule before, which picked the
tips clone) the mean over the cells of that difference in pp. The candidate with the largest
wins. Every episode runs through ``gsparse eval`` (rows in ``--out``: the baselines once per cell,
each candidate's learned rows apart; a rerun reads what is there).

Run:  python benchmarks/select_checkpoint.py CKPT [CKPT ...] [--moderate 200] [--dense1000 50]
      [--criterion min-z|mean] [--workers 2] [--out results/scratch/select]
Last line: ``selected: <path> (<criterion> <X>)``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # repo root

import polars as pl  # noqa: E402

from graphsparse_cli.experiments.summary import paired_difference  # noqa: E402
from graphsparse_cli.train.config import VALIDATION_SEED_BASE  # noqa: E402

#: The baselines, each evaluated into its own folder (``baselines/<pruner>/<cell>``), so adding
#: one leaves the cached rows of the others valid.
BASELINES = ("random", "sticky", "frontier", "tips", "tipsdest")


def paired(rows: pl.DataFrame, a: str, b: str) -> tuple[float, float, int]:
    """(mean, SE, n) of ``a - b`` in coverage pp, paired by seed."""
    j = rows.filter(pl.col("pruner") == a).select("seed", pl.col("coverage_pct").alias("a")).join(
        rows.filter(pl.col("pruner") == b).select("seed", pl.col("coverage_pct").alias("b")), on="seed"
    )
    return paired_difference(j["a"].to_list(), j["b"].to_list())


def evaluate(pruners: list[str], ckpt: Path | None, cell: tuple, rules: str, workers: int, out: Path) -> pl.DataFrame:
    """The rows of ``gsparse eval`` of ``pruners`` in ``cell`` (a rerun reads the rows there)."""
    density, moves, episodes, seed = cell
    if not out.exists():
        cmd = ["gsparse", "eval", "--rules", rules, "--density", density, "--moves", str(moves), "--episodes", str(episodes),
               "--seed", str(seed), "--pruner", ",".join(pruners), "--workers", str(workers), "--no-progress", "--out", str(out),
               *(["--checkpoint", str(ckpt)] if ckpt is not None else [])]  # fmt: skip
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    rows = pl.read_parquet(out / "episodes-*.parquet")
    if rows.height != episodes * len(pruners):  # an interrupted eval: its rows are not the cell
        raise SystemExit(f"{out} holds {rows.height} rows, not {episodes * len(pruners)}: remove it and rerun")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", type=Path)
    ap.add_argument("--moderate", type=int, default=200, help="validation worlds at moderate 100")
    ap.add_argument("--dense1000", type=int, default=50, help="validation worlds at dense 1000")
    ap.add_argument("--rules", default="fair")
    ap.add_argument("--criterion", choices=["min-z", "mean"], default="min-z")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results/scratch/select"))
    args = ap.parse_args()
    cells = [("moderate", 100, args.moderate, VALIDATION_SEED_BASE + 1000),
             ("dense", 1000, args.dense1000, VALIDATION_SEED_BASE + 2000)]  # fmt: skip
    best = None
    for ckpt in args.checkpoints:
        gains, z = [], []
        for cell in cells:
            name = f"{cell[0]}-{cell[1]}"
            base = pl.concat([evaluate([b], None, cell, args.rules, args.workers, args.out / "baselines" / b / name)
                              for b in BASELINES], how="diagonal_relaxed")  # fmt: skip
            folder = args.out / f"{ckpt.parent.name}-{ckpt.stem}" / name
            mine = evaluate(["learned"], ckpt, cell, args.rules, args.workers, folder)
            rows = pl.concat([base, mine], how="diagonal_relaxed")
            line = ", ".join(f"- {b} {m:+.2f} +- {se:.2f}" for b in BASELINES for m, se, _ in [paired(rows, "learned", b)])
            gain, se, _ = paired(rows, "learned", "sticky")
            gains.append(gain)
            z.append(gain / se)
            print(f"{ckpt}: {name} (n = {cell[2]}, seeds {cell[3]}..): learned {line} pp (SE)")
        mean = sum(gains) / len(gains)
        print(f"{ckpt}: mean learned - sticky {mean:+.2f} pp, min-z (smallest learned - sticky / SE) {min(z):+.2f}")
        score = min(z) if args.criterion == "min-z" else mean
        if best is None or score > best[1]:
            best = (ckpt, score)
    print(f"selected: {best[0]} ({args.criterion} {best[1]:+.2f})")


if __name__ == "__main__":
    main()
