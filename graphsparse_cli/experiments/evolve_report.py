"""What a search of ``gsparse evolve`` found, for its run folder and for ``gsparse report
--evolve``: the learning curve (gain over ``tipsdest`` per generation) and the table of its
validations, and beside them other checkpoints scored on the same validation worlds
(``gsparse report --validated``: rows of ``gsparse eval``, paired with the search's own
``tipsdest`` episodes there). It reads only the search's files (:data:`LOG`, :data:`VALIDATION`,
:data:`CONFIG`, its episode store), so the report needs neither ``cma`` nor the search's code.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import polars as pl
from matplotlib.figure import Figure

from graphsparse_cli.config import VALIDATION_SEED_BASE
from graphsparse_cli.experiments import plots
from graphsparse_cli.experiments.dataset import EPISODE_REQUIRED, read_kind
from graphsparse_cli.experiments.results import ResultsError
from graphsparse_cli.experiments.summary import md_table

CONFIG, LOG, VALIDATION, EPISODES = "es_config.json", "es_log.parquet", "es_validation.parquet", "episodes"
#: The pruner every gain is paired against (the search's reference).
REFERENCE = "tipsdest"
#: The report's figure of a search.
ES_CURVE = "es_curve"


def cell_names(config: dict) -> list[tuple[str, str]]:
    """(column suffix, words) of each cell of a search's config: ``("dense1000", "dense 1000")``."""
    return [(f"{c['density']}{c['moves']}", f"{c['density']} {c['moves']}") for c in config["cells"]]


def curve_figure(log: list[dict], validations: list[dict], config: dict) -> Figure:
    """Per generation, the population's mean gain over tipsdest per cell (training worlds) and
    the validated mean's gain per cell (validation worlds, +- 1 SE as a band), pp; 0 is tipsdest."""
    x = np.array([r["generation"] for r in log], dtype=float)
    series = []
    for c, (key, words) in enumerate(cell_names(config)):
        series.append(plots.Series(f"{words}: population mean, training worlds", x,
                                   np.array([r[f"mean_gain_{key}"] for r in log]), plots.PALETTE[2 * c]))  # fmt: skip
        if validations:
            vx = np.array([v["generation"] for v in validations], dtype=float)
            gains = np.array([v[f"gain_{key}"] for v in validations])
            series.append(plots.Series(f"{words}: search mean, validation worlds", vx, gains, plots.PALETTE[2 * c + 1]))
    return plots.line_plot(series, title=f"CMA-ES over the linear rule, rules {config['rules']}: gain over tipsdest",
                           x_label="generation", y_label="coverage gain over tipsdest (pp)",
                           x_range=(0.0, max(float(x.max()) if len(x) else 1.0, 1.0)), from_zero=False)  # fmt: skip


def read_search(run_dir: Path) -> tuple[dict, list[dict], list[dict]]:
    """(config, log rows, validation rows) of a search folder; :class:`ResultsError` naming what is missing."""
    run_dir = Path(run_dir)
    for name in (CONFIG, LOG):
        if not (run_dir / name).is_file():
            raise ResultsError(f"{run_dir} holds no {name}; pass the --run-dir of a gsparse evolve search")
    config = json.loads((run_dir / CONFIG).read_text())
    log = pl.read_parquet(run_dir / LOG).to_dicts()
    validations = pl.read_parquet(run_dir / VALIDATION).to_dicts() if (run_dir / VALIDATION).is_file() else []
    return config, log, validations


