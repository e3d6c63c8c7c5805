"""Seeded rectangle worlds (SPEC 1).

A world is a pure function of one integer seed and a :class:`WorldConfig`. The seed is split with
``numpy.random.SeedSequence`` into independent streams, so the world, the start, the RRT samples
and a random pruner's scores never share draws, and the world of seed ``s`` is the same whatever
pruner later explores it (paired comparisons, common random numbers).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graphsparse_cli.config import WorldConfig

# Stream indices of SeedSequence(seed).spawn(...). Fixed forever: changing them changes every world.
STREAM_WORLD, STREAM_TREE, STREAM_PRUNER, STREAM_AGENT = 0, 1, 2, 3
N_STREAMS = 4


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
        Initial heading in radians (our rule: uniform in [0, 2 pi), SPEC is silent).
    seed : int
        The world seed it was made from.
    rectangles : int64[n, 4]
        The obstacles as drawn (x, y, width, height), before clipping and the start clearing.
    """

    obstacles: np.ndarray
    start: tuple[float, float]
    heading: float
    seed: int
    rectangles: np.ndarray

    @property
    def free_pixels(self) -> int:
        return int(self.obstacles.size - int(self.obstacles.sum()))


def make_world(seed: int, config: WorldConfig | None = None) -> World:
    """Generate the world of ``seed`` (SPEC 1).

    Obstacles are rectangles with top-left corner uniform in ``[corner_min, size)^2``, width and
    height uniform integers in ``[extent_min, extent_max)``, clipped at the border; their count is
    a uniform integer in the density's inclusive range. The start is a uniform integer point in
    ``[start_min, start_max]^2`` and every obstacle pixel within ``start_clearing`` px of it
    (Euclidean, pixel centres) is cleared.
    """
    config = config or WorldConfig()
    rng = np.random.default_rng(episode_streams(seed)[STREAM_WORLD])
    size = config.size
    grid = np.zeros((size, size), dtype=np.uint8)
    lo, hi = config.obstacle_count_range
    count = int(rng.integers(lo, hi + 1))
    corners = rng.integers(config.corner_min, size, size=(count, 2))
    extents = rng.integers(config.extent_min, config.extent_max, size=(count, 2))
    for (x, y), (w, h) in zip(corners, extents):
        grid[y : min(y + h, size), x : min(x + w, size)] = 1
    sx, sy = (int(v) for v in rng.integers(config.start_min, config.start_max + 1, size=2))
    heading = float(rng.uniform(0.0, 2.0 * np.pi))
    ys, xs = np.mgrid[0:size, 0:size]
    grid[(xs - sx) ** 2 + (ys - sy) ** 2 <= config.start_clearing**2] = 0
    rectangles = np.concatenate([corners, extents], axis=1).astype(np.int64)
    return World(grid, (float(sx), float(sy)), heading, seed, rectangles)
