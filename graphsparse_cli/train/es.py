"""``gsparse evolve``: CMA-ES over the linear rule, scored by its paired gain over ``tipsdest``
(issue 31, ours).

The policy is :class:`~graphsparse_cli.prune.linear.LinearPruner`: 12 weights over the node
features and their products with the episode's progress, the re-parent guard first; the search
starts at ``tipsdest`` (:data:`~graphsparse_cli.prune.linear.TIPSDEST`), which lies in the space.
The search is CMA-ES (``cma``, the reference implementation, in the ``[es]`` extra), minimising
minus the fitness below, with mirrored (antithetic) candidates: the population is ``population
/ 2`` pairs ``m + d``, ``m - d``.

**Fitness: paired worlds.** Every generation draws fresh training worlds per cell (the
``--cells``, moderate 100 and dense 1000 by default, under the run's rules), ``worlds`` per cell,
from the run seed and the generation (:func:`generation_seeds`, in the training range
``[TRAIN_SEED_BASE, TRAIN_SEED_END)``). Every candidate runs on the same worlds (common random
numbers), and so does ``tipsdest``, once per world (its episodes stay in the run's dataset, so
a resumed run or a later validation never reruns them). A candidate's gain in a cell is its mean
paired difference in coverage over ``tipsdest`` on those worlds (``tipsdest``'s own coverage of
the world is the control variate that removes what the world alone decides); its z in the cell
is that gain over the cell's pooled standard error (the paired differences' SD pooled over the
generation's candidates, / sqrt(worlds)); its fitness is the smaller z of the cells, so a
candidate must gain in both to rank high (our rule). All of a generation's episodes are one
list of units for the project's executor (the local pool or Ray, :mod:`graphsparse_cli.experiments.evaluate`),
world-major, each candidate a rule checkpoint in ``candidates/`` run as ``learned``.

**Validation.** After every ``validate_every`` generations (and the last) the distribution's
mean runs on the validation worlds (``VALIDATION_SEED_BASE + i``, never trained on, nor the
reported seeds 0 .. n - 1), ``validation`` worlds per cell, paired with ``tipsdest`` there.
``best.pt`` is the validated mean with the largest smaller-z on validation (picked on
validation worlds only); ``mean.pt`` the latest mean.

**Resume.** The run folder holds ``es_config.json``, ``es_log.parquet`` (one row per
generation: candidates, gains, fitness, step size), ``es_validation.parquet``, the episode
dataset ``episodes/`` (every episode, written as it finishes), ``candidates/``, ``tensorboard/``
(with the extra) and ``learning_curve.png``. A resumed run replays the logged generations
through a fresh CMA-ES of the same seed (the search's own random generator, not numpy's global
one, draws the candidates), checks that each replayed generation asks the logged candidates to
the bit, and goes on; episodes already in the dataset are not rerun. An interrupted run so loses
at most its episodes in flight, and its continuation equals an uninterrupted run.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import polars as pl

from graphsparse_cli.config import (
    PROFILES,
    TRAIN_SEED_BASE,
    TRAIN_SEED_END,
    VALIDATION_SEED_BASE,
    Rules,
    SimConfig,
    make_sim_config,
)
from graphsparse_cli.experiments.evaluate import Executor, LocalPool, Unit, run_units
from graphsparse_cli.experiments.evolve_report import CONFIG, EPISODES, LOG, REFERENCE, VALIDATION, curve_figure
from graphsparse_cli.experiments.results import new_run_id
from graphsparse_cli.prune.linear import MAX_WEIGHT, TIPSDEST

CANDIDATES, BEST, MEAN, CURVE = "candidates", "best.pt", "mean.pt", "learning_curve.png"


@dataclass(frozen=True)
class Cell:
    """A config the fitness scores: density, lambda_M, worlds per generation, validation worlds."""

    density: str
    moves: int
    worlds: int
    validation: int

    @property
    def name(self) -> str:
        return f"{self.density}{self.moves}"


@dataclass(frozen=True)
class ESConfig:
    """A search's settings (``gsparse evolve``'s options); saved as ``es_config.json``."""

    generations: int = 16
    population: int = 8
    sigma: float = 0.3
    seed: int = 1
    rules: str = "fair"
    cells: tuple[Cell, ...] = (Cell("moderate", 100, 200, 300), Cell("dense", 1000, 64, 100))
    validate_every: int = 4

    def __post_init__(self) -> None:
        if self.generations < 1 or self.validate_every < 1:
            raise ValueError("generations and validate_every must be positive integers")
        if self.population < 2 or self.population % 2:
            raise ValueError(f"population must be an even number >= 2 (mirrored pairs), got {self.population}")
        if not (math.isfinite(self.sigma) and 0 < self.sigma <= MAX_WEIGHT):
            raise ValueError(f"sigma must be a number in (0, {MAX_WEIGHT:g}], got {self.sigma}")
        if self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed}")
        if self.rules not in PROFILES:
            raise ValueError(f"rules takes a profile: {', '.join(PROFILES)}; got {self.rules!r}")
        if not self.cells or any(c.worlds < 2 or c.validation < 2 or c.moves < 1 for c in self.cells):
            raise ValueError("every cell needs moves >= 1 and at least 2 worlds and 2 validation worlds")

    def to_dict(self) -> dict:
        return {**asdict(self), "cells": [asdict(c) for c in self.cells]}

    @classmethod
    def from_dict(cls, d: dict) -> "ESConfig":
        return cls(**{**d, "cells": tuple(Cell(**c) for c in d["cells"])})

    def sim(self, cell: Cell) -> SimConfig:
        return make_sim_config(cell.density, cell.moves, rules=PROFILES[self.rules])

    @property
    def sim_rules(self) -> Rules:
        return PROFILES[self.rules]


def generation_seeds(seed: int, generation: int, cell: int, n: int) -> list[int]:
    """The training worlds of ``generation`` in cell ``cell``: ``n`` seeds drawn from
    (run seed, generation, cell) in the training range."""
    rng = np.random.default_rng([seed, generation, cell])
    return [int(s) for s in rng.integers(TRAIN_SEED_BASE, TRAIN_SEED_END, size=n)]


def validation_seeds(n: int) -> list[int]:
    return [VALIDATION_SEED_BASE + i for i in range(n)]


@dataclass(frozen=True)
class Gains:
    """Paired gains over ``tipsdest`` of J candidates in each cell: ``diff[c]`` float[J, W_c]
    of coverage pp, and the fitness that ranks them."""

    diff: list[np.ndarray]

    @property
    def gain(self) -> np.ndarray:
        """float[C, J]: mean paired gain, pp."""
        return np.array([d.mean(axis=1) for d in self.diff])

    @property
    def se(self) -> np.ndarray:
        """float[C, J]: each candidate's own standard error of its gain."""
        return np.array([d.std(axis=1, ddof=1) / math.sqrt(d.shape[1]) for d in self.diff])

    @property
    def z(self) -> np.ndarray:
        """float[C, J]: gain / the cell's pooled standard error (0 where every difference is 0)."""
        out = []
        for d in self.diff:
            pooled = math.sqrt(float(np.mean(d.var(axis=1, ddof=1)))) / math.sqrt(d.shape[1])
            out.append(d.mean(axis=1) / pooled if pooled > 0 else np.zeros(d.shape[0]))
        return np.array(out)

    @property
    def fitness(self) -> np.ndarray:
        """float[J]: the smaller z over the cells."""
        return self.z.min(axis=0)


