"""Results as a Parquet dataset folder: schema, run ids, atomic no-clobber writes.

A results folder holds two kinds of files, told apart by their name:

- ``episodes-<run_id>-part<k>.parquet``: one row per (pruner, episode), schema :data:`EPISODE_SCHEMA`;
- ``traces-<run_id>-part<k>.parquet``: one row per (pruner, episode, timestep), :data:`TRACE_SCHEMA`;
- ``run-<run_id>.json``: the run's command, executor, workers and machine, :data:`RUN_INFO_FIELDS`,
  written with the run's first part (folders written before it existed have none).

Every run writes its own files (the run id is in the name) and flushes finished episodes as a
new part every 20 s and when it stops: Ctrl-C or SIGTERM saves every finished episode; a hard
kill (SIGKILL, power loss) loses at most the last 20 s of finished episodes. A part is written to a temporary file and
hard-linked into place, which fails instead of replacing an existing file: nothing is ever
overwritten. Read the whole folder with ``polars.read_parquet(folder / "episodes-*.parquet")``.
"""

from __future__ import annotations

import json
import os
import platform
import secrets
import shutil
import signal
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from graphsparse_cli import __version__


def _rule_columns() -> list[tuple[str, pa.DataType, str]]:
    """One column per rule field (``rule_<field>``), typed as the field."""
    from graphsparse_cli.config import rule_types

    kinds = {bool: pa.bool_(), int: pa.int64(), float: pa.float64(), str: pa.string()}
    return [(f"rule_{name}", kinds[kind], f"rule field {name} (docs/rules.md)") for name, kind in rule_types().items()]


#: (column, type, meaning). docs/reference/schema.md is generated from these lists (``python docs/generate.py``).
EPISODE_COLUMNS: list[tuple[str, pa.DataType, str]] = [
    ("run_id", pa.string(), "id of the run that wrote the row: UTC time, config hash, random suffix"),
    ("timestamp", pa.string(), "UTC time the run started, ISO 8601"),
    ("version", pa.string(), "graphsparse-cli version"),
    ("pruner", pa.string(), "none, random, sticky, frontier, tips, tipsdest or learned"),
    ("checkpoint", pa.string(), "checkpoint of a learned pruner, else null"),
    ("checkpoint_rules", pa.string(), "rules label the learned pruner's checkpoint was trained under, else null"),
    ("rules_mismatch", pa.bool_(), "true when the checkpoint was trained under other rules than the row's (a warning)"),
    ("density", pa.string(), "sparse, moderate, dense or open"),
    ("max_moves", pa.int64(), "lambda_M, the move budget"),
    ("max_growth_attempts", pa.int64(), "lambda_R, the growth-attempt budget"),
    ("prune_frac", pa.float64(), "lambda_f, fraction of each timestep's growth pruned"),
    ("time_limit_s", pa.float64(), "wall-clock limit per episode in s, null when off"),
    ("config_hash", pa.string(), "hash of the resolved simulation config"),
    ("episode", pa.int64(), "episode index i within the run"),
    ("seed", pa.int64(), "world seed (base seed + i), shared by every pruner"),
    ("coverage_pct", pa.float64(), "the reported coverage, %: the gain (paper rules) or the final coverage (clean)"),
    ("coverage_initial_pct", pa.float64(), "observed free / free pixels before the first timestep (after the scan), %"),
    ("coverage_final_pct", pa.float64(), "observed free pixels / free pixels at the end, %"),
    ("coverage_gain_pct", pa.float64(), "final - initial coverage, pp"),
    ("moves", pa.int64(), "moves made"),
    ("growth_attempts", pa.int64(), "growth attempts used"),
    ("timesteps", pa.int64(), "pruning decisions (timesteps)"),
    ("budget_counter", pa.int64(), "the one-counter budget: 1 + growth attempts summed over explorer steps"),
    ("end_reason", pa.string(), "coverage, moves, growth_attempts, counter, time_limit or timeout_model"),
    ("nodes_end", pa.int64(), "alive tree nodes at the end"),
    ("nodes_peak", pa.int64(), "most alive nodes after any move"),
    ("nodes_mean", pa.float64(), "alive nodes averaged over timesteps"),
    ("nodes_grown", pa.int64(), "nodes ever added"),
    ("nodes_pruned", pa.int64(), "nodes deleted by the pruner"),
    ("budget_sum", pa.int64(), "sum over timesteps of the budget floor(lambda_f * growth); 0 for none (below: the floor count)"),
    ("nodes_invalidated", pa.int64(), "nodes deleted by invalidation"),
    ("growth_failures", pa.int64(), "node growths that hit the tries-per-node bound"),
    ("collisions", pa.int64(), "collisions"),
    ("distance_px", pa.float64(), "distance travelled, px"),
    ("wall_s", pa.float64(), "wall time of the episode, s"),
    ("sim_s", pa.float64(), "of which simulation (explorer steps), s"),
    ("pruner_s", pa.float64(), "of which pruning (decision, scoring, selection, deletion), s"),
    ("decide_s", pa.float64(), "of pruner_s, the pruner's decision (rendering the state and the policy, for learned), s"),
    ("model_whole_s", pa.int64(), "the authors' timeout clock by the cost model: whole seconds summed over steps"),
    ("model_max_step_s", pa.float64(), "the cost model's longest step, s"),
    ("model_timed_out", pa.bool_(), "whether the authors' 30 s timeout would have ended the episode (cost model)"),
    ("rules", pa.string(), "rules profile and the fields changed from it, e.g. paper+walk_off=false"),
    *_rule_columns(),
]

