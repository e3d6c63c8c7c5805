"""Collision and line-of-sight tests (docs/rules.md §2, §4).

:func:`collides` is the ``clean`` travel's collision test against the ground truth (the authors'
travel has its own, in :mod:`graphsparse_cli.explore.travel`). :func:`corridor_blocked` is the
line-of-sight test of the ``corridor`` rule against known obstacles: the authors' line of width 2
between rounded pixels under the default ``paper`` rules, the 2 px corridor of
:func:`segment_blocked` under ``clean``.
"""

from __future__ import annotations

import math

from numba import njit

from graphsparse_cli.sim.geometry import authors_line_blocked, pixel_of, round_pixel
from graphsparse_cli.sim.knownmap import CORRIDOR, CORRIDOR_AUTHORS, MODE_CORRIDOR, OBSTACLE, OBSTACLE_KNOWN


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
