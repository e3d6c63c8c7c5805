"""How the robot travels toward a target (docs/rules.md §4): the travel kernels, their
outcomes and the robot array they move (float64[5], the ``R_*`` indices).

One family of kernels per ``travel`` rule:

- ``authors`` (the default ``paper`` rule): the authors' ``goto`` (:func:`travel_authors`),
  tries of 3 unit steps along the heading, sensing after each, retried at 15 degree wiggles when
  a try does not move; a fallback path is walked with a goto to every node
  (:func:`follow_legs_authors`, ``fallback_path = authors``) or leg by leg with corner cutting
  (:func:`follow_path_authors`).
- ``substep`` (the ``clean`` alternative): 1 px sub-steps, sensing after each, stopping when a
  newly known obstacle blocks the remaining line or on a collision, which backs the robot off
  (:func:`travel`); a path is walked leg by leg with corner cutting (:func:`follow_path`).
"""

from __future__ import annotations

import math

from numba import njit

from graphsparse_cli.explore.tree import NONE
from graphsparse_cli.sim.collision import collides, corridor_blocked, segment_blocked
from graphsparse_cli.sim.geometry import authors_line_blocked, round_pixel, trunc_pixel
from graphsparse_cli.sim.knownmap import C_KNOWN_OBSTACLES, OBSTACLE, OBSTACLE_KNOWN
from graphsparse_cli.sim.sensing import cast_fov

# Travel outcomes.
ARRIVED, BLOCKED, COLLIDED, WEDGED = 0, 1, 2, 3
#: The authors' travel (docs/rules.md §4, paper rules): unit steps per try, the wiggle angle step, the
#: corridor re-check period (their VIEW_DIST - 4), arrival tolerance.
TRY_STEPS, WIGGLE_DEG, RECHECK_EVERY, ARRIVAL_PX = 3, 15, 17, 1.5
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
    reached = NONE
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
            return status, NONE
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
    so it is skipped: the rows are the same without it.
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
    reached = NONE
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
            return status, NONE
        tree.visited[node] = 1
        reached = node
        fx = tx
        fy = ty
        if status != ARRIVED:
            return status, reached
        cur = j
    return status, reached


@njit(cache=True)
def follow_legs_authors(km, tree, path, n, robot, fx, fy, walk_off):
    """The authors' path following: a goto to every node of ``path[:n]`` in turn, each from the
    previous node's geometry (or the robot's position when it stopped off the tree), stopping
    after a leg that fails (WEDGED or BLOCKED). Returns (outcome, the node the robot stands on
    or NONE); nodes reached within 1.5 px are marked visited."""
    status = ARRIVED
    reached = NONE
    for k in range(n):
        node = path[k]
        tx = tree.xy[node, 0]
        ty = tree.xy[node, 1]
        status = travel_authors(km, robot, fx, fy, tx, ty, walk_off)
        if math.hypot(robot[R_X] - tx, robot[R_Y] - ty) > ARRIVAL_PX:
            reached = NONE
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
