"""RRT growth speed, ours (numba) vs OMPL's RRT (pip ``ompl`` Python bindings), in one run.

Checks: docs/results/performance.md, "RRT growth against OMPL" (nodes/s against OMPL's RRT at
1k / 2k / 5k / 60k nodes, and the >= 12x goal at 5k).

Both grow a tree from ``world.start`` on the same fully known 250 x 250 world (``--density``,
default dense: the spicy walls of docs/rules.md §1, start (132, 36)) with the same rule: a node is valid
iff its pixel ``floor(v + 0.5)`` is inside the map and has no obstacle within ``--clearance`` px
(default 2, the paper rules' node clearance; Euclidean, pixel centres). Step / range 1 px, no goal bias, an unreachable
goal (OMPL adds a sample nearer than 1 px as is; ours always steps 1 px). Timed: the growth
loop only (sampling, nearest neighbour, validity, failed tries included), as new nodes/s.
For each size of ``--nodes`` (a comma list), each of ``--repeats`` rounds grows OMPL to about
that many new nodes, then ours to the same count (both rates change as the tree grows, so
compare at equal sizes only); the printed ratio is the median of the per-round ratios. Ours
also reports its tries per node (samples until a valid node: the failed tries are what makes
small trees slow, since a compact tree near walls steps into their clearance more often).

Run with the package and its ``[bench]`` extra installed (``pip install -e '.[bench]'``; from any folder,
no ``sys.path`` edit):
      python benchmarks/bench_rrt_vs_ompl.py [--seed 0] [--nodes 1000,2000,5000,60000] [--repeats 5]
      [--density dense] [--clearance 2]
Smallest run: ``python benchmarks/bench_rrt_vs_ompl.py --nodes 1000 --repeats 1``.
One line per size ``rrt_growth_speedup_vs_ompl@<nodes>: <ours / ompl>x``; the last line
``rrt_growth_speedup_vs_ompl: <ours / ompl>x`` is the first size's.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from numba import njit
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from graphsparse_cli.config import PROFILES, TreeConfig, WorldConfig
from graphsparse_cli.explore.growth import grow, new_tree
from graphsparse_cli.explore.tree import M_TRIES, reserve
from graphsparse_cli.sim.geometry import disk_offsets
from graphsparse_cli.sim.knownmap import NEAR_EXPLORED, NEAR_OBSTACLE, OBSTACLE, new_known_map
from graphsparse_cli.sim.rng import make_state
from graphsparse_cli.sim.sensing import mark_free, mark_obstacle
from graphsparse_cli.sim.world import STREAM_TREE, episode_streams, make_world


@njit(cache=True)
def _reveal_all(km):
    """Make every pixel known: obstacles known, free pixels observed."""
    h, w = km.flags.shape
    for y in range(h):
        for x in range(w):
            if km.flags[y, x] & OBSTACLE:
                mark_obstacle(km, x, y)
            else:
                mark_free(km, x, y)


def valid_mask(obstacles: np.ndarray, clearance: float) -> np.ndarray:
    """bool[H, W]: no obstacle pixel within ``clearance`` px (independent of the KnownMap)."""
    h, w = obstacles.shape
    pad = int(clearance) + 1
    padded = np.pad(obstacles > 0, pad)
    near = np.zeros((h, w), dtype=bool)
    for dx, dy in disk_offsets(clearance):
        near |= padded[pad + dy : pad + dy + h, pad + dx : pad + dx + w]
    return ~near


def bench_ours(world, n_nodes: int, tcfg: TreeConfig, clearance: int) -> tuple[int, float, float]:
    """(nodes grown, growth seconds, tries per node)."""
    # the clean rules' Euclidean disks, at the given clearance: the same rule as OMPL's checker
    km = new_known_map(world.obstacles, tree=tcfg, rules=PROFILES["clean"].override({"node_clearance": clearance}))
    _reveal_all(km)
    flags = km.flags
    ok = ((flags & NEAR_OBSTACLE) == 0) & ((flags & NEAR_EXPLORED) != 0)
    assert np.array_equal(ok, valid_mask(world.obstacles, clearance))
    h, w = flags.shape
    warm = new_tree(world.start, w, h, tcfg.cell_size)  # JIT warm-up, untimed
    grow(reserve(warm, 100), flags, make_state(np.random.SeedSequence(1)), 100, 1.0, 1000)
    tree = new_tree(world.start, w, h, tcfg.cell_size, capacity=n_nodes + 16)
    rng = make_state(episode_streams(world.seed)[STREAM_TREE])
    elapsed = 0.0
    while tree.n_total - 1 < n_nodes:
        k = min(50, n_nodes - (tree.n_total - 1))  # 50 per call, as the explorer grows
        tree = reserve(tree, k)
        t0 = time.perf_counter()
        fails = grow(tree, flags, rng, k, 1.0, 1000)
        elapsed += time.perf_counter() - t0
        assert fails == 0, fails
    return tree.n_total - 1, elapsed, float(tree.meta[M_TRIES]) / (tree.n_total - 1)


def bench_ompl(world, n_nodes: int, clearance: float) -> tuple[int, float]:
    h, w = world.obstacles.shape
    okl = valid_mask(world.obstacles, clearance).ravel().tolist()  # list: fastest from Python
    space = ob.RealVectorStateSpace(2)
    space.setBounds(0.0, float(w - 1))  # square map: [0, 249] x [0, 249]
    si = ob.SpaceInformation(space)

    # OMPL 2.0.1's bindings (nanobind) accept a Python callable or a Python subclass of
    # StateValidityChecker; both are called back into Python once per checked state. There is
    # no way to hand it a compiled/numba checker, so this is what a Python user of OMPL gets.
    # The callback is a small share here: on an empty map at 50k nodes, RRT with the C++
    # AllValidStateValidityChecker ran ~73k nodes/s vs ~72k with a Python `lambda s: True`.
    # States stay in the bounds (>= 0): int(v + 0.5) == floor(v + 0.5), pixel inside the map.
    def is_valid(s):
        return okl[int(s[1] + 0.5) * w + int(s[0] + 0.5)]

    si.setStateValidityChecker(is_valid)
    # Motion check spacing = resolution * max extent: a shade over 1 px, so a 1 px RRT step is
    # one check (its end state), exactly like ours; a bare 1 px gives 2 checks by rounding.
    si.setStateValidityCheckingResolution(1.000001 / space.getMaximumExtent())
    si.setup()
    start, goal_state = si.allocState(), si.allocState()
    start[0], start[1] = world.start
    assert is_valid(start)
    ys, xs = np.nonzero(world.obstacles)  # goal inside an obstacle: never reached
    goal_state[0], goal_state[1] = float(xs[0]), float(ys[0])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal_state)
    planner = og.RRT(si)
    planner.setRange(1.0)
    planner.setGoalBias(0.0)
    planner.setProblemDefinition(pdef)
    # Grow in timed solve() slices (RRT keeps its tree between calls) until >= n_nodes; the
    # slices use OMPL's C++ timed termination condition, so no Python runs per iteration
    # besides the checker. Counting the tree (PlannerData) between slices is not timed.
    n, elapsed = 0, 0.0
    while n < n_nodes:
        dt = 0.1 if n == 0 else max(0.005, 1.02 * (n_nodes - n) * elapsed / n)
        t0 = time.perf_counter()
        planner.solve(dt)
        elapsed += time.perf_counter() - t0
        pd = ob.PlannerData(si)
        planner.getPlannerData(pd)
        n = pd.numVertices() - 1  # minus the start
    assert not pdef.hasExactSolution()
    return n, elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--nodes", default="1000,2000,5000,60000", help="comma list of tree sizes to grow (both)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--density", default="dense", choices=["sparse", "moderate", "dense", "open"])
    ap.add_argument("--clearance", type=int, default=2)
    args = ap.parse_args()
    tcfg = TreeConfig()
    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(args.seed + 1)  # once per process (OMPL refuses later re-seeding)
    world = make_world(args.seed, WorldConfig(density=args.density))
    print(f"world: seed {args.seed}, {args.density}, {world.obstacles.shape[1]}x{world.obstacles.shape[0]}"
          f", start {world.start}, clearance {args.clearance} px, step 1 px")
    ratios = []
    for size in [int(v) for v in args.nodes.split(",")]:
        rate_o, rate_u, tries = [], [], []
        for _ in range(args.repeats):  # interleaved, so both sides see the same machine load
            n, t = bench_ompl(world, size, args.clearance)
            rate_o.append(n / t)
            n_u, t_u, per = bench_ours(world, n, tcfg, args.clearance)
            rate_u.append(n_u / t_u)
            tries.append(per)
            print(f"  {n} nodes: ompl {t:.3f} s = {n / t:,.0f} nodes/s, "
                  f"ours {t_u:.3f} s = {n_u / t_u:,.0f} nodes/s ({per:.2f} tries per node)")
        ratio = float(np.median(np.array(rate_u) / np.array(rate_o)))
        ratios.append(ratio)
        print(f"~{size} nodes: ompl RRT (Python checker) {np.median(rate_o):,.0f} nodes/s, ours grow (numba) "
              f"{np.median(rate_u):,.0f} nodes/s, {np.median(tries):.2f} tries per node (medians)")
        print(f"rrt_growth_speedup_vs_ompl@{size}: {ratio:.1f}x", flush=True)
    print(f"rrt_growth_speedup_vs_ompl: {ratios[0]:.1f}x")
    sys.stdout.flush()  # OMPL 2.0.1's nanobind module prints "leaked objects" warnings at
    os._exit(0)  # interpreter exit; skip the teardown so they do not follow the result line


if __name__ == "__main__":
    main()
