"""The robot's known map, field-of-view sensing and collisions (docs/rules.md §2).

All map state lives in one ``uint8[H, W]`` array of bit flags, indexed ``[y, x]``. Besides the
ground truth and what is known, it carries the dilated masks that the tree needs, kept up to date
incrementally whenever a pixel becomes known, so that every tree rule is one lookup:

- ``NEAR_OBSTACLE``: a known obstacle within the node clearance (rules: 2 or 5 px; docs/rules.md §3, invalidation)
- ``NEAR_EXPLORED``: an observed free pixel within ``explored_reach`` (7) px (docs/rules.md §3)
- ``NEAR_FREE``: an observed free pixel within ``frontier_radius`` (2) px (not a frontier)
- ``CORRIDOR``: a known obstacle within 1 px, i.e. inside a 2 px wide corridor (line of sight)

Distances are Euclidean between pixel centres; a continuous position belongs to the pixel
``floor(v + 0.5)`` in each axis.

Sensing (our rule where docs/rules.md §2 allows): every pixel of the 21 px / 120 degree cone gets its own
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

from graphsparse_cli.config import Rules, SensorConfig, TreeConfig

# Bit flags of the map array.
OBSTACLE = np.uint8(1)  # ground truth obstacle (never shown to planner or agent)
FREE_SEEN = np.uint8(2)  # observed free
OBSTACLE_KNOWN = np.uint8(4)  # known obstacle
NEAR_OBSTACLE = np.uint8(8)
NEAR_EXPLORED = np.uint8(16)
NEAR_FREE = np.uint8(32)
CORRIDOR = np.uint8(64)
#: Every flag but the ground truth: what a pruner may see of the map (``flags & KNOWN_BITS``).
KNOWN_BITS = np.uint8(0xFF ^ OBSTACLE)

# Indices of the mode array: the rule variants, resolved to integers once per episode.
MODE_RAY, MODE_TOUCH, MODE_CORRIDOR = 0, 1, 2
N_MODES = 3
RAY_BRESENHAM, RAY_AUTHORS = 0, 1
CORRIDOR_2PX, CORRIDOR_AUTHORS = 0, 1

#: The touch rule's offsets (docs/rules.md §2, paper rules): an obstacle pixel here from an observed free
#: pixel becomes known: the 8 neighbours and 2 and 3 px along each axis.
TOUCH_OFFSETS = np.array(
    [(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dx or dy]
    + [(s * d, 0) for d in (2, 3) for s in (-1, 1)] + [(0, s * d) for d in (2, 3) for s in (-1, 1)],
    dtype=np.int32,
)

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
    fov : float64[3]               radius, cos(half angle), half angle (rad)
    fov_buf : uint8[H, W]          scratch: the visible cone of the last ``cast_fov(..., True)``
    touch : int32[t, 2]            offsets of the touch rule (empty: first-hit rule)
    mode : int64[N_MODES]          ray, touch and corridor rule (the MODE_* indices)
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
    touch: np.ndarray
    mode: np.ndarray

    @property
    def coverage(self) -> float:
        """Observed free pixels / free pixels, in [0, 1]."""
        return float(self.counters[C_OBSERVED_FREE]) / float(self.counters[C_FREE_TOTAL])


def disk_offsets(radius: float, lopsided: bool = False) -> np.ndarray:
    """``int32[n, 2]`` offsets (dx, dy) with dx^2 + dy^2 <= radius^2, nearest first.

    ``lopsided``: the authors' disk (``gen_circle``), whose square spans -r..r-1 on each axis.
    A test "some pixel p + d, d in the disk" is kept as a mask spread from each marked pixel q
    over q - d, so :func:`spread_offsets` negates it."""
    r = int(math.floor(radius))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    d2 = dx * dx + dy * dy
    keep = d2 <= radius * radius
    if lopsided:
        keep &= (dx < r) & (dy < r)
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


def spread_offsets(radius: float, lopsided: bool) -> np.ndarray:
    """The offsets a marked pixel spreads its mask bit over: the test disk, negated."""
    return np.ascontiguousarray(-disk_offsets(radius, lopsided))


def new_known_map(
    obstacles: np.ndarray,
    sensor: SensorConfig | None = None,
    tree: TreeConfig | None = None,
    rules: Rules | None = None,
) -> KnownMap:
    """An all-unknown map over the ground truth ``obstacles`` (uint8[H, W], 1 = obstacle),
    with the ray, touch, disk, clearance, corridor and pixel rules of ``rules``."""
    sensor = sensor or SensorConfig()
    tree = tree or TreeConfig()
    rules = rules or Rules()
    lop = rules.disks == "authors"
    mode = np.zeros(N_MODES, dtype=np.int64)
    mode[MODE_RAY] = RAY_AUTHORS if rules.ray == "authors" else RAY_BRESENHAM
    mode[MODE_TOUCH] = int(rules.known_obstacles == "touch")
    mode[MODE_CORRIDOR] = CORRIDOR_AUTHORS if rules.corridor == "authors" else CORRIDOR_2PX
    flags = np.where(obstacles > 0, OBSTACLE, np.uint8(0)).astype(np.uint8)
    counters = np.zeros(N_COUNTERS, dtype=np.int64)
    counters[C_FREE_TOTAL] = int((obstacles == 0).sum())
    offsets, norms, ptr, cells = ray_table(sensor.fov_radius)
    return KnownMap(
        flags=flags,
        counters=counters,
        new_obstacles=np.zeros((obstacles.size, 2), dtype=np.int32),
        disk_clearance=spread_offsets(rules.node_clearance, lop),
        disk_reach=spread_offsets(tree.explored_reach, lop),
        disk_frontier=spread_offsets(tree.frontier_radius, lop),
        disk_corridor=disk_offsets(1.0),
        ray_offsets=offsets,
        ray_norm=norms,
        ray_ptr=ptr,
        ray_cells=cells,
        fov=np.array([sensor.fov_radius, sensor.cos_half_angle, math.radians(sensor.fov_half_angle_deg)]),
        fov_buf=np.zeros(obstacles.shape, dtype=np.uint8),
        touch=TOUCH_OFFSETS.copy() if mode[MODE_TOUCH] else np.zeros((0, 2), dtype=np.int32),
        mode=mode,
    )


@njit(cache=True, inline="always")
def pixel_of(v):
    """The pixel index of a continuous coordinate."""
    return int(math.floor(v + 0.5))


@njit(cache=True, inline="always")
def trunc_pixel(v):
    """The authors' pixel of a coordinate: ``v as u32`` (truncation, negatives saturate to 0)."""
    return int(v) if v > 0.0 else 0


