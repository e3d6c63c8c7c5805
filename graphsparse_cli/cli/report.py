"""``gsparse report``: Table I, Fig. 3, Fig. 4, the other figures and report.md of a results folder."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from graphsparse_cli.cli.common import usage_error
from graphsparse_cli.experiments.plots import FORMATS
from graphsparse_cli.experiments.report import build_report, parse_formats
from graphsparse_cli.experiments.results import ResultsError

#: The input: the committed dataset of ``gsparse sweep --grid table1``.
DEFAULT_RESULTS = Path("results") / "sweep"
#: The output: under runs/, which git ignores, so a report on the defaults leaves the checkout clean.
DEFAULT_OUT = Path("runs") / "report"


def report_command(
    results: Annotated[
        Path, typer.Option(help="Parquet dataset folder (episodes-*.parquet and traces-*.parquet).")
    ] = DEFAULT_RESULTS,
    out: Annotated[Path, typer.Option(help="Folder for the report; existing files are never overwritten.")] = DEFAULT_OUT,
    ablation: Annotated[
        Optional[Path], typer.Option(help="Dataset of gsparse sweep --grid ablation: adds ablation.md and its figures.")
    ] = None,
    decomposition: Annotated[
        Optional[Path],
        typer.Option(help="Dataset of the random pruner under paper+random_scope=patch (grid table1-count-effect): "
                     "adds decomposition.md and its figure (learned - random by count, tie and tie-order effect)."),
    ] = None,
    speedup: Annotated[
        Optional[Path],
        typer.Option(help="Dataset of gsparse sweep --grid fig4: Fig. 4 from its rows (none and learned of each world "
                     "timed in one run) [default: --results' own rows].", show_default=False),
    ] = None,
    evolve: Annotated[
        Optional[Path],
        typer.Option(help="The --run-dir of a gsparse evolve search: adds its learning curve and validations.",
                     show_default=False),
    ] = None,
    validated: Annotated[
        Optional[list[Path]],
        typer.Option(help="With --evolve: a dataset of gsparse eval of learned checkpoints on the search's validation "
                     "worlds (--seed 68719476736), shown beside its validations (repeatable).", show_default=False),
    ] = None,
    format: Annotated[
        str,
        typer.Option("--format", help=f"Figure formats, a comma list of {', '.join(FORMATS)} (PNG: report, PDF: papers)."),
    ] = ",".join(FORMATS),
) -> int:
    """Write Table I (md, csv), Fig. 3, Fig. 4, the other figures (PNG and PDF) and report.md; print Table I."""
    try:
        formats = parse_formats(format)
    except ValueError as err:
        raise usage_error(str(err)) from None
    try:
        outcome = build_report(
            results, out, ablation, decomposition, formats, speedup_dir=speedup, evolve_dir=evolve,
            validated_dirs=tuple(validated or ()),
        )  # fmt: skip
    except ResultsError as err:
        raise usage_error(str(err)) from None
    except FileExistsError as err:
        raise usage_error(f"{err.filename} exists; the report never overwrites, choose another --out or remove it") from None
    typer.echo(f"Final explored area (%), {outcome.n_episodes} episodes from {results}/")
    typer.echo(outcome.table_text)
    for name, why in outcome.skipped.items():
        typer.echo(f"not drawn: {name} ({why})")
    for path in outcome.files:
        typer.echo(f"wrote {path}")
    return 0
