"""Field-of-view sensing (docs/rules.md §2): a cast from a pose observes the cone's pixels, makes
obstacles known and keeps the map's masks (:mod:`graphsparse_cli.sim.knownmap`) up to date.

The ray rule (``ray``):

- ``authors`` (the default ``paper`` rule): the cone is the pixels of the authors' lopsided disk
  around the truncated robot pixel that lie within the radius of the continuous position and
  within the half angle of the heading; a cone pixel is observed when the authors' line (width
  1) from the truncated robot pixel to it holds no obstacle pixel, itself included, so obstacles
  are never observed directly.
- ``bresenham`` (the ``clean`` alternative, our rule where docs/rules.md §2 allows): every pixel
  of the 21 px / 120 degree cone gets its own integer (Bresenham) ray from the robot's rounded
  pixel; a ray whose cells before its target are all free observes the target.

Known obstacles (``known_obstacles``): under ``paper`` the touch rule, the obstacle pixels
8-adjacent to an observed free pixel or 2-3 px from one along an axis; under ``clean`` the first
obstacle pixel a ray meets, nothing behind it observed. Pixels outside the map are never observed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from graphsparse_cli.sim.geometry import authors_line, pixel_of, trunc_pixel
from graphsparse_cli.sim.knownmap import (
    C_KNOWN_OBSTACLES,
    C_NEW_OBSTACLES,
    C_OBSERVED_FREE,
    CORRIDOR,
    FREE_SEEN,
    MODE_RAY,
    NEAR_EXPLORED,
    NEAR_FREE,
    NEAR_OBSTACLE,
    OBSTACLE,
    OBSTACLE_KNOWN,
    RAY_AUTHORS,
    KnownMap,
)

#: Half-width (rad) of the band along the cone's edge where the authors' cone test runs atan2.
CONE_BAND = 1e-6


@njit(cache=True, inline="always")
def _spread(flags, x, y, disk, bit):
    h, w = flags.shape
    for k in range(disk.shape[0]):
        px = x + disk[k, 0]
        py = y + disk[k, 1]
        if 0 <= px < w and 0 <= py < h:
            flags[py, px] |= bit


# The per-pixel kernels below take the arrays they touch rather than the KnownMap tuple: numba
# counts references to every array a call passes, and the sensing loop calls them per pixel.


@njit(cache=True, inline="always")
def _mark_free(flags, counters, reach, frontier, x, y):
    f = flags[y, x]
    if f & FREE_SEEN:
        return 0
    flags[y, x] = f | FREE_SEEN
    counters[C_OBSERVED_FREE] += 1
    _spread(flags, x, y, reach, NEAR_EXPLORED)
    _spread(flags, x, y, frontier, NEAR_FREE)
    return 1


@njit(cache=True)
def _touch(flags, counters, new_obstacles, clearance, corridor, touch, x, y):
    """The touch rule: obstacle pixels at the ``touch`` offsets of observed free (x, y) become known."""
    h, w = flags.shape
    for k in range(touch.shape[0]):
        ox = x + touch[k, 0]
        oy = y + touch[k, 1]
        if 0 <= ox < w and 0 <= oy < h:
            f = flags[oy, ox]
            if f & OBSTACLE and not f & OBSTACLE_KNOWN:
                _mark_obstacle(flags, counters, new_obstacles, clearance, corridor, ox, oy)


@njit(cache=True, inline="always")
def _mark_obstacle(flags, counters, new_obstacles, clearance, corridor, x, y):
    f = flags[y, x]
    if f & OBSTACLE_KNOWN:
        return 0
    flags[y, x] = f | OBSTACLE_KNOWN
    counters[C_KNOWN_OBSTACLES] += 1
    _spread(flags, x, y, clearance, NEAR_OBSTACLE)
    _spread(flags, x, y, corridor, CORRIDOR)
    n = counters[C_NEW_OBSTACLES]
    new_obstacles[n, 0] = x
    new_obstacles[n, 1] = y
    counters[C_NEW_OBSTACLES] = n + 1
    return 1


@njit(cache=True)
def mark_free(km, x, y):
    """Mark pixel (x, y) observed free and update the masks; returns 1 if it was new."""
    return _mark_free(km.flags, km.counters, km.disk_reach, km.disk_frontier, x, y)


@njit(cache=True)
def mark_obstacle(km, x, y):
    """Mark pixel (x, y) a known obstacle, update the masks, queue it for invalidation."""
    return _mark_obstacle(
        km.flags, km.counters, km.new_obstacles, km.disk_clearance, km.disk_corridor, x, y
    )


@njit(cache=True)
def cast_fov(km, x, y, heading, mark, write_fov):
    """Cast the FOV rays from pose (x, y, heading).

    With ``mark`` the known map is updated (sensing); with ``write_fov`` the visible cone pixels
    are set to 1 in ``km.fov_buf`` (rendering). Returns newly observed free pixels.
    The ray rule (``km.mode[MODE_RAY]``) picks the kernel.
    """
    if km.mode[MODE_RAY] == RAY_AUTHORS:
        return _cast_authors(
            km.flags, km.counters, km.new_obstacles, km.disk_clearance, km.disk_corridor,
            km.disk_reach, km.disk_frontier, km.touch, int(km.fov[0]), km.fov[2], km.fov_buf,
            x, y, heading, mark, write_fov,
        )  # fmt: skip
    return _cast(
        km.flags, km.counters, km.new_obstacles, km.disk_clearance, km.disk_corridor,
        km.disk_reach, km.disk_frontier, km.ray_offsets, km.ray_norm, km.ray_ptr, km.ray_cells,
        km.fov[1], km.fov_buf, km.touch, x, y, heading, mark, write_fov,
    )  # fmt: skip


@njit(cache=True)
def _cast(
    flags, counters, new_obstacles, clearance, corridor, reach, frontier,
    offsets, norms, ptr, cells, cos_half, fov_out, touch, x, y, heading, mark, write_fov,
):  # fmt: skip
    h, w = flags.shape
    first_hit = touch.shape[0] == 0
    rx = pixel_of(x)
    ry = pixel_of(y)
    c = math.cos(heading)
    s = math.sin(heading)
    gained = 0
    if not (0 <= rx < w and 0 <= ry < h):
        return 0
    for k in range(offsets.shape[0]):
        dx = offsets[k, 0]
        dy = offsets[k, 1]
        if k > 0 and dx * c + dy * s < cos_half * norms[k] - 1e-9:
            continue
        tx = rx + dx
        ty = ry + dy
        if not (0 <= tx < w and 0 <= ty < h):
            continue
        blocked = False
        for j in range(ptr[k], ptr[k + 1] - 1):  # cells before the target
            cx = rx + cells[j, 0]
            cy = ry + cells[j, 1]
            if not (0 <= cx < w and 0 <= cy < h):
                blocked = True
                break
            f = flags[cy, cx]
            if f & OBSTACLE:
                if mark and first_hit and not f & OBSTACLE_KNOWN:
                    _mark_obstacle(flags, counters, new_obstacles, clearance, corridor, cx, cy)
                blocked = True
                break
        if blocked:
            continue
        if write_fov:
            fov_out[ty, tx] = 1
        f = flags[ty, tx]
        if mark and not f & (FREE_SEEN | OBSTACLE_KNOWN):
            if f & OBSTACLE:
                if first_hit:
                    _mark_obstacle(flags, counters, new_obstacles, clearance, corridor, tx, ty)
            else:
                gained += _mark_free(flags, counters, reach, frontier, tx, ty)
                if not first_hit:
                    _touch(flags, counters, new_obstacles, clearance, corridor, touch, tx, ty)
    return gained


@njit(cache=True)
def _cast_authors(
    flags, counters, new_obstacles, clearance, corridor, reach, frontier, touch,
    radius, half_angle, fov_out, x, y, heading, mark, write_fov,
):  # fmt: skip
    """Sensing with the authors' rules (docs/rules.md §2, paper rules): the cone is their ``fov``: the pixels of
    the lopsided disk of ``radius`` around the truncated robot pixel that lie within ``radius``
    of the continuous position and within the half angle of the heading; a cone pixel is
    observed when their line (width 1) from the truncated robot pixel to it holds no obstacle
    pixel (itself included, so obstacles are never observed directly). Known obstacles: the
    touch rule, or with an empty ``touch`` the first obstacle on the line from the robot."""
    h, w = flags.shape
    ox = trunc_pixel(x)
    oy = trunc_pixel(y)
    two_pi = 2.0 * math.pi
    facing = heading % two_pi
    lo = facing - half_angle
    hi = facing + half_angle
    if lo < 0.0:
        lo += two_pi
        hi += two_pi
    first_hit = touch.shape[0] == 0
    # Under the touch rule a sensing cast (no FOV output) can change nothing at a cone pixel
    # already observed free or an obstacle: its line marks no obstacle (only first_hit does), and
    # the pixel itself is not marked again. Such pixels skip the angle test and the line walk.
    settled = np.uint8(FREE_SEEN | OBSTACLE) if mark and not write_fov and not first_hit else np.uint8(0)
    # The cone test is atan2's; a dot product decides first wherever it is sure, 1e-6 rad away
    # from the cone's edge (float error is ~1e-15 there), so atan2 only runs along the edge.
    c = math.cos(heading)
    s = math.sin(heading)
    banded = CONE_BAND < half_angle < math.pi - CONE_BAND
    cos_out = math.cos(half_angle + CONE_BAND)
    cos_in = math.cos(half_angle - CONE_BAND)
    cells = np.empty((2 * radius + 2, 2), dtype=np.int32)
    r2 = radius * radius
    x_lo = max(ox - radius, 0)
    y_lo = max(oy - radius, 0)
    gained = 0
    for ty in range(y_lo, min(y_lo + 2 * radius, h)):
        for tx in range(x_lo, min(x_lo + 2 * radius, w)):
            if (tx - ox) ** 2 + (ty - oy) ** 2 > r2:
                continue
            ddx = tx - x
            ddy = ty - y
            d2 = ddx * ddx + ddy * ddy
            if d2 > r2:
                continue
            if flags[ty, tx] & settled:
                continue
            inside = False
            if banded:
                dot = ddx * c + ddy * s
                dd = math.sqrt(d2)
                if dot < cos_out * dd:
                    continue
                inside = dot > cos_in * dd
            if not inside:
                angle = math.atan2(ddy, ddx)
                if ddy < 0.0 or hi > two_pi:
                    angle += two_pi
                if not lo <= angle <= hi:
                    continue
            n = authors_line(ox, oy, tx, ty, cells)
            blocked = False
            from_q = cells[0, 0] != ox or cells[0, 1] != oy  # the line runs toward the robot
            for j in range(n):
                k = n - 1 - j if from_q else j
                cx = cells[k, 0]
                cy = cells[k, 1]
                if 0 <= cx < w and 0 <= cy < h and flags[cy, cx] & OBSTACLE:
                    if mark and first_hit and not flags[cy, cx] & OBSTACLE_KNOWN:
                        _mark_obstacle(flags, counters, new_obstacles, clearance, corridor, cx, cy)
                    blocked = True
                    break
            if blocked:
                continue
            if flags[ty, tx] & OBSTACLE:
                continue  # off its own line (f32 truncation can drop the end pixel); our rule
            if write_fov:
                fov_out[ty, tx] = 1
            if mark and not flags[ty, tx] & FREE_SEEN:
                gained += _mark_free(flags, counters, reach, frontier, tx, ty)
                if not first_hit:
                    _touch(flags, counters, new_obstacles, clearance, corridor, touch, tx, ty)
    return gained


def sense(km: KnownMap, x: float, y: float, heading: float) -> int:
    """Sense from a pose, updating ``km`` in place; returns newly observed free pixels."""
    return int(cast_fov(km, x, y, heading, True, False))


def fov_mask(km: KnownMap, x: float, y: float, heading: float) -> np.ndarray:
    """``uint8[H, W]``: 1 on the cone pixels visible from the pose (the map is not changed)."""
    km.fov_buf[:] = 0
    cast_fov(km, x, y, heading, False, True)
    return km.fov_buf.copy()
