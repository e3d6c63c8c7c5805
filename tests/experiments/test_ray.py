"""The Ray executor: a local Ray runtime (2 CPUs) runs the local pool's units to the same rows,
survives a killed worker without losing or duplicating a row, and stops on Ctrl-C like the pool."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import pytest

from graphsparse_cli.agent.shipped import SHIPPED_LABEL
from graphsparse_cli.cli.app import main
from graphsparse_cli.experiments.evaluate import LocalPool
from graphsparse_cli.experiments.results import TIMING_COLUMNS
from graphsparse_cli.experiments.sweep import Cell, Grid, run_sweep

ray = pytest.importorskip("ray")

from graphsparse_cli.experiments.ray_pool import ClusterError, RayPool  # noqa: E402 - needs ray

GRID = Grid("tiny", (Cell("sparse", 8, 3), Cell("dense", 40, 3)), ("none", "random", "frontier", "learned"), seed=11)
VOLATILE = ["run_id", "timestamp", *TIMING_COLUMNS]
KEYS = ["config_hash", "pruner", "checkpoint", "seed"]


def _rows(folder: Path) -> pl.DataFrame:
    return pl.read_parquet(sorted(folder.glob("episodes-*.parquet"))).drop(VOLATILE).sort(KEYS)


def _traces(folder: Path) -> pl.DataFrame:
    return pl.read_parquet(sorted(folder.glob("traces-*.parquet"))).drop("run_id").sort(
        "config_hash", "pruner", "seed", "timestep"
    )


@pytest.fixture(scope="module")
def runtime():
    """One local runtime for the module; RayPool leaves a runtime it did not start running."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    run_sweep(GRID, out, LocalPool(1), progress=False, checkpoint=SHIPPED_LABEL)
    return _rows(out), _traces(out)


def test_ray_rows_equal_the_local_pools(runtime, local_rows, tmp_path):
    outcome = run_sweep(GRID, tmp_path, RayPool(), progress=False, checkpoint=SHIPPED_LABEL)
    assert not outcome.run.interrupted and len(outcome.run.rows) == 24
    rows, traces = local_rows
    assert _rows(tmp_path).equals(rows)  # the learned pruner's weights came through the object store
    assert _traces(tmp_path).equals(traces)
    assert ray.is_initialized()  # not ours to shut down


def _busy_workers() -> list[int]:
    """Pids of Ray worker processes executing a unit (Ray titles them ``ray::ray_unit``)."""
    pids = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and (entry / "cmdline").read_bytes().startswith(b"ray::ray_unit"):
                pids.append(int(entry.name))
        except OSError:
            continue
    return pids


class KillAWorker:
    """``pool``, but after the first finished unit a worker in the middle of one is SIGKILLed."""

    def __init__(self, pool: RayPool) -> None:
        self.pool = pool
        self.killed: list[int] = []

    def run(self, units):
        for k, result in enumerate(self.pool.run(units)):
            if k == 0:
                deadline = time.monotonic() + 30
                while not self.killed and time.monotonic() < deadline:
                    for pid in _busy_workers()[:1]:
                        os.kill(pid, signal.SIGKILL)
                        self.killed.append(pid)
                    time.sleep(0.01)
            yield result


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="finds Ray workers through /proc")
def test_a_killed_worker_loses_no_row_and_duplicates_none(runtime, local_rows, tmp_path):
    executor = KillAWorker(RayPool())
    outcome = run_sweep(GRID, tmp_path, executor, progress=False, checkpoint=SHIPPED_LABEL)
    assert executor.killed, "no Ray worker was busy to kill"
    assert not outcome.run.interrupted and len(outcome.run.rows) == 24
    rows = _rows(tmp_path)
    assert rows.select(KEYS).is_duplicated().sum() == 0
    assert rows.equals(local_rows[0])  # the killed unit was retried, its row written once


