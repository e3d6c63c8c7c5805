"""The robot's known map, field-of-view sensing and collisions (SPEC 2).

All map state lives in one ``uint8[H, W]`` array of bit flags, indexed ``[y, x]``. Besides the
ground truth and what is known, it carries the dilated masks that the tree needs, kept up to date
incrementally whenever a pixel becomes known, so that every tree rule is one lookup:

- ``NEAR_OBSTACLE``: a known obstacle within ``obstacle_clearance`` (5) px (SPEC 3 (b), invalidation)
- ``NEAR_EXPLORED``: an observed free pixel within ``explored_reach`` (7) px (SPEC 3 (c))
- ``NEAR_FREE``: an observed free pixel within ``frontier_radius`` (2) px (not a frontier)
- ``CORRIDOR``: a known obstacle within 1 px, i.e. inside a 2 px wide corridor (line of sight)

Distances are Euclidean between pixel centres; a continuous position belongs to the pixel
``floor(v + 0.5)`` in each axis.

Sensing (our rule where SPEC 2 allows): every pixel of the 21 px / 120 degree cone gets its own
integer (Bresenham) ray from the robot's pixel. A ray whose cells before its target are all free
observes the target: free -> observed free, obstacle -> known obstacle. A ray that meets an
obstacle first marks that first obstacle pixel known and observes nothing behind it. Pixels
outside the map are never observed.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numba import njit

from graphsparse_cli.config import SensorConfig, TreeConfig

# Bit flags of the map array.
OBSTACLE = np.uint8(1)  # ground truth obstacle (never shown to planner or agent)
FREE_SEEN = np.uint8(2)  # observed free
OBSTACLE_KNOWN = np.uint8(4)  # known obstacle
NEAR_OBSTACLE = np.uint8(8)
NEAR_EXPLORED = np.uint8(16)
NEAR_FREE = np.uint8(32)
CORRIDOR = np.uint8(64)

# Indices of the counters array.
C_FREE_TOTAL, C_OBSERVED_FREE, C_KNOWN_OBSTACLES, C_NEW_OBSTACLES = 0, 1, 2, 3
N_COUNTERS = 4


class KnownMap(NamedTuple):
    """Map state and its lookup tables, passed whole to kernels.

    flags : uint8[H, W]            bit flags above, mutated by sensing
    counters : int64[N_COUNTERS]   free pixels in the world, observed free, known obstacles,
                                   length of ``new_obstacles`` since the tree last consumed it
    new_obstacles : int32[H*W, 2]  (x, y) of obstacles made known since the last invalidation
    disk_clearance, disk_reach, disk_frontier, disk_corridor : int32[n, 2]
                                   (dx, dy) offsets of the dilation disks (radii 5, 7, 2, 1)
    ray_offsets : int32[R, 2]      (dx, dy) of every pixel of the FOV disk, by distance
    ray_norm : float64[R]          their lengths
    ray_ptr : int32[R + 1]         ray k's cells are ray_cells[ray_ptr[k]:ray_ptr[k + 1]]
    ray_cells : int32[M, 2]        Bresenham cells from the origin (excluded) to the target
    fov : float64[2]               radius, cos(half angle)
    fov_buf : uint8[H, W]          scratch: the visible cone of the last ``cast_fov(..., True)``
    """

    flags: np.ndarray
    counters: np.ndarray
    new_obstacles: np.ndarray
    disk_clearance: np.ndarray
    disk_reach: np.ndarray
    disk_frontier: np.ndarray
    disk_corridor: np.ndarray
    ray_offsets: np.ndarray
    ray_norm: np.ndarray
    ray_ptr: np.ndarray
    ray_cells: np.ndarray
    fov: np.ndarray
    fov_buf: np.ndarray

    @property
    def coverage(self) -> float:
        """Observed free pixels / free pixels, in [0, 1]."""
        return float(self.counters[C_OBSERVED_FREE]) / float(self.counters[C_FREE_TOTAL])


def disk_offsets(radius: float) -> np.ndarray:
    """``int32[n, 2]`` offsets (dx, dy) with dx^2 + dy^2 <= radius^2, nearest first."""
    r = int(math.floor(radius))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    d2 = dx * dx + dy * dy
    keep = d2 <= radius * radius
    order = np.argsort(d2[keep], kind="stable")
    return np.stack([dx[keep], dy[keep]], axis=1)[order].astype(np.int32)


@njit(cache=True)
def line_cells(x0, y0, x1, y1, out):
    """Write the integer (Bresenham) cells from (x0, y0) to (x1, y1), both ends included, into
    ``out`` (int32[>= max(|dx|, |dy|) + 1, 2], mutated); returns how many."""
    dx = abs(x1 - x0)
    dy = abs(y1 - y0)
    sx = 1 if x1 > x0 else -1
    sy = 1 if y1 > y0 else -1
    err = dx - dy
    x = x0
    y = y0
    n = 0
    while True:
        out[n, 0] = x
        out[n, 1] = y
        n += 1
        if x == x1 and y == y1:
            return n
        e2 = 2 * err
        if e2 > -dy:
            err -= dy
            x += sx
        if e2 < dx:
            err += dx
            y += sy


def bresenham(dx: int, dy: int) -> list[tuple[int, int]]:
    """Integer cells of the line from (0, 0) to (dx, dy), origin excluded, target included."""
    out = np.empty((max(abs(dx), abs(dy)) + 1, 2), dtype=np.int32)
    n = line_cells(0, 0, dx, dy, out)
    return [(int(x), int(y)) for x, y in out[1:n]]


@lru_cache(maxsize=8)
def ray_table(radius: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Precomputed rays to every pixel of the FOV disk: offsets, norms, ptr, cells."""
    offsets = disk_offsets(radius)
    ptr = [0]
    cells: list[tuple[int, int]] = []
    for dx, dy in offsets:
        cells.extend(bresenham(int(dx), int(dy)))
        ptr.append(len(cells))
    norms = np.hypot(offsets[:, 0], offsets[:, 1]).astype(np.float64)
    cell_arr = np.array(cells, dtype=np.int32).reshape(-1, 2)
    return offsets, norms, np.array(ptr, dtype=np.int32), cell_arr


