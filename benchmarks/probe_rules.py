"""Hand rules over the node head's own features under ``fair``, paired with sticky and random.

The probe that found the ``tips`` and ``tipsdest`` pruners (issue 18): each rule is a retention score computed
from the node table (:mod:`graphsparse_cli.prune.node_table`, the features the node head sees:
``unknown_near``, ``reparent_blocked``, ``children``, ``depth``, ``age``, ``robot_distance``,
``destination_order``, each about [0, 1]); inside each patch's exact share the lowest scores
go (ties by the ``persistent`` order). ``GUARD`` is the frontier pruner's guard weight, so
"+ guard" keeps first the nodes whose deletion would re-parent a child across a known obstacle.

World seeds 5000 .. 5000 + n - 1 (as ``bench_headroom.py``): none of the reported seeds
0 .. n - 1, the validation worlds (2^36 + i) or the training worlds (>= 2^40). Which rule
became ``tips`` was chosen here (our rule: the largest mean over the two bar cells of the
paired difference to sticky), never on reported seeds. ``tipsdest`` (round 5, n = 1000 at
moderate 100 and 200 at dense 1000) by the bar's own test instead, which needs both cells: the
largest minimum over the two cells of that difference in units of its SE (tips 2.8; depth -
age - w x destination order: w = 0.5 3.9, w = 1 3.3; 2 depth - age - dest 3.2). ``switch<T>`` rules (frontier, then tips
after T timesteps) test whether the episode's clock would do it.

Run:  python benchmarks/probe_rules.py DENSITY MOVES EPISODES [RULE,RULE,...] [--workers 2]
Lines: ``<density> <moves> <rule> cov <mean %> -sticky <pp>+-<SE> -random <pp>+-<SE>``.
Measured output: ``results/benchmarks/probe_rules.txt``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time
from typing import Callable

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # repo root

from graphsparse_cli.agent.config import NODE_FEATURES  # noqa: E402
from graphsparse_cli.config import PATCH_SIZE, Density, make_sim_config  # noqa: E402
from graphsparse_cli.experiments.episode import run_episode  # noqa: E402
from graphsparse_cli.experiments.summary import paired_difference  # noqa: E402
from graphsparse_cli.prune.base import Pruner, PruneView  # noqa: E402
from graphsparse_cli.prune.frontier import GUARD  # noqa: E402
from graphsparse_cli.prune.node_table import by_node, node_table  # noqa: E402
from graphsparse_cli.prune.registry import PRUNERS, make_pruner  # noqa: E402

F = {name: i for i, name in enumerate(NODE_FEATURES)}


def _f(name: str) -> Callable[[np.ndarray], np.ndarray]:
    return lambda f: f[..., F[name]]


guard, unknown, depth, age = _f("reparent_blocked"), _f("unknown_near"), _f("depth"), _f("age")
dest = _f("destination_order")

#: name -> retention score of the features [T, M, F] (higher = kept).
RULES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "ties": lambda f: np.zeros(f.shape[:2]),  # the persistent order alone
    "guard": lambda f: GUARD * guard(f),
    "old": lambda f: age(f) + GUARD * guard(f),
    "young": lambda f: -age(f) + GUARD * guard(f),
    "kids": lambda f: np.round(f[..., F["children"]] * 8) + GUARD * guard(f),
    "deep": lambda f: depth(f) + GUARD * guard(f),
    "shallow": lambda f: -depth(f) + GUARD * guard(f),
    "near": lambda f: -f[..., F["robot_distance"]] + GUARD * guard(f),
    "far": lambda f: f[..., F["robot_distance"]] + GUARD * guard(f),
    "fbin": lambda f: (unknown(f) > 0) + GUARD * guard(f),
    "dest": lambda f: -f[..., F["destination_order"]] + GUARD * guard(f),
    "f_young": lambda f: np.round(unknown(f) * 81) - 0.5 * age(f) + GUARD * guard(f),
    "fbin_young": lambda f: (unknown(f) > 0) - 0.5 * age(f) + GUARD * guard(f),
    "f_deep": lambda f: np.round(unknown(f) * 81) + 0.5 * depth(f) + GUARD * guard(f),
    "young_deep": lambda f: depth(f) - age(f) + GUARD * guard(f),  # became the tips pruner
    "young_nog": lambda f: -age(f),
    "f10_young": lambda f: 10 * unknown(f) - age(f) + GUARD * guard(f),
    "yd_f": lambda f: depth(f) - age(f) + 0.5 * unknown(f) + GUARD * guard(f),
    "yd_f2": lambda f: depth(f) - age(f) + 2 * unknown(f) + GUARD * guard(f),
    "yd2": lambda f: 2 * depth(f) - age(f) + GUARD * guard(f),
    "yd_h": lambda f: 0.5 * depth(f) - age(f) + GUARD * guard(f),
    "yd_dest": lambda f: depth(f) - age(f) - dest(f) + GUARD * guard(f),
    "yd_dest2": lambda f: depth(f) - age(f) - 2 * dest(f) + GUARD * guard(f),
    "yd_dest05": lambda f: depth(f) - age(f) - 0.5 * dest(f) + GUARD * guard(f),  # became tipsdest
    "yd2_dest": lambda f: 2 * depth(f) - age(f) - dest(f) + GUARD * guard(f),
    "fd_yd": lambda f: unknown(f) + depth(f) - age(f) - dest(f) + GUARD * guard(f),
    "f_yd_dest": lambda f: np.round(unknown(f) * 81) + 0.5 * (depth(f) - age(f) - dest(f)) + GUARD * guard(f),
    "f_tips": lambda f: np.round(unknown(f) * 81) + depth(f) - age(f) + GUARD * guard(f),  # frontier, ties by tips
}


class Rule(Pruner):
    """A retention score of the node table's features."""

    def __init__(self, name: str) -> None:
        self.name, self.score = name, RULES[name]

    def retention_scores(self, view: PruneView) -> np.ndarray:
        table, feats = node_table(view, view.robot_xy, PATCH_SIZE, view.n_total)
        return by_node(np.asarray(view.node_ids, np.int64), table, self.score(feats))


