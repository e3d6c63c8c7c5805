"""Grid geometry of the simulator: the pixel of a coordinate, disks of offsets and the two line
algorithms (docs/rules.md §2-4).

- Pixels: :func:`pixel_of` rounds (``floor(v + 0.5)``), as the tree's node pixels and the
  ``clean`` rules do; :func:`trunc_pixel` and :func:`round_pixel` are the authors' pixels of a
  coordinate, by truncation (their robot pixel) and by rounding (their node pixel), negatives to 0.
- Disks: :func:`disk_offsets`, Euclidean or the authors' lopsided one (offsets -r..r-1 per axis).
- Lines: the integer (Bresenham) line (:func:`line_cells`), whose rays from the origin to every
  pixel of the field-of-view disk :func:`ray_table` precomputes (the ``bresenham`` ray rule), and
  the authors' f32 DDA line ``gen_line`` (:func:`authors_line`; :func:`authors_line_blocked` walks
  it against a flag without a buffer), which the ``paper`` rules use for sensing, line of sight
  and travel.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit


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
