"""The frontier explorer over the global RRT (docs/rules.md §4).

One explorer step ("move") under the default ``paper`` rules, the ``clean`` alternative in
brackets:

1. invalidate the nodes whose parent edge changed since the last move (pruning re-parents) and
   grow ``grow_per_move`` (50) nodes (those of the very first step need no explored pixel near
   them [they do]); then an off-tree robot joins the tree under the nearest node < 30 px away
   with a clear corridor (re-anchoring) [no re-anchoring];
2. destination = the first frontier node in the per-episode hash order of the node ids [the
   newest] with a clear corridor (the authors' line of width 2 [a 2 px corridor]) from the
   robot's node [from the robot] that is neither the robot's node nor on its pixel, and was
   never visited [visited or not];
3. none: grow ``grow_per_attempt`` (25) nodes, which is one *growth attempt*, and try again; on
   every ``path_fallback_every``-th (5th) attempt of the move, instead walk a path through the
   tree to the frontier node farthest from [nearest to] the robot: the authors' path (half paths
   to the root joined, mostly via the root) with a goto to every node of it [the tree path via
   the lowest common ancestor, each leg to the farthest path node still in line of sight (corner
   cutting)]; those attempts make no direct search [unless no frontier node is left to walk to];
4. travel by the authors' goto: tries of 3 unit steps with wiggle retries, sensing after each
   step, until the distance is walked, the robot is wedged or the line to the target is blocked
   [1 px sub-steps, sensing after each; stop early when a newly known obstacle blocks the
   remaining line, or on collision (back off 2 px)] (:mod:`graphsparse_cli.explore.travel`);
   then invalidate the nodes the map updates of the move made invalid (docs/rules.md §3), so
   that the tree a pruner sees is always valid.

Our rules where the paper and the authors' code are silent: re-anchoring happens only inside the
map [the robot's tree node, which starts a fallback path and is protected from pruning, is the
alive node nearest to the robot]; after a move the robot is on its destination node when it ends
within 1.5 px of it, otherwise off the tree; the search gives up after 5+ growth attempts once the
one budget counter would reach lambda, or after 200 [once the episode's growth attempts are
spent], and a move that gives up ends without moving, is not counted and ends the episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from graphsparse_cli.config import SimConfig
from graphsparse_cli.explore import cost
from graphsparse_cli.explore.deletion import invalidate
from graphsparse_cli.explore.frontiers import fallback_frontier, hashed_visible_frontier, newest_visible_frontier
from graphsparse_cli.explore.growth import add_node, grow, new_tree
from graphsparse_cli.explore.paths import authors_fallback_path, tree_path
from graphsparse_cli.explore.spatial_index import anchor_node, nearest
from graphsparse_cli.explore.travel import (
    ARRIVAL_PX,
    ARRIVED,
    R_COLLISIONS,
    R_DISTANCE,
    R_HEADING,
    R_X,
    R_Y,
    follow_legs_authors,
    follow_path,
    follow_path_authors,
    travel,
    travel_authors,
)
from graphsparse_cli.explore.tree import M_GROWTH_FAILURES, M_TRIES, NONE, ROOT, Tree, reserve
from graphsparse_cli.sim.knownmap import KnownMap, new_known_map
from graphsparse_cli.sim.rng import make_state
from graphsparse_cli.sim.sensing import sense
from graphsparse_cli.sim.world import STREAM_TREE, World, episode_streams

#: The authors' re-anchoring radius (docs/rules.md §4, paper rules), px.
ANCHOR_PX = 30.0
N_SCAN_TURNS = 10


@dataclass
class MoveResult:
    """What one explorer step did."""

    moved: bool  # False: the growth-attempt budget ran out before a destination was found
    attempts: int  # growth attempts this step needed (N_a of the move)
    outcome: int  # ARRIVED, BLOCKED or COLLIDED (ARRIVED when not moved)
    fallback: bool  # the destination came from the tree-path fallback
    invalidated: int


class Explorer:
    """Robot, known map and global RRT of one episode, advanced one explorer step at a time.

    The rule variants (``config.rules``) are resolved here once: the known map takes the ray,
    touch, disk, clearance and corridor rules; the tree its bounds; the step its candidate
    order, fallback target, travel, re-anchoring and visited exclusion.
    """

    def __init__(self, world: World, config: SimConfig) -> None:
        self.config = config
        self.world = world
        rules = config.rules
        self.rules = rules
        h, w = world.obstacles.shape
        self.km: KnownMap = new_known_map(world.obstacles, config.sensor, config.tree, rules)
        self.robot = np.array([world.start[0], world.start[1], world.heading, 0.0, 0.0])
        self.rng = make_state(episode_streams(world.seed)[STREAM_TREE])
        # the hash order's per-episode salt, drawn first from the tree stream
        self.salt = np.uint64(int(self.rng[0]) ^ int(self.rng[2]))
        if rules.initial_scan:  # ten turns of 36 deg, sensing after each (no sensing before)
            for _ in range(N_SCAN_TURNS):
                self.robot[R_HEADING] += 2.0 * math.pi / N_SCAN_TURNS
                sense(self.km, self.robot[R_X], self.robot[R_Y], self.robot[R_HEADING])
        else:
            sense(self.km, self.robot[R_X], self.robot[R_Y], self.robot[R_HEADING])
        self.coverage_initial = self.km.coverage
        self.tree: Tree = new_tree(
            world.start, w, h, config.tree.cell_size, config.tree.initial_capacity, authors_bounds=rules.bounds == "authors"
        )
        self.moves = 0
        self.steps = 0
        self.growth_attempts = 0
        self.counter = 0  # the one-counter budget: 1 + growth attempts per step
        self.max_growth_attempts = config.episode.max_growth_attempts
        self.node = ROOT  # the robot's node (paper rules: NONE while it stands off the tree)
        self.gave_up = False
        self.max_tries = cost.STALL_TRIES if rules.timeout_model else config.tree.max_tries_per_node
        # the authors' timeout, by the cost model (explore/cost.py): whole seconds, longest step
        self.model_whole_s = 0
        self.model_max_step_s = 0.0
        self.model_timed_out = False
        self._bind_rules()

    # -- state -----------------------------------------------------------------------------
    @property
    def coverage(self) -> float:
        return self.km.coverage

    @property
    def collisions(self) -> int:
        return int(self.robot[R_COLLISIONS])

    @property
    def distance(self) -> float:
        return float(self.robot[R_DISTANCE])

    def robot_node(self) -> int:
        """The node the robot stands on: its tracked node under re-anchoring (when alive),
        otherwise the alive node nearest to it."""
        if self.rules.reanchor and self.node != NONE and self.tree.alive[self.node]:
            return int(self.node)
        return int(nearest(self.tree, self.robot[R_X], self.robot[R_Y]))

    # -- the steps of docs/rules.md §4 ----------------------------------------------------------
    def grow(self, k: int, check_reach: bool = True) -> int:
        self.tree = reserve(self.tree, k)
        cfg = self.config.tree
        return int(grow(self.tree, self.km.flags, self.rng, k, cfg.step, self.max_tries, check_reach))

    def invalidate(self) -> int:
        rules = self.rules
        return int(invalidate(self.tree, self.km, float(rules.node_clearance), rules.invalidation == "subtree"))

    def _reanchor(self) -> None:
        """docs/rules.md §4, paper rules: an off-tree robot joins the tree under the nearest node < 30 px away
        with a clear corridor. Our rule: only inside the map (the grid index holds no node
        outside it); outside, the robot stays off the tree until it walks back."""
        if self.node != NONE and self.tree.alive[self.node]:
            return
        self.node = NONE
        x, y = float(self.robot[R_X]), float(self.robot[R_Y])
        w, h = self.world.obstacles.shape[1], self.world.obstacles.shape[0]
        if not (0.0 < x < w and 0.0 < y < h):
            return
        anchor = int(anchor_node(self.tree, self.km.flags, self.km.mode, x, y, ANCHOR_PX))
        if anchor != NONE:
            self.tree = reserve(self.tree, 1)
            self.node = int(add_node(self.tree, self.km.flags, x, y, anchor))
            self.tree.visited[self.node] = 1  # the robot ended its last move here

    def _origin(self) -> tuple[float, float]:
        """Where searches and travel start: the robot's node under re-anchoring (the authors'
        ``current``, up to 1.5 px from the robot), else the robot's position."""
        if self.rules.reanchor and self.node != NONE and self.tree.alive[self.node]:
            return float(self.tree.xy[self.node, 0]), float(self.tree.xy[self.node, 1])
        return float(self.robot[R_X]), float(self.robot[R_Y])

    # -- the rule functions, chosen once in __init__ (:meth:`_bind_rules`) ---------------------
    def _bind_rules(self) -> None:
        """Pick the search, travel, path and follow functions of ``self.rules`` once, so no step
        tests a rule string. They are kept as the class's plain functions (called with
        ``self``), not bound methods: a bound method would make the explorer reference itself,
        and its arrays would wait for the cycle collector instead of going with its episode."""
        rules, cls = self.rules, type(self)
        self._search_fn = cls._search_hash if rules.candidate_order == "hash" else cls._search_newest
        self._move_fn = cls._move_authors if rules.travel == "authors" else cls._move_substep
        self._path_fn = cls._path_authors if rules.fallback_path == "authors" else cls._path_lca
        if rules.travel != "authors":
            self._walk_fn = cls._walk_substep
        elif rules.fallback_path == "authors":
            self._walk_fn = cls._walk_legs_authors
        else:
            self._walk_fn = cls._walk_path_authors

    def _search_hash(self, fx: float, fy: float, exclude: int) -> int:
        return int(hashed_visible_frontier(
            self.tree, self.km.flags, self.km.mode, fx, fy, exclude, self.rules.visited_exclusion, self.salt
        ))  # fmt: skip

    def _search_newest(self, fx: float, fy: float, exclude: int) -> int:
        km = self.km
        return int(newest_visible_frontier(self.tree, km.flags, km.mode, fx, fy, exclude, self.rules.visited_exclusion))

    def _move_authors(self, fx: float, fy: float, tx: float, ty: float) -> int:
        return int(travel_authors(self.km, self.robot, fx, fy, tx, ty, self.rules.walk_off))

    def _move_substep(self, fx: float, fy: float, tx: float, ty: float) -> int:
        return int(travel(self.km, self.robot, tx, ty, self.config.sensor.collision_backoff))

    def _path_authors(self, start: int, target: int, out: np.ndarray) -> int:
        return int(authors_fallback_path(self.tree, self.km.flags, self.km.mode, start, target, out))

    def _path_lca(self, start: int, target: int, out: np.ndarray) -> int:
        return int(tree_path(self.tree, start, target, out))

    def _walk_legs_authors(self, path: np.ndarray, n: int, fx: float, fy: float) -> tuple[int, int]:
        return follow_legs_authors(self.km, self.tree, path, n, self.robot, fx, fy, self.rules.walk_off)

    def _walk_path_authors(self, path: np.ndarray, n: int, fx: float, fy: float) -> tuple[int, int]:
        return follow_path_authors(self.km, self.tree, path, n, self.robot, fx, fy, self.rules.walk_off, self.km.mode)

    def _walk_substep(self, path: np.ndarray, n: int, fx: float, fy: float) -> tuple[int, int]:
        return follow_path(self.km, self.tree, path, n, self.robot, self.config.sensor.collision_backoff)

    def _search(self, fx: float, fy: float, exclude: int) -> int:
        """The newest (``clean``) or first-in-hash-order (``paper``) frontier node with a clear
        corridor from (fx, fy), or NONE."""
        return self._search_fn(self, fx, fy, exclude)

    def _travel(self, dest: int, fx: float, fy: float) -> int:
        outcome = self._move_fn(self, fx, fy, float(self.tree.xy[dest, 0]), float(self.tree.xy[dest, 1]))
        self._landed(dest)
        return outcome

    def _landed(self, dest: int) -> None:
        """After a move toward ``dest``, under every travel rule: within 1.5 px the robot is on
        that node (visited); otherwise it stands off the tree (NONE)."""
        if math.hypot(self.robot[R_X] - self.tree.xy[dest, 0], self.robot[R_Y] - self.tree.xy[dest, 1]) <= ARRIVAL_PX:
            self.node = dest
            self.tree.visited[dest] = 1
        else:
            self.node = NONE

    def _follow(self, target: int, fx: float, fy: float) -> int:
        """Plan the fallback path from the robot's node to ``target`` and walk it; the robot
        ends on the last path node it reached within 1.5 px, or off the tree."""
        path = self.tree.path
        n = self._path_fn(self, self.robot_node(), target, path)
        outcome, reached = self._walk_fn(self, path, n, fx, fy)
        self.node = int(reached)
        return int(outcome)

    def _out_of_attempts(self, attempts: int) -> bool:
        """Whether the step's search gives up. Separate budgets: the episode's lambda_R is spent.
        One counter (our rule): 5+ attempts once the counter would reach lambda, or 200."""
        ep = self.config.episode
        if self.rules.budget == "separate":
            return self.growth_attempts >= self.max_growth_attempts
        if attempts >= ep.max_step_attempts:
            return True
        return attempts >= ep.giveup_attempts and self.counter + 1 + attempts >= ep.max_moves

    def step(self) -> MoveResult:
        """One explorer step (docs/rules.md §4), priced by the authors' cost model on the way."""
        meta = self.tree.meta
        tries, failures = int(meta[M_TRIES]), int(meta[M_GROWTH_FAILURES])
        result = self._step()
        meta = self.tree.meta
        step_s = cost.step_cost_s(
            self.tree.n_alive, int(meta[M_TRIES]) - tries, 1 + result.attempts, int(meta[M_GROWTH_FAILURES]) - failures
        )
        self.model_timed_out = self.model_timed_out or cost.times_out(step_s, self.model_whole_s)
        self.model_whole_s += math.floor(step_s)
        self.model_max_step_s = max(self.model_max_step_s, step_s)
        return result

    def _step(self) -> MoveResult:
        cfg = self.config.explorer
        rules = self.rules
        invalidated = self.invalidate()
        self.grow(cfg.grow_per_move, check_reach=not (rules.first_step_skips_reach and self.moves == 0))
        if rules.reanchor:
            self._reanchor()
        attempts = 0
        flags = self.km.flags
        self.steps += 1
        while True:
            fx, fy = self._origin()
            exclude = self.node if rules.reanchor else NONE
            fallback_now = attempts > 0 and attempts % cfg.path_fallback_every == 0
            if fallback_now:
                target = int(fallback_frontier(
                    self.tree, flags, fx, fy, exclude, rules.visited_exclusion, rules.fallback_target == "farthest"
                ))  # fmt: skip
                if target != NONE:
                    outcome = self._follow(target, fx, fy)
                    fallback = True
                    break
            dest = NONE if (fallback_now and rules.budget == "counter") else self._search(fx, fy, exclude)
            if dest != NONE:
                outcome = self._travel(dest, fx, fy)
                fallback = False
                break
            if self._out_of_attempts(attempts):
                self.counter += 1 + attempts
                self.gave_up = True
                return MoveResult(False, attempts, ARRIVED, False, invalidated)
            self.grow(cfg.grow_per_attempt)
            attempts += 1
            self.growth_attempts += 1
        self.moves += 1
        self.counter += 1 + attempts
        # docs/rules.md §3: invalidate after every map update, so the pruner never sees invalid nodes.
        invalidated += self.invalidate()
        return MoveResult(True, attempts, int(outcome), fallback, invalidated)