@dataclass
class ESResult:
    generations: int
    best: dict | None
    wall_s: float
    interrupted: bool = False


class ESRunError(ValueError):
    """A run folder that cannot be started or resumed with these settings (one line)."""


def _file(checkpoint: str | None) -> str | None:
    """A candidate by its file's name: rows record the path, which moves with the folder."""
    return None if checkpoint is None else Path(checkpoint).name


@dataclass
class _Store:
    """Coverage of every finished episode of the run, by (config hash, pruner, checkpoint file
    name, seed): a run folder moved elsewhere resumes without rerunning anything."""

    coverage: dict[tuple[str, str, str | None, int], float] = field(default_factory=dict)

    def add(self, row: dict) -> None:
        key = (row["config_hash"], row["pruner"], _file(row["checkpoint"]), int(row["seed"]))
        self.coverage[key] = float(row["coverage_pct"])

    def has(self, unit: Unit) -> bool:
        return (unit.config.digest(), unit.pruner, _file(unit.checkpoint), unit.seed) in self.coverage

    def of(self, config: SimConfig, pruner: str, checkpoint: str | None, seed: int) -> float:
        return self.coverage[(config.digest(), pruner, _file(checkpoint), seed)]

    @classmethod
    def load(cls, folder: Path) -> "_Store":
        store = cls()
        columns = ["config_hash", "pruner", "checkpoint", "seed", "coverage_pct"]
        for path in sorted(folder.glob("episodes-*.parquet")):
            for row in pl.read_parquet(path, columns=columns).iter_rows(named=True):
                store.add(row)
        return store


