"""``gsparse evolve``: CMA-ES over the linear rule, paired against ``tipsdest``
(:mod:`graphsparse_cli.train.es`).

A verb of its own, not ``gsparse train --algo es``: the search shares none of ``train``'s
options (preset, timesteps, environments, device, the PPO and agent sections) and has its own
(generations, population, step size, worlds per cell), and it runs its episodes through the
executor of ``eval`` and ``sweep`` (``--workers``, ``--executor``, ``--ray-address``), which
``train`` does not have. Its result is a checkpoint ``--pruner learned --checkpoint`` loads.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from graphsparse_cli.cli.common import (
    ExecutorOption,
    RayAddressOption,
    WorkersOption,
    build_executor,
    executor_errors,
    run_exit_code,
    usage_error,
)
from graphsparse_cli.config import PROFILES, Density

#: Under runs/, which git ignores.
DEFAULT_RUN_DIR = Path("runs") / "evolve"


def _ints(text: str, option: str, count: int) -> list[int]:
    parts = text.split(",")
    if len(parts) != count or not all(p.strip().isdigit() and int(p) >= 2 for p in parts):
        raise usage_error(f"{option} takes {count} comma-separated integers >= 2 (one per cell), got {text!r}")
    return [int(p) for p in parts]


def _cells(text: str) -> list[tuple[str, int]]:
    out = []
    for item in text.split(","):
        density, _, moves = item.partition(":")
        if density not in Density.__members__ or not moves.isdigit() or int(moves) < 1:
            names = ", ".join(Density.__members__)
            raise usage_error(f"--cells takes density:moves[,...] with density one of {names}, got {item!r}")
        out.append((density, int(moves)))
    return out


def evolve_command(
    generations: Annotated[int, typer.Option(help="Generations to run in all (a resumed search may raise it).")] = 16,
    population: Annotated[int, typer.Option(help="Candidates per generation, an even number (mirrored pairs).")] = 8,
    sigma: Annotated[float, typer.Option(help="CMA-ES's initial step size around tipsdest's weights.")] = 0.3,
    cells: Annotated[str, typer.Option(help="The configs the fitness scores, density:moves,...")] = "moderate:100,dense:1000",
    worlds: Annotated[str, typer.Option(help="Fresh training worlds per generation, one count per cell.")] = "200,64",
    validation: Annotated[str, typer.Option(help="Validation worlds, one count per cell.")] = "300,100",
    validate_every: Annotated[int, typer.Option(help="Validate the search's mean every this many generations.")] = 4,
    seed: Annotated[int, typer.Option(help="Search seed: its candidates and its training worlds.")] = 1,
    rules: Annotated[str, typer.Option(help=f"Rule profile: {', '.join(PROFILES)}.")] = "fair",
    workers: WorkersOption = 0,
    executor: ExecutorOption = "local",
    ray_address: RayAddressOption = None,
    run_dir: Annotated[Path, typer.Option(help="Folder for the search's log, episodes and checkpoints.")] = DEFAULT_RUN_DIR,
    resume: Annotated[bool, typer.Option(help="Continue the search in --run-dir.")] = False,
    progress: Annotated[bool, typer.Option(help="Show the progress bar.")] = True,
) -> int:
    """Search the linear rule's weights with CMA-ES, scored by the paired gain over tipsdest; best.pt is picked on validation."""
    from graphsparse_cli.train.es import Cell, ESConfig, ESRunError, check_run_dir, evolve

    try:
        from graphsparse_cli.train.es import require_cma

        require_cma()
    except ImportError as err:
        raise usage_error(str(err)) from None
    where = _cells(cells)
    counts, held = _ints(worlds, "--worlds", len(where)), _ints(validation, "--validation", len(where))
    if rules not in PROFILES:
        raise usage_error(f"--rules takes one of {', '.join(PROFILES)}, got {rules!r}")
    try:
        cfg = ESConfig(generations, population, sigma, seed, rules,
                       tuple(Cell(d, m, w, v) for (d, m), w, v in zip(where, counts, held)), validate_every)  # fmt: skip
        check_run_dir(cfg, run_dir, resume)
    except (ValueError, ESRunError) as err:
        raise usage_error(str(err)) from None
    if run_dir.exists() and not run_dir.is_dir():
        raise usage_error(f"--run-dir {run_dir} is a file; expected a folder")
    per_generation = sum(c.worlds for c in cfg.cells) * (population + 1)
    pool, on = build_executor(executor, ray_address, workers, per_generation)
    typer.echo(
        f"CMA-ES over the linear rule, rules {rules}: {generations} generations of {population} candidates, "
        + ", ".join(f"{c.density} {c.moves} on {c.worlds} worlds" for c in cfg.cells) + f", seed {seed}, on {on}"
    )
    try:
        with executor_errors():
            result = evolve(cfg, run_dir, pool, resume=resume, progress=progress)
    except ESRunError as err:
        raise usage_error(str(err)) from None
    best = result.best
    if best is not None:
        gains = ", ".join(f"{c.density} {c.moves} {best[f'gain_{c.name}']:+.2f} +- {best[f'se_{c.name}']:.2f} pp"
                          for c in cfg.cells)  # fmt: skip
        typer.echo(f"best validated mean: generation {best['generation']}, gain over tipsdest {gains}")
    saved = f"{run_dir}/ ({result.generations} generations: es_log.parquet, best.pt, mean.pt, learning_curve.png)"
    return run_exit_code(result.wall_s, result.interrupted, saved, "rerun with --resume to continue")
