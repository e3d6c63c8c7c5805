"""One episode: timesteps of (prune, explore) until a budget ends it (docs/rules.md §5).

A *timestep* is one decision of the pruner: prune with the patch-wise rule, then run explorer
steps until the tree is larger than it was right after pruning (normally one step). The episode
ends when coverage reaches the goal (95 %), or, only when one is set, the wall-clock limit
passes, or its budget is spent: with separate budgets (``clean``) when moves reach lambda_M or
growth attempts reach lambda_R; with the one counter (``paper``) after a timestep that leaves
the counter (1 + growth attempts per explorer step) or the timesteps at lambda or more, or when
a step gives up its search (our rule, :meth:`Explorer._out_of_attempts`). Under ``paper`` one
unpruned explorer step runs before the first timestep (``preloop_step``), and the random
pruner ranks the whole tree (``random_scope``).

Patch-wise pruning takes two rules from here (docs/rules.md §5): ``patch_count`` (``floor``: the
authors' learned arm deletes floor(pf * n_p) per patch, fewer than the budget; or
``largest_remainder``: exactly the budget) and ``tie_order``, the tie key among equal scores:
``persistent`` = the explorer's hash order reversed (the node the explorer would try last as a
destination goes first; fixed for the episode, so a patch keeps a stable set of survivors),
``fresh`` = a uniform draw at every decision from the episode seed's ties stream. Rows record
``budget_sum`` (the sum of the budgets) beside ``nodes_pruned``.

:class:`Episode` exposes the timestep as two calls (``prune`` then ``advance``) so that the
learning environment can put an agent between them; :func:`run_episode` drives it with a
:class:`Pruner` and returns the result row and per-timestep trace.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numba import njit

from graphsparse_cli import __version__
from graphsparse_cli.config import SimConfig
from graphsparse_cli.explore.deletion import delete_node
from graphsparse_cli.explore.explorer import Explorer
from graphsparse_cli.explore.frontiers import hash_priorities, nearest_frontier
from graphsparse_cli.explore.paths import tree_path
from graphsparse_cli.explore.render import render_frame
from graphsparse_cli.explore.spatial_index import alive_nodes
from graphsparse_cli.explore.travel import R_HEADING, R_X, R_Y
from graphsparse_cli.explore.tree import M_GROWN, M_GROWTH_FAILURES, M_INVALIDATED, M_PRUNED, ROOT, Tree
from graphsparse_cli.prune.base import MapGraph, Pruner, PruneView, prune_budget, select_global, select_prune
from graphsparse_cli.sim.knownmap import C_FREE_TOTAL, C_OBSERVED_FREE, KNOWN_BITS
from graphsparse_cli.sim.world import STREAM_TIES, episode_streams, make_world

END_MOVES = "moves"
END_GROWTH = "growth_attempts"
END_COVERAGE = "coverage"
END_TIME = "time_limit"
END_COUNTER = "counter"
END_TIMEOUT_MODEL = "timeout_model"


@njit(cache=True)
def _delete_many(tree, ids):
    for k in range(ids.shape[0]):
        delete_node(tree, ids[k])
    tree.meta[M_PRUNED] += ids.shape[0]


@dataclass
class TimestepInfo:
    """What the exploring half of a timestep did; ``gain`` and ``mean_attempts`` are the
    reward's terms (docs/rules.md §6)."""

    moves: int  # explorer steps that moved
    gain: float  # fraction of free space newly observed during the timestep
    mean_attempts: float  # N_a averaged over the timestep's moves (0 when none moved)


@dataclass
class Trace:
    """Per-timestep series of one episode (for curves)."""

    moves: list[int] = field(default_factory=list)
    growth_attempts: list[int] = field(default_factory=list)
    coverage: list[float] = field(default_factory=list)
    nodes: list[int] = field(default_factory=list)
    pruned: list[int] = field(default_factory=list)