def _write_atomic(data: bytes, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _write_frame(rows: list[dict], path: Path) -> None:
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.parquet")
    pl.DataFrame(rows).write_parquet(tmp)
    os.replace(tmp, path)


def _read_rows(path: Path) -> list[dict]:
    return pl.read_parquet(path).to_dicts() if path.is_file() else []


def require_cma() -> None:
    """ImportError with the install line when ``cma`` (the ``[es]`` extra) is missing."""
    try:
        import cma  # noqa: F401
    except ImportError:
        raise ImportError("gsparse evolve needs CMA-ES (cma), not installed: pip install 'graphsparse-cli[es]'") from None


def new_search(cfg: ESConfig, x0: np.ndarray = TIPSDEST):  # noqa: ANN201 - a cma.CMAEvolutionStrategy
    """A fresh CMA-ES of the run: mirrored pairs, its candidates drawn by its own generator
    (seeded by the run seed), quiet, no files, no stopping rule but the generation count."""
    import cma

    rng = np.random.default_rng([cfg.seed, 0x65])

    def randn(*shape: int) -> np.ndarray:
        return rng.standard_normal(shape)

    opts = {"popsize": cfg.population, "CMA_mirrors": cfg.population // 2, "CMA_mirrormethod": 0, "seed": math.nan,
            "randn": randn, "verbose": -9, "verb_log": 0, "verb_disp": 0, "tolflatfitness": 10**9, "tolfun": 0,
            "tolfunhist": 0, "tolx": 0, "tolstagnation": 10**9, "maxiter": 10**9,
            "bounds": [-MAX_WEIGHT, MAX_WEIGHT]}  # fmt: skip
    return cma.CMAEvolutionStrategy(np.asarray(x0, dtype=np.float64).tolist(), cfg.sigma, opts)


def search_state(cfg: ESConfig, log: list[dict]):  # noqa: ANN201
    """The CMA-ES after the logged generations, replayed; each replayed generation must ask the
    logged candidates exactly (else :class:`ESRunError`)."""
    es = new_search(cfg)
    for row in log:
        asked = np.array(es.ask())
        logged = np.array(row["candidates"])
        if asked.shape != logged.shape or not np.array_equal(asked, logged):
            raise ESRunError(
                f"generation {row['generation']} does not replay: this installation's CMA-ES (cma) asks other candidates "
                "than the run logged; resume with the cma version that started it"
            )
        es.tell(list(asked), [-f for f in row["fitness"]])
    return es


def _labels(run_dir: Path, generation: int, n: int) -> list[str]:
    return [str(run_dir / CANDIDATES / f"g{generation:04d}-c{j:02d}.pt") for j in range(n)]


def _save_rule(weights: np.ndarray, path: Path, cfg: ESConfig, meta: dict, fresh: bool) -> None:
    """A candidate or result checkpoint; a candidate file already there (a resumed run) must
    hold the same weights."""
    from graphsparse_cli.agent.checkpoint import read_checkpoint, rule_checkpoint, rule_weights, save_atomic

    w = np.clip(weights, -MAX_WEIGHT, MAX_WEIGHT)
    if fresh and path.is_file():
        if not np.array_equal(rule_weights(read_checkpoint(path)), w):
            raise ESRunError(f"{path} holds other weights than this run asks; the folder was changed, start a new --run-dir")
        return
    save_atomic(rule_checkpoint(w, cfg.sim_rules, {"algo": "es", **cfg.to_dict()}, meta), path)


def _units(cfg: ESConfig, labels: list[str], seeds: list[list[int]], store: _Store) -> list[Unit]:
    """World-major: per cell and world, tipsdest (if not run yet) then every candidate."""
    units = []
    for c, cell in enumerate(cfg.cells):
        sim = cfg.sim(cell)
        for k, s in enumerate(seeds[c]):
            units.append(Unit(sim, REFERENCE, None, k, s))
            units.extend(Unit(sim, "learned", label, k, s) for label in labels)
    return [u for u in units if not store.has(u)]


def _gains(cfg: ESConfig, labels: list[str], seeds: list[list[int]], store: _Store) -> Gains:
    diff = []
    for c, cell in enumerate(cfg.cells):
        sim = cfg.sim(cell)
        ref = np.array([store.of(sim, REFERENCE, None, s) for s in seeds[c]])
        diff.append(np.array([[store.of(sim, "learned", label, s) for s in seeds[c]] for label in labels]) - ref)
    return Gains(diff)


def _run(units: list[Unit], cfg: ESConfig, run_dir: Path, executor: Executor, store: _Store, progress: bool) -> None:
    if not units:
        return
    run_id, stamp = new_run_id(cfg.sim(cfg.cells[0]).digest())
    outcome = run_units(units, run_dir / EPISODES, run_id, stamp, executor, progress, on_result=store.add, command="evolve")
    if outcome.interrupted:
        raise KeyboardInterrupt


def check_run_dir(cfg: ESConfig, run_dir: Path, resume: bool) -> None:
    """A new search needs a folder without one; a resumed search, the same settings but
    ``generations`` (which may grow). Raises :class:`ESRunError`."""
    path = run_dir / CONFIG
    if not resume:
        if path.exists():
            raise ESRunError(f"{run_dir} already holds a search; pass --resume to continue it or choose another --run-dir")
        return
    if not path.is_file():
        raise ESRunError(f"--resume: {path} does not exist; start the search without --resume")
    saved = json.loads(path.read_text())
    a, b = {k: v for k, v in saved.items() if k != "generations"}, {k: v for k, v in cfg.to_dict().items() if k != "generations"}
    if a != b:
        diff = [k for k in b if a.get(k) != b[k]]
        raise ESRunError(f"{run_dir} holds a search with other settings ({', '.join(diff)}); resume with the settings in {path}")


def evolve(
    cfg: ESConfig,
    run_dir: Path,
    executor: Executor | None = None,
    *,
    resume: bool = False,
    progress: bool = True,
    stop_after: int | None = None,
    on_generation: Callable[[dict], None] | None = None,
) -> ESResult:
    """Run (or continue) the search in ``run_dir``: module docstring. ``stop_after``: return
    after this many generations of this call (tests use it to stop a run part-way)."""
    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    executor = executor or LocalPool(1)
    check_run_dir(cfg, run_dir, resume)
    (run_dir / CANDIDATES).mkdir(parents=True, exist_ok=True)
    (run_dir / EPISODES).mkdir(exist_ok=True)
    _write_atomic(json.dumps(cfg.to_dict(), indent=2, sort_keys=True).encode(), run_dir / CONFIG)
    log, validations = _read_rows(run_dir / LOG), _read_rows(run_dir / VALIDATION)
    store = _Store.load(run_dir / EPISODES)
    es = search_state(cfg, log)
    scalars = _Scalars(run_dir, len(log))
    done_here = 0
    try:
        for g in range(len(log), cfg.generations):
            if stop_after is not None and done_here >= stop_after:
                break
            _validate_due(cfg, run_dir, executor, store, log, validations, progress, scalars)
            candidates = np.array(es.ask())
            labels = _labels(run_dir, g, len(candidates))
            for x, label in zip(candidates, labels):
                _save_rule(x, Path(label), cfg, {"generation": g}, fresh=True)
            seeds = [generation_seeds(cfg.seed, g, c, cell.worlds) for c, cell in enumerate(cfg.cells)]
            _run(_units(cfg, labels, seeds, store), cfg, run_dir, executor, store, progress)
            gains = _gains(cfg, labels, seeds, store)
            es.tell(list(candidates), [-f for f in gains.fitness])
            row = _log_row(cfg, g, candidates, gains, es)
            log.append(row)
            _write_frame(log, run_dir / LOG)
            _save_rule(np.array(es.mean), run_dir / MEAN, cfg, {"generation": g}, fresh=False)
            scalars.generation(row)
            if on_generation is not None:
                on_generation(row)
            done_here += 1
        _validate_due(cfg, run_dir, executor, store, log, validations, progress, scalars)
    except KeyboardInterrupt:
        return ESResult(len(log), _best(validations), time.perf_counter() - t0, interrupted=True)
    finally:
        scalars.close()
        if log:
            _write_atomic(learning_curve(log, validations, cfg), run_dir / CURVE)
    return ESResult(len(log), _best(validations), time.perf_counter() - t0)


def _log_row(cfg: ESConfig, g: int, candidates: np.ndarray, gains: Gains, es) -> dict:  # noqa: ANN001
    row: dict = {"generation": g, "candidates": candidates.tolist(), "fitness": gains.fitness.tolist(),
                 "sigma": float(es.sigma), "mean": [float(v) for v in es.mean], "best_fitness": float(gains.fitness.max()),
                 "median_fitness": float(np.median(gains.fitness))}  # fmt: skip
    for c, cell in enumerate(cfg.cells):
        row[f"gain_{cell.name}"] = gains.gain[c].tolist()
        row[f"se_{cell.name}"] = gains.se[c].tolist()
        row[f"mean_gain_{cell.name}"] = float(gains.gain[c].mean())
    return row


def _validate_due(cfg, run_dir, executor, store, log, validations, progress, scalars) -> None:  # noqa: ANN001
    """Validate the mean after every ``validate_every``-th logged generation (and the last) not
    validated yet; updates ``best.pt``."""
    done = {v["generation"] for v in validations}
    for row in log:
        g = row["generation"]
        if g in done or not ((g + 1) % cfg.validate_every == 0 or g + 1 == cfg.generations):
            continue
        label = str(run_dir / CANDIDATES / f"g{g:04d}-mean.pt")
        _save_rule(np.array(row["mean"]), Path(label), cfg, {"generation": g}, fresh=True)
        seeds = [validation_seeds(cell.validation) for cell in cfg.cells]
        _run(_units(cfg, [label], seeds, store), cfg, run_dir, executor, store, progress)
        gains = _gains(cfg, [label], seeds, store)
        v: dict = {"generation": g, "weights": row["mean"], "fitness": float(gains.fitness[0])}
        for c, cell in enumerate(cfg.cells):
            v[f"gain_{cell.name}"] = float(gains.gain[c, 0])
            v[f"se_{cell.name}"] = float(gains.se[c, 0])
            v[f"n_{cell.name}"] = cell.validation
        validations.append(v)
        _write_frame(validations, run_dir / VALIDATION)
        best = _best(validations)
        if best is not None and best["generation"] == g:
            _save_rule(np.array(row["mean"]), run_dir / BEST, cfg, {"picked_on": "validation", **v}, fresh=False)
        scalars.validation(v)


def _best(validations: list[dict]) -> dict | None:
    """The validation with the largest fitness (earliest on ties)."""
    return max(validations, key=lambda v: (v["fitness"], -v["generation"])) if validations else None


class _Scalars:
    """TensorBoard scalars per generation (with the extra; else nothing)."""

    def __init__(self, run_dir: Path, start: int) -> None:
        from graphsparse_cli.train.tensorboard import TENSORBOARD_DIR, tensorboard_available

        self.writer = None
        if tensorboard_available():
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(run_dir / TENSORBOARD_DIR), purge_step=start or None)

    def generation(self, row: dict) -> None:
        if self.writer is not None:
            for key, value in row.items():
                if isinstance(value, float):
                    self.writer.add_scalar(f"es/{key}", value, row["generation"])
            self.writer.flush()

    def validation(self, v: dict) -> None:
        if self.writer is not None:
            for key, value in v.items():
                if key.startswith(("gain_", "fitness")):
                    self.writer.add_scalar(f"validation/{key}", value, v["generation"])
            self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def learning_curve(log: list[dict], validations: list[dict], cfg: ESConfig) -> bytes:
    """PNG bytes of the search's curve (:func:`~graphsparse_cli.experiments.evolve_report.curve_figure`)."""
    from graphsparse_cli.experiments import plots

    return plots.render(curve_figure(log, validations, cfg.to_dict()), "png")
