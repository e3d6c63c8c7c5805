"""``gsparse sweep``: named grids of (config, pruner, episode) units, resumable.

A grid is a list of configurations (density, moves, episodes) and a list of pruners. Episode
``i`` of every pruner of a configuration runs on world seed ``seed + i`` (paired). Units go to an
:class:`~graphsparse_cli.experiments.evaluate.Executor` (local processes by default) and every
finished episode is written to the dataset folder as it arrives, under this run's own file
names, so two sweeps never write the same file.

Resuming: before it starts, a sweep reads the ``(config_hash, pruner, seed)`` of every episode
row already in the folder and skips those units; a sweep killed part-way and started again
finishes exactly the rest. The config hash covers every simulation setting (budgets, prune
fraction, time limit), so changing any of them starts new cells instead of mixing them.

Grids (SPEC 7):

- ``table1``: sparse / moderate / dense at 100 moves with n = 500, dense at 1000 and 2000 moves
  with n = 100; pruners none, random, learned.
- ``speedup``: sparse / moderate / dense x 100, 500, 1000, 2000 moves, n = 20; none, learned.
- a TOML file::

      pruners = ["none", "random"]
      seed = 0                      # optional, default 0
      [[config]]
      density = "dense"
      moves = 100
      episodes = 50
      growth_budget = 100           # optional, default = moves
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import polars as pl

from graphsparse_cli.config import SimConfig, make_sim_config
from graphsparse_cli.experiments.evaluate import EvalOutcome, Executor, Unit, run_units
from graphsparse_cli.experiments.results import new_run_id
from graphsparse_cli.prune.base import PRUNERS


class GridError(ValueError):
    """A grid that cannot be run; the message says what is accepted."""


@dataclass(frozen=True)
class Cell:
    """One configuration of a grid."""

    density: str
    moves: int
    episodes: int
    growth_budget: int | None = None


@dataclass(frozen=True)
class Grid:
    name: str
    cells: tuple[Cell, ...]
    pruners: tuple[str, ...]
    seed: int = 0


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
        ("none", "random", "learned"),
    ),
    "speedup": Grid(
        "speedup",
        tuple(Cell(d, m, 20) for d in ("sparse", "moderate", "dense") for m in (100, 500, 1000, 2000)),
        ("none", "learned"),
    ),
}


def load_grid(spec: str) -> Grid:
    """A named grid, or one read from a TOML file (see the module docstring)."""
    if spec in GRIDS:
        return GRIDS[spec]
    path = Path(spec)
    if not path.is_file():
        raise GridError(f"unknown grid {spec!r}; accepted: {', '.join(GRIDS)} or a TOML file")
    try:
        data = tomllib.loads(path.read_text())
        pruners = tuple(data["pruners"])
        cells = tuple(
            Cell(str(c["density"]), int(c["moves"]), int(c["episodes"]), c.get("growth_budget"))
            for c in data["config"]
        )
        seed = int(data.get("seed", 0))
    except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as err:
        raise GridError(
            f"grid file {path}: {err}; expected pruners = [...] and [[config]] tables with "
            "density, moves, episodes"
        ) from None
    if not cells or not pruners:
        raise GridError(f"grid file {path}: needs at least one [[config]] and one pruner")
    return Grid(path.stem, cells, pruners, seed)


def scaled(episodes: int, scale: float) -> int:
    """Episodes after ``--episodes-scale`` (at least 1)."""
    return max(1, round(episodes * scale))


def plan(grid: Grid, scale: float = 1.0, time_limit_s: float | None = None) -> tuple[list[Unit], list[str]]:
    """All units of the grid (config-major, then episode, then pruner) and the pruners left out
    because they are not available in this installation."""
    if not scale > 0:
        raise GridError(f"--episodes-scale must be > 0, got {scale}")
    missing = [p for p in grid.pruners if p not in PRUNERS]
    pruners = [p for p in grid.pruners if p in PRUNERS]
    units = []
    for cell in grid.cells:
        if cell.episodes <= 0:
            raise GridError(f"episodes must be positive, got {cell.episodes} for {cell}")
        config = make_sim_config(cell.density, cell.moves, cell.growth_budget, time_limit_s=time_limit_s)
        for i in range(scaled(cell.episodes, scale)):
            units += [Unit(config, p, None, i, grid.seed + i) for p in pruners]
    return units, missing


def done_keys(out_dir: Path) -> set[tuple[str, str, int]]:
    """(config hash, pruner, seed) of every episode row already in ``out_dir``."""
    files = sorted(Path(out_dir).glob("episodes-*.parquet"))
    if not files:
        return set()
    rows = pl.read_parquet(files, columns=["config_hash", "pruner", "seed"])
    return set(rows.iter_rows())


def unit_key(unit: Unit, digests: dict[SimConfig, str]) -> tuple[str, str, int]:
    if unit.config not in digests:
        digests[unit.config] = unit.config.digest()
    return digests[unit.config], unit.pruner, unit.seed


@dataclass
class SweepOutcome:
    grid: Grid
    planned: int
    skipped: int
    missing_pruners: list[str]
    run: EvalOutcome | None


def run_sweep(
    grid: Grid,
    out_dir: Path,
    executor: Executor,
    scale: float = 1.0,
    time_limit_s: float | None = None,
    progress: bool = True,
) -> SweepOutcome:
    """Run the units of ``grid`` not yet in ``out_dir``; see the module docstring."""
    units, missing = plan(grid, scale, time_limit_s)
    done = done_keys(out_dir)
    digests: dict[SimConfig, str] = {}
    todo = [u for u in units if unit_key(u, digests) not in done]
    outcome = SweepOutcome(grid, len(units), len(units) - len(todo), missing, None)
    if todo:
        run_id, timestamp = new_run_id(f"sweep-{grid.name}")
        outcome.run = run_units(todo, out_dir, run_id, timestamp, executor, progress)
    return outcome
