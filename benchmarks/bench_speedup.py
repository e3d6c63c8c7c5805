"""Wall-clock speedup of pruning over none, interleaved on one core (the paper's Fig. 4 headline).

Checks: docs/results/performance.md, "Speedup of pruning over none" (dense 1000 / 2000 under
``paper``, and dense 2000 under ``--rules fair``).

For each config (default dense 1000 and dense 2000 under the ``paper`` rules) the episodes of
every pruner run on world seeds ``seed-base .. seed-base + n - 1``, pruner after pruner for each
seed (interleaved, so a slow phase of the machine hits them alike), in this one process with
one torch thread (as in a ``gsparse sweep`` worker). Kernels (each pruner's too, by a short
unmeasured episode) and the checkpoint are loaded before the clock starts.

Columns: mean wall s per episode, speedup = mean wall of none / mean wall of the pruner, and the
time of a timestep split into simulation, decision (state rendering + policy) and prune, in ms.

Run with the package installed (``pip install -e .``; from any folder, no ``sys.path`` edit):
      python benchmarks/bench_speedup.py [--configs dense:1000,dense:2000] [--episodes 5]
      [--pruners none,random,learned] [--checkpoint PATH] [--rules paper] [--seed-base 0]
Smallest run: ``python benchmarks/bench_speedup.py --configs dense:20 --episodes 1 --pruners none,random``.
Last line: ``speedup_over_none: <config>:<pruner>=<x> ...``.
"""

from __future__ import annotations

import argparse

import torch

from graphsparse_cli.agent.shipped import checkpoint_label
from graphsparse_cli.config import PROFILES, make_sim_config
from graphsparse_cli.episode import run_episode, warm_up
from graphsparse_cli.experiments.pruners import make_pruner


def _configs(text: str) -> list[tuple[str, int]]:
    out = []
    for item in text.split(","):
        density, _, moves = item.partition(":")
        if not moves.isdigit() or int(moves) < 1:
            raise argparse.ArgumentTypeError(f"takes density:moves[,...], e.g. dense:2000, got {item!r}")
        out.append((density, int(moves)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", type=_configs, default=_configs("dense:1000,dense:2000"))
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--pruners", default="none,random,learned")
    ap.add_argument("--checkpoint", default=None, help="learned checkpoint [default: the one shipped for --rules]")
    ap.add_argument("--rules", default="paper", choices=sorted(PROFILES))
    ap.add_argument("--seed-base", type=int, default=0)
    args = ap.parse_args()
    names = args.pruners.split(",")
    if "none" not in names:
        ap.error("--pruners must include none (the speedup's reference)")
    torch.set_num_threads(1)
    warm_up()
    learned_ckpt = checkpoint_label(args.checkpoint, PROFILES[args.rules])
    pruners = {n: make_pruner(n, learned_ckpt if n == "learned" else None) for n in names}
    for n in names:  # one short unmeasured episode each: every pruner's own kernels loaded too
        run_episode(make_sim_config("dense", 10, rules=args.rules), pruners[n], 0)
    print(f"rules {args.rules}; seeds {args.seed_base}..{args.seed_base + args.episodes - 1}; one core, torch threads 1")
    print(f"{'config':<12} {'pruner':<9} {'n':>3} {'wall s':>8} {'speedup':>8} {'timesteps':>9} "
          f"{'sim ms':>7} {'decide ms':>9} {'prune ms':>8}")  # fmt: skip
    headline = []
    for density, moves in args.configs:
        config = make_sim_config(density, moves, rules=args.rules)
        rows: dict[str, list[dict]] = {n: [] for n in names}
        for seed in range(args.seed_base, args.seed_base + args.episodes):
            for n in names:
                rows[n].append(run_episode(config, pruners[n], seed).row)
        base = sum(r["wall_s"] for r in rows["none"]) / args.episodes
        for n in names:
            rs = rows[n]
            wall = sum(r["wall_s"] for r in rs) / len(rs)
            steps = sum(r["timesteps"] for r in rs)
            sim, decide = sum(r["sim_s"] for r in rs), sum(r["decide_s"] for r in rs)
            prune = sum(r["pruner_s"] for r in rs) - decide
            label = f"{density} {moves}"
            print(f"{label:<12} {n:<9} {len(rs):>3} {wall:>8.2f} {base / wall:>7.2f}x {steps / len(rs):>9.0f} "
                  f"{1e3 * sim / steps:>7.2f} {1e3 * decide / steps:>9.2f} {1e3 * prune / steps:>8.2f}", flush=True)  # fmt: skip
            if n != "none":
                headline.append(f"{density}{moves}:{n}={base / wall:.2f}")
    print("speedup_over_none: " + " ".join(headline))


if __name__ == "__main__":
    main()
