"""``gsparse sweep``: named grids of (config, pruner, episode) units, resumable.

A grid is a list of configurations (density, moves, episodes) and a list of pruners. Episode
``i`` of every pruner of a configuration runs on world seed ``seed + i`` (paired). Units go to an
:class:`~graphsparse_cli.experiments.evaluate.Executor` (local processes by default) and every
finished episode is written to the dataset folder as it arrives, under this run's own file
names, so two sweeps never write the same file.

Resuming: before it starts, a sweep reads the ``(config_hash, pruner, checkpoint, seed)`` of
every episode row already in the folder and skips those units; a sweep killed part-way and started again
finishes exactly the rest. The config hash covers every simulation setting (budgets, prune
fraction, time limit), so changing any of them starts new cells instead of mixing them. Rows of
configurations that are not in the grid (another grid's, or other rules) are kept and never
rerun; ``gsparse sweep`` says how many there are before it runs anything. A lock file keeps a
second sweep out of a folder while one is writing to it.

Grids (docs/rules.md §7):

- ``table1``: sparse / moderate / dense at 100 moves with n = 500, dense at 1000 and 2000 moves
  with n = 100; pruners none, random, sticky, frontier, learned.
- ``speedup``: sparse / moderate / dense x 100, 500, 1000, 2000 moves, n = 20; none, random,
  sticky, frontier, learned (Fig. 4 is none / learned; the others show what pruning alone saves).
- ``fig4``: the ``speedup`` grid's cells with none and learned only, the rows of Fig. 4. The
  plan's order (config-major, then episode, then pruner) hands out none and learned of one world
  one after the other, so a run of this grid times both arms of every world in the same run,
  interleaved on the same workers; Fig. 4 compares only such pairs
  (:func:`~graphsparse_cli.experiments.speedup.speedup_grid`). Run it into a folder of its own:
  in a folder that already holds none or learned rows of these cells, resuming skips them and
  the arms of a world end up in different runs.
- ``ablation`` (beyond the paper): the ``paper`` profile and, for every rule field, the
  profile with that one field set to its ``clean`` value (leave-one-out), on sparse / moderate /
  dense at 100 moves (n = 100) and dense at 1000 moves (n = 30), none and random, paired.
  ``gsparse report`` turns it into ``ablation.md`` and a figure of each rule's effect.
- a TOML file::

      pruners = ["none", "random"]
      seed = 0                      # optional, default 0
      [[config]]
      density = "dense"
      moves = 100
      episodes = 50
      growth_budget = 100           # optional, default = moves
      rules = "paper"               # optional, default: the sweep's --rules
      set = { node_clearance = 5 }  # optional rule fields over that profile

``--rules`` / ``--set`` of the command apply to every cell that does not name its own.
"""

from __future__ import annotations

import fcntl
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import polars as pl

from graphsparse_cli.config import PROFILES, Rules, SimConfig, field_changes, make_rules, make_sim_config
from graphsparse_cli.experiments.evaluate import EvalOutcome, Executor, Unit, run_units
from graphsparse_cli.experiments.pruners import PRUNERS
from graphsparse_cli.experiments.results import new_run_id


class GridError(ValueError):
    """A grid that cannot be run; the message says what is accepted."""


@dataclass(frozen=True)
class Cell:
    """One configuration of a grid."""

    density: str
    moves: int
    episodes: int
    growth_budget: int | None = None
    rules: str | None = None  # None: the sweep's --rules
    sets: tuple[tuple[str, object], ...] = ()  # rule fields over the profile (--set)


@dataclass(frozen=True)
class Grid:
    name: str
    cells: tuple[Cell, ...]
    pruners: tuple[str, ...]
    seed: int = 0
    #: The TOML file as the user named it; empty for a built-in grid.
    source: str = field(default="", compare=False)

    def where(self, k: int) -> str:
        """Cell ``k`` (from 0) as the user wrote it: ``config 3 of grid.toml``, ``config 3 of grid ablation``."""
        return f"config {k + 1} of {self.source or f'grid {self.name}'}"


#: The cells of Fig. 4: three densities x four horizons, n = 20.
SPEEDUP_CELLS = tuple(Cell(d, m, 20) for d in ("sparse", "moderate", "dense") for m in (100, 500, 1000, 2000))

