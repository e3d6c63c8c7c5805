"""Typed, frozen configuration, one dataclass per concern (docs/rules.md §1-5).

Every value the paper or the authors' code fixes is a default here; values they leave to us ("our rule") are
marked as such. Configs validate themselves in ``__post_init__`` and raise ``ValueError`` with a
message that says what is accepted, which the CLI turns into a one-line error with exit code 2.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import typing
from dataclasses import asdict, dataclass, field, fields, replace
from enum import Enum


class Density(str, Enum):
    """Obstacle density of a world (docs/rules.md §1): the paper's names, plus ``open`` (v1's sparse)."""

    sparse = "sparse"
    moderate = "moderate"
    dense = "dense"
    open = "open"


#: The side of a patch in px: the agent's tokenizer cuts the state into these patches, and every
#: patch-wise pruning rule splits the budget over them (10 x 10 patches on a 250 px map).
PATCH_SIZE = 25

#: Densities in the order of every table and figure.
DENSITY_ORDER: tuple[str, ...] = tuple(d.value for d in Density)
#: density -> its rank in :data:`DENSITY_ORDER`.
DENSITY_RANK: dict[str, int] = {d: i for i, d in enumerate(DENSITY_ORDER)}

#: The authors' clutter class of each density (docs/rules.md §1, both profiles).
WORLD_CLASS: dict[Density, str] = {
    Density.sparse: "mid",
    Density.moderate: "high",
    Density.dense: "spicy",
    Density.open: "low",
}

#: Rectangle count range per rectangle class, inclusive on both ends (docs/rules.md §1).
OBSTACLE_COUNTS: dict[str, tuple[int, int]] = {"low": (7, 9), "mid": (20, 39), "high": (50, 56)}


#: Accepted values of the rule fields that take a name (the first is the [paper] value).
RULE_CHOICES: dict[str, tuple[str, ...]] = {
    "start": ("fixed", "random"),
    "ray": ("authors", "bresenham"),
    "known_obstacles": ("touch", "first_hit"),
    "reported_coverage": ("gain", "final"),
    "disks": ("authors", "euclidean"),
    "bounds": ("authors", "centres"),
    "invalidation": ("subtree", "reparent"),
    "candidate_order": ("hash", "newest"),
    "corridor": ("authors", "2px"),
    "fallback_target": ("farthest", "nearest"),
    "fallback_path": ("authors", "lca"),
    "travel": ("authors", "substep"),
    "budget": ("counter", "separate"),
    "random_scope": ("global", "patch"),
    "patch_count": ("floor", "largest_remainder"),
    "tie_order": ("persistent", "fresh"),
}


@dataclass(frozen=True)
class Rules:
    """The implementation rules in which the authors' two code revisions differ (docs/rules.md §0).

    One field per rule; a *profile* is a named bundle of field values (:data:`PROFILES`):
    ``paper`` is the later revision (commit c7232a2, whose reward and hyperparameters are the
    paper's), ``clean`` the first upload as this project's v1 had it. Each layer reads only its own
    fields, once, when it is built (the world its start rule, the known map its ray, disks and
    clearance, the explorer its travel and candidate order, the episode its budget), so no hot
    loop tests a profile. ``--set sim.<field>=<value>`` overrides one field for an ablation.

    World (docs/rules.md §1): ``start`` fixed (132, 36), heading pi/4, obstacles at distance < clearing
    cleared / random point and heading, cleared at distance <= clearing; ``start_clearing`` px.
    Sensing (docs/rules.md §2): ``ray`` the authors' f32 DDA line from the truncated robot pixel /
    Bresenham from the rounded one; ``known_obstacles`` touch (8-adjacent to an observed free
    pixel, or 2-3 px from one along an axis) / the first pixel a ray hits; ``initial_scan`` ten
    36 deg turns before the first timestep; ``reported_coverage`` (the ``coverage_pct`` column)
    the gain over the initial coverage / the final coverage.
    Tree (docs/rules.md §3): ``node_clearance`` px; ``disks`` lopsided (offsets -r..r-1) / Euclidean;
    ``bounds`` samples in [0, W), nodes need 0 < x < W, pixels by truncation / samples and
    nodes within the pixel centres' range, pixels by rounding; ``first_step_skips_reach`` the
    first step's 50 nodes need no explored pixel near; ``invalidation`` deletes the subtree /
    re-parents the children.
    Explorer (docs/rules.md §4): ``reanchor`` attach the robot's position to the tree each step;
    ``visited_exclusion`` never choose a node the robot ended a move on; ``candidate_order``
    per-episode salted hash of the node id / newest first; ``corridor`` the authors' line of
    width 2 / a 2 px corridor; ``fallback_target`` farthest / nearest frontier node;
    ``fallback_path`` the authors' path (half paths to the root kept where the line of sight
    breaks, joined after their last common node: mostly via the root; a goto to every node) /
    the tree path via the lowest common ancestor with corner cutting;
    ``travel`` the authors' 3 px tries with wiggle retries / 1 px sub-steps; ``walk_off`` the
    map border does not stop the robot.
    Episode (docs/rules.md §5): ``budget`` one counter of 1 + attempts per step against lambda / moves and
    growth attempts apart; ``random_scope`` the random pruner ranks the whole tree / patch-wise;
    ``patch_count`` how many nodes a patch of a patch-wise pruner deletes: floor(pf * n_p) with
    pf = lambda_f * growth / alive nodes in float32, remainders dropped (the authors' learned
    arm) / the budget split by largest remainder, exactly floor(B) in all; ``tie_order`` equal
    scores in a patch go by a fixed per-node order for the episode (the explorer's hash order,
    the node it would try last first) / by a fresh uniform draw at every decision.
    ``preloop_step``: one explorer step before the first timestep, unpruned, counted in the
    budget (the authors' evaluation loop).
    ``timeout_model``: opt-in (false in both profiles): end the episode where the authors' 30 s
    timeout would, by a cost model of their loops (:mod:`graphsparse_cli.explore.cost`); every
    row carries the modelled times either way.
    """

    start: str = "fixed"
    start_clearing: float = 21.0
    ray: str = "authors"
    known_obstacles: str = "touch"
    initial_scan: bool = True
    reported_coverage: str = "gain"
    node_clearance: int = 2
    disks: str = "authors"
    bounds: str = "authors"
    first_step_skips_reach: bool = True
    invalidation: str = "subtree"
    reanchor: bool = True
    visited_exclusion: bool = True
    candidate_order: str = "hash"
    corridor: str = "authors"
    fallback_target: str = "farthest"
    fallback_path: str = "authors"
    travel: str = "authors"
    walk_off: bool = True
    budget: str = "counter"
    random_scope: str = "global"
    patch_count: str = "floor"
    tie_order: str = "persistent"
    preloop_step: bool = True
    timeout_model: bool = False

    def __post_init__(self) -> None:
        types = rule_types()
        for f in fields(self):
            value = getattr(self, f.name)
            where = f"sim.{f.name}"
            if f.name in RULE_CHOICES:
                if value not in RULE_CHOICES[f.name]:
                    raise ValueError(f"{where} takes one of {', '.join(RULE_CHOICES[f.name])}, got {value!r}")
            elif types[f.name] is bool and not isinstance(value, bool):
                raise ValueError(f"{where} takes true or false, got {value!r}")
        clearance = self.node_clearance
        if isinstance(clearance, bool) or not isinstance(clearance, int) or not 0 <= clearance <= 20:
            raise ValueError(f"sim.node_clearance takes an integer in 0..20 px, got {self.node_clearance!r}")
        if not (isinstance(self.start_clearing, (int, float)) and 0 <= self.start_clearing <= 250):
            raise ValueError(f"sim.start_clearing takes a number of px in [0, 250], got {self.start_clearing!r}")

    def label(self) -> str:
        """The profile's name, plus every field that differs from it (``paper+walk_off=false``)."""
        base = self.profile()
        changed = [f"{k}={_text(v)}" for k, v in asdict(self).items() if v != getattr(PROFILES[base], k)]
        return base + ("+" + ",".join(changed) if changed else "")

    def profile(self) -> str:
        """The profile this bundle is, or is nearest to (fewest fields changed; paper on ties)."""
        def distance(name: str) -> int:
            return sum(v != getattr(PROFILES[name], k) for k, v in asdict(self).items())
        return min(PROFILES, key=distance)

    def override(self, changes: dict[str, object]) -> "Rules":
        """These rules with ``changes`` (field -> value or ``--set`` text) applied, validated."""
        names = {f.name: f for f in fields(self)}
        typed = {}
        for key, value in changes.items():
            if key not in names:
                raise ValueError(f"unknown setting sim.{key}; accepted: {', '.join(sorted(names))}")
            typed[key] = _coerce_rule(key, getattr(self, key), value)
        return replace(self, **typed)


@functools.cache
def rule_types() -> dict[str, type]:
    """Rule field -> its type (bool, int, float or str), resolved from the annotations."""
    return typing.get_type_hints(Rules)


def _text(value: object) -> str:
    return str(value).lower() if isinstance(value, bool) or value is None else str(value)


def _coerce_rule(key: str, current: object, value: object) -> object:
    """A ``--set`` string or TOML value converted to the type of rule ``key``."""
    text = str(value).strip().lower() if not isinstance(value, (bool, int, float)) else value
    if isinstance(current, bool):
        if isinstance(text, bool):
            return text
        if text in ("true", "1", "yes", "on"):
            return True
        if text in ("false", "0", "no", "off"):
            return False
        raise ValueError(f"sim.{key} takes true or false, got {value!r}")
    if isinstance(current, float):
        if isinstance(text, bool):
            raise ValueError(f"sim.{key} takes a number, got {value!r}")
        try:
            return float(text)
        except (TypeError, ValueError):
            raise ValueError(f"sim.{key} takes a number, got {value!r}") from None
    if isinstance(current, int):
        try:
            number = float(text)
        except (TypeError, ValueError):
            raise ValueError(f"sim.{key} takes an integer, got {value!r}") from None
        if isinstance(text, bool) or number != int(number):
            raise ValueError(f"sim.{key} takes an integer, got {value!r}")
        return int(number)
    return str(text)


#: World seeds: training worlds are drawn in [TRAIN_SEED_BASE, TRAIN_SEED_END), validation
#: worlds are VALIDATION_SEED_BASE + i; both far above the seeds eval and sweep use (0 .. n - 1).
TRAIN_SEED_BASE = 1 << 40
TRAIN_SEED_END = 1 << 62
VALIDATION_SEED_BASE = 1 << 36


#: The rule profiles (docs/rules.md §0): ``paper`` (the default: the authors' later revision, as
#: Table I was made), ``clean`` (= v1 behaviour) and ``fair`` (``paper`` with every pruner
#: deleting exactly the budget: a difference between pruners is a difference of choice).
PROFILES: dict[str, Rules] = {}
PROFILES["paper"] = Rules()
PROFILES["clean"] = Rules(
    start="random", start_clearing=40.0, ray="bresenham", known_obstacles="first_hit", initial_scan=False,
    reported_coverage="final", node_clearance=5, disks="euclidean", bounds="centres", first_step_skips_reach=False,
    invalidation="reparent", reanchor=False, visited_exclusion=False, candidate_order="newest", corridor="2px",
    fallback_target="nearest", fallback_path="lca", travel="substep", walk_off=False, budget="separate", random_scope="patch",
    patch_count="largest_remainder", tie_order="fresh", preloop_step=False, timeout_model=False,
)  # fmt: skip
PROFILES["fair"] = replace(PROFILES["paper"], patch_count="largest_remainder")


#: The last release that reads the retired formats: rules saved without every field of
#: :class:`Rules` (training configs and checkpoints written before the patch count and the tie
#: order existed), agents of the v1 actor or the RGB state (:mod:`graphsparse_cli.agent.config`).
RETIRED_IN = "0.1.0"


class RetiredError(ValueError):
    """Saved data of a format this release no longer reads (the message says which release does)."""


def retired(what: str) -> RetiredError:
    """The error for saved data holding ``what``, a retired format: it names the last release that reads it."""
    return RetiredError(f"{what}, which graphsparse {RETIRED_IN} is the last release to read")


def rules_from_dict(d: dict | None) -> Rules:
    """Rules saved as a dict (a training run's config, a checkpoint's); :class:`RetiredError`
    when there are none (saved before the rule profiles existed) or a field is missing (saved
    before the field existed): graphsparse :data:`RETIRED_IN` is the last release that reads them."""
    if d is None:
        raise retired("no rules (older than the rule profiles)")
    missing = [name for name in rule_types() if name not in d]
    if missing:
        raise retired(f"rules without {', '.join(missing)}")
    return Rules(**d)


def field_changes(profile: str, to: str) -> list[tuple[str, object]]:
    """(field, value of ``to``) for every rule field in which profile ``profile`` differs from
    profile ``to``, in field order: the single-field variants of the ablation and the rule
    combination checks."""
    base, other = asdict(PROFILES[profile]), asdict(PROFILES[to])
    return [(k, other[k]) for k in base if base[k] != other[k]]


def make_rules(profile: str = "paper", sets: dict[str, object] | None = None) -> Rules:
    """The rules of ``profile`` with ``sets`` (field -> value) applied; ValueError names what is accepted."""
    if profile not in PROFILES:
        raise ValueError(f"unknown rules profile {profile!r}; accepted: {', '.join(PROFILES)}")
    return PROFILES[profile].override(sets or {})


def parse_sim_sets(items: list[str]) -> dict[str, str]:
    """``["sim.node_clearance=5", ...]`` -> ``{"node_clearance": "5"}``; ValueError if malformed."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or section != "sim" or not name:
            raise ValueError(f"--set takes sim.field=value (fields: {', '.join(f.name for f in fields(Rules))}), got {item!r}")
        out[name] = value.strip()
    return out


@dataclass(frozen=True)
class WorldConfig:
    """World generation (docs/rules.md §1): a 250 x 250 grid of axis-aligned rectangles."""

    density: Density = Density.dense
    size: int = 250
    corner_min: int = 30  # top-left corner x, y uniform in [corner_min, size)
    extent_min: int = 3  # width, height uniform integers in [extent_min, extent_max)
    extent_max: int = 30
    start_min: int = 10  # random start: uniform integer point in [start_min, start_max]^2
    start_max: int = 240
    fixed_start: tuple[int, int] = (132, 36)  # the authors' start (x, y) and heading
    fixed_heading: float = math.pi / 4
    wall_thickness: int = 2  # spicy walls (docs/rules.md §1)
    wall_fraction: float = 0.15  # walls are added until this fraction of cells is obstacle
    max_walls: int = 5000
    closing_size: int = 5  # morphological closing with a square of this side

    def __post_init__(self) -> None:
        if not isinstance(self.density, Density):
            try:
                object.__setattr__(self, "density", Density(self.density))
            except ValueError:
                raise ValueError(
                    f"unknown density {self.density!r}; accepted: {', '.join(d.value for d in Density)}"
                ) from None
        if self.size < 50:
            raise ValueError(f"world size must be >= 50 px, got {self.size}")

    @property
    def world_class(self) -> str:
        return WORLD_CLASS[self.density]

    @property
    def obstacle_count_range(self) -> tuple[int, int]:
        return OBSTACLE_COUNTS[self.world_class]


@dataclass(frozen=True)
class SensorConfig:
    """Field of view (docs/rules.md §2)."""

    fov_radius: int = 21
    fov_half_angle_deg: float = 60.0
    collision_backoff: float = 2.0

    @property
    def cos_half_angle(self) -> float:
        return math.cos(math.radians(self.fov_half_angle_deg))


@dataclass(frozen=True)
class TreeConfig:
    """Global RRT (docs/rules.md §3)."""

    step: float = 1.0  # new node placed this far from its nearest node
    explored_reach: int = 7  # some observed free pixel within this many px of a node
    frontier_radius: int = 2  # frontier node: no observed free pixel within this many px
    max_tries_per_node: int = 1000  # our rule: the authors retry forever
    cell_size: int = 5  # spatial-index cell edge in px (our rule)
    initial_capacity: int = 4096


@dataclass(frozen=True)
class ExplorerConfig:
    """One explorer step (docs/rules.md §4)."""

    grow_per_move: int = 50
    grow_per_attempt: int = 25
    path_fallback_every: int = 5


@dataclass(frozen=True)
class EpisodeConfig:
    """Episode budgets and pruning (docs/rules.md §5)."""

    max_moves: int = 100  # lambda_M (with the one-counter budget: lambda)
    max_growth_attempts: int = 100  # lambda_R (separate budgets only)
    giveup_attempts: int = 5  # our rule, counter budget: a step past lambda gives up after this many
    max_step_attempts: int = 200  # our rule, counter budget: ... and any step after this many
    coverage_goal: float = 0.95
    prune_frac: float = 0.96  # lambda_f
    time_limit_s: float | None = None  # off by default; emulates the authors' ~60 s cut-off
    patch_size: int = PATCH_SIZE  # the tokenizer's patches, the same as the agent's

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

    rules: Rules = field(default_factory=Rules)
    world: WorldConfig = field(default_factory=WorldConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    tree: TreeConfig = field(default_factory=TreeConfig)
    explorer: ExplorerConfig = field(default_factory=ExplorerConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)

    def to_dict(self) -> dict:
        return json.loads(json.dumps(asdict(self), default=_enum_value))

    def rule_columns(self) -> dict[str, object]:
        """The columns every result row carries: the rules label and each rule field."""
        return {"rules": self.rules.label(), **{f"rule_{k}": v for k, v in asdict(self.rules).items()}}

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
    rules: Rules | str = "paper",
) -> SimConfig:
    """The config of the paper's experiments: lambda_M = lambda_R = ``moves`` unless told apart;
    ``rules`` a profile name or a :class:`Rules` bundle."""
    return SimConfig(
        rules=make_rules(rules) if isinstance(rules, str) else rules,
        world=WorldConfig(density=density),  # type: ignore[arg-type]
        episode=EpisodeConfig(
            max_moves=moves,
            max_growth_attempts=moves if growth_budget is None else growth_budget,
            prune_frac=prune_frac,
            time_limit_s=time_limit_s,
        ),
    )
