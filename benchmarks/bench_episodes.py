"""Episode wall time per configuration, one core, kernels warm (JIT load excluded).

Checks: docs/results/performance.md, "Episode wall time" (none and random per config, the
target of a mean <= 15 s for an unpruned dense 2000 episode).

Configs: sparse / moderate / dense at 100 moves, dense at 1000 and 2000 moves, each with the
none and random pruners, under the ``--rules`` profile (default paper: lambda is the one budget
counter; clean: lambda_M = lambda_R = moves), on world seeds 0..n-1 (paired).

Run with the package installed (``pip install -e .``; from any folder, no ``sys.path`` edit):
      python benchmarks/bench_episodes.py [--episodes-100 10] [--episodes-long 3] [--rules paper]
Smallest run: ``python benchmarks/bench_episodes.py --episodes-100 2 --episodes-long 1`` (still one
unpruned dense 2000 episode per pruner: some 20 s).
Last line: ``dense_2000_unpruned_wall_s: <mean seconds>`` (target <= 15 s on one core).
"""

from __future__ import annotations

import argparse
import statistics

from graphsparse_cli.config import make_sim_config
from graphsparse_cli.episode import run_episode, warm_up
from graphsparse_cli.experiments.pruners import make_pruner


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes-100", type=int, default=10)
    ap.add_argument("--episodes-long", type=int, default=3)
    ap.add_argument("--rules", default="paper", choices=["paper", "clean"])
    args = ap.parse_args()
    warm_up()
    configs = [("sparse", 100), ("moderate", 100), ("dense", 100), ("dense", 1000), ("dense", 2000)]
    print(f"{'config':<14} {'pruner':<7} {'n':>3} {'wall s mean':>11} {'min':>7} {'max':>7} "
          f"{'sim s':>7} {'pruner s':>8} {'moves':>6} {'nodes end':>9} {'coverage %':>10}")
    headline = float("nan")
    for density, moves in configs:
        n = args.episodes_100 if moves == 100 else args.episodes_long
        config = make_sim_config(density, moves, rules=args.rules)
        for name in ("none", "random"):
            rows = [run_episode(config, make_pruner(name), seed).row for seed in range(n)]
            wall = [r["wall_s"] for r in rows]
            mean = statistics.fmean
            print(f"{density + ' ' + str(moves):<14} {name:<7} {n:>3} {mean(wall):>11.3f} {min(wall):>7.3f} "
                  f"{max(wall):>7.3f} {mean(r['sim_s'] for r in rows):>7.3f} "
                  f"{mean(r['pruner_s'] for r in rows):>8.3f} {mean(r['moves'] for r in rows):>6.0f} "
                  f"{mean(r['nodes_end'] for r in rows):>9.0f} {mean(r['coverage_pct'] for r in rows):>10.2f}",
                  flush=True)
            if (density, moves, name) == ("dense", 2000, "none"):
                headline = mean(wall)
    print(f"dense_2000_unpruned_wall_s: {headline:.2f}")


if __name__ == "__main__":
    main()
