"""Frames: the known map with the graph drawn over it (SPEC 6 colours).

One renderer serves both the learned pruner's state and what people look at (PNG panels, MP4).
The frame is ``uint8[H, W, 3]`` in RGB: unknown black, observed free gray, known obstacle
magenta, the current field of view yellow, tree edges and nodes blue, the robot red (a disk of
radius 2 px, drawn last).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from graphsparse_cli.sim.knownmap import FREE_SEEN, OBSTACLE_KNOWN, KnownMap, cast_fov, line_cells, pixel_of

UNKNOWN = (0, 0, 0)
FREE = (128, 128, 128)
KNOWN_OBSTACLE = (255, 0, 255)
FOV = (255, 255, 0)
GRAPH = (0, 0, 255)
ROBOT = (255, 0, 0)
ROBOT_RADIUS = 2


@njit(cache=True, inline="always")
def _put(out, x, y, color):
    h, w = out.shape[0], out.shape[1]
    if 0 <= x < w and 0 <= y < h:
        out[y, x, 0] = color[0]
        out[y, x, 1] = color[1]
        out[y, x, 2] = color[2]


@njit(cache=True)
def _line(out, cells, x0, y0, x1, y1):
    """Draw a line in the graph colour; ``cells`` is scratch for its pixels."""
    for k in range(line_cells(x0, y0, x1, y1, cells)):
        _put(out, cells[k, 0], cells[k, 1], GRAPH)


NO_PARENT = -1


@njit(cache=True)
def _draw(km, xy, parent, ids, rx, ry, heading, out):
    flags = km.flags
    h, w = flags.shape
    km.fov_buf[:] = 0
    cast_fov(km, rx, ry, heading, False, True)
    for y in range(h):
        for x in range(w):
            f = flags[y, x]
            if f & OBSTACLE_KNOWN:
                _put(out, x, y, KNOWN_OBSTACLE)
            elif km.fov_buf[y, x]:
                _put(out, x, y, FOV)
            elif f & FREE_SEEN:
                _put(out, x, y, FREE)
            else:
                _put(out, x, y, UNKNOWN)
    # The graph: the given (alive) node ids only, no scan of dead ids.
    cells = np.empty((h + w + 1, 2), dtype=np.int32)
    for k in range(ids.shape[0]):
        i = ids[k]
        p = parent[i]
        xi = pixel_of(xy[i, 0])
        yi = pixel_of(xy[i, 1])
        if p != NO_PARENT:
            _line(out, cells, xi, yi, pixel_of(xy[p, 0]), pixel_of(xy[p, 1]))
        else:
            _put(out, xi, yi, GRAPH)
    px = pixel_of(rx)
    py = pixel_of(ry)
    for oy in range(-ROBOT_RADIUS, ROBOT_RADIUS + 1):
        for ox in range(-ROBOT_RADIUS, ROBOT_RADIUS + 1):
            if ox * ox + oy * oy <= ROBOT_RADIUS * ROBOT_RADIUS:
                _put(out, px + ox, py + oy, ROBOT)


def render_frame(
    km: KnownMap, node_xy: np.ndarray, node_parent: np.ndarray, node_ids: np.ndarray,
    robot_xy: tuple[float, float], heading: float, out: np.ndarray | None = None,
) -> np.ndarray:
    """Render the known map, the graph and the robot into ``out`` (uint8[H, W, 3], RGB).

    The graph comes as arrays (the renderer knows no tree type): ``node_xy`` float64[cap, 2]
    and ``node_parent`` int32[cap] indexed by node id (-1: no parent), ``node_ids`` int32[n] the
    ids to draw, each with the edge to its parent."""
    h, w = km.flags.shape
    if out is None:
        out = np.empty((h, w, 3), dtype=np.uint8)
    elif out.shape != (h, w, 3) or out.dtype != np.uint8:
        raise ValueError(f"frame buffer must be uint8[{h}, {w}, 3], got {out.dtype}{list(out.shape)}")
    _draw(km, node_xy, node_parent, node_ids, float(robot_xy[0]), float(robot_xy[1]), float(heading), out)
    return out


def render_world(obstacles: np.ndarray, start: tuple[float, float]) -> np.ndarray:
    """Ground-truth panel (the paper's Fig. 1 left): obstacles magenta, free gray, start red."""
    out = np.empty(obstacles.shape + (3,), dtype=np.uint8)
    out[:] = FREE
    out[obstacles > 0] = KNOWN_OBSTACLE
    sx, sy = (int(np.floor(v + 0.5)) for v in start)
    yy, xx = np.ogrid[: obstacles.shape[0], : obstacles.shape[1]]
    out[(xx - sx) ** 2 + (yy - sy) ** 2 <= ROBOT_RADIUS**2] = ROBOT
    return out
