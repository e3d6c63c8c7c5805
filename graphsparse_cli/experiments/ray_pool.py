"""The Ray executor (``--executor ray``): the local pool's episode units as Ray tasks.

A unit is a pure function of (config, pruner, checkpoint, seed), so the rows are the local pool's
(timings aside) wherever the tasks run. What this executor guarantees, and how:

- **At most a window in flight** (two units per CPU of the cluster), submitted in plan order
  (episode-major, as the local pool), so the pairs of an episode finish together and an
  interruption leaves little half-done work.
- **A dead worker costs one retry, never a duplicate row.** A worker process that dies mid-unit
  (killed, out of memory, its node lost) makes Ray rerun the task (``max_retries``); the caller
  sees a unit's result once, when its task's result arrives, and only then writes the row. A unit
  whose *code* raises is not retried: the error reaches the caller, as with the local pool.
- **Stopping stops the work.** Closing the generator (Ctrl-C, SIGTERM, an error) shuts down a
  runtime this process started, which kills its workers and the units in flight. Joined to a
  cluster, the job's workers are killed when the driver disconnects (``gsparse`` exits); a
  caller who initialised Ray itself sees the at most one window of units in flight finish and
  their results dropped. (Units are not cancelled one by one: in ray 2.61 a force-cancel that
  meets a task finishing at that moment is a fatal error of the driver,
  ``TaskManager::CompletePendingTask``, exit 1 without saving the rows.)
- **Signals as with the local pool.** ``ray.init`` first installs a SIGTERM handler that exits
  at once; a SIGTERM during the start becomes KeyboardInterrupt, and afterwards the caller's
  handler is put back, so SIGTERM saves the finished episodes. A private runtime's daemons
  start with SIGINT blocked, so a terminal's Ctrl-C (sent to the whole process group) reaches
  only the driver, which then shuts them down; a Ctrl-C during the start takes effect once
  the runtime is up.
- **Checkpoints travel with the tasks.** The driver reads each checkpoint file once and puts its
  bytes in the object store; a worker loads the learned pruner from those bytes, so a
  ``--checkpoint`` on the driver's disk works on nodes that do not share it. Rows keep the
  driver's label.
- **One code version.** Each task carries the driver's package version; a worker running another
  ``graphsparse-cli`` raises an error naming both instead of writing rows of other code.

``address`` None starts a private local runtime (``workers`` CPUs; the default); otherwise it is
a running cluster: ``HOST:PORT`` of its head (gsparse runs on a node of the cluster) or
``ray://HOST:PORT`` (Ray Client, from outside it). :func:`check_address` vets it beforehand.
"""

from __future__ import annotations

import itertools
import logging
import os
import signal
import socket
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from typing import ClassVar, Iterator

from graphsparse_cli import __version__
from graphsparse_cli.agent.shipped import checkpoint_path
from graphsparse_cli.episode import EpisodeResult, warm_up
from graphsparse_cli.experiments.evaluate import (
    RESUME_HINT,
    WINDOW_PER_WORKER,
    ExecutorError,
    Unit,
    available_cores,
    run_unit,
)
from graphsparse_cli.prune.base import Pruner

#: Seconds to wait for a TCP connection to ``--ray-address`` before calling it unreachable.
CONNECT_TIMEOUT_S = 3.0

_warm = False


class AddressError(ValueError):
    """A ``--ray-address`` that is malformed, not reachable or not a Ray cluster (one-line message)."""


class ClusterError(ExecutorError):
    """The cluster could not run a unit: its worker died more often than the retries allow, or a
    node runs another version of the package (one-line message; finished episodes are saved)."""


class VersionMismatch(RuntimeError):
    """Raised in a worker whose package version is not the driver's."""


def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def check_address(address: str) -> None:
    """Raise AddressError unless ``address`` is ``[ray://]HOST:PORT`` and accepts a TCP connection."""
    accepted = "accepted: HOST:PORT of a Ray head node (e.g. 10.0.0.5:6379) or ray://HOST:PORT (Ray Client)"
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise AddressError(f"--ray-address {address!r} is not an address; {accepted}")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise AddressError(
            f"--ray-address {address} is not reachable ({reason}); start a head node there "
            "(ray start --head) or leave --ray-address out to start a local Ray runtime"
        ) from None


@contextmanager
def _sigint_held() -> Iterator[None]:
    """Start processes with SIGINT blocked (the mask survives fork and exec), and deliver a
    SIGINT that arrived meanwhile as KeyboardInterrupt afterwards.

    A terminal's Ctrl-C reaches the whole foreground process group, the local runtime's
    daemons included (the GCS dies of it), while the driver still needs them to wind down. With
    SIGINT blocked in them only the driver sees it, and shuts them down in order.
    """
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    caught: list[int] = []
    if previous is not signal.SIG_IGN:  # another thread may take it: note it, raise it after
        signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