GRIDS: dict[str, Grid] = {
    "table1": Grid(
        "table1",
        (
            Cell("sparse", 100, 500),
            Cell("moderate", 100, 500),
            Cell("dense", 100, 500),
            Cell("dense", 1000, 100),
            Cell("dense", 2000, 100),
        ),
        ("none", "random", "sticky", "frontier", "learned"),
    ),
    "speedup": Grid("speedup", SPEEDUP_CELLS, ("none", "random", "sticky", "frontier", "learned")),
    "fig4": Grid("fig4", SPEEDUP_CELLS, ("none", "learned")),
}


def _ablation() -> Grid:
    cells = [("sparse", 100, 100), ("moderate", 100, 100), ("dense", 100, 100), ("dense", 1000, 30)]
    variants: list[tuple[tuple[str, object], ...]] = [()]
    variants += [(change,) for change in field_changes("paper", "clean")]
    return Grid(
        "ablation",
        tuple(Cell(d, m, n, None, "paper", v) for v in variants for d, m, n in cells),
        ("none", "random"),
    )


GRIDS["ablation"] = _ablation()

#: Pruners a grid may name; those not installed yet (``learned`` before its issue) are left out.
_CELL_KEYS = {"density": str, "moves": int, "episodes": int, "growth_budget": int, "rules": str, "set": dict}
MAX_SEED = 2**63 - 1


def _typed(value: object, kind: type, where: str) -> object:
    if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise GridError(f"{where} must be an integer, got {value!r}")
    if kind is str and not isinstance(value, str):
        raise GridError(f"{where} must be a string, got {value!r}")
    if kind is dict and not isinstance(value, dict):
        raise GridError(f"{where} must be a table of rule fields, e.g. {{ node_clearance = 5 }}, got {value!r}")
    return value


def load_grid(spec: str) -> Grid:
    """A named grid, or one read from a TOML file (see the module docstring); every key and
    value is checked, so a typo fails here instead of running something else."""
    if spec in GRIDS:
        return GRIDS[spec]
    path = Path(spec)
    if not path.is_file():
        raise GridError(f"unknown grid {spec!r}; accepted: {', '.join(GRIDS)} or a TOML file")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise GridError(f"grid file {path} is not valid TOML: {err}") from None
    unknown = set(data) - {"pruners", "seed", "config"}
    if unknown:
        raise GridError(f"grid file {path}: unknown keys {sorted(unknown)}; accepted: pruners, seed, config")
    pruners = data.get("pruners")
    if not isinstance(pruners, list) or not pruners or any(p not in PRUNERS for p in pruners):
        raise GridError(f"grid file {path}: pruners must be a non-empty list of {', '.join(PRUNERS)}")
    seed = _typed(data.get("seed", 0), int, f"grid file {path}: seed")
    configs = data.get("config")
    if not isinstance(configs, list) or not configs:
        raise GridError(f"grid file {path}: needs at least one [[config]] table with density, moves, episodes")
    cells = []
    for k, table in enumerate(configs):
        where = f"grid file {path}: config {k + 1}"
        if not isinstance(table, dict) or set(table) - set(_CELL_KEYS) or not {"density", "moves", "episodes"} <= set(table):
            raise GridError(f"{where}: keys must be density, moves, episodes and optionally growth_budget, rules, set")
        values = {key: _typed(v, _CELL_KEYS[key], f"{where}: {key}") for key, v in table.items()}
        sets = tuple(sorted(values.pop("set", {}).items()))
        cells.append(Cell(**values, sets=sets))
    return Grid(path.stem, tuple(cells), tuple(dict.fromkeys(pruners)), int(seed), source=spec)


def scaled(episodes: int, scale: float) -> int:
    """Episodes after ``--episodes-scale`` (at least 1)."""
    return max(1, round(episodes * scale))


def cell_rules(cell: Cell, default: Rules) -> Rules:
    """The rules of a cell: its own profile and fields, else the sweep's (``--rules``/``--set``);
    :class:`GridError` (the caller names the cell) when they are not valid."""
    if cell.rules is None and not cell.sets:
        return default
    base = PROFILES[cell.rules] if cell.rules in PROFILES else None
    if cell.rules is not None and base is None:
        raise GridError(f"unknown rules profile {cell.rules!r}; accepted: {', '.join(PROFILES)}")
    try:
        return (base or default).override(dict(cell.sets))
    except ValueError as err:
        raise GridError(str(err)) from None


