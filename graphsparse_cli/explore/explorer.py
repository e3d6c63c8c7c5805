"""The frontier explorer over the global RRT (SPEC 4).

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
   of the move made invalid (SPEC 3), so that the tree a pruner sees is always valid.

Our rules where SPEC is silent: the robot's tree node (start of a fallback path, protected from
pruning) is the alive node nearest to the robot; a move that runs out of the episode's growth
attempts while searching ends without moving and is not counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from graphsparse_cli.config import SimConfig
from graphsparse_cli.explore import rrt
from graphsparse_cli.sim.knownmap import (
    C_KNOWN_OBSTACLES,
    KnownMap,
    cast_fov,
    collides,
    new_known_map,
    segment_blocked,
    sense,
)
from graphsparse_cli.sim.rng import make_state
from graphsparse_cli.sim.world import STREAM_TREE, World, episode_streams

# Travel outcomes.
ARRIVED, BLOCKED, COLLIDED = 0, 1, 2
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
    """Follow ``path[:n]`` (node ids) leg by leg with corner cutting; returns the last outcome."""
    flags = km.flags
    cur = -1
    status = ARRIVED
    while cur < n - 1:
        j = cur + 1
        while j + 1 < n:
            nxt = path[j + 1]
            if segment_blocked(flags, robot[R_X], robot[R_Y], tree.xy[nxt, 0], tree.xy[nxt, 1]):
                break
            j += 1
        node = path[j]
        status = travel(km, robot, tree.xy[node, 0], tree.xy[node, 1], backoff)
        if status != ARRIVED:
            return status
        cur = j
    return status


@dataclass
class MoveResult:
    """What one explorer step did."""

    moved: bool  # False: the growth-attempt budget ran out before a destination was found
    attempts: int  # growth attempts this step needed (N_a of the move)
    outcome: int  # ARRIVED, BLOCKED or COLLIDED (ARRIVED when not moved)
    fallback: bool  # the destination came from the tree-path fallback
    invalidated: int


class Explorer:
    """Robot, known map and global RRT of one episode, advanced one move at a time."""

    def __init__(self, world: World, config: SimConfig) -> None:
        self.config = config
        self.world = world
        h, w = world.obstacles.shape
        self.km: KnownMap = new_known_map(world.obstacles, config.sensor, config.tree)
        self.robot = np.array([world.start[0], world.start[1], world.heading, 0.0, 0.0])
        self.rng = make_state(episode_streams(world.seed)[STREAM_TREE])
        sense(self.km, self.robot[R_X], self.robot[R_Y], self.robot[R_HEADING])
        self.tree: rrt.Tree = rrt.new_tree(
            world.start, w, h, config.tree.cell_size, config.tree.initial_capacity
        )
        self.moves = 0
        self.growth_attempts = 0
        self.max_growth_attempts = config.episode.max_growth_attempts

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
        """The node the robot stands on: the alive node nearest to it."""
        return int(rrt.nearest(self.tree, self.robot[R_X], self.robot[R_Y]))

    # -- the steps of SPEC 4 ------------------------------------------------------------------
    def grow(self, k: int) -> int:
        self.tree = rrt.reserve(self.tree, k)
        cfg = self.config.tree
        return int(rrt.grow(self.tree, self.km.flags, self.rng, k, cfg.step, cfg.max_tries_per_node))

    def invalidate(self) -> int:
        return int(rrt.invalidate(self.tree, self.km, float(self.config.tree.obstacle_clearance)))

    def step(self) -> MoveResult:
        """One move (SPEC 4)."""
        cfg = self.config.explorer
        backoff = self.config.sensor.collision_backoff
        invalidated = self.invalidate()
        self.grow(cfg.grow_per_move)
        attempts = 0
        flags = self.km.flags
        while True:
            rx, ry = self.robot[R_X], self.robot[R_Y]
            dest = rrt.newest_visible_frontier(self.tree, flags, rx, ry)
            if dest != rrt.NONE:
                xy = self.tree.xy[dest]
                outcome = travel(self.km, self.robot, xy[0], xy[1], backoff)
                fallback = False
                break
            if self.growth_attempts >= self.max_growth_attempts:
                return MoveResult(False, attempts, ARRIVED, False, invalidated)
            self.grow(cfg.grow_per_attempt)
            attempts += 1
            self.growth_attempts += 1
            if attempts % cfg.path_fallback_every == 0:
                target = rrt.nearest_frontier(self.tree, flags, rx, ry)
                if target != rrt.NONE:
                    start = self.robot_node()
                    path = self.tree.work
                    n = rrt.tree_path(self.tree, start, target, path)
                    outcome = follow_path(self.km, self.tree, path, n, self.robot, backoff)
                    fallback = True
                    break
        self.moves += 1
        # SPEC 3: invalidate after every map update, so the pruner never sees invalid nodes.
        invalidated += self.invalidate()
        return MoveResult(True, attempts, int(outcome), fallback, invalidated)

