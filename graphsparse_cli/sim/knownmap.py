"""The robot's known map (docs/rules.md §2, §3): its bit flags, rule modes and counters.

All map state lives in one ``uint8[H, W]`` array of bit flags, indexed ``[y, x]``. Besides the
ground truth and what is known, it carries the dilated masks that the tree needs, kept up to date
incrementally whenever a pixel becomes known (:mod:`graphsparse_cli.sim.sensing`), so that every
tree rule is one lookup:

- ``NEAR_OBSTACLE``: a known obstacle within the node clearance (``node_clearance``: 2 px under
  the default ``paper`` rules, 5 px under ``clean``; docs/rules.md §3, invalidation)
- ``NEAR_EXPLORED``: an observed free pixel within ``explored_reach`` (7) px (docs/rules.md §3)
- ``NEAR_FREE``: an observed free pixel within ``frontier_radius`` (2) px (not a frontier)
- ``CORRIDOR``: a known obstacle within 1 px, i.e. inside a 2 px wide corridor (the line of
  sight of the ``clean`` corridor rule; ``paper`` tests the authors' line against
  ``OBSTACLE_KNOWN`` instead)

The first three disks are the authors' lopsided ones under ``paper`` (offsets -r..r-1 on each
axis) and Euclidean under ``clean`` (the ``disks`` rule); distances are between pixel centres.
The pixel rules, disks and lines are in :mod:`graphsparse_cli.sim.geometry`, the collision and
line-of-sight tests in :mod:`graphsparse_cli.sim.collision`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from graphsparse_cli.config import Rules, SensorConfig, TreeConfig
from graphsparse_cli.sim.geometry import disk_offsets, ray_table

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