def test_a_unit_lost_past_its_retries_is_one_error_and_the_finished_rows_stay(runtime, tmp_path):
    executor = KillAWorker(RayPool(max_retries=0))
    with pytest.raises(ClusterError, match="lost on the Ray cluster after 0 retries"):
        run_sweep(GRID, tmp_path, executor, progress=False, checkpoint=SHIPPED_LABEL)
    assert executor.killed
    rows = _rows(tmp_path)
    assert 1 <= rows.height < 24 and rows.select(KEYS).is_duplicated().sum() == 0  # a rerun resumes from these


def test_eval_on_ray_gives_the_local_rows(runtime, tmp_path, capsys):
    args = ["eval", "--episodes", "3", "--moves", "15", "--pruner", "none,frontier", "--seed", "5", "--no-progress"]
    for executor in ("local", "ray"):
        code, _ = _cli([*args, "--out", str(tmp_path / executor), "--executor", executor], capsys)
        assert code == 0
    assert _rows(tmp_path / "local").equals(_rows(tmp_path / "ray"))


def _cli(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    _, err = capsys.readouterr()
    return exit_info.value.code, err


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("command", ["eval", "sweep"])
@pytest.mark.parametrize(
    "args, says",
    [
        (["--executor", "spark"], "--executor must be one of local, ray"),
        (["--executor", "ray", "--ray-address", "headnode"], "accepted: HOST:PORT"),
        (["--executor", "ray", "--ray-address", "127.0.0.1:99999"], "accepted: HOST:PORT"),
        (["--executor", "ray", "--ray-address", "127.0.0.1:{port}"], "is not reachable"),
        (["--ray-address", "127.0.0.1:6379"], "applies to --executor ray"),
        (["--executor", "ray", "--ray-address", "127.0.0.1:{port}", "--workers", "2"], "--workers"),
    ],
)
def test_bad_executor_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, command, args, says):
    out = tmp_path / "res"
    args = [a.replace("{port}", str(_closed_port())) for a in args]
    extra = ["--episodes", "1"] if command == "eval" else ["--episodes-scale", "0.01"]
    code, err = _cli([command, "--out", str(out), *extra, *args], capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("gsparse: error:") and says in lines[0], err
    assert not out.exists()


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_an_interrupted_ray_sweep_saves_what_finished_and_a_rerun_finishes_it(tmp_path, how):
    """As with the local pool: Ctrl-C (SIGINT to the whole process group, as a terminal sends it)
    or SIGTERM to the driver exits 130 with every finished episode saved and no Ray process
    left; a rerun finishes the rest (checked once)."""
    grid = tmp_path / "g.toml"
    grid.write_text('pruners = ["none", "random"]\nseed = 3\n[[config]]\ndensity = "dense"\nmoves = 30\nepisodes = 150\n')
    out = tmp_path / "res"
    cmd = [sys.executable, "-m", "graphsparse_cli.cli.app", "sweep", "--grid", str(grid), "--out", str(out),
           "--executor", "ray", "--workers", "2"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})  # fmt: skip
    seen, done, deadline = "", 0, time.monotonic() + 180
    while done < 5 and time.monotonic() < deadline:  # the bar counts a few finished episodes
        chunk = os.read(proc.stderr.fileno(), 4096).decode()
        if not chunk:
            break
        seen += chunk
        done = max((int(c) for c in re.findall(r"(\d+)/300", seen)), default=0)
    assert proc.poll() is None, f"the sweep ended before it could be interrupted: {seen[-500:]}"
    if how == "ctrl-c":
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in stderr, stderr[-500:]
    saved = pl.read_parquet(sorted(out.glob("episodes-*.parquet"))).height
    assert done <= saved < 300
    time.sleep(1)
    left = subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert left == [], "Ray processes outlived the interrupted sweep"
    if how == "sigterm":
        return
    again = subprocess.run([*cmd, "--no-progress"], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and f"{saved} already in" in again.stdout, again.stderr[-500:]
    rows = _rows(out)
    assert rows.height == 300 and rows.select(KEYS).is_duplicated().sum() == 0
