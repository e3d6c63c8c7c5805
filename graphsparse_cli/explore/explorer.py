"""The frontier explorer over the global RRT (docs/rules.md §4).

One explorer step ("move"):

1. invalidate nodes whose parent edge changed since the last move (pruning re-parents), grow
   ``grow_per_move`` (50) nodes;
2. destination = the newest frontier node with a clear 2 px corridor from the robot that is not
   on the robot's own pixel;
3. none: grow ``grow_per_attempt`` (25) nodes, which is one *growth attempt*, and try again; on
   every ``path_fallback_every``-th (5th) attempt of the move, instead plan a path through the
   tree to the frontier node nearest the robot and follow it leg by leg, each leg going to the
   farthest path node still in line of sight (corner cutting);
4. travel in 1 px sub-steps, sensing after each; stop early when a newly known obstacle blocks
   the remaining line, or on collision (back off 2 px); then invalidate the nodes the map updates
   of the move made invalid (docs/rules.md §3), so that the tree a pruner sees is always valid.

Our rules where the paper and the authors' code are silent: the robot's tree node (start of a fallback path, protected from
pruning) is the alive node nearest to the robot; a move that runs out of the episode's growth
attempts while searching ends without moving and is not counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from graphsparse_cli.config import SimConfig
from graphsparse_cli.explore import cost, rrt
from graphsparse_cli.sim.knownmap import (
    C_KNOWN_OBSTACLES,
    OBSTACLE,
    OBSTACLE_KNOWN,
    KnownMap,
    authors_line_blocked,
    cast_fov,
    collides,
    corridor_blocked,
    new_known_map,
    round_pixel,
    segment_blocked,
    sense,
    trunc_pixel,
)
from graphsparse_cli.sim.rng import make_state
from graphsparse_cli.sim.world import STREAM_TREE, World, episode_streams

# Travel outcomes.
ARRIVED, BLOCKED, COLLIDED, WEDGED = 0, 1, 2, 3
#: The authors' travel (docs/rules.md §4, paper rules): unit steps per try, the wiggle angle step, the
#: corridor re-check period (their VIEW_DIST - 4), arrival tolerance, re-anchoring radius.
TRY_STEPS, WIGGLE_DEG, RECHECK_EVERY, ARRIVAL_PX, ANCHOR_PX = 3, 15, 17, 1.5, 30.0
N_SCAN_TURNS = 10
# Indices of the robot array.
R_X, R_Y, R_HEADING, R_DISTANCE, R_COLLISIONS = 0, 1, 2, 3, 4

@njit(cache=True)
def travel(km, robot, tx, ty, backoff):
    """Move the robot (float64[5]: x, y, heading, distance, collisions; mutated) toward
    (tx, ty) in 1 px sub-steps, sensing after each; returns ARRIVED, BLOCKED or COLLIDED."""
    flags = km.flags
    h, w = flags.shape
    x = robot[R_X]
    y = robot[R_Y]
    length = math.hypot(tx - x, ty - y)
    if length < 1e-9:
        return ARRIVED
    ux = (tx - x) / length
    uy = (ty - y) / length
    robot[R_HEADING] = math.atan2(uy, ux)
    done = 0.0
    while done < length - 1e-9:
        step = min(1.0, length - done)
        nx = x + ux * step
        ny = y + uy * step
        if collides(flags, nx, ny):
            bx = min(max(nx - ux * backoff, 0.0), w - 1.0)
            by = min(max(ny - uy * backoff, 0.0), h - 1.0)
            robot[R_DISTANCE] += step + backoff
            robot[R_COLLISIONS] += 1
            robot[R_X] = bx
            robot[R_Y] = by
            cast_fov(km, bx, by, robot[R_HEADING], True, False)
            return COLLIDED
        x = nx
        y = ny
        done += step
        robot[R_DISTANCE] += step
        robot[R_X] = x
        robot[R_Y] = y
        known = km.counters[C_KNOWN_OBSTACLES]
        cast_fov(km, x, y, robot[R_HEADING], True, False)
        if km.counters[C_KNOWN_OBSTACLES] != known and done < length - 1e-9:
            if segment_blocked(flags, x, y, tx, ty):
                return BLOCKED
    robot[R_X] = tx
    robot[R_Y] = ty
    return ARRIVED


@njit(cache=True)
def follow_path(km, tree, path, n, robot, backoff):
    """Follow ``path[:n]`` (node ids) leg by leg with corner cutting; returns (the last
    outcome, the last node reached or NONE). A leg that stops short (blocked, collided) ends
    the walk off the tree: NONE. Nodes reached are marked visited."""
    flags = km.flags
    cur = -1
    status = ARRIVED
    reached = rrt.NONE
    while cur < n - 1:
        j = cur + 1
        while j + 1 < n:
            nxt = path[j + 1]
            if segment_blocked(flags, robot[R_X], robot[R_Y], tree.xy[nxt, 0], tree.xy[nxt, 1]):
                break
            j += 1
        node = path[j]
        status = travel(km, robot, tree.xy[node, 0], tree.xy[node, 1], backoff)
        if math.hypot(robot[R_X] - tree.xy[node, 0], robot[R_Y] - tree.xy[node, 1]) > ARRIVAL_PX:
            return status, rrt.NONE
        tree.visited[node] = 1
        reached = node
        if status != ARRIVED:
            return status, reached
        cur = j
    return status, reached


@njit(cache=True, inline="always")
def _ground_obstacle(flags, x, y):
    """The authors' collision test: the robot's rounded pixel (negatives saturate to 0, past the
    far border taken as the last row / column: our rule for their index aliasing)."""
    h, w = flags.shape
    px = min(round_pixel(x), w - 1)
    py = min(round_pixel(y), h - 1)
    return flags[py, px] & OBSTACLE != 0


@njit(cache=True)
def travel_authors(km, robot, fx, fy, tx, ty, walk_off):
    """The authors' ``goto`` (docs/rules.md §4, paper rules) from node geometry (fx, fy) to (tx, ty); mutates
    ``robot``; returns ARRIVED (the loop ran out), BLOCKED or WEDGED.

    Heading theta and distance r come from (fx, fy). round(r) iterations of: a try of
    TRY_STEPS unit steps along the heading, sensing after each, a step onto a ground-truth
    obstacle pixel undone (a collision); a try that moved no more than 1.5 px in both axes is
    repeated at theta + 15, + 30, ... + 345 deg from where it stopped; none moves: WEDGED.
    Then the heading returns to theta, and after a wiggle or every 17th iteration the authors'
    line (width 2) from the truncated robot pixel to the target's rounded pixel is re-checked
    against known obstacles: blocked: BLOCKED. ``walk_off``: the border does not stop the
    robot (coordinates that truncate past W are set to W, negatives stay); otherwise a step
    off the map is undone like a collision.

    A collision leaves the pose as it was, so the sensing after it would be a second cast from
    the pose of the last one, with the map changed by nothing but that cast: it would mark
    nothing (every pixel it can observe is observed, every first obstacle on its lines known),
    and it is skipped. The same rows, at a fraction of the casts where robots collide often
    (44 % of the unit steps at dense 100, 81 % for none at dense 1000).
    """
    flags = km.flags
    h, w = flags.shape
    theta = math.atan2(ty - fy, tx - fx)
    r = math.hypot(tx - fx, ty - fy)
    n_iter = int(math.floor(r + 0.5))
    robot[R_HEADING] = theta
    for i in range(n_iter):
        moved = False
        used = 0
        for off in range(0, 360, WIGGLE_DEG):
            bx = robot[R_X]
            by = robot[R_Y]
            heading = theta + math.radians(off)
            robot[R_HEADING] = heading
            c = math.cos(heading)
            s = math.sin(heading)
            sensed = False  # whether the last cast was from this pose (position and heading)
            for _ in range(TRY_STEPS):
                x = robot[R_X]
                y = robot[R_Y]
                nx = x + c
                ny = y + s
                if walk_off:
                    if nx >= w + 1:
                        nx = float(w)
                    if ny >= h + 1:
                        ny = float(h)
                    hit = _ground_obstacle(flags, nx, ny)
                else:
                    hit = not (0.0 <= nx <= w - 1 and 0.0 <= ny <= h - 1) or _ground_obstacle(flags, nx, ny)
                if hit:
                    robot[R_COLLISIONS] += 1
                else:
                    robot[R_DISTANCE] += math.hypot(nx - x, ny - y)
                    robot[R_X] = nx
                    robot[R_Y] = ny
                    sensed = False
                if not sensed:  # after a collision the pose is the last cast's: see the docstring
                    cast_fov(km, robot[R_X], robot[R_Y], heading, True, False)
                    sensed = True
            if abs(robot[R_X] - bx) > ARRIVAL_PX or abs(robot[R_Y] - by) > ARRIVAL_PX:
                moved = True
                used = off
                break
        if not moved:
            return WEDGED
        robot[R_HEADING] = theta
        if used != 0 or i % RECHECK_EVERY == RECHECK_EVERY - 1:
            if authors_line_blocked(
                flags, OBSTACLE_KNOWN, trunc_pixel(robot[R_X]), trunc_pixel(robot[R_Y]),
                round_pixel(tx), round_pixel(ty), True,
            ):  # fmt: skip
                return BLOCKED
    return ARRIVED


@njit(cache=True)
def follow_path_authors(km, tree, path, n, robot, fx, fy, walk_off, mode):
    """Follow ``path[:n]`` leg by leg with the authors' travel, each leg to the farthest path
    node still in line of sight of the current position (corner cutting); stops after a leg that
    does not end within 1.5 px of its node. Returns (outcome, last node reached or NONE); nodes
    reached are marked visited."""
    flags = km.flags
    cur = 0
    status = ARRIVED
    reached = rrt.NONE
    while cur < n - 1:
        j = cur + 1
        while j + 1 < n:
            nxt = path[j + 1]
            if corridor_blocked(flags, mode, fx, fy, tree.xy[nxt, 0], tree.xy[nxt, 1]):
                break
            j += 1
        node = path[j]
        tx = tree.xy[node, 0]
        ty = tree.xy[node, 1]
        status = travel_authors(km, robot, fx, fy, tx, ty, walk_off)
        if math.hypot(robot[R_X] - tx, robot[R_Y] - ty) > ARRIVAL_PX:
            return status, rrt.NONE
        tree.visited[node] = 1
        reached = node
        fx = tx
        fy = ty
        if status != ARRIVED:
            return status, reached
        cur = j
    return status, reached


@njit(cache=True)
def _half_path(tree, flags, mode, start, buf):
    """The authors' half path from node ``start`` up to the root: a node is kept where the line
    of sight from the last kept node breaks (their ``tp`` walk). Writes the kept ids into
    ``buf`` from ``start`` upward (``buf[0] == start``, the last one the root); returns how many."""
    n = 1
    buf[0] = start
    last = start
    while True:
        p = tree.parent[last]
        if p == rrt.NONE:
            if buf[n - 1] != last:
                buf[n] = last
                n += 1
            return n
        front = buf[n - 1]
        fx = tree.xy[front, 0]
        fy = tree.xy[front, 1]
        if corridor_blocked(flags, mode, fx, fy, tree.xy[p, 0], tree.xy[p, 1]) and not corridor_blocked(
            flags, mode, fx, fy, tree.xy[last, 0], tree.xy[last, 1]
        ):
            buf[n] = last
            n += 1
        last = p


@njit(cache=True)
def authors_fallback_path(tree, flags, mode, a, b, out):
    """The authors' fallback path from node ``a`` to node ``b`` (docs/rules.md §4, paper rules, their
    ``RrtInc::step``): both half paths to the root (:func:`_half_path`), read root first, are
    joined after their last common entry (compared up to the first difference; the root at
    least, since the kept nodes of the two walks rarely coincide), so the robot mostly travels
    back through the root. Writes the node ids from ``a`` to ``b`` into ``out``; returns how many."""
    depth = tree.meta[rrt.M_TOTAL] + 1  # no chain to the root is longer
    hs = np.empty(depth, dtype=np.int32)
    he = np.empty(depth, dtype=np.int32)
    ns = _half_path(tree, flags, mode, a, hs)
    ne = _half_path(tree, flags, mode, b, he)
    com = 0
    for i in range(1, min(ns, ne)):  # root-first index i is entry n - 1 - i
        if hs[ns - 1 - i] != he[ne - 1 - i]:
            break
        com = i
    k = 0
    for i in range(ns - 1 - com + 1):  # a .. hs[root-first com]
        out[k] = hs[i]
        k += 1
    for i in range(com + 1, ne):  # he[root-first com + 1 ..] .. b
        out[k] = he[ne - 1 - i]
        k += 1
    return k


@njit(cache=True)
def follow_legs_authors(km, tree, path, n, robot, fx, fy, walk_off):
    """The authors' path following: a goto to every node of ``path[:n]`` in turn, each from the
    previous node's geometry (or the robot's position when it stopped off the tree), stopping
    after a leg that fails (WEDGED or BLOCKED). Returns (outcome, the node the robot stands on
    or NONE); nodes reached within 1.5 px are marked visited."""
    status = ARRIVED
    reached = rrt.NONE
    for k in range(n):
        node = path[k]
        tx = tree.xy[node, 0]
        ty = tree.xy[node, 1]
        status = travel_authors(km, robot, fx, fy, tx, ty, walk_off)
        if math.hypot(robot[R_X] - tx, robot[R_Y] - ty) > ARRIVAL_PX:
            reached = rrt.NONE
            fx = robot[R_X]
            fy = robot[R_Y]
        else:
            reached = node
            tree.visited[node] = 1
            fx = tx
            fy = ty
        if status != ARRIVED:
            break
    return status, reached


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
        self.tree: rrt.Tree = rrt.new_tree(
            world.start, w, h, config.tree.cell_size, config.tree.initial_capacity, authors_bounds=rules.bounds == "authors"
        )
        self.moves = 0
        self.steps = 0
        self.growth_attempts = 0
        self.counter = 0  # the one-counter budget: 1 + growth attempts per step
        self.max_growth_attempts = config.episode.max_growth_attempts
        self.node = rrt.ROOT  # the robot's node (paper rules: NONE while it stands off the tree)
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
        if self.rules.reanchor and self.node != rrt.NONE and self.tree.alive[self.node]:
            return int(self.node)
        return int(rrt.nearest(self.tree, self.robot[R_X], self.robot[R_Y]))

    # -- the steps of docs/rules.md §4 ----------------------------------------------------------
    def grow(self, k: int, check_reach: bool = True) -> int:
        self.tree = rrt.reserve(self.tree, k)
        cfg = self.config.tree
        return int(rrt.grow(self.tree, self.km.flags, self.rng, k, cfg.step, self.max_tries, check_reach))

    def invalidate(self) -> int:
        rules = self.rules
        return int(rrt.invalidate(self.tree, self.km, float(rules.node_clearance), rules.invalidation == "subtree"))

    def _reanchor(self) -> None:
        """docs/rules.md §4, paper rules: an off-tree robot joins the tree under the nearest node < 30 px away
        with a clear corridor. Our rule: only inside the map (the grid index holds no node
        outside it); outside, the robot stays off the tree until it walks back."""
        if self.node != rrt.NONE and self.tree.alive[self.node]:
            return
        self.node = rrt.NONE
        x, y = float(self.robot[R_X]), float(self.robot[R_Y])
        w, h = self.world.obstacles.shape[1], self.world.obstacles.shape[0]
        if not (0.0 < x < w and 0.0 < y < h):
            return
        anchor = int(rrt.anchor_node(self.tree, self.km.flags, self.km.mode, x, y, ANCHOR_PX))
        if anchor != rrt.NONE:
            self.tree = rrt.reserve(self.tree, 1)
            self.node = int(rrt.add_node(self.tree, self.km.flags, x, y, anchor))
            self.tree.visited[self.node] = 1  # the robot ended its last move here

    def _origin(self) -> tuple[float, float]:
        """Where searches and travel start: the robot's node under re-anchoring (the authors'
        ``current``, up to 1.5 px from the robot), else the robot's position."""
        if self.rules.reanchor and self.node != rrt.NONE and self.tree.alive[self.node]:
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
        return int(rrt.hashed_visible_frontier(
            self.tree, self.km.flags, self.km.mode, fx, fy, exclude, self.rules.visited_exclusion, self.salt
        ))  # fmt: skip

    def _search_newest(self, fx: float, fy: float, exclude: int) -> int:
        km = self.km
        return int(rrt.newest_visible_frontier(self.tree, km.flags, km.mode, fx, fy, exclude, self.rules.visited_exclusion))

    def _move_authors(self, fx: float, fy: float, tx: float, ty: float) -> int:
        return int(travel_authors(self.km, self.robot, fx, fy, tx, ty, self.rules.walk_off))

    def _move_substep(self, fx: float, fy: float, tx: float, ty: float) -> int:
        return int(travel(self.km, self.robot, tx, ty, self.config.sensor.collision_backoff))

    def _path_authors(self, start: int, target: int, out: np.ndarray) -> int:
        return int(authors_fallback_path(self.tree, self.km.flags, self.km.mode, start, target, out))

    def _path_lca(self, start: int, target: int, out: np.ndarray) -> int:
        return int(rrt.tree_path(self.tree, start, target, out))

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
            self.node = rrt.NONE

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
        tries, failures = int(meta[rrt.M_TRIES]), int(meta[rrt.M_GROWTH_FAILURES])
        result = self._step()
        meta = self.tree.meta
        step_s = cost.step_cost_s(
            self.tree.n_alive, int(meta[rrt.M_TRIES]) - tries, 1 + result.attempts, int(meta[rrt.M_GROWTH_FAILURES]) - failures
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
            exclude = self.node if rules.reanchor else rrt.NONE
            fallback_now = attempts > 0 and attempts % cfg.path_fallback_every == 0
            if fallback_now:
                target = int(rrt.fallback_frontier(
                    self.tree, flags, fx, fy, exclude, rules.visited_exclusion, rules.fallback_target == "farthest"
                ))  # fmt: skip
                if target != rrt.NONE:
                    outcome = self._follow(target, fx, fy)
                    fallback = True
                    break
            dest = rrt.NONE if (fallback_now and rules.budget == "counter") else self._search(fx, fy, exclude)
            if dest != rrt.NONE:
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
