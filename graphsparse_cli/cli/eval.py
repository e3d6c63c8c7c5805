"""``gsparse eval``: paired evaluation of pruners, a summary table, a Parquet dataset."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import polars as pl
import typer

from graphsparse_cli.cli.common import (
    PRUNER_HELP,
    CheckpointOption,
    ExecutorOption,
    RayAddressOption,
    RulesOption,
    SetOption,
    WorkersOption,
    build_config,
    build_executor,
    build_rules,
    executor_errors,
    output_dir,
    parse_pruners,
    require_positive,
    require_seeds,
    resolve_checkpoint,
    run_exit_code,
    warn_rules_mismatch,
)  # fmt: skip
from graphsparse_cli.config import Density
from graphsparse_cli.experiments.evaluate import evaluate
from graphsparse_cli.experiments.pruners import comparison_pairs
from graphsparse_cli.experiments.summary import format_table, summarize

#: Under runs/, which git ignores: a run on the defaults leaves the checkout clean.
DEFAULT_OUT = Path("runs") / "eval"


def eval_command(
    density: Annotated[
        Density, typer.Option(help="Worlds: sparse, moderate, dense (spicy walls), open (v1's sparse).")
    ] = Density.dense,
    moves: Annotated[
        int, typer.Option(help="Budget lambda: the one counter (paper rules), or lambda_M = lambda_R (clean).")
    ] = 100,
    growth_budget: Annotated[
        Optional[int], typer.Option(help="Growth-attempt budget lambda_R of the clean rules [default: = --moves].")
    ] = None,
    episodes: Annotated[int, typer.Option(help="Episodes per pruner (episode i on world seed + i).")] = 200,
    pruner: Annotated[str, typer.Option(help=PRUNER_HELP)] = "none,random,learned",
    checkpoint: CheckpointOption = None,
    rules: RulesOption = "paper",
    set_: SetOption = None,
    seed: Annotated[int, typer.Option(help="Base world seed.")] = 0,
    workers: WorkersOption = 0,
    executor: ExecutorOption = "local",
    ray_address: RayAddressOption = None,
    prune_frac: Annotated[float, typer.Option(help="lambda_f: fraction of growth pruned, in [0, 1).")] = 0.96,
    time_limit: Annotated[
        Optional[float], typer.Option(help="Wall-clock limit per episode in s (off by default).")
    ] = None,
    out: Annotated[Path, typer.Option(help="Parquet dataset folder; every run adds its own files.")] = DEFAULT_OUT,
    progress: Annotated[bool, typer.Option(help="Show the progress bar.")] = True,
) -> int:
    """Run paired episodes of each pruner and print coverage, graph size and time per pruner."""
    require_positive("--episodes", episodes)
    require_seeds(seed, episodes)
    names = parse_pruners(pruner)
    config = build_config(density.value, moves, growth_budget, prune_frac, time_limit, build_rules(rules, set_))
    label, trained = resolve_checkpoint(names, checkpoint, config.rules)
    pool, where = build_executor(executor, ray_address, workers, episodes * len(names))
    out = output_dir(out)
    warn_rules_mismatch(label, trained, [config.rules])  # after every check: bad input stays one line
    e = config.episode
    limit = f", time limit {e.time_limit_s:g} s" if e.time_limit_s else ""
    if config.rules.budget == "counter":
        budget = f"lambda {e.max_moves} (one counter of steps and growth attempts)"
    else:
        budget = f"lambda_M {e.max_moves}, lambda_R {e.max_growth_attempts}"
    learned = f"; learned pruner: {label}" if label else ""
    typer.echo(
        f"rules {config.rules.label()}; {config.world.density.value} worlds, {budget}, "
        f"lambda_f {e.prune_frac:g}{limit}; {episodes} episodes x {len(names)} pruners, "
        f"seeds {seed}..{seed + episodes - 1}, on {where}{learned}"
    )
    with executor_errors():
        outcome = evaluate(config, names, episodes, seed, out, pool, checkpoint=label, progress=progress)
    if outcome.rows:
        summary = summarize(pl.DataFrame(outcome.rows))
        order = {name: i for i, name in enumerate(names)}
        summary = summary.sort(pl.col("pruner").replace_strict(order, return_dtype=pl.Int64))
        typer.echo(format_table(summary))
        rows = pl.DataFrame(outcome.rows)
        pairs = comparison_pairs(names)  # the registry's: frontier and learned against the others
        by_base = {base: summarize(rows, baseline=base) for base in dict.fromkeys(b for _, b in pairs)}  # one each
        for subject, base in pairs:
            for r in by_base[base].filter(pl.col("pruner") == subject).iter_rows(named=True):
                if r["diff_pp"] is not None and r["diff_se"] is not None:
                    d, se, n = r["diff_pp"], r["diff_se"], r["n_paired"]
                    typer.echo(f"{subject} vs {base} (paired): {d:+.2f} +- {se:.2f} pp (SE), n = {n}")
    saved = f"{len(outcome.rows)} episodes in {out}/ (run {outcome.run_id})"
    return run_exit_code(outcome.wall_s, outcome.interrupted, saved, "rerun to start a new run")
