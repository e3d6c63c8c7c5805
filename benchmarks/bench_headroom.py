"""How much a pruner that *knows where the frontier is* gains over random pruning.

The learned pruner can only beat random by keeping the right nodes inside each patch (the
patch-wise rule fixes how many go where). This script measures that headroom with
hand-written pruners that read only what the agent reads (the rendered frame), paired with the
random pruner on the same worlds:

- ``frontier-gmm``: a GMM policy, so within what the learned pruner can express. Every patch
  holding frontier pixels (known pixels with an unknown 4-neighbour) gets one component at their
  centroid with the smallest std the action allows (``sigma_min``); when more than K patches
  qualify, those with the most graph pixels win; patches without one prune at random.
- ``frontier-kmeans``: a GMM too, its K components at the k-means centres of the frontier
  pixels (OpenCV, k-means++ seeded per frame, 10 iterations), smallest std: more components
  where the frontier is long, none where there is none.
- ``frontier-gmm+jJ``: ``frontier-gmm`` with every mean moved by a Gaussian of J px std per axis
  (``--jitter``): how precisely a learned actor would have to place its components.
- ``frontier-nodes``: not a GMM; each node scores the unknown pixels within 4 px of it (random
  tie-break), so the nodes poking into unknown space are kept (from the frame).
- ``frontier-own`` / ``frontier-anc`` / ``frontier`` / ``frontier+anc``: the package's frontier
  rule (:mod:`graphsparse_cli.prune.frontier`, reads the known map and the tree) with only its
  frontier score, plus the ancestor lift, plus the re-parenting guard (the package's default
  ``frontier``), and both.
- ``frontier-nodes`` subclasses the random pruner, so under ``paper`` (``random_scope=global``)
  it ranks the whole tree, not patch-wise: it shows what a global frontier ranking costs.
- ``none``: the unpruned ceiling of the same worlds.

World seeds default to ``5000 .. 5000 + n - 1``: outside the reported range 0..n-1 of
``gsparse eval`` (n <= 5000), and far below the training (>= 2^40) and validation (2^36 + i)
worlds. Nothing here is used by training.

Run:  python benchmarks/bench_headroom.py [--densities moderate,dense] [--moves 100] [--episodes 100]
      [--rules paper] [--jitter 2,4,8] [--pruners random,none,...]
Columns: coverage, paired difference to random and to none (pp +- SE). Last line:
``gmm_minus_random_pp: <density>:<pruner>=<mean>+-<SE> ...`` for the two GMM pruners.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # repo root

from graphsparse_cli.agent.config import AgentConfig  # noqa: E402
from graphsparse_cli.agent.gmm import MU, SIGMA, WEIGHT  # noqa: E402
from graphsparse_cli.config import PROFILES, Density, make_sim_config  # noqa: E402
from graphsparse_cli.experiments.episode import run_episode  # noqa: E402
from graphsparse_cli.experiments.summary import paired_difference  # noqa: E402
from graphsparse_cli.prune.base import NonePruner, Pruner, PruneView, RandomPruner, patch_of  # noqa: E402
from graphsparse_cli.prune.frontier import FrontierPruner  # noqa: E402
from graphsparse_cli.prune.gmm import GMMScores  # noqa: E402
from graphsparse_cli.sim.render import GRAPH, KNOWN_OBSTACLE  # noqa: E402

AGENT = AgentConfig()


def _is(frame: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    return np.all(frame == np.array(colour, dtype=np.uint8), axis=2)


def frontier_pixels(frame: np.ndarray) -> np.ndarray:
    """bool[H, W]: known pixels (not unknown black, not known obstacle) with an unknown 4-neighbour."""
    unknown = ~frame.any(axis=2)
    near = np.zeros_like(unknown)
    near[1:] |= unknown[:-1]
    near[:-1] |= unknown[1:]
    near[:, 1:] |= unknown[:, :-1]
    near[:, :-1] |= unknown[:, 1:]
    return near & ~unknown & ~_is(frame, KNOWN_OBSTACLE)


def frontier_points(frame: np.ndarray, cfg: AgentConfig) -> np.ndarray:
    """float[m, 2], m <= K: frontier-pixel centroid of each chosen patch, normalised."""
    size, ps = cfg.image_size, cfg.patch_size
    n = size // ps
    ys, xs = np.nonzero(frontier_pixels(frame))
    if not len(xs):
        return np.zeros((0, 2))
    patch = patch_of(np.stack([xs, ys], axis=1), ps, n)  # the pruning rule's patches
    count = np.bincount(patch, minlength=n * n)
    sum_x = np.bincount(patch, weights=xs, minlength=n * n)
    sum_y = np.bincount(patch, weights=ys, minlength=n * n)
    gy, gx = np.nonzero(_is(frame, GRAPH))
    graph = np.bincount(patch_of(np.stack([gx, gy], axis=1), ps, n), minlength=n * n)
    has = np.nonzero(count)[0]
    chosen = has[np.lexsort((-count[has], -graph[has]))][: cfg.components]
    centre = np.stack([sum_x[chosen], sum_y[chosen]], axis=1) / count[chosen, None]
    return (centre + 0.5) / size


def points_action(points: np.ndarray, cfg: AgentConfig) -> np.ndarray:
    """float64[5K] raw action: one active component of std sigma_min per point, the rest off."""

    def logit(p: np.ndarray | float) -> np.ndarray:
        p = np.clip(p, 1e-4, 1.0 - 1e-4)
        return np.log(p / (1.0 - p))

    act = np.zeros((cfg.components, 5))
    act[:, SIGMA] = logit(1e-3)  # sigma_min to within 0.1 % of the std range
    act[:, WEIGHT] = -4.0  # sigmoid(-4) = 0.02 < lambda_w: off
    act[: len(points), MU] = logit(points)
    act[: len(points), WEIGHT] = 4.0
    return act.ravel()


class FrontierGMM(GMMScores):
    name = "frontier-gmm"

    def __init__(self, jitter_px: float = 0.0) -> None:
        super().__init__(AGENT)
        self.jitter = jitter_px / AGENT.image_size
        self.noise = np.random.default_rng(0)

    def reset(self, seed: int) -> None:
        super().reset(seed)
        self.noise = np.random.default_rng([seed, 0x717])

    def observe(self, view: PruneView) -> None:
        points = frontier_points(view.frame(), self.cfg)
        if self.jitter > 0:
            points = points + self.noise.normal(0.0, self.jitter, points.shape)
        self.action = points_action(points, self.cfg)


class FrontierKMeans(GMMScores):
    name = "frontier-kmeans"

    def __init__(self) -> None:
        super().__init__(AGENT)

    def observe(self, view: PruneView) -> None:
        ys, xs = np.nonzero(frontier_pixels(view.frame()))
        pts = np.stack([xs, ys], axis=1).astype(np.float32)
        k = min(self.cfg.components, len(pts))
        centres = np.zeros((0, 2))
        if k:
            cv2.setRNGSeed(len(pts))
            criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 10, 0.5)
            centres = cv2.kmeans(pts, k, None, criteria, 1, cv2.KMEANS_PP_CENTERS)[2]
        self.action = points_action((centres + 0.5) / self.cfg.image_size, self.cfg)


class FrontierNodes(RandomPruner):
    name = "frontier-nodes"

    def retention_scores(self, view: PruneView) -> np.ndarray:
        unknown = (~view.frame().any(axis=2)).astype(np.float32)
        h, w = unknown.shape
        # Unknown pixels in the 9 x 9 box around every pixel (outside the map counts as known).
        count = cv2.boxFilter(unknown, -1, (9, 9), normalize=False, borderType=cv2.BORDER_CONSTANT)
        xy = np.clip(np.floor(view.node_xy + 0.5).astype(np.int64), 0, [w - 1, h - 1])
        return count[xy[:, 1], xy[:, 0]].astype(np.float64) + 0.5 * self._rng.random(len(xy))


FRONTIER_VARIANTS = {
    "frontier-own": dict(ancestors=False, guard=False),
    "frontier-anc": dict(ancestors=True, guard=False),
    "frontier": dict(ancestors=False, guard=True),  # the package's default
    "frontier+anc": dict(ancestors=True, guard=True),
}
DEFAULT_PRUNERS = ["random", "none", "frontier-gmm", "frontier-kmeans", "frontier-nodes", *FRONTIER_VARIANTS]


def make(name: str) -> Pruner:
    """``random``, ``none``, ``frontier-gmm``, ``frontier-gmm+j<px>``, ``frontier-kmeans``,
    ``frontier-nodes`` or one of :data:`FRONTIER_VARIANTS`."""
    if name == "random":
        return RandomPruner()
    if name == "none":
        return NonePruner()
    if name in FRONTIER_VARIANTS:
        return FrontierPruner(**FRONTIER_VARIANTS[name])
    if name == "frontier-nodes":
        return FrontierNodes()
    if name == "frontier-kmeans":
        return FrontierKMeans()
    base, _, jitter = name.partition("+j")
    if base != "frontier-gmm":
        raise ValueError(f"unknown pruner {name!r}")
    return FrontierGMM(float(jitter) if jitter else 0.0)


def _jitters(text: str) -> list[str]:
    try:
        values = [float(j) for j in text.split(",") if j.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"takes a comma list of pixel stds >= 0, got {text!r}") from None
    if any(v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"takes a comma list of pixel stds >= 0, got {text!r}")
    return [f"{v:g}" for v in values]


def _coverage(args: tuple[str, int, str, str, int]) -> float:
    density, moves, rules, name, seed = args
    return run_episode(make_sim_config(density, moves, rules=rules), make(name), seed).row["coverage_pct"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--densities", default="moderate,dense")
    ap.add_argument("--moves", type=int, default=100)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed-base", type=int, default=5000)
    ap.add_argument("--rules", default="paper", choices=sorted(PROFILES), help="rule profile (docs/rules.md §0)")
    ap.add_argument("--pruners", default=",".join(DEFAULT_PRUNERS), help="comma list; random and none are always run")
    ap.add_argument("--jitter", type=_jitters, default=[], help="comma list of px: extra frontier-gmm rows with jittered means")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    densities = args.densities.split(",")
    if unknown := [d for d in densities if d not in {x.value for x in Density}]:
        ap.error(f"--densities takes a comma list of {', '.join(x.value for x in Density)}, got {', '.join(unknown)}")
    if args.episodes < 2 or args.moves < 1 or args.workers < 1:
        ap.error("--episodes takes an integer >= 2 (for an SE), --moves and --workers integers >= 1")
    seeds = range(args.seed_base, args.seed_base + args.episodes)
    names = list(dict.fromkeys(["random", "none", *args.pruners.split(","), *(f"frontier-gmm+j{j}" for j in args.jitter)]))
    for name in names:
        try:
            make(name)
        except ValueError as err:
            ap.error(str(err))
    print(f"rules {args.rules}, world seeds {seeds.start}..{seeds.stop - 1}")
    print(f"{'config':<14} {'pruner':<17} {'n':>4} {'coverage %':>10} {'- random pp':>12} {'SE':>5} {'- none pp':>10} {'SE':>5}")
    headline = []
    with mp.get_context("spawn").Pool(args.workers) as pool:
        for density in densities:
            cov = {name: pool.map(_coverage, [(density, args.moves, args.rules, name, s) for s in seeds]) for name in names}
            for name, values in cov.items():
                mean, se, n = paired_difference(values, cov["random"])
                to_none, se_none, _ = paired_difference(values, cov["none"])
                print(
                    f"{density + ' ' + str(args.moves):<14} {name:<17} {n:>4} {np.mean(values):>10.2f} "
                    f"{mean:>12.2f} {se:>5.2f} {to_none:>10.2f} {se_none:>5.2f}",
                    flush=True,
                )
                if name in ("frontier-gmm", "frontier-kmeans"):
                    headline.append(f"{density}:{name}={mean:.2f}+-{se:.2f}")
    print("gmm_minus_random_pp: " + " ".join(headline))


if __name__ == "__main__":
    main()
