"""``gsparse eval``: paired episodes of several pruners, in worker processes, to Parquet.

Episode ``i`` of every pruner runs on world seed ``seed + i`` (common random numbers). Work units
are (episode, pruner) pairs, handed to a process pool in episode order so that pairs complete
together; finished episodes are written as they arrive (see :mod:`results`), so an interrupted
evaluation keeps every finished episode on disk.
"""

from __future__ import annotations

import inspect
import itertools
import multiprocessing as mp
import os
import signal
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, ClassVar, Iterator, Protocol

from tqdm import tqdm

from graphsparse_cli.config import SimConfig
from graphsparse_cli.episode import EpisodeResult, run_episode, warm_up
from graphsparse_cli.experiments.pruners import make_pruner
from graphsparse_cli.experiments.results import ResultsWriter, new_run_id, run_info
from graphsparse_cli.prune.base import Pruner


@dataclass(frozen=True)
class Unit:
    """One episode of one pruner."""

    config: SimConfig
    pruner: str
    checkpoint: str | None
    episode: int
    seed: int


@dataclass
class EvalOutcome:
    run_id: str
    rows: list[dict] = field(default_factory=list)
    interrupted: bool = False
    wall_s: float = 0.0


_PRUNERS: dict[tuple[str, str | None], Pruner] = {}


def run_unit(unit: Unit, build: Callable[[Unit], Pruner] | None = None) -> EpisodeResult:
    """Run one unit (in whatever process); pruners are built once per process, by ``build``
    (default: from the registry, the checkpoint read from its label's file)."""
    key = (unit.pruner, unit.checkpoint)
    if key not in _PRUNERS:
        _PRUNERS[key] = build(unit) if build else make_pruner(unit.pruner, unit.checkpoint)
    return run_episode(unit.config, _PRUNERS[key], unit.seed, unit.episode)


def _init_worker() -> None:
    # Ctrl-C reaches the whole process group; only the parent handles it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    warm_up()


#: Units in flight per worker (per CPU of a Ray cluster): enough to keep every worker busy, few
#: enough that an interruption leaves little half-done work.
WINDOW_PER_WORKER = 2
#: How an executor's error message ends: what became of the run.
RESUME_HINT = "the finished episodes are saved, rerun to resume"


class ExecutorError(RuntimeError):
    """An executor could not run a unit (its workers kept dying, a node runs other code): one
    line for the user; the episodes finished before it are saved."""


class Executor(Protocol):
    """Runs units somewhere and yields their results as they finish (any order).

    The seam for other engines (:class:`LocalPool` here, ``ray_pool.RayPool``): an executor
    only has to implement ``run``; the callers write results and handle interruption. ``run`` must stop its workers when the
    caller stops iterating (``close`` of the generator or KeyboardInterrupt). What a run's sidecar
    records of it are its ``kind`` and ``worker_count`` where it has them (:func:`executor_fields`).
    """

    def run(self, units: list[Unit]) -> Iterator[EpisodeResult]: ...


@dataclass(frozen=True)
class LocalPool:
    """The default executor: ``workers`` local processes (spawned), or this process if 1.

    At most two units per worker are in flight, handed out in plan order. A worker process that
    dies mid-unit (killed, out of memory) breaks the pool; the units in flight are then rerun on
    a fresh pool, up to ``max_retries`` times per run, so no row is lost and none is written
    twice (a result is yielded once, when its unit finished). Closing the generator (Ctrl-C,
    SIGTERM, an error) kills the workers at once.
    """

    workers: int = 1
    max_retries: int = 3
    kind: ClassVar[str] = "local"

    @property
    def worker_count(self) -> int:
        """Processes that run units: ``workers``, or this process alone."""
        return max(self.workers, 1)

    def run(self, units: list[Unit]) -> Iterator[EpisodeResult]:
        if self.workers <= 1 or len(units) <= 1:
            warm_up()
            yield from map(run_unit, units)
            return
        source: Iterator[Unit] = iter(units)
        lost: list[Unit] = []  # the units in flight on a pool that broke
        for attempt in itertools.count():
            source = itertools.chain(lost, source)  # those first, then the rest of the plan
            lost = []
            others = set(mp.active_children())  # children that are not this pool's workers
            pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"), initializer=_init_worker)
            running: dict[Future, Unit] = {}

            def submit(n: int) -> None:
                for unit in itertools.islice(source, n):
                    running[pool.submit(run_unit, unit)] = unit

            try:
                submit(WINDOW_PER_WORKER * self.workers)
                broken = False
                while running and not broken:
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    for future in sorted(done, key=lambda f: f.exception() is not None):  # results first
                        unit = running.pop(future)
                        if isinstance(future.exception(), BrokenProcessPool):
                            lost.append(unit)  # a worker died: the pool fails every unit in flight
                            broken = True
                            continue
                        result = future.result()  # a unit's own error is raised here, as always
                        if not broken:
                            submit(1)
                        yield result
                if not broken:
                    return
                lost.extend(running.values())  # in flight on the broken pool: none is lost
                if attempt >= self.max_retries:
                    raise ExecutorError(
                        f"a worker process died mid-unit {attempt + 1} times (retries: {self.max_retries}); {RESUME_HINT}"
                    )
            finally:
                _kill(pool, others)


