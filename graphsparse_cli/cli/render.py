"""``gsparse render``: the final state of one world per pruner as PNG (Fig. 1), or an MP4."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from graphsparse_cli.cli.common import (
    PRUNER_HELP,
    CheckpointOption,
    RulesOption,
    SetOption,
    build_config,
    build_rules,
    output_dir,
    parse_pruners,
    require_seeds,
    resolve_checkpoint,
    usage_error,
)
from graphsparse_cli.config import Density
from graphsparse_cli.experiments.render import render_episode_files

#: Under runs/, which git ignores: a render on the defaults leaves the checkout clean.
DEFAULT_OUT = Path("runs") / "render"


def render_command(
    density: Annotated[Density, typer.Option(help="Obstacle density of the world.")] = Density.dense,
    seed: Annotated[int, typer.Option(help="World seed.")] = 3,
    moves: Annotated[int, typer.Option(help="Move budget lambda_M = lambda_R.")] = 300,
    pruner: Annotated[str, typer.Option(help=PRUNER_HELP)] = "none,random",
    checkpoint: CheckpointOption = None,
    rules: RulesOption = "paper",
    set_: SetOption = None,
    prune_frac: Annotated[float, typer.Option(help="lambda_f, in [0, 1).")] = 0.96,
    out: Annotated[Path, typer.Option(help="Folder for the images.")] = DEFAULT_OUT,
    video: Annotated[bool, typer.Option(help="Also write an MP4 of each episode, one frame per timestep.")] = False,
    scale: Annotated[int, typer.Option(help="Upscaling of the 250 px frames (nearest neighbour), 1..8.")] = 3,
) -> int:
    """Render the world and each pruner's final known map with its graph (the paper's Fig. 1)."""
    require_seeds(seed, 1)
    if not 1 <= scale <= 8:
        raise usage_error(f"--scale must be an integer in 1..8, got {scale}")
    names = parse_pruners(pruner)
    config = build_config(density.value, moves, None, prune_frac, None, build_rules(rules, set_))
    label, _ = resolve_checkpoint(names, checkpoint, config.rules)
    out = output_dir(out)
    try:
        written = render_episode_files(config, names, seed, out, scale, video, label)
    except FileExistsError as err:
        raise usage_error(f"{err.filename} exists; choose another --out or remove it") from None
    for path, row in written:
        extra = f": coverage {row['coverage_pct']:.1f} %, {row['nodes_end']} nodes" if row else ""
        typer.echo(f"wrote {path}{extra}")
    return 0