def plan(
    grid: Grid,
    scale: float = 1.0,
    time_limit_s: float | None = None,
    checkpoint: str | None = None,
    rules: Rules | None = None,
) -> tuple[list[Unit], list[str]]:
    """All units of the grid (config-major, then episode, then pruner) and the pruners left out
    because they are not available in this installation. ``checkpoint`` is the learned
    pruner's checkpoint label (None: learned is left out); ``rules`` the rules of every cell
    that names none (default: the paper profile)."""
    rules = rules or make_rules("paper")
    if not scale > 0:
        raise GridError(f"--episodes-scale must be > 0, got {scale}")
    most = max(scaled(c.episodes, scale) for c in grid.cells)
    if grid.seed < 0 or grid.seed + most - 1 > MAX_SEED:
        raise GridError(f"seed must be an integer in [0, {MAX_SEED - most + 1}] for {most} episodes, got {grid.seed}")
    missing = [p for p in grid.pruners if p not in PRUNERS or (p == "learned" and checkpoint is None)]
    pruners = [p for p in grid.pruners if p not in missing]
    units = []
    for k, cell in enumerate(grid.cells):
        if cell.episodes <= 0:
            raise GridError(f"{grid.where(k)}: episodes must be positive, got {cell.episodes}")
        try:  # GridError is a ValueError: the cell is named here, once
            config = make_sim_config(
                cell.density, cell.moves, cell.growth_budget, time_limit_s=time_limit_s, rules=cell_rules(cell, rules)
            )
        except ValueError as err:
            raise GridError(f"{grid.where(k)}: {err}") from None
        for i in range(scaled(cell.episodes, scale)):
            units += [Unit(config, p, checkpoint if p == "learned" else None, i, grid.seed + i) for p in pruners]
    return units, missing


#: (config hash, pruner, checkpoint, seed): what makes an episode row done.
Key = tuple[str, str, str | None, int]


def row_keys(out_dir: Path) -> list[Key]:
    """(config hash, pruner, checkpoint, seed) of each episode row in ``out_dir``, one per row."""
    keys: list[Key] = []
    for path in sorted(Path(out_dir).glob("episodes-*.parquet")):
        try:
            rows = pl.read_parquet(path, columns=["config_hash", "pruner", "checkpoint", "seed"])
        except Exception as err:  # polars raises several kinds for a damaged or foreign file
            raise GridError(f"cannot read {path} ({type(err).__name__}); move it out of the folder") from None
        keys.extend(rows.iter_rows())
    return keys


def unit_key(unit: Unit, digests: dict[SimConfig, str]) -> Key:
    if unit.config not in digests:
        digests[unit.config] = unit.config.digest()
    return digests[unit.config], unit.pruner, unit.checkpoint, unit.seed


@contextmanager
def folder_lock(out_dir: Path) -> Iterator[None]:
    """Hold ``out_dir/.sweep.lock`` for the whole sweep: a second sweep into the same folder
    would read the same 'done' set and run every unit twice."""
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    with open(Path(out_dir) / ".sweep.lock", "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise GridError(f"another sweep is writing to {out_dir}; wait for it or use another --out") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@dataclass
class SweepOutcome:
    grid: Grid
    planned: int
    skipped: int
    missing_pruners: list[str]
    run: EvalOutcome | None
    #: Episode rows already in the folder whose config hash no cell of the grid has (another
    #: grid's, or other rules or budgets): kept, never rerun, not counted in ``skipped``.
    other_rows: int = 0


def run_sweep(
    grid: Grid,
    out_dir: Path,
    executor: Executor,
    scale: float = 1.0,
    time_limit_s: float | None = None,
    progress: bool = True,
    checkpoint: str | None = None,
    rules: Rules | None = None,
    on_plan: Callable[[SweepOutcome], None] | None = None,
) -> SweepOutcome:
    """Run the units of ``grid`` not yet in ``out_dir``; see the module docstring.
    ``on_plan`` is called with the outcome so far (planned, skipped, other rows; no run yet)
    once the folder is read, before any unit runs."""
    units, missing = plan(grid, scale, time_limit_s, checkpoint, rules)
    with folder_lock(out_dir):
        keys = row_keys(out_dir)
        done = set(keys)
        digests: dict[SimConfig, str] = {}
        todo = [u for u in units if unit_key(u, digests) not in done]
        hashes = set(digests.values())  # every unit's config went through unit_key
        other = sum(1 for key in keys if key[0] not in hashes)
        outcome = SweepOutcome(grid, len(units), len(units) - len(todo), missing, None, other)
        if on_plan is not None:
            on_plan(outcome)
        if todo:
            run_id, timestamp = new_run_id(f"sweep-{grid.name}")
            outcome.run = run_units(todo, out_dir, run_id, timestamp, executor, progress, command="sweep")
    return outcome