def new_known_map(
    obstacles: np.ndarray, sensor: SensorConfig | None = None, tree: TreeConfig | None = None
) -> KnownMap:
    """An all-unknown map over the ground truth ``obstacles`` (uint8[H, W], 1 = obstacle)."""
    sensor = sensor or SensorConfig()
    tree = tree or TreeConfig()
    flags = np.where(obstacles > 0, OBSTACLE, np.uint8(0)).astype(np.uint8)
    counters = np.zeros(N_COUNTERS, dtype=np.int64)
    counters[C_FREE_TOTAL] = int((obstacles == 0).sum())
    offsets, norms, ptr, cells = ray_table(sensor.fov_radius)
    return KnownMap(
        flags=flags,
        counters=counters,
        new_obstacles=np.zeros((obstacles.size, 2), dtype=np.int32),
        disk_clearance=disk_offsets(tree.obstacle_clearance),
        disk_reach=disk_offsets(tree.explored_reach),
        disk_frontier=disk_offsets(tree.frontier_radius),
        disk_corridor=disk_offsets(1.0),
        ray_offsets=offsets,
        ray_norm=norms,
        ray_ptr=ptr,
        ray_cells=cells,
        fov=np.array([sensor.fov_radius, sensor.cos_half_angle], dtype=np.float64),
        fov_buf=np.zeros(obstacles.shape, dtype=np.uint8),
    )


@njit(cache=True, inline="always")
def pixel_of(v):
    """The pixel index of a continuous coordinate."""
    return int(math.floor(v + 0.5))


@njit(cache=True, inline="always")
def _spread(flags, x, y, disk, bit):
    h, w = flags.shape
    for k in range(disk.shape[0]):
        px = x + disk[k, 0]
        py = y + disk[k, 1]
        if 0 <= px < w and 0 <= py < h:
            flags[py, px] |= bit


# The per-pixel kernels below take the arrays they touch rather than the KnownMap tuple, which
# measured faster in the sensing loop.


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
    """
    return _cast(
        km.flags, km.counters, km.new_obstacles, km.disk_clearance, km.disk_corridor,
        km.disk_reach, km.disk_frontier, km.ray_offsets, km.ray_norm, km.ray_ptr, km.ray_cells,
        km.fov[1], km.fov_buf, x, y, heading, mark, write_fov,
    )  # fmt: skip


@njit(cache=True)
def _cast(
    flags, counters, new_obstacles, clearance, corridor, reach, frontier,
    offsets, norms, ptr, cells, cos_half, fov_out, x, y, heading, mark, write_fov,
):  # fmt: skip
    h, w = flags.shape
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
                if mark and not f & OBSTACLE_KNOWN:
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
                _mark_obstacle(flags, counters, new_obstacles, clearance, corridor, tx, ty)
            else:
                gained += _mark_free(flags, counters, reach, frontier, tx, ty)
    return gained


def sense(km: KnownMap, x: float, y: float, heading: float) -> int:
    """Sense from a pose, updating ``km`` in place; returns newly observed free pixels."""
    return int(cast_fov(km, x, y, heading, True, False))


def fov_mask(km: KnownMap, x: float, y: float, heading: float) -> np.ndarray:
    """``uint8[H, W]``: 1 on the cone pixels visible from the pose (the map is not changed)."""
    km.fov_buf[:] = 0
    cast_fov(km, x, y, heading, False, True)
    return km.fov_buf.copy()


@njit(cache=True)
def collides(flags, x, y):
    """True if the pixel of (x, y) is outside the map, or on / 8-adjacent to an obstacle."""
    h, w = flags.shape
    px = pixel_of(x)
    py = pixel_of(y)
    if not (0 <= px < w and 0 <= py < h):
        return True
    for oy in range(max(py - 1, 0), min(py + 2, h)):
        for ox in range(max(px - 1, 0), min(px + 2, w)):
            if flags[oy, ox] & OBSTACLE:
                return True
    return False


@njit(cache=True)
def segment_blocked(flags, x0, y0, x1, y1):
    """True if the 2 px wide corridor from (x0, y0) to (x1, y1) holds a known obstacle.

    The segment is sampled at <= 0.5 px spacing, ends included; a sample is blocked when its
    pixel is outside the map or has a known obstacle within 1 px (the ``CORRIDOR`` mask).
    """
    h, w = flags.shape
    length = math.hypot(x1 - x0, y1 - y0)
    n = int(math.ceil(length * 2.0)) + 1
    for i in range(n):
        t = i / (n - 1) if n > 1 else 0.0
        px = pixel_of(x0 + (x1 - x0) * t)
        py = pixel_of(y0 + (y1 - y0) * t)
        if not (0 <= px < w and 0 <= py < h):
            return True
        if flags[py, px] & CORRIDOR:
            return True
    return False
