"""``gsparse train``: PPO training of the learned pruner (see :mod:`graphsparse_cli.train.loop`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from graphsparse_cli.cli.common import require_positive, run_exit_code, usage_error
from graphsparse_cli.config import Density
from graphsparse_cli.train.config import PRESETS, ConfigError, apply_overrides, resolve

#: Under runs/, which git ignores.
DEFAULT_RUN_DIR = Path("runs") / "train"


def train_command(
    preset: Annotated[str, typer.Option(help=f"Hyperparameter preset: {', '.join(PRESETS)}.")] = "cpu",
    timesteps: Annotated[
        Optional[int], typer.Option(help="Training timesteps [default: the preset's].", show_default=False)
    ] = None,
    density: Annotated[
        Optional[Density], typer.Option(help="Training world density [default: the preset's, dense].", show_default=False)
    ] = None,
    moves: Annotated[
        Optional[int],
        typer.Option(help="lambda_M = lambda_R of training episodes [default: the preset's, 100].", show_default=False),
    ] = None,
    envs: Annotated[
        Optional[int],
        typer.Option(help="Environments stepped together, one worker process each [default: the preset's].", show_default=False),
    ] = None,
    device: Annotated[str, typer.Option(help="auto, cpu or cuda.")] = "auto",
    seed: Annotated[
        Optional[int], typer.Option(help="Run seed: weights, noise, training worlds [default: 1].", show_default=False)
    ] = None,
    run_dir: Annotated[Path, typer.Option(help="Folder for config, checkpoints, log and curve.")] = DEFAULT_RUN_DIR,
    resume: Annotated[bool, typer.Option(help="Continue the run in --run-dir from its latest checkpoint.")] = False,
    config: Annotated[Optional[Path], typer.Option(help="TOML file with [agent], [ppo], [run], [sim] overrides.")] = None,
    rules: Annotated[str, typer.Option(help="Simulation rule profile: paper, clean or fair (docs/rules.md §0).")] = "paper",
    set_: Annotated[
        Optional[list[str]],
        typer.Option("--set", help="Override one setting: section.field=value (sections agent, ppo, run, sim; repeatable)."),
    ] = None,
    progress: Annotated[bool, typer.Option(help="Show the progress bar.")] = True,
) -> int:
    """Train the learned pruner with PPO; checkpoints, a Parquet log and a learning curve go to --run-dir."""
    from graphsparse_cli.agent.checkpoint import CheckpointError
    from graphsparse_cli.agent.policy import Agent, parameter_count
    from graphsparse_cli.train.loop import LATEST, check_resume, resolve_device, train
    from graphsparse_cli.train.tensorboard import tensorboard_available

    if device not in ("auto", "cpu", "cuda"):
        raise usage_error(f"--device must be auto, cpu or cuda, got {device!r}")
    run_over: dict[str, object] = {}
    for name, value in (("timesteps", timesteps), ("moves", moves), ("envs", envs)):
        if value is not None:
            require_positive(f"--{name}", value)
            run_over[name] = value
    if seed is not None:
        if seed < 0:
            raise usage_error(f"--seed must be a non-negative integer, got {seed}")
        run_over["seed"] = seed
    if density is not None:
        run_over["density"] = density.value
    try:
        cfg = resolve(preset, config, set_ or [], rules)
        cfg = apply_overrides(cfg, {"run": run_over}) if run_over else cfg
        dev = resolve_device(device)
    except (ConfigError, ValueError) as err:
        raise usage_error(str(err)) from None
    if cfg.ppo.update_timesteps % cfg.run.envs:
        raise usage_error(f"--envs {cfg.run.envs} must divide ppo.update_timesteps {cfg.ppo.update_timesteps}")
    if resume and not (run_dir / LATEST).is_file():
        raise usage_error(f"--resume: {run_dir / LATEST} does not exist; start the run without --resume")
    if not resume and (run_dir / LATEST).exists():
        raise usage_error(f"{run_dir} already holds a training run; pass --resume to continue it or choose another --run-dir")
    if run_dir.exists() and not run_dir.is_dir():
        raise usage_error(f"--run-dir {run_dir} is a file; expected a folder")
    if resume:
        try:
            check_resume(cfg, run_dir)
        except CheckpointError as err:
            raise usage_error(str(err)) from None
    r = cfg.run
    typer.echo(
        f"preset {cfg.preset}: {parameter_count(Agent(cfg.agent)):,} parameters, {r.timesteps:,} timesteps on "
        f"{r.density.value} worlds, {r.moves} moves, rules {cfg.sim.label()}, {r.envs} envs, seed {r.seed}, device {dev.type}"
    )
    try:
        result = train(cfg, run_dir, resume=resume, device=device, progress=progress)
    except CheckpointError as err:
        raise usage_error(str(err)) from None
    except KeyboardInterrupt:
        typer.echo(f"interrupted: the last finished update is in {run_dir / LATEST}; rerun with --resume to continue", err=True)
        return 130
    best = f"best validation coverage {result.best_coverage:.2f} %" if result.updates else "no update run"
    typer.echo(f"{result.updates} updates, {result.timesteps:,} timesteps; {best}")
    files = "latest.pt, best.pt, train_log.parquet, learning_curve.png" + (", tensorboard/" if tensorboard_available() else "")
    return run_exit_code(result.wall_s, False, f"{run_dir}/ ({files})", "")
