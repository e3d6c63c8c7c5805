"""Seeded worlds: rectangles and spicy thin walls (docs/rules.md §1).

A world is a pure function of one integer seed and a :class:`WorldConfig`. The seed is split with
``numpy.random.SeedSequence`` into independent streams, so the world, the start, the RRT samples
and a random pruner's scores never share draws, and the world of seed ``s`` is the same whatever
pruner later explores it (paired comparisons, common random numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from graphsparse_cli.config import Rules, WorldConfig

# Stream indices of SeedSequence(seed).spawn(...). Fixed forever: changing them changes every world.
# A new stream goes at the end (spawn's children are keyed by their index, so the others stay).
# STREAM_TIES: the fresh tie order of the patch rule (tie_order = fresh).
STREAM_WORLD, STREAM_TREE, STREAM_PRUNER, STREAM_AGENT, STREAM_TIES = 0, 1, 2, 3, 4
N_STREAMS = 5


def episode_streams(seed: int) -> list[np.random.SeedSequence]:
    """The independent seed sequences of one episode seed, indexed by the ``STREAM_*`` constants."""
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    return np.random.SeedSequence(seed).spawn(N_STREAMS)


@dataclass(frozen=True)
class World:
    """Ground truth of one episode.

    Attributes
    ----------
    obstacles : uint8[H, W]
        1 where an obstacle pixel is, 0 where free; indexed ``[y, x]``.
    start : tuple[float, float]
        Robot start ``(x, y)`` in px (integer-valued).
    heading : float
        Initial heading in radians (fixed start: pi/4; random start: uniform in [0, 2 pi)).
    seed : int
        The world seed it was made from.
    rectangles : int64[n, 4]
        The obstacles (rectangles or walls) as drawn (x, y, width, height), before clipping, the
        closing and the start clearing.
    """

    obstacles: np.ndarray
    start: tuple[float, float]
    heading: float
    seed: int
    rectangles: np.ndarray

    @property
    def free_pixels(self) -> int:
        return int(self.obstacles.size - int(self.obstacles.sum()))


def make_world(seed: int, config: WorldConfig | None = None, rules: Rules | None = None) -> World:
    """Generate the world of ``seed`` (docs/rules.md §1) under ``rules`` (its start rule and clearing).

    Rectangle classes (low / mid / high): a uniform integer count in the class's inclusive range,
    top-left corners uniform in ``[corner_min, size)^2``, widths and heights uniform integers in
    ``[extent_min, extent_max)``, clipped at the border. Spicy: thin walls (:func:`spicy_walls`).
    Start ``fixed``: the authors' point and heading, obstacle pixels at distance < clearing from
    it cleared; ``random``: a uniform integer point in ``[start_min, start_max]^2`` and a uniform
    heading (drawn after the obstacles), pixels at distance <= clearing cleared. Distances are
    Euclidean between pixel centres.
    """
    config = config or WorldConfig()
    rules = rules or Rules()
    rng = np.random.default_rng(episode_streams(seed)[STREAM_WORLD])
    size = config.size
    if config.world_class == "spicy":
        grid, rectangles = spicy_walls(rng, config)
    else:
        grid, rectangles = _rectangles(rng, config)
    if rules.start == "fixed":
        sx, sy = config.fixed_start
        heading = float(config.fixed_heading)
    else:
        sx, sy = (int(v) for v in rng.integers(config.start_min, config.start_max + 1, size=2))
        heading = float(rng.uniform(0.0, 2.0 * np.pi))
    ys, xs = np.mgrid[0:size, 0:size]
    d2 = (xs - sx) ** 2 + (ys - sy) ** 2
    r2 = rules.start_clearing**2
    grid[(d2 < r2) if rules.start == "fixed" else (d2 <= r2)] = 0
    return World(grid, (float(sx), float(sy)), heading, seed, rectangles)


def _rectangles(rng: np.random.Generator, config: WorldConfig) -> tuple[np.ndarray, np.ndarray]:
    size = config.size
    grid = np.zeros((size, size), dtype=np.uint8)
    lo, hi = config.obstacle_count_range
    count = int(rng.integers(lo, hi + 1))
    corners = rng.integers(config.corner_min, size, size=(count, 2))
    extents = rng.integers(config.extent_min, config.extent_max, size=(count, 2))
    for (x, y), (w, h) in zip(corners, extents):
        grid[y : min(y + h, size), x : min(x + w, size)] = 1
    return grid, np.concatenate([corners, extents], axis=1).astype(np.int64)


def wall_length(u: float) -> int:
    """Length in px of a spicy wall from ``u`` ~ U(-0.15, 0.15): 6 + floor(84 clamp(0.15 + u, 0, 1))."""
    return 6 + int(math.floor(84.0 * min(max(0.15 + u, 0.0), 1.0)))


def spicy_walls(rng: np.random.Generator, config: WorldConfig) -> tuple[np.ndarray, np.ndarray]:
    """The ``dense`` (authors' "spicy") world of docs/rules.md §1: thin walls, then a closing.

    Each wall is horizontal or vertical (p = 1/2), ``wall_thickness`` (2) px thick and
    :func:`wall_length` long, its top-left corner uniform over ``[0, size - w) x [0, size - h)``.
    Walls are added until at least ``wall_fraction`` (15 %) of the cells are obstacle, each cell
    counted once, or ``max_walls`` were drawn. Then a morphological closing with a
    ``closing_size`` (5 x 5) square: dilation with the outside of the map free, erosion with the
    outside obstacle; the cells it adds become obstacle. Returns the grid and the walls
    (x, y, w, h) as drawn.
    """
    size = config.size
    grid = np.zeros((size, size), dtype=np.uint8)
    goal = int(math.ceil(config.wall_fraction * size * size))
    filled = 0
    walls = []
    while filled < goal and len(walls) < config.max_walls:
        horizontal = rng.random() < 0.5
        length = wall_length(float(rng.uniform(-0.15, 0.15)))
        w, h = (length, config.wall_thickness) if horizontal else (config.wall_thickness, length)
        x = int(rng.integers(0, size - w))
        y = int(rng.integers(0, size - h))
        block = grid[y : y + h, x : x + w]
        filled += int(block.size - block.sum())
        block[:] = 1
        walls.append((x, y, w, h))
    kernel = np.ones((config.closing_size, config.closing_size), dtype=np.uint8)
    dilated = cv2.dilate(grid, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    closed = cv2.erode(dilated, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=1)
    return grid | closed, np.array(walls, dtype=np.int64).reshape(-1, 4)
