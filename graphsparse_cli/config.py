"""Typed, frozen configuration, one dataclass per concern (SPEC sections 1-5).

Every value the paper or SPEC fixes is a default here; values SPEC leaves to us ("our rule") are
marked as such. Configs validate themselves in ``__post_init__`` and raise ``ValueError`` with a
message that says what is accepted, which the CLI turns into a one-line error with exit code 2.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from enum import Enum


class Density(str, Enum):
    """Obstacle density of a world (SPEC 1)."""

    sparse = "sparse"
    moderate = "moderate"
    dense = "dense"


#: Obstacle count range per density, inclusive on both ends (SPEC 1 table).
OBSTACLE_COUNTS: dict[Density, tuple[int, int]] = {
    Density.sparse: (7, 9),
    Density.moderate: (20, 39),
    Density.dense: (42, 56),
}


@dataclass(frozen=True)
class WorldConfig:
    """World generation (SPEC 1): a 250 x 250 grid of axis-aligned rectangles."""

    density: Density = Density.dense
    size: int = 250
    corner_min: int = 30  # top-left corner x, y uniform in [corner_min, size)
    extent_min: int = 3  # width, height uniform integers in [extent_min, extent_max)
    extent_max: int = 30
    start_min: int = 10  # start uniform integer point in [start_min, start_max]^2
    start_max: int = 240
    start_clearing: float = 40.0  # obstacle pixels within this radius of the start are removed

    def __post_init__(self) -> None:
        if not isinstance(self.density, Density):
            try:
                object.__setattr__(self, "density", Density(self.density))
            except ValueError:
                raise ValueError(
                    f"unknown density {self.density!r}; accepted: sparse, moderate, dense"
                ) from None
        if self.size < 50:
            raise ValueError(f"world size must be >= 50 px, got {self.size}")

    @property
    def obstacle_count_range(self) -> tuple[int, int]:
        return OBSTACLE_COUNTS[self.density]


@dataclass(frozen=True)
class SensorConfig:
    """Field of view (SPEC 2)."""

    fov_radius: int = 21
    fov_half_angle_deg: float = 60.0
    collision_backoff: float = 2.0

    @property
    def cos_half_angle(self) -> float:
        return math.cos(math.radians(self.fov_half_angle_deg))


@dataclass(frozen=True)
class TreeConfig:
    """Global RRT (SPEC 3)."""

    step: float = 1.0  # new node placed this far from its nearest node
    obstacle_clearance: int = 5  # no known obstacle within this many px of a node
    explored_reach: int = 7  # some observed free pixel within this many px of a node
    frontier_radius: int = 2  # frontier node: no observed free pixel within this many px
    max_tries_per_node: int = 1000  # our rule: the authors retry forever
    cell_size: int = 5  # spatial-index cell edge in px (our rule)
    initial_capacity: int = 4096


@dataclass(frozen=True)
class ExplorerConfig:
    """One explorer step (SPEC 4)."""

    grow_per_move: int = 50
    grow_per_attempt: int = 25
    path_fallback_every: int = 5


@dataclass(frozen=True)
class EpisodeConfig:
    """Episode budgets and pruning (SPEC 5)."""

    max_moves: int = 100  # lambda_M
    max_growth_attempts: int = 100  # lambda_R
    coverage_goal: float = 0.95
    prune_frac: float = 0.96  # lambda_f
    time_limit_s: float | None = None  # off by default; emulates the authors' ~60 s cut-off
    patch_size: int = 25  # the tokenizer's patches: 10 x 10 on a 250 px map

    def __post_init__(self) -> None:
        if self.max_moves <= 0:
            raise ValueError(f"moves must be a positive integer, got {self.max_moves}")
        if self.max_growth_attempts <= 0:
            raise ValueError(
                f"growth budget must be a positive integer, got {self.max_growth_attempts}"
            )
        if not 0.0 <= self.prune_frac < 1.0:  # also rejects NaN
            raise ValueError(f"prune fraction must be in [0, 1), got {self.prune_frac}")
        if self.time_limit_s is not None and not (math.isfinite(self.time_limit_s) and self.time_limit_s > 0):
            raise ValueError(f"time limit must be a finite number of seconds > 0, got {self.time_limit_s}")
        if not 0.0 < self.coverage_goal <= 1.0:
            raise ValueError(f"coverage goal must be in (0, 1], got {self.coverage_goal}")


@dataclass(frozen=True)
class SimConfig:
    """Everything one episode needs, bundled; hashed into run ids."""

    world: WorldConfig = field(default_factory=WorldConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    tree: TreeConfig = field(default_factory=TreeConfig)
    explorer: ExplorerConfig = field(default_factory=ExplorerConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)

    def to_dict(self) -> dict:
        return json.loads(json.dumps(asdict(self), default=_enum_value))

    def digest(self) -> str:
        """Short stable hash of the resolved config (part of every run id)."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:8]


def _enum_value(obj: object) -> object:
    if isinstance(obj, Enum):
        return obj.value
    raise TypeError(f"not serialisable: {obj!r}")


def make_sim_config(
    density: Density | str = Density.dense,
    moves: int = 100,
    growth_budget: int | None = None,
    prune_frac: float = 0.96,
    time_limit_s: float | None = None,
) -> SimConfig:
    """The config of the paper's experiments: lambda_M = lambda_R = ``moves`` unless told apart."""
    return SimConfig(
        world=WorldConfig(density=density),  # type: ignore[arg-type]
        episode=EpisodeConfig(
            max_moves=moves,
            max_growth_attempts=moves if growth_budget is None else growth_budget,
            prune_frac=prune_frac,
            time_limit_s=time_limit_s,
        ),
    )