class Switch(Pruner):
    """``switch<T>``: the frontier pruner's scores for the first T timesteps of an episode, then
    the tips pruner's (a clock rule: the head would need to see the timestep)."""

    def __init__(self, name: str) -> None:
        self.name, self.until = name, int(name.removeprefix("switch"))
        self.early, self.late = make_pruner("frontier"), make_pruner("tips")
        self.t = 0

    def reset(self, seed: int) -> None:
        self.t = 0
        self.early.reset(seed)
        self.late.reset(seed)

    def observe(self, view: PruneView) -> None:
        self.t += 1

    def retention_scores(self, view: PruneView) -> np.ndarray:
        return (self.early if self.t <= self.until else self.late).retention_scores(view)


def is_switch(name: str) -> bool:
    return name.startswith("switch") and name.removeprefix("switch").isdigit()


def make(name: str) -> Pruner:
    if is_switch(name):
        return Switch(name)
    return Rule(name) if name in RULES else make_pruner(name)


def _coverage(args: tuple[str, int, str, int]) -> float:
    density, moves, name, seed = args
    return run_episode(make_sim_config(density, moves, rules="fair"), make(name), seed).row["coverage_pct"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("density", choices=[d.value for d in Density])
    ap.add_argument("moves", type=int)
    ap.add_argument("episodes", type=int)
    ap.add_argument("rules", nargs="?", default=",".join(["sticky", "random", "none", "frontier", *RULES]))
    ap.add_argument("--seed-base", type=int, default=5000)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    names = list(dict.fromkeys(["sticky", "random", *args.rules.split(",")]))
    accepted = [*RULES, *(p for p in PRUNERS if p != "learned")]
    if unknown_names := [n for n in names if n not in accepted and not is_switch(n)]:
        ap.error(f"rules take a comma list of {', '.join(accepted)} or switch<T>, got {', '.join(unknown_names)}")
    if args.episodes < 2 or args.moves < 1 or args.workers < 1:
        ap.error("episodes takes an integer >= 2 (for an SE), moves and --workers integers >= 1")
    seeds = range(args.seed_base, args.seed_base + args.episodes)
    t0 = time.time()
    with mp.get_context("spawn").Pool(args.workers) as pool:
        cov = {n: pool.map(_coverage, [(args.density, args.moves, n, s) for s in seeds]) for n in names}
    for n, values in cov.items():
        d, se, _ = paired_difference(values, cov["sticky"])
        r, rse, _ = paired_difference(values, cov["random"])
        print(f"{args.density} {args.moves} {n:<10} cov {np.mean(values):6.2f}  -sticky {d:+6.2f}+-{se:4.2f}  "
              f"-random {r:+6.2f}+-{rse:4.2f}", flush=True)  # fmt: skip
    print(f"{time.time() - t0:.0f}s")


if __name__ == "__main__":
    main()