@njit(cache=True, inline="always")
def round_pixel(v):
    """The authors' pixel of a node: ``v.round() as u32`` (half away from zero, negatives to 0)."""
    return int(math.floor(v + 0.5)) if v > 0.0 else 0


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


@njit(cache=True, inline="always")
def _authors_dda(ax, ay, bx, by):
    """The set-up of the authors' ``gen_line``: (steep, vertical, first minor coordinate, f32
    step of the minor coordinate per major step, major range lo..hi). The DDA runs from the
    leftmost end (the lower one of a vertical line); a steep line whose right end is lower runs
    from that end."""
    if ax > bx:
        px, py, qx, qy = bx, by, ax, ay
    else:
        px, py, qx, qy = ax, ay, bx, by
    if qx == px and qy < py:
        px, py, qx, qy = qx, qy, px, py
    dx = qx - px
    dy = qy - py
    if abs(dy) > abs(dx):
        step = np.float32(np.float32(dx) / np.float32(dy))
        if qy > py:
            return True, dx == 0, np.float32(px), step, py, qy
        return True, dx == 0, np.float32(qx), step, qy, py
    step = np.float32(np.float32(dy) / np.float32(dx)) if dx != 0 else np.float32(0.0)
    return False, dx == 0, np.float32(py), step, px, qx


@njit(cache=True)
def authors_line(ax, ay, bx, by, out):
    """The authors' ``gen_line`` of width 1 from pixel (ax, ay) to (bx, by) (non-negative ints):
    an f32 DDA along the major axis starting at the leftmost end (the lower one of a vertical
    line), both ends included, the minor coordinate accumulated in f32 and truncated. Writes
    (x, y) into ``out`` (int32[>= max(|dx|, |dy|) + 1, 2], mutated); returns how many."""
    steep, _, minor, step, lo, hi = _authors_dda(ax, ay, bx, by)
    n = 0
    for i in range(lo, hi + 1):
        m = int(minor) if minor > 0 else 0
        out[n, 0] = m if steep else i
        out[n, 1] = i if steep else m
        n += 1
        minor = np.float32(minor + step)
    return n


@njit(cache=True, inline="always")
def _hit(flags, bit, x, y, vertical, width2):
    h, w = flags.shape
    for j in range(-1, 2):
        if j != 0 and not width2:
            continue
        px = x + (j if vertical else 0)
        py = y + (0 if vertical else j)
        if 0 <= px < w and 0 <= py < h and flags[py, px] & bit:
            return True
    return False


@njit(cache=True)
def authors_line_blocked(flags, bit, ax, ay, bx, by, width2):
    """True if the authors' line between pixels (ax, ay) and (bx, by) (the cells of
    :func:`authors_line`, walked without a buffer) touches a pixel with ``bit`` set. ``width2``:
    their width 2, which adds the rows +-1 of a non-vertical line and the columns +-1 of a
    vertical one. Pixels outside the map are skipped (our rule: their buffer index arithmetic
    aliases them)."""
    steep, vertical, minor, step, lo, hi = _authors_dda(ax, ay, bx, by)
    for i in range(lo, hi + 1):
        m = int(minor) if minor > 0 else 0
        if _hit(flags, bit, m if steep else i, i if steep else m, vertical, width2):
            return True
        minor = np.float32(minor + step)
    return False


@njit(cache=True)
def corridor_blocked(flags, mode, x0, y0, x1, y1):
    """The corridor test of docs/rules.md §3 / 4 under the corridor rule ``mode`` (km.mode): the 2 px
    corridor (:func:`segment_blocked`) or the authors' line of width 2 between the rounded
    pixels (their ``Node::pnt32``), blocked by known obstacles."""
    if mode[MODE_CORRIDOR] == CORRIDOR_AUTHORS:
        return authors_line_blocked(
            flags, OBSTACLE_KNOWN, round_pixel(x0), round_pixel(y0), round_pixel(x1), round_pixel(y1), True
        )
    return segment_blocked(flags, x0, y0, x1, y1)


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
            if ddx * ddx + ddy * ddy > r2:
                continue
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