def _natural(text: str) -> list:
    """Sort key that orders the numbers in a name by value: update20 before update100."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", text)]


def validated_rows(run_dir: Path, config: dict, folders: list[Path]) -> list[list[str]]:
    """One table row per checkpoint of the ``learned`` rows in ``folders`` (datasets of ``gsparse
    eval`` under the search's rules): its paired gain over tipsdest +- 1 SE (n) per cell, paired by
    world with the search's tipsdest episodes on the validation worlds. Rows on other worlds, of
    other pruners or rules are left out; :class:`ResultsError` if a folder has none to pair."""
    if not folders:
        return []
    teacher = (
        read_kind(Path(run_dir) / EPISODES, "episodes", EPISODE_REQUIRED)
        .filter((pl.col("pruner") == REFERENCE) & (pl.col("seed") >= VALIDATION_SEED_BASE))
        .unique(subset=["density", "max_moves", "seed"], keep="first")
        .select("density", "max_moves", "seed", pl.col("coverage_pct").alias("teacher_pct"))
    )
    parts = []
    for folder in folders:
        paired = (
            read_kind(Path(folder), "episodes", EPISODE_REQUIRED)
            .filter((pl.col("pruner") == "learned") & (pl.col("rules") == config["rules"]))
            .select("checkpoint", "density", "max_moves", "seed", "coverage_pct")
            .join(teacher, on=["density", "max_moves", "seed"])
        )
        if paired.height == 0:
            raise ResultsError(f"{folder} holds no learned rows (rules {config['rules']}) on the validation worlds "
                               f"of {run_dir}; score a checkpoint with gsparse eval --seed {VALIDATION_SEED_BASE}")  # fmt: skip
        parts.append(paired)
    paired = (
        pl.concat(parts)
        .unique(subset=["checkpoint", "density", "max_moves", "seed"], keep="first", maintain_order=True)
        .with_columns((pl.col("coverage_pct") - pl.col("teacher_pct")).alias("gain"))
    )
    rows = []
    for checkpoint in sorted(paired["checkpoint"].unique().to_list(), key=_natural):
        cells = []
        for c in config["cells"]:
            g = paired.filter((pl.col("checkpoint") == checkpoint) & (pl.col("density") == c["density"])
                              & (pl.col("max_moves") == c["moves"]))["gain"]  # fmt: skip
            cells.append(f"{g.mean():+.2f} +- {g.std() / np.sqrt(g.len()):.2f} (n={g.len()})" if g.len() > 1 else "-")
        rows.append([f"`{checkpoint}`", *cells])
    return rows


def search_section(
    run_dir: Path, config: dict, log: list[dict], validations: list[dict], embed: str | None,
    validated: list[list[str]] | None = None,
) -> list[str]:  # fmt: skip
    """report.md's section of a search: what it ran, the curve, every validation of its mean, and
    the ``validated`` rows of other checkpoints (:func:`validated_rows`)."""
    cells = cell_names(config)
    worlds = ", ".join(f"{words} on {c['worlds']}" for (_, words), c in zip(cells, config["cells"]))
    lines = ["## Learning beyond tipsdest: CMA-ES over the linear rule", "",
             f"From `{run_dir}`: {len(log)} generations of {config['population']} candidates (seed {config['seed']}, "
             f"rules {config['rules']}), each generation on fresh training worlds ({worlds} worlds); a candidate's "
             "fitness is the smaller z of its paired gain over tipsdest in the cells. The search's mean, validated on "
             "the validation worlds (seeds 2^36 + i) paired with tipsdest there, gain +- 1 SE in pp:", ""]  # fmt: skip
    if embed is not None:
        lines[2:2] = [embed, ""]
    rows = [[str(v["generation"]), *(f"{v[f'gain_{k}']:+.2f} +- {v[f'se_{k}']:.2f} (n={v[f'n_{k}']})" for k, _ in cells),
             f"{v['fitness']:+.2f}"] for v in validations]  # fmt: skip
    if not rows:
        lines += ["No validation yet."]
    else:
        best = max(validations, key=lambda v: (v["fitness"], -v["generation"]))
        lines += [md_table(["generation", *(w for _, w in cells), "fitness (smaller z)"], rows), "",
                  f"Picked on validation (best.pt): generation {best['generation']}."]  # fmt: skip
    if validated:
        lines += ["", "Other checkpoints on the same validation worlds, paired with the search's tipsdest episodes "
                  "there (gain over tipsdest +- 1 SE in pp, n worlds):", "",
                  md_table(["checkpoint", *(w for _, w in cells)], validated)]  # fmt: skip
    return lines
