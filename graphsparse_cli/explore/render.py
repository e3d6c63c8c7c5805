"""Frames: the known map with the graph drawn over it (docs/rules.md §6 colours).

One renderer serves both the learned pruner's state and what people look at (PNG panels, MP4).
The frame is ``uint8[H, W, 3]`` in RGB: unknown black, observed free gray, known obstacle
magenta, the current field of view yellow, tree edges and nodes blue, the robot red (a disk of
radius 2 px, drawn last). The agent's state of the authors' later revision is one grayscale
channel, ``uint8[H, W, 1]`` (``state="gray"``): unknown 0, edge 40, node 80, explored 120, field
of view 160, known obstacle 200, robot 255 (docs/rules.md §6); one kernel draws both through a palette.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from graphsparse_cli.explore.tree import NONE
from graphsparse_cli.sim.geometry import line_cells, pixel_of
from graphsparse_cli.sim.knownmap import FREE_SEEN, OBSTACLE_KNOWN, KnownMap
from graphsparse_cli.sim.sensing import cast_fov

UNKNOWN = (0, 0, 0)
FREE = (128, 128, 128)
KNOWN_OBSTACLE = (255, 0, 255)
FOV = (255, 255, 0)
GRAPH = (0, 0, 255)
ROBOT = (255, 0, 0)
ROBOT_RADIUS = 2


#: The grayscale state of the authors' later revision (docs/rules.md §6), one channel.
GRAY_UNKNOWN, GRAY_EDGE, GRAY_NODE, GRAY_FREE, GRAY_FOV, GRAY_OBSTACLE, GRAY_ROBOT = 0, 40, 80, 120, 160, 200, 255
GRAY_LEVELS = (GRAY_UNKNOWN, GRAY_EDGE, GRAY_NODE, GRAY_FREE, GRAY_FOV, GRAY_OBSTACLE, GRAY_ROBOT)

# Palette rows (what is drawn), one column per channel.
P_UNKNOWN, P_FREE, P_OBSTACLE, P_FOV, P_EDGE, P_NODE, P_ROBOT = range(7)
PALETTES = {
    "rgb": np.array([UNKNOWN, FREE, KNOWN_OBSTACLE, FOV, GRAPH, GRAPH, ROBOT], dtype=np.uint8),
    "gray": np.array(
        [[GRAY_UNKNOWN], [GRAY_FREE], [GRAY_OBSTACLE], [GRAY_FOV], [GRAY_EDGE], [GRAY_NODE], [GRAY_ROBOT]], dtype=np.uint8
    ),
}
STATES = tuple(PALETTES)


def state_channels(state: str) -> int:
    """Channels of a state format: 3 for ``rgb`` (the first upload), 1 for ``gray`` (docs/rules.md §6)."""
    if state not in PALETTES:
        raise ValueError(f"unknown state format {state!r}; accepted: {', '.join(STATES)}")
    return PALETTES[state].shape[1]


@njit(cache=True, inline="always")
def _put(out, x, y, palette, k):
    h, w = out.shape[0], out.shape[1]
    if 0 <= x < w and 0 <= y < h:
        for c in range(out.shape[2]):
            out[y, x, c] = palette[k, c]


@njit(cache=True)
def _line(out, cells, x0, y0, x1, y1, palette):
    """Draw a tree edge; ``cells`` is scratch for its pixels."""
    for k in range(line_cells(x0, y0, x1, y1, cells)):
        _put(out, cells[k, 0], cells[k, 1], palette, P_EDGE)


def _colour_table(palette: np.ndarray) -> np.ndarray:
    """uint8[512, C]: the colour of a map pixel by ``fov * 256 + flags`` (flags uint8, fov 0 or
    1): a known obstacle over everything, then the field of view, then observed free, else unknown."""
    flags = np.arange(256, dtype=np.uint8)
    base = np.where(flags & OBSTACLE_KNOWN, P_OBSTACLE, np.where(flags & FREE_SEEN, P_FREE, P_UNKNOWN))
    seen = np.where(flags & OBSTACLE_KNOWN, P_OBSTACLE, P_FOV)
    return palette[np.concatenate([base, seen])]


#: :func:`_colour_table` of each palette.
COLOURS = {state: _colour_table(palette) for state, palette in PALETTES.items()}


@njit(cache=True)
def _draw(km, xy, parent, ids, rx, ry, heading, palette, colours, out):
    flags = km.flags
    fov = km.fov_buf
    h, w = flags.shape
    channels = out.shape[2]
    fov[:] = 0
    cast_fov(km, rx, ry, heading, False, True)
    for y in range(h):  # every pixel is inside: no bounds test (not through _put)
        for x in range(w):
            k = (fov[y, x] != 0) * 256 + flags[y, x]
            for c in range(channels):
                out[y, x, c] = colours[k, c]
    # The graph: the given (alive) node ids only, no scan of dead ids; edges first, then the
    # nodes over them (one colour for both in RGB, two levels in gray).
    cells = np.empty((h + w + 1, 2), dtype=np.int32)
    for k in range(ids.shape[0]):
        i = ids[k]
        p = parent[i]
        if p != NONE:
            _line(out, cells, pixel_of(xy[i, 0]), pixel_of(xy[i, 1]), pixel_of(xy[p, 0]), pixel_of(xy[p, 1]), palette)
    for k in range(ids.shape[0]):
        i = ids[k]
        _put(out, pixel_of(xy[i, 0]), pixel_of(xy[i, 1]), palette, P_NODE)
    px = pixel_of(rx)
    py = pixel_of(ry)
    for oy in range(-ROBOT_RADIUS, ROBOT_RADIUS + 1):
        for ox in range(-ROBOT_RADIUS, ROBOT_RADIUS + 1):
            if ox * ox + oy * oy <= ROBOT_RADIUS * ROBOT_RADIUS:
                _put(out, px + ox, py + oy, palette, P_ROBOT)


def render_frame(
    km: KnownMap, node_xy: np.ndarray, node_parent: np.ndarray, node_ids: np.ndarray,
    robot_xy: tuple[float, float], heading: float, out: np.ndarray | None = None, state: str = "rgb",
) -> np.ndarray:
    """Render the known map, the graph and the robot into ``out``: uint8[H, W, 3] in RGB, or
    uint8[H, W, 1] in the grayscale levels of docs/rules.md §6 with ``state="gray"``.

    The graph comes as arrays (the renderer knows no tree type): ``node_xy`` float64[cap, 2]
    and ``node_parent`` int32[cap] indexed by node id (-1: no parent), ``node_ids`` int32[n] the
    ids to draw, each with the edge to its parent."""
    h, w = km.flags.shape
    c = state_channels(state)
    if out is None:
        out = np.empty((h, w, c), dtype=np.uint8)
    elif out.shape != (h, w, c) or out.dtype != np.uint8:
        raise ValueError(f"{state} frame buffer must be uint8[{h}, {w}, {c}], got {out.dtype}{list(out.shape)}")
    rx, ry = float(robot_xy[0]), float(robot_xy[1])
    _draw(km, node_xy, node_parent, node_ids, rx, ry, float(heading), PALETTES[state], COLOURS[state], out)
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