TRACE_COLUMNS: list[tuple[str, pa.DataType, str]] = [
    ("run_id", pa.string(), "run id, as in the episode rows"),
    ("config_hash", pa.string(), "hash of the simulation config, as in the episode rows"),
    ("pruner", pa.string(), "pruner"),
    ("density", pa.string(), "density"),
    ("max_moves", pa.int64(), "lambda_M"),
    ("episode", pa.int64(), "episode index"),
    ("seed", pa.int64(), "world seed"),
    ("timestep", pa.int64(), "timestep index, from 0"),
    ("moves", pa.int64(), "moves made by the end of the timestep"),
    ("growth_attempts", pa.int64(), "growth attempts used by the end of the timestep"),
    ("coverage_pct", pa.float64(), "coverage at the end of the timestep, %"),
    ("nodes", pa.int64(), "alive nodes at the end of the timestep"),
    ("pruned", pa.int64(), "nodes pruned at the start of the timestep"),
]

#: Columns that measure time: they differ between two runs of the same episodes, nothing else does
#: (besides ``run_id`` and ``timestamp``).
TIMING_COLUMNS = ("wall_s", "sim_s", "pruner_s", "decide_s")

EPISODE_SCHEMA = pa.schema([(n, t) for n, t, _ in EPISODE_COLUMNS])
#: The columns that say a row's rules: the label and one per rule field.
RULE_COLUMNS = ["rules", *(name for name, _, _ in _rule_columns())]
TRACE_SCHEMA = pa.schema([(n, t) for n, t, _ in TRACE_COLUMNS])

#: The episode columns that may be null: a checkpoint (and its rules) only for a learned pruner,
#: the time limit only when one is set. Every other column is never null.
NULLABLE_EPISODE_COLUMNS = frozenset({"checkpoint", "checkpoint_rules", "time_limit_s"})


#: The run sidecar ``run-<run_id>.json``: (key, JSON type, meaning), every key always present.
RUN_INFO_FIELDS: list[tuple[str, str, str]] = [
    ("run_id", "string", "id of the run, as in its rows"),
    ("command", "string", "the gsparse command that ran it: eval or sweep"),
    ("executor", "string", "where its episodes ran: local (a process pool) or ray; null for another executor"),
    ("workers", "integer", "worker processes of the local pool, CPUs of a local Ray runtime; null for a Ray cluster"),
    ("host", "string", "host name of the machine that ran the command (with a Ray cluster: the driver's)"),
    ("cpu_model", "string", "that machine's CPU model: /proc/cpuinfo's model name, else platform.processor(); null if neither"),
    ("logical_cores", "integer", "that machine's logical cores (os.cpu_count)"),
    ("torch_threads", "integer", "torch threads per worker process where a learned pruner ran, else null"),
    ("version", "string", "graphsparse-cli version"),
    ("timestamp", "string", "UTC time the run started, ISO 8601, as in its rows"),
]
NULLABLE_RUN_INFO_FIELDS = frozenset({"executor", "workers", "cpu_model", "torch_threads"})


class ResultsError(Exception):
    """A results folder that cannot be used; the message says why."""


class SchemaMismatch(ValueError):
    """Rows whose keys are not exactly the schema's columns, or null where the schema forbids it."""