def _learned_from_bytes(unit: Unit, blob: bytes) -> Pruner:
    """The learned pruner from checkpoint bytes (a temporary file), labelled as on the driver."""
    from graphsparse_cli.agent.pruner import load_pruner

    fd, name = tempfile.mkstemp(prefix="gsparse-ckpt-", suffix=".pt")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        return load_pruner(name, label=unit.checkpoint)
    finally:
        os.unlink(name)


def ray_unit(unit: Unit, blob_ref: list, version: str) -> EpisodeResult:
    """One unit in a Ray worker; ``blob_ref`` = [ObjectRef of checkpoint bytes] or [] (nested
    in a list so Ray does not fetch the bytes for a worker that already built its pruner)."""
    global _warm
    if version != __version__:
        raise VersionMismatch(
            f"a Ray worker runs graphsparse-cli {__version__}, the driver {version}; install one version on every node"
        )
    if not _warm:  # as the local pool's initializer: no episode's wall time pays for compiling
        warm_up()
        _warm = True
    if not blob_ref:
        return run_unit(unit)
    import ray

    return run_unit(unit, lambda u: _learned_from_bytes(u, ray.get(blob_ref[0])))


@dataclass(frozen=True)
class RayPool:
    """Runs units as Ray tasks on a local runtime (``address`` None) or a running cluster."""

    address: str | None = None
    workers: int = 0  # CPUs of a local runtime; 0 = every core (ignored with an address)
    max_retries: int = 3
    kind: ClassVar[str] = "ray"

    @property
    def worker_count(self) -> int | None:
        """CPUs of a local runtime; None on a cluster (its CPUs are the cluster's to say)."""
        return None if self.address is not None else self.workers or available_cores()

    def connect(self) -> bool:
        """Initialise Ray unless it is already; True when this call started it. A failure to
        join a cluster raises AddressError (Ray itself may wait a long time on an address that
        accepts connections but is not a Ray head)."""
        import ray

        if ray.is_initialized():
            return False
        quiet = {"log_to_driver": False, "logging_level": logging.WARNING}  # the progress bar stays one line
        sigterm = signal.getsignal(signal.SIGTERM)  # Ray's driver installs its own (exit at once)
        try:
            if self.address is None:
                with _sigint_held():
                    ray.init(address="local", num_cpus=self.workers or available_cores(), include_dashboard=False, **quiet)
            else:
                ray.init(address=self.address, **quiet)
        except SystemExit as stop:  # Ray's SIGTERM handler, set first thing in ray.init, fired
            if stop.code != signal.SIGTERM:
                raise
            raise KeyboardInterrupt from None  # as the caller's handler would; Ray's atexit cleans up
        except Exception as err:  # noqa: BLE001 - Ray raises ConnectionError, ValueError, RuntimeError...
            if self.address is None:
                raise
            reason = (str(err).strip().splitlines() or [type(err).__name__])[0]
            raise AddressError(f"could not join the Ray cluster at {self.address}: {reason}") from None
        finally:  # the caller's handler: SIGTERM stops a run with its rows saved, as Ctrl-C
            signal.signal(signal.SIGTERM, sigterm)
        return True

    def run(self, units: list[Unit]) -> Iterator[EpisodeResult]:
        import ray

        started = self.connect()
        pending: list = []
        try:
            task = ray.remote(ray_unit).options(num_cpus=1, max_retries=self.max_retries, retry_exceptions=False)
            labels = dict.fromkeys(u.checkpoint for u in units if u.checkpoint is not None)
            blobs = {label: [ray.put(checkpoint_path(label).read_bytes())] for label in labels}
            cpus = int(ray.cluster_resources().get("CPU", 1))
            todo = iter(units)

            def submit(batch: Iterator[Unit]) -> None:
                pending.extend(task.remote(u, blobs.get(u.checkpoint, []), __version__) for u in batch)

            submit(itertools.islice(todo, max(WINDOW_PER_WORKER * cpus, 2)))
            while pending:
                done, _ = ray.wait(pending, num_returns=1)
                pending.remove(done[0])
                result = self._result(done[0])
                submit(itertools.islice(todo, 1))
                yield result
        finally:  # also reached on Ctrl-C / SIGTERM in the caller (generator close)
            if started:  # kills the workers, and with them the units in flight
                ray.shutdown()

    def _result(self, ref: object) -> EpisodeResult:
        """A finished task's result; a unit's own error is raised as with the local pool."""
        import ray

        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as err:
            if isinstance(err.cause, VersionMismatch):
                raise ClusterError(str(err.cause)) from None
            raise
        except ray.exceptions.RayError as err:
            raise ClusterError(
                f"a unit was lost on the Ray cluster after {self.max_retries} retries ({type(err).__name__}); {RESUME_HINT}"
            ) from None
