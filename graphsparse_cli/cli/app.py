"""The ``gsparse`` command line: one module per command, all thin over the library.

Errors a user can cause (bad values, unusable paths) end in one line on stderr naming what is
accepted, with exit code 2, before anything is written.
"""

from __future__ import annotations

import sys

import typer

from graphsparse_cli.cli import eval as eval_cmd
from graphsparse_cli.cli import evolve as evolve_cmd
from graphsparse_cli.cli import render as render_cmd
from graphsparse_cli.cli import report as report_cmd
from graphsparse_cli.cli import sweep as sweep_cmd
from graphsparse_cli.cli import train as train_cmd
from graphsparse_cli.cli.common import Abort, TyperException

app = typer.Typer(
    name="gsparse",
    help="Learned sparsification of RRT exploration graphs: train, evolve, evaluate, sweep, report, render.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts show "[default: ...]" and "[agent]" literally
)
# The one-line summaries of `gsparse --help`, each a whole sentence: click would otherwise cut a
# docstring's first sentence at its first period (the report's "Fig. 3") or at 45 characters.
SHORT_HELP = {
    "train": "Train the learned pruner with PPO.",
    "evolve": "Search a linear pruning rule with CMA-ES against tipsdest.",
    "eval": "Evaluate pruners on paired episodes; print a summary.",
    "render": "Draw each pruner's final map and graph (Fig. 1).",
    "sweep": "Run a grid of paired episodes, resumably.",
    "report": "Write Table I, the figures and report.md.",
}
COMMANDS = {
    "train": train_cmd.train_command, "evolve": evolve_cmd.evolve_command, "eval": eval_cmd.eval_command,
    "render": render_cmd.render_command,
    "sweep": sweep_cmd.sweep_command, "report": report_cmd.report_command,
}  # fmt: skip
for name, command in COMMANDS.items():
    app.command(name, short_help=SHORT_HELP[name])(command)


def main(argv: list[str] | None = None) -> None:
    """Console entry point; raises SystemExit with the command's exit code."""
    args = sys.argv[1:] if argv is None else argv
    try:
        rv = app(args=args or ["--help"], prog_name="gsparse", standalone_mode=False)  # bare gsparse: its help
    except TyperException as err:  # ours and typer's parse errors (its click exceptions derive from it)
        message = err.format_message()
        print(f"gsparse: error: {message}", file=sys.stderr)
        sys.exit(err.exit_code)
    except Abort:
        sys.exit(130)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":
    main()