def check_rows(rows: list[dict], schema: pa.Schema, nullable: frozenset[str] | None = None) -> None:
    """:class:`SchemaMismatch` when a row has a key the schema lacks or lacks one it has
    (``Table.from_pylist`` would drop the one and write nulls for the other, silently), or holds
    None in a column outside ``nullable`` (None: any column may be null)."""
    names = schema.names
    expected = set(names)
    for row in rows:
        if row.keys() != expected:
            extra, missing = sorted(row.keys() - expected), sorted(expected - row.keys())
            raise SchemaMismatch(f"row keys differ from the schema: unknown {extra}, missing {missing}")
        if nullable is not None:
            nulls = [k for k in names if row[k] is None and k not in nullable]
            if nulls:
                raise SchemaMismatch(f"null in non-nullable columns {nulls}")


def new_run_id(config_hash: str) -> tuple[str, str]:
    """(run id, ISO timestamp): unique per run, sortable by start time."""
    now = datetime.now(timezone.utc)
    return f"{now:%Y%m%dT%H%M%SZ}-{config_hash}-{secrets.token_hex(3)}", now.isoformat()


def prepare_output_dir(path: Path) -> None:
    """Make ``path`` a folder and prove it writable with a probe file, or raise
    :class:`ResultsError` having left nothing behind (folders it created are removed)."""
    path = Path(path)
    missing = []
    probe = path
    while not probe.exists() and probe.parent != probe:
        missing.append(probe)
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise ResultsError(f"--out {path}: {probe} is not a folder; give a folder path")
    try:
        path.mkdir(parents=True, exist_ok=True)
        test = temp_path(path / "write-probe")
        test.write_bytes(b"")
        test.unlink()
    except OSError as err:
        if missing:
            shutil.rmtree(missing[-1], ignore_errors=True)
        reason = err.strerror or type(err).__name__
        raise ResultsError(f"--out {path}: cannot write there ({reason}); give a writable folder") from None


def temp_path(path: Path) -> Path:
    """A hidden temporary sibling of ``path`` that keeps its suffix (writers pick formats by it)."""
    return path.with_name(f".{path.stem}.{os.getpid()}.{secrets.token_hex(4)}.tmp{path.suffix}")


def publish(tmp: Path, path: Path) -> None:
    """Move the finished ``tmp`` to ``path`` atomically; FileExistsError if ``path`` exists."""
    try:
        os.link(tmp, path)  # atomic, and never replaces an existing file
    finally:
        tmp.unlink(missing_ok=True)


