"""Probe: after every explorer step, how far is the robot from the node it is recorded on?

Runs ``--episodes`` random-pruner episodes per rule set and counts the landings (steps that
moved) whose recorded node (``Explorer.node``) lies more than 1.5 px from the robot. A correct
explorer records no node (NONE) when the robot stopped short. Prints one line per rule set, then
``landings_off: <total>``. ``--all`` adds every single-field change of both profiles (``paper``
with one field at its ``clean`` value and the reverse), on sparse and dense worlds.

    python benchmarks/probe_landing.py --episodes 5 [--all]
"""

from __future__ import annotations

import argparse
import math

from graphsparse_cli.config import field_changes, make_rules, make_sim_config
from graphsparse_cli.experiments.episode import Episode
from graphsparse_cli.explore import rrt
from graphsparse_cli.explore.explorer import ARRIVAL_PX, R_X, R_Y
from graphsparse_cli.prune.registry import make_pruner

CASES = [
    ("clean", "sparse", {}),
    ("clean", "moderate", {}),
    ("paper", "dense", {"travel": "substep"}),
    ("paper", "dense", {}),
    ("paper", "sparse", {}),
]


def probe(profile: str, density: str, sets: dict[str, str], episodes: int, moves: int) -> tuple[int, int, float]:
    """(landings, landings off by more than 1.5 px, largest offset px) over ``episodes``."""
    config = make_sim_config(density, moves, rules=make_rules(profile, sets))
    landings = off = 0
    worst = 0.0
    for seed in range(episodes):
        pruner = make_pruner("random")
        pruner.reset(seed)
        ep = Episode(config, seed)
        ex = ep.explorer
        step = ex.step

        def checked_step():
            nonlocal landings, off, worst
            result = step()
            if result.moved:
                landings += 1
                node = ex.node
                if node != rrt.NONE and ex.tree.alive[node]:
                    d = math.hypot(ex.robot[R_X] - ex.tree.xy[node, 0], ex.robot[R_Y] - ex.tree.xy[node, 1])
                    if d > ARRIVAL_PX:
                        off += 1
                        worst = max(worst, d)
            return result

        ex.step = checked_step
        while not ep.done:
            ep.prune(pruner)
            ep.advance()
    return landings, off, worst


def combinations() -> list[tuple[str, str, dict[str, str]]]:
    """Both profiles with each differing field flipped to the other's value, sparse and dense."""
    flips = [(p, k, v) for p, q in (("paper", "clean"), ("clean", "paper")) for k, v in field_changes(p, q)]
    return [(p, d, {k: str(v)}) for p, k, v in flips for d in ("sparse", "dense")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--moves", type=int, default=100)
    parser.add_argument("--all", action="store_true", help="every single-field change of both profiles too")
    args = parser.parse_args()
    total = 0
    for profile, density, sets in CASES + (combinations() if args.all else []):
        landings, off, worst = probe(profile, density, sets, args.episodes, args.moves)
        total += off
        label = make_rules(profile, sets).label()
        print(f"{label:<36} {density:<9} {args.moves:>5} moves: {off} of {landings} landings > {ARRIVAL_PX} px off, "
              f"largest {worst:.0f} px", flush=True)
    print(f"landings_off: {total}")


if __name__ == "__main__":
    main()