class Episode:
    """The simulator side of one episode on world ``seed``."""

    def __init__(self, config: SimConfig, seed: int) -> None:
        self.config = config
        self.seed = seed
        self.world = make_world(seed, config.world, config.rules)
        self._started = time.perf_counter()
        self.explorer = Explorer(self.world, config)
        self.end_reason: str | None = None
        self.timesteps = 0
        self.peak_nodes = self.explorer.tree.n_alive
        self.sim_s = 0.0
        self.pruner_s = 0.0
        self.decide_s = 0.0
        self.budget_sum = 0
        self._ties = np.random.default_rng(episode_streams(seed)[STREAM_TIES])
        self._ids = np.empty(0, dtype=np.int32)
        # the pruners' copy of the known map, without the ground-truth OBSTACLE bit
        self._known_flags = np.empty_like(self.explorer.km.flags)
        if config.rules.preloop_step:
            t0 = time.perf_counter()
            result = self.explorer.step()
            self.peak_nodes = max(self.peak_nodes, self.explorer.tree.n_alive)
            self._check_end(result.moved)
            self.sim_s += time.perf_counter() - t0
        self.size_after_prune = self.explorer.tree.n_alive

    @property
    def done(self) -> bool:
        return self.end_reason is not None

    @property
    def tree(self) -> Tree:
        return self.explorer.tree

    @property
    def coverage(self) -> float:
        return self.explorer.coverage

    def frame(self, out: np.ndarray | None = None, state: str = "rgb") -> np.ndarray:
        """The rendered state: known map, graph, field of view, robot (uint8[H, W, 3] for
        ``rgb``, uint8[H, W, 1] for ``gray``: :func:`~graphsparse_cli.explore.render.render_frame`)."""
        r = self.explorer.robot
        tree = self.tree
        if self._ids.shape[0] < tree.capacity:
            self._ids = np.empty(tree.capacity, dtype=np.int32)
        n = alive_nodes(tree, self._ids)
        return render_frame(self.explorer.km, tree.xy, tree.parent, self._ids[:n], (r[R_X], r[R_Y]), r[R_HEADING], out, state)

    def prunable_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids int64[n] ascending, xy float64[n, 2]) of every alive node but the root and the
        node the robot stands on."""
        tree = self.tree
        if self._ids.shape[0] < tree.capacity:
            self._ids = np.empty(tree.capacity, dtype=np.int32)
        n = alive_nodes(tree, self._ids)
        ids = np.sort(self._ids[:n]).astype(np.int64)
        keep = (ids != ROOT) & (ids != self.explorer.robot_node())
        ids = ids[keep]
        return ids, tree.xy[ids]

    def prune_budget(self, prunable: int) -> int:
        return prune_budget(
            self.tree.n_alive, self.size_after_prune, self.config.episode.prune_frac, prunable
        )

    def decision_view(self) -> PruneView:
        """What a pruner sees at this timestep's decision: the prunable nodes (none while the tree
        has not grown since the last prune), the budget, the frame, the known map and tree."""
        size = self.config.world.size
        if self.tree.n_alive > self.size_after_prune:
            ids, xy = self.prunable_nodes()
            budget = self.prune_budget(len(ids))
        else:
            ids, xy, budget = np.empty(0, dtype=np.int64), np.empty((0, 2)), 0
        t = self.tree
        km = self.explorer.km
        np.bitwise_and(km.flags, KNOWN_BITS, out=self._known_flags)  # no ground truth for pruners
        graph = MapGraph(self._known_flags, km.mode, t.xy, t.parent, t.first_child, t.next_sibling)
        robot = (float(self.explorer.robot[0]), float(self.explorer.robot[1]))
        spent = self.explorer.counter if self.config.rules.budget == "counter" else self.explorer.moves
        progress = min(spent / self.config.episode.max_moves, 1.0)
        return PruneView(ids, xy, (size, size), budget, self.frame, graph, robot, t.n_total, self.destination_order, progress)

    def destination_order(self, ids: np.ndarray) -> np.ndarray:
        """float64[n] in [0, 1): where each node of ``ids`` stands in the order the explorer tries
        destinations (``candidate_order``, docs/rules.md §4; 0 = tried first): its hash priority
        / 2^64, or under ``newest`` its age. The ``persistent`` tie key is this order reversed."""
        if self.config.rules.candidate_order == "hash":
            return hash_priorities(np.asarray(ids, dtype=np.int64), self.explorer.salt) / 2.0**64
        return (self.tree.n_total - 1 - np.asarray(ids)) / max(self.tree.n_total - 1, 1)

    def prune(self, pruner: Pruner) -> tuple[int, int]:
        """The pruning half of a timestep; returns (budget, pruned)."""
        t0 = time.perf_counter()
        budget = 0
        pruned = 0
        if pruner.prunes:
            view = self.decision_view()
            ids, xy, budget = view.node_ids, view.node_xy, view.budget
            t1 = time.perf_counter()
            pruner.observe(view)
            self.decide_s += time.perf_counter() - t1
            if budget > 0:
                scores = pruner.retention_scores(view)
                if pruner.follows_random_scope and self.config.rules.random_scope == "global":
                    chosen = select_global(ids, scores, budget)
                else:
                    chosen = self._select_patchwise(ids, xy, scores, budget)
                _delete_many(self.tree, chosen.astype(np.int32))
                pruned = len(chosen)
        self.budget_sum += budget
        self.size_after_prune = self.tree.n_alive
        self.pruner_s += time.perf_counter() - t0
        return budget, pruned

    def tie_key(self, ids: np.ndarray) -> np.ndarray:
        """The ``tie_order`` key of each node of ``ids`` (lowest pruned first among equal scores)."""
        if self.config.rules.tie_order == "persistent":
            return ~hash_priorities(ids, self.explorer.salt)  # the explorer's last try first
        return self._ties.random(len(ids))

    def _select_patchwise(self, ids: np.ndarray, xy: np.ndarray, scores: np.ndarray, budget: int) -> np.ndarray:
        rules, e = self.config.rules, self.config.episode
        return select_prune(
            ids, xy, scores, budget, e.patch_size, self.config.world.size, count=rules.patch_count,
            growth=self.tree.n_alive - self.size_after_prune, alive=self.tree.n_alive, prune_frac=e.prune_frac,
            tie_key=self.tie_key(ids),
        )  # fmt: skip

    def advance(self) -> TimestepInfo:
        """The exploring half of a timestep: explorer steps until the tree outgrows its size
        right after pruning, or the episode ends."""
        t0 = time.perf_counter()
        ex = self.explorer
        before = ex.km.counters.copy()
        moves = 0
        attempts = 0
        while not self.done:
            result = ex.step()
            self.peak_nodes = max(self.peak_nodes, ex.tree.n_alive)
            if result.moved:
                moves += 1
                attempts += result.attempts
            self._check_end(result.moved)
            if ex.tree.n_alive > self.size_after_prune:
                break
        self.timesteps += 1
        self._check_counter()
        self.sim_s += time.perf_counter() - t0
        gain = (ex.km.counters[C_OBSERVED_FREE] - before[C_OBSERVED_FREE]) / float(
            ex.km.counters[C_FREE_TOTAL]
        )
        return TimestepInfo(moves, float(gain), attempts / moves if moves else 0.0)

    def _check_end(self, moved: bool) -> None:
        """After every explorer step: the goal, a spent separate budget, a step that gave up,
        the wall-clock limit. The one counter is checked per timestep (:meth:`advance`)."""
        ep = self.config.episode
        ex = self.explorer
        if ex.coverage >= ep.coverage_goal:
            self.end_reason = END_COVERAGE
        elif self.config.rules.budget == "counter":
            if not moved:
                self.end_reason = END_GROWTH
        elif ex.moves >= ep.max_moves:
            self.end_reason = END_MOVES
        elif ex.growth_attempts >= ep.max_growth_attempts or not moved:
            self.end_reason = END_GROWTH
        if self.end_reason is None and ep.time_limit_s is not None and time.perf_counter() - self._started >= ep.time_limit_s:
            self.end_reason = END_TIME
        if self.end_reason is None and self.config.rules.timeout_model and ex.model_timed_out:
            self.end_reason = END_TIMEOUT_MODEL

    def _check_counter(self) -> None:
        ep = self.config.episode
        if self.end_reason is None and self.config.rules.budget == "counter":
            if self.explorer.counter >= ep.max_moves or self.timesteps >= ep.max_moves:
                self.end_reason = END_COUNTER


@dataclass
class EpisodeResult:
    row: dict
    trace: Trace


def run_episode(
    config: SimConfig,
    pruner: Pruner,
    seed: int,
    episode_index: int = 0,
    on_timestep: Callable[[Episode], None] | None = None,
) -> EpisodeResult:
    """Run one episode of ``pruner`` on world ``seed``; returns its result row and trace.
    ``on_timestep`` (e.g. a video writer) sees the episode after every timestep."""
    t0 = time.perf_counter()
    pruner.reset(seed)
    ep = Episode(config, seed)
    trace = Trace()
    node_sum = 0
    while not ep.done:
        _, pruned = ep.prune(pruner)
        ep.advance()
        ex = ep.explorer
        trace.moves.append(ex.moves)
        trace.growth_attempts.append(ex.growth_attempts)
        trace.coverage.append(100.0 * ex.coverage)
        trace.nodes.append(ex.tree.n_alive)
        trace.pruned.append(pruned)
        node_sum += ex.tree.n_alive
        if on_timestep is not None:
            on_timestep(ep)
    wall = time.perf_counter() - t0
    ex = ep.explorer
    meta = ex.tree.meta
    e = config.episode
    final = 100.0 * ex.coverage
    initial = 100.0 * ex.coverage_initial
    row = {
        "pruner": pruner.name,
        "checkpoint": pruner.checkpoint,
        "checkpoint_rules": None if pruner.trained_rules is None else pruner.trained_rules.label(),
        "rules_mismatch": pruner.trained_rules is not None and pruner.trained_rules != config.rules,
        "density": config.world.density.value,
        "max_moves": e.max_moves,
        "max_growth_attempts": e.max_growth_attempts,
        "prune_frac": e.prune_frac,
        "time_limit_s": e.time_limit_s,
        "config_hash": config.digest(),
        "episode": episode_index,
        "seed": seed,
        "coverage_pct": final - initial if config.rules.reported_coverage == "gain" else final,
        "coverage_initial_pct": initial,
        "coverage_final_pct": final,
        "coverage_gain_pct": final - initial,
        "moves": ex.moves,
        "budget_counter": ex.counter,
        "model_whole_s": ex.model_whole_s,
        "model_max_step_s": ex.model_max_step_s,
        "model_timed_out": ex.model_timed_out,
        "growth_attempts": ex.growth_attempts,
        "timesteps": ep.timesteps,
        "end_reason": ep.end_reason,
        "nodes_end": ex.tree.n_alive,
        "nodes_peak": ep.peak_nodes,
        "nodes_mean": node_sum / max(ep.timesteps, 1),
        "nodes_grown": int(meta[M_GROWN]),
        "nodes_pruned": int(meta[M_PRUNED]),
        "budget_sum": ep.budget_sum,
        "nodes_invalidated": int(meta[M_INVALIDATED]),
        "growth_failures": int(meta[M_GROWTH_FAILURES]),
        "collisions": ex.collisions,
        "distance_px": ex.distance,
        "wall_s": wall,
        "sim_s": ep.sim_s,
        "pruner_s": ep.pruner_s,
        "decide_s": ep.decide_s,
        "version": __version__,
        **config.rule_columns(),
    }
    return EpisodeResult(row=row, trace=trace)


def warm_up() -> None:
    """Load (or compile) every kernel an episode uses, so no episode's wall time pays for it:
    a short pruned episode with frames, then the tree-path fallback and a collision, which a
    short episode may not reach."""
    from graphsparse_cli.config import make_sim_config
    from graphsparse_cli.explore.travel import follow_path, travel
    from graphsparse_cli.prune.base import RandomPruner

    config = make_sim_config("dense", moves=3)
    ep = Episode(config, seed=0)
    pruner = RandomPruner()
    pruner.reset(0)
    while not ep.done:
        ep.prune(pruner)
        ep.advance()
        ep.frame()
    ex = ep.explorer
    tree = ex.tree
    target = nearest_frontier(tree, ex.km.flags, ex.robot[R_X], ex.robot[R_Y])
    n = tree_path(tree, ex.robot_node(), max(target, ROOT), tree.path)
    follow_path(ex.km, tree, tree.path, n, ex.robot.copy(), 2.0)
    ys, xs = np.nonzero(ep.world.obstacles)
    travel(ex.km, ex.robot.copy(), float(xs[0]), float(ys[0]), 2.0)
    for rules in ("paper", "clean"):  # both rule sets' kernels (the other one's too)
        ep = Episode(make_sim_config("dense", moves=3, rules=rules), seed=0)
        while not ep.done:
            ep.prune(pruner)
            ep.advance()