def write_table_new(table: pa.Table, path: Path) -> None:
    """Write ``table`` to ``path`` atomically; raise FileExistsError if it exists already."""
    tmp = temp_path(path)
    try:
        pq.write_table(table, tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    publish(tmp, path)


def write_bytes_new(data: bytes, path: Path) -> None:
    """Write ``data`` to ``path`` atomically; raise FileExistsError if it exists already."""
    tmp = temp_path(path)
    tmp.write_bytes(data)
    publish(tmp, path)


def cpu_model() -> str | None:
    """This machine's CPU model: the first ``model name`` of /proc/cpuinfo, else
    ``platform.processor()``; None when neither says."""
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and value.strip():
                    return value.strip()
    except OSError:
        pass
    return platform.processor() or None


def run_info(
    run_id: str, timestamp: str, command: str, executor: str | None, workers: int | None, torch_threads: int | None
) -> dict:
    """The sidecar of a run (:data:`RUN_INFO_FIELDS`), this machine's fields filled in."""
    return {
        "run_id": run_id,
        "command": command,
        "executor": executor,
        "workers": workers,
        "host": platform.node() or "unknown",
        "cpu_model": cpu_model(),
        "logical_cores": os.cpu_count() or 1,
        "torch_threads": torch_threads,
        "version": __version__,
        "timestamp": timestamp,
    }


def run_info_path(out_dir: Path, run_id: str) -> Path:
    return Path(out_dir) / f"run-{run_id}.json"


def check_run_info(info: dict) -> None:
    """:class:`SchemaMismatch` unless ``info`` has exactly the keys of :data:`RUN_INFO_FIELDS`,
    null only where :data:`NULLABLE_RUN_INFO_FIELDS` allows."""
    expected = {name for name, _, _ in RUN_INFO_FIELDS}
    if info.keys() != expected:
        extra, missing = sorted(info.keys() - expected), sorted(expected - info.keys())
        raise SchemaMismatch(f"run info keys differ from RUN_INFO_FIELDS: unknown {extra}, missing {missing}")
    nulls = sorted(k for k, v in info.items() if v is None and k not in NULLABLE_RUN_INFO_FIELDS)
    if nulls:
        raise SchemaMismatch(f"null in non-nullable run info fields {nulls}")


def read_run_infos(results_dir: Path) -> dict[str, dict]:
    """Run id -> sidecar of every ``run-*.json`` in ``results_dir``; a run without one is simply
    absent (its machine is unknown). :class:`ResultsError` naming a sidecar that is not JSON."""
    infos: dict[str, dict] = {}
    for path in sorted(Path(results_dir).glob("run-*.json")):
        try:
            info = json.loads(path.read_text())
            infos[info["run_id"]] = info
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as err:
            raise ResultsError(f"cannot read run sidecar {path} ({type(err).__name__}); move it out of the folder") from None
    return infos


class ResultsWriter:
    """Buffers finished episodes and flushes them as new parts of one run's files; with
    ``info`` (:func:`run_info`), the first part that holds rows is preceded by the run's
    sidecar ``run-<run_id>.json``, which, as every file here, is never overwritten."""

    def __init__(self, out_dir: Path, run_id: str, flush_every_s: float = 20.0, info: dict | None = None) -> None:
        if info is not None:
            check_run_info(info)
        self.out_dir = Path(out_dir)
        self.run_id = run_id
        self.flush_every_s = flush_every_s
        self._info = info
        self._rows: list[dict] = []
        self._traces: list[dict] = []
        self._part = 0
        self._last_flush = time.monotonic()

    def add(self, row: dict, trace_rows: list[dict]) -> None:
        """Buffer one episode; :class:`SchemaMismatch` at once (nothing buffered) when its row or
        trace rows do not fit the schema."""
        check_rows([row], EPISODE_SCHEMA, NULLABLE_EPISODE_COLUMNS)
        check_rows(trace_rows, TRACE_SCHEMA, frozenset())
        self._rows.append(row)
        self._traces.extend(trace_rows)
        if time.monotonic() - self._last_flush >= self.flush_every_s:
            self.flush()

    def flush(self) -> None:
        """Write buffered rows as a new part (no-op when nothing is buffered).

        Ctrl-C and SIGTERM are held off while a part is written (in the main thread), so a part
        is published whole: its traces and its episodes, or neither.
        """
        self._last_flush = time.monotonic()
        if not self._rows:
            return
        main = threading.current_thread() is threading.main_thread()
        if main:
            signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            if self._info is not None:  # before the rows it describes; FileExistsError if there
                write_bytes_new(json.dumps(self._info, indent=2).encode() + b"\n", run_info_path(self.out_dir, self.run_id))
                self._info = None
            name = f"{self.run_id}-part{self._part:04d}.parquet"
            self._part += 1
            episodes = pa.Table.from_pylist(self._rows, schema=EPISODE_SCHEMA)  # checked in add()
            traces = pa.Table.from_pylist(self._traces, schema=TRACE_SCHEMA)
            for prefix, table in (("traces", traces), ("episodes", episodes)):
                path = self.out_dir / f"{prefix}-{name}"
                write_table_new(table, path)
            self._rows.clear()
            self._traces.clear()
        finally:
            if main:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, _HELD)


_HELD = {signal.SIGINT, signal.SIGTERM}


def markdown_cell(text: str) -> str:
    """``text`` safe in a Markdown table cell: no column break, no emphasis, no HTML."""
    for char, escaped in (("\\", "\\\\"), ("|", "\\|"), ("*", "\\*"), ("<", "&lt;"), (">", "&gt;")):
        text = text.replace(char, escaped)
    return text


def schema_markdown() -> str:
    """The dataset schema as Markdown tables, one per file kind (column or key, type, whether it
    may be null, meaning): the body of docs/reference/schema.md, written by ``python docs/generate.py``."""
    lines = []
    kinds = (
        ("episodes-*.parquet", "One row per (pruner, episode)", "columns", EPISODE_COLUMNS, NULLABLE_EPISODE_COLUMNS),
        ("traces-*.parquet", "One row per (pruner, episode, timestep)", "columns", TRACE_COLUMNS, frozenset()),
        ("run-*.json", "One JSON object per run: where and how it ran", "keys", RUN_INFO_FIELDS, NULLABLE_RUN_INFO_FIELDS),
    )
    for title, rows, unit, cols, nullable in kinds:
        lines += [f"## `{title}`", "", f"{rows}, {len(cols)} {unit}.", ""]
        lines += [f"| {unit[:-1]} | type | null | meaning |", "|---|---|---|---|"]
        lines += [f"| `{n}` | {t} | {'yes' if n in nullable else 'no'} | {markdown_cell(d)} |" for n, t, d in cols]
        lines.append("")
    return "\n".join(lines)
