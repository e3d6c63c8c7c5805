"""Option parsing shared by the commands."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Iterator, Optional

import typer
from typer import Abort, TyperException

__all__ = ["Abort", "CommandError", "TyperException", "UsageError"]

from graphsparse_cli.config import PROFILES, Rules, SimConfig, make_rules, make_sim_config, parse_sim_sets
from graphsparse_cli.experiments.evaluate import Executor, ExecutorError, LocalPool, available_cores
from graphsparse_cli.experiments.pruners import PRUNERS
from graphsparse_cli.experiments.ray_pool import AddressError, RayPool, check_address, ray_available
from graphsparse_cli.experiments.results import ResultsError, prepare_output_dir

#: The --pruner help text: the registry's names.
PRUNER_HELP = f"Comma list of pruners: {', '.join(PRUNERS)}."


class CommandError(TyperException):
    """A command that cannot go on: one line on stderr (the message), exit code 1. A
    :class:`typer.TyperException`, as typer's own parse errors are, so ``gsparse``'s entry point
    reports both the same way (public API: no import from typer's vendored click)."""

    exit_code = 1

    def format_message(self) -> str:
        return str(self)


class UsageError(CommandError):
    """Bad input (a value, a path): one line naming what is accepted, exit code 2."""

    exit_code = 2


def usage_error(message: str) -> UsageError:
    return UsageError(message)


def parse_pruners(text: str) -> list[str]:
    """Comma-separated pruner names, validated, duplicates dropped, order kept."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise usage_error(f"--pruner is empty; accepted: a comma list of {', '.join(PRUNERS)}")
    for n in names:
        if n not in PRUNERS:
            raise usage_error(f"unknown pruner {n!r}; accepted: a comma list of {', '.join(PRUNERS)}")
    return list(dict.fromkeys(names))


#: ``--checkpoint`` of eval, render and sweep.
CheckpointOption = Annotated[
    Optional[Path],
    typer.Option(
        help="Learned pruner weights [default: the checkpoint shipped for the run's rules; clean takes paper's].",
        show_default=False,
    ),
]


def resolve_checkpoint(pruners: list[str], checkpoint: Path | None, rules: Rules) -> tuple[str | None, Rules | None]:
    """(label, rules it was trained under) of the learned pruner's checkpoint, (None, None) when
    it is not asked for; without ``checkpoint``, the shipped default of the run's ``rules``
    (:func:`~graphsparse_cli.agent.shipped.shipped_checkpoint`). Checked by loading it: a
    missing, corrupt or mismatched checkpoint is a usage error."""
    if "learned" not in pruners:
        if checkpoint is not None:
            raise usage_error("--checkpoint applies to the learned pruner; add learned to --pruner")
        return None, None
    from graphsparse_cli.agent.checkpoint import CheckpointError
    from graphsparse_cli.agent.pruner import load_pruner
    from graphsparse_cli.agent.shipped import checkpoint_label

    label = checkpoint_label(checkpoint, rules)
    try:
        pruner = load_pruner(label)
    except CheckpointError as err:
        raise usage_error(str(err)) from None
    return label, pruner.trained_rules


def warn_rules_mismatch(label: str | None, trained: Rules | None, used: list[Rules]) -> None:
    """One warning line on stderr per rule set of the run that the checkpoint did not learn."""
    if label is None or trained is None:
        return
    from graphsparse_cli.agent.checkpoint import rules_warning

    for rules in dict.fromkeys(used):
        if (line := rules_warning(label, trained, rules)) is not None:
            typer.echo(line, err=True)


#: ``--rules`` and ``--set`` of eval, render, sweep (and train's ``--rules``).
RulesOption = Annotated[
    str, typer.Option(help=f"Rule profile (docs/rules.md §0): {', '.join(PROFILES)}; paper = the authors' later revision.")
]
SetOption = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Override one rule field: sim.FIELD=VALUE (repeatable), e.g. sim.node_clearance=5."),
]


def build_rules(profile: str, sets: list[str] | None) -> Rules:
    """The rules of ``--rules`` with every ``--set sim.field=value`` applied; a usage error
    (one line, exit 2) names what is accepted."""
    try:
        return make_rules(profile, parse_sim_sets(sets or []))
    except ValueError as err:
        raise usage_error(str(err)) from None


#: ``--executor``, ``--ray-address`` and ``--workers`` of eval and sweep.
EXECUTORS = ("local", "ray")
ExecutorOption = Annotated[
    str, typer.Option(help="Where episodes run: local (a process pool) or ray (Ray tasks; see --ray-address).")
]
RayAddressOption = Annotated[
    Optional[str],
    typer.Option(
        help="With --executor ray: a running cluster, HOST:PORT of its head or ray://HOST:PORT (Ray Client) "
        "[default: start a local Ray runtime].",
        show_default=False,
    ),
]
WorkersOption = Annotated[
    int, typer.Option(help="Worker processes (local pool or local Ray runtime) [default: all cores].", show_default=False)
]


def build_executor(kind: str, address: str | None, workers: int, units: int) -> tuple[Executor, str]:
    """(executor, a few words saying where the episodes run) for the options, checked: a bad
    kind, a missing Ray, or an unreachable address is a usage error (one line, exit 2)."""
    if kind not in EXECUTORS:
        raise usage_error(f"--executor must be one of {', '.join(EXECUTORS)}; got {kind!r}")
    if workers < 0:
        raise usage_error(f"--workers must be >= 0 (0 = all cores), got {workers}")
    if kind == "local":
        if address is not None:
            raise usage_error("--ray-address applies to --executor ray")
        n = max(1, min(workers or available_cores(), units))
        return LocalPool(n), f"{n} workers"
    if not ray_available():
        raise usage_error("--executor ray needs Ray, which is not installed: pip install 'graphsparse-cli[ray]'")
    if address is None:
        n = workers or available_cores()
        return RayPool(workers=n), f"a local Ray runtime of {n} CPUs"
    if workers:
        raise usage_error("--workers sizes the local pool or a local Ray runtime; a cluster's tasks use all its CPUs")
    pool = RayPool(address=address)
    try:
        check_address(address)
        pool.connect()  # joined before anything is written
    except AddressError as err:
        raise usage_error(str(err)) from None
    return pool, f"the Ray cluster at {address}"


@contextmanager
def executor_errors() -> Iterator[None]:
    """A unit the executor could not run (local or Ray) ends the command in one line, exit 1
    (rows so far saved)."""
    try:
        yield
    except ExecutorError as err:
        raise CommandError(str(err)) from None


def build_config(
    density: str,
    moves: int,
    growth_budget: int | None,
    prune_frac: float,
    time_limit: float | None,
    rules: Rules | None = None,
) -> SimConfig:
    try:
        return make_sim_config(density, moves, growth_budget, prune_frac, time_limit, rules or make_rules("paper"))
    except ValueError as err:
        raise usage_error(str(err)) from None


def require_positive(name: str, value: int) -> None:
    if value <= 0:
        raise usage_error(f"{name} must be a positive integer, got {value}")


MAX_SEED = 2**63 - 1


def require_seeds(seed: int, count: int) -> None:
    """Seeds ``seed .. seed + count - 1`` must be non-negative 64-bit integers."""
    if seed < 0 or seed + count - 1 > MAX_SEED:
        raise usage_error(f"--seed must be an integer in [0, {MAX_SEED - count + 1}] for {count} episodes, got {seed}")


def output_dir(path: Path) -> Path:
    """Validate (and create) the output folder; call it last, after every other check."""
    try:
        prepare_output_dir(path)
    except ResultsError as err:
        raise usage_error(str(err)) from None
    return path


def run_exit_code(wall_s: float, interrupted: bool, saved: str, rerun_hint: str) -> int:
    """Say what a run saved (on stderr when interrupted) and give its exit code (130 / 0)."""
    if interrupted:
        typer.echo(f"interrupted after {wall_s:.1f} s: {saved}; {rerun_hint}", err=True)
        return 130
    typer.echo(f"{wall_s:.1f} s; wrote {saved}")
    return 0
