"""Episodes/s of ``gsparse sweep`` with the local process pool and with Ray, on this machine.

Checks: docs/results/performance.md, "Executors: the local pool against Ray" (episodes/s of the
local pool against Ray, and that both write the same rows).

Runs the same command once per executor, each into a fresh temporary folder (one run each way,
in turn, so they never share the cores), then checks that both wrote the same rows (timings
aside). The Ray run starts (and stops) its own local runtime, as ``--executor ray`` without an
address does; its time includes that start-up. Needs the ``[ray]`` extra.

Run with the package installed (``pip install -e .``; from any folder, no ``sys.path`` edit):
      python benchmarks/bench_executor.py [--grid table1] [--episodes-scale 0.1] [--workers 0]
Smallest run: ``python benchmarks/bench_executor.py --episodes-scale 0.01`` (Ray's start-up dominates).
Last line: ``episodes_per_s: local=<> ray=<>``.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import polars as pl

from graphsparse_cli.experiments.results import TIMING_COLUMNS

KEYS = ["config_hash", "pruner", "checkpoint", "seed"]


def sweep(executor: str, out: Path, args: argparse.Namespace) -> tuple[int, float, float]:
    """(episodes written, the run's own wall s, the whole command's wall s)."""
    cmd = [sys.executable, "-m", "graphsparse_cli.cli.app", "sweep", "--grid", args.grid, "--episodes-scale",
           str(args.episodes_scale), "--workers", str(args.workers), "--executor", executor, "--out", str(out),
           "--no-progress"]  # fmt: skip
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    whole = time.perf_counter() - t0
    print(done.stdout.strip())
    m = re.search(r"([\d.]+) s; wrote (\d+) new episodes", done.stdout)
    if m is None:
        raise SystemExit(f"{executor}: no run line in the output: {done.stdout}{done.stderr}")
    return int(m.group(2)), float(m.group(1)), whole


def rows(folder: Path) -> pl.DataFrame:
    frame = pl.read_parquet(sorted(folder.glob("episodes-*.parquet")))
    return frame.drop(["run_id", "timestamp", *TIMING_COLUMNS]).sort(KEYS)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grid", default="table1")
    ap.add_argument("--episodes-scale", type=float, default=0.1)
    ap.add_argument("--workers", type=int, default=0, help="worker processes / local Ray CPUs (0 = all cores)")
    args = ap.parse_args()
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        for executor in ("local", "ray"):
            n, run_s, whole_s = sweep(executor, Path(tmp) / executor, args)
            rates[executor] = n / whole_s
            print(f"{executor}: {n} episodes, run {run_s:.1f} s ({n / run_s:.2f} ep/s), "
                  f"command {whole_s:.1f} s ({n / whole_s:.2f} ep/s)")  # fmt: skip
        same = rows(Path(tmp) / "local").equals(rows(Path(tmp) / "ray"))
    print(f"rows equal (timings aside): {same}")
    print(f"episodes_per_s: local={rates['local']:.2f} ray={rates['ray']:.2f}")


if __name__ == "__main__":
    main()