def _kill(pool: ProcessPoolExecutor, others: set) -> None:
    """Stop a process pool now, its running units included (workers ignore SIGINT). Its workers
    are this process's children that were not there before it (``others``): found through
    ``multiprocessing.active_children``, a public API, not the pool's private table."""
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for process in mp.active_children():
        if process not in others:
            process.terminate()
    pool.shutdown(wait=True, cancel_futures=True)


def available_cores() -> int:
    """Cores this process may run on (affinity-aware where the OS tells)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def executor_fields(executor: Executor) -> tuple[str | None, int | None]:
    """(kind, worker count) of ``executor`` as a run's sidecar records them: its own ``kind`` and
    ``worker_count`` (:class:`LocalPool`, ``RayPool``), None for what it does not say."""
    return getattr(executor, "kind", None), getattr(executor, "worker_count", None)


def torch_threads(units: list[Unit]) -> int | None:
    """Torch threads of a worker process that runs the learned pruner (its ``threads`` default,
    set when the pruner is built); None when no unit runs it."""
    if not any(u.pruner == "learned" for u in units):
        return None
    from graphsparse_cli.agent.pruner import LearnedPruner

    return inspect.signature(LearnedPruner).parameters["threads"].default


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run_units(
    units: list[Unit],
    out_dir: Path,
    run_id: str,
    timestamp: str,
    executor: Executor,
    progress: bool = True,
    on_result: Callable[[dict], None] | None = None,
    *,
    command: str,
) -> EvalOutcome:
    """Run ``units`` on ``executor``, writing each finished episode to ``out_dir`` and, with the
    first, the run's sidecar (``command``: eval or sweep; :data:`~.results.RUN_INFO_FIELDS`);
    Ctrl-C / SIGTERM stop it with every finished episode saved (``outcome.interrupted``)."""
    outcome = EvalOutcome(run_id=run_id)
    info = run_info(run_id, timestamp, command, *executor_fields(executor), torch_threads(units))
    writer = ResultsWriter(out_dir, run_id, info=info)
    t0 = time.perf_counter()
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    bar = tqdm(total=len(units), desc="episodes", unit="ep", disable=not progress, dynamic_ncols=True)
    results = executor.run(units)
    try:
        for result in results:
            row = {"run_id": run_id, "timestamp": timestamp, **result.row}
            writer.add(row, trace_rows(row, result))
            outcome.rows.append(row)
            if on_result:
                on_result(row)
            bar.update(1)
    except KeyboardInterrupt:
        outcome.interrupted = True
    finally:
        close = getattr(results, "close", None)
        if close is not None:  # stops the workers, wherever the interrupt landed
            close()
        bar.close()
        signal.signal(signal.SIGTERM, previous)
        writer.flush()
        outcome.wall_s = time.perf_counter() - t0
    return outcome


def trace_rows(row: dict, result: EpisodeResult) -> list[dict]:
    t = result.trace
    fixed = {k: row[k] for k in ("run_id", "config_hash", "pruner", "density", "max_moves", "episode", "seed")}
    return [
        {**fixed, "timestep": i, "moves": m, "growth_attempts": a, "coverage_pct": c, "nodes": n, "pruned": p}
        for i, (m, a, c, n, p) in enumerate(
            zip(t.moves, t.growth_attempts, t.coverage, t.nodes, t.pruned)
        )
    ]


def plan_units(
    config: SimConfig, pruners: list[str], episodes: int, seed: int, checkpoint: str | None = None
) -> list[Unit]:
    """Episode-major units: episode i of every pruner on world seed ``seed + i``."""
    return [
        Unit(config, p, checkpoint if p == "learned" else None, i, seed + i)
        for i in range(episodes)
        for p in pruners
    ]


def evaluate(
    config: SimConfig,
    pruners: list[str],
    episodes: int,
    seed: int,
    out_dir: Path,
    executor: Executor | None = None,
    checkpoint: str | None = None,
    progress: bool = True,
) -> EvalOutcome:
    """Run the paired evaluation on ``executor`` (default: this process) and write it to
    ``out_dir`` (a new run's files)."""
    run_id, timestamp = new_run_id(config.digest())
    units = plan_units(config, pruners, episodes, seed, checkpoint)
    for u in units[: len(pruners)]:  # fail fast on a bad pruner name in this process
        make_pruner(u.pruner, u.checkpoint)
    return run_units(units, out_dir, run_id, timestamp, executor or LocalPool(1), progress, command="eval")
