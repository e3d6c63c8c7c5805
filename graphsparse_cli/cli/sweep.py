"""``gsparse sweep``: run a named or TOML grid of paired episodes, resumable."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from graphsparse_cli.agent.shipped import shipped_checkpoint
from graphsparse_cli.cli.common import (
    CheckpointOption,
    ExecutorOption,
    RayAddressOption,
    RulesOption,
    SetOption,
    WorkersOption,
    build_executor,
    build_rules,
    executor_errors,
    output_dir,
    resolve_checkpoint,
    run_exit_code,
    usage_error,
    warn_rules_mismatch,
)
from graphsparse_cli.experiments.sweep import GRIDS, GridError, SweepOutcome, load_grid, plan, run_sweep

#: Under runs/, which git ignores: a sweep on the defaults leaves the checkout clean (the
#: committed datasets, results/sweep and the others, are written by naming them with --out).
DEFAULT_OUT = Path("runs") / "sweep"


def sweep_command(
    grid: Annotated[str, typer.Option(help=f"Grid: {', '.join(GRIDS)}, or a TOML file.")] = "table1",
    workers: WorkersOption = 0,
    executor: ExecutorOption = "local",
    ray_address: RayAddressOption = None,
    episodes_scale: Annotated[float, typer.Option(help="Multiply every cell's episode count (quick runs: 0.1).")] = 1.0,
    time_limit: Annotated[
        Optional[float], typer.Option(help="Wall-clock limit per episode in s, as the authors' runs (off by default).")
    ] = None,
    out: Annotated[Path, typer.Option(help="Parquet dataset folder; a rerun skips what is there.")] = DEFAULT_OUT,
    checkpoint: CheckpointOption = None,
    rules: RulesOption = "paper",
    set_: SetOption = None,
    progress: Annotated[bool, typer.Option(help="Show the progress bar.")] = True,
) -> int:
    """Run a grid of paired episodes; episodes already in --out are skipped (resume)."""
    if not (math.isfinite(episodes_scale) and episodes_scale > 0):
        raise usage_error(f"--episodes-scale must be a number > 0, got {episodes_scale}")
    sim_rules = build_rules(rules, set_)
    try:
        spec = load_grid(grid)
    except GridError as err:
        raise usage_error(str(err)) from None
    label, trained = None, None
    if "learned" in spec.pruners and (checkpoint is not None or shipped_checkpoint(sim_rules).is_file()):
        label, trained = resolve_checkpoint(["learned"], checkpoint, sim_rules)
    elif checkpoint is not None:
        raise usage_error(f"--checkpoint applies to the learned pruner, which grid {spec.name} does not run")
    try:
        units, missing = plan(spec, episodes_scale, time_limit, label, sim_rules)
    except (GridError, ValueError) as err:
        raise usage_error(str(err)) from None
    pool, where = build_executor(executor, ray_address, workers, len(units))
    out = output_dir(out)
    warn_rules_mismatch(label, trained, [u.config.rules for u in units if u.pruner == "learned"])  # after every check
    if missing:
        typer.echo(f"pruners not available in this installation (no checkpoint), left out: {', '.join(missing)}")

    def say_other_rows(planned: SweepOutcome) -> None:  # before any unit runs
        if planned.other_rows:
            n = planned.other_rows
            typer.echo(
                f"{out} holds {n:,} {'row' if n == 1 else 'rows'} of other configs (config hashes not in this grid); "
                "they are kept and not rerun",
                err=True,
            )

    try:
        with executor_errors():
            outcome = run_sweep(spec, out, pool, episodes_scale, time_limit, progress, label, sim_rules, say_other_rows)
    except GridError as err:
        raise usage_error(str(err)) from None
    typer.echo(
        f"grid {spec.name}: {outcome.planned} episodes planned, {outcome.skipped} already in {out}/"
    )
    run = outcome.run
    if run is None:
        typer.echo("nothing left to run")
        return 0
    saved = f"{len(run.rows)} new episodes in {out}/ (run {run.run_id}, on {where})"
    return run_exit_code(run.wall_s, run.interrupted, saved, "rerun the same command to finish")
