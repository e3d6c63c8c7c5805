"""Time per explorer move against tree size (unpruned dense worlds, lambda = 2000, one core).

Every move (docs/rules.md §4: invalidate, grow 50, pick a destination with its growth attempts, travel)
is timed on its own; moves are binned by the tree's size when they start. Shows how the cost of
a move grows with the graph: the reason pruning pays off in wall-clock time.

Run:  python benchmarks/bench_move_time.py [--episodes 3]
Last line: ``move_ms_per_10k_nodes: <slope of ms per move against nodes / 10k>``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # repo root

from graphsparse_cli.config import make_sim_config  # noqa: E402
from graphsparse_cli.experiments.episode import warm_up  # noqa: E402
from graphsparse_cli.explore.explorer import Explorer  # noqa: E402
from graphsparse_cli.sim.world import make_world  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--moves", type=int, default=2000)
    args = ap.parse_args()
    warm_up()
    config = make_sim_config("dense", args.moves)
    sizes, times, attempts = [], [], []
    for seed in range(args.episodes):
        ex = Explorer(make_world(seed, config.world), config)
        while ex.moves < args.moves and ex.growth_attempts < args.moves:
            n = ex.tree.n_alive
            t0 = time.perf_counter()
            result = ex.step()
            dt = time.perf_counter() - t0
            if not result.moved:
                break
            sizes.append(n)
            times.append(dt * 1e3)
            attempts.append(result.attempts)
    sizes_a, times_a, att_a = np.array(sizes), np.array(times), np.array(attempts)
    edges = [0, 5_000, 10_000, 20_000, 30_000, 45_000, 60_000, 80_000, 10**9]
    print(f"{'nodes at move start':<22} {'moves':>6} {'ms/move mean':>12} {'median':>8} {'attempts/move':>13}")
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (sizes_a >= lo) & (sizes_a < hi)
        if sel.any():
            label = f"{lo:,} - {hi:,}" if hi < 10**9 else f">= {lo:,}"
            print(f"{label:<22} {sel.sum():>6} {times_a[sel].mean():>12.3f} {np.median(times_a[sel]):>8.3f} "
                  f"{att_a[sel].mean():>13.2f}")
    slope = np.polyfit(sizes_a / 1e4, times_a, 1)[0]
    print(f"move_ms_per_10k_nodes: {slope:.3f}")


if __name__ == "__main__":
    main()
