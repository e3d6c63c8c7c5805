"""A results folder as the report reads it: the rows (episodes, traces), their rules, the
configs they form, the pruners' order and colours (docs/rules.md §0, :mod:`.results` for the schema).

A config is one value of :data:`~graphsparse_cli.experiments.summary.CONFIG_KEYS` (rules, density,
lambda_M, lambda_R, lambda_f, time limit), as :func:`~graphsparse_cli.experiments.summary.summarize`
groups them; the report modules (:mod:`.table1`, :mod:`.pairs`, :mod:`.speedup`,
:mod:`.graph_size`, :mod:`.time_split`, :mod:`.ablation`, :mod:`.decomposition`) build on it.
"""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from graphsparse_cli.config import DENSITY_RANK
from graphsparse_cli.experiments.pruners import PRUNERS, Color
from graphsparse_cli.experiments.results import RULE_COLUMNS, ResultsError
from graphsparse_cli.experiments.summary import CONFIG_KEYS, base_pruner

BASELINE = "none"
PRUNER_ORDER = tuple(PRUNERS)
PRUNER_COLORS: dict[str, Color] = {name: spec.color for name, spec in PRUNERS.items()}
#: Colours (BGR) for pruners the registry does not know and for further checkpoint arms.
EXTRA_COLORS: tuple[Color, ...] = (
    (189, 103, 148), (75, 86, 140), (194, 119, 227), (34, 189, 188), (207, 190, 23), (127, 127, 127),
)  # fmt: skip
MIN_EPISODES = 2  # a std (and an SE) needs two episodes

#: The rule columns every episode row carries (``SimConfig.rule_columns()``): its rules label and each rule field.
#: The script that adds the rule columns to a file written before they existed.
RULE_MIGRATION = "results/migrations/add_rule_columns.py"
EPISODE_REQUIRED = [
    "run_id", "config_hash", "pruner", "checkpoint", *[k for k in CONFIG_KEYS if k != "rules"], "episode", "seed", "version",
    "coverage_pct", "nodes_mean", "nodes_end", "nodes_pruned", "moves", "wall_s", *RULE_COLUMNS,
]  # fmt: skip
TRACE_REQUIRED = ["run_id", "config_hash", "pruner", "density", "max_moves", "episode", "seed", "moves", "nodes"]
#: Columns that attribute a trace row to its episode row (and so to its config).
TRACE_JOIN = ["run_id", "config_hash", "pruner", "density", "max_moves", "episode", "seed"]
#: One episode per key: rows repeated by reruns into the same folder are dropped (earliest kept).
EPISODE_KEY = [*CONFIG_KEYS, "pruner", "checkpoint", "seed"]


# ------------------------------------------------------------------------------------ reading


def read_kind(results_dir: Path, prefix: str, required: list[str]) -> pl.DataFrame:
    """All ``<prefix>-*.parquet`` files of ``results_dir`` as one frame.

    Raises
    ------
    ResultsError
        When there are no such files, they cannot be read, hold no rows, lack a column of ``required``
        (a file without the rule columns: the message names :data:`RULE_MIGRATION`, which adds them)
        or hold a null in a required rule column.
    """
    pattern = f"{prefix}-*.parquet"
    files = sorted(results_dir.glob(pattern))
    if not files:
        below = sorted({str(f.parent) for f in results_dir.rglob(pattern)})
        if below:  # a folder of datasets: name them (pooling several datasets would mix their runs)
            shown = ", ".join(below[:6]) + (f" and {len(below) - 6} more" if len(below) > 6 else "")
            raise ResultsError(f"no {pattern} files in {results_dir} itself; datasets below it: {shown}; pass one as --results")
        raise ResultsError(f"no {pattern} files in {results_dir}; run gsparse sweep or gsparse eval with --out {results_dir}")
    for path in files:  # schemas first (metadata only), to name the file that lacks a column
        try:
            names = pq.read_schema(path).names
        except (pa.ArrowException, OSError) as err:
            raise ResultsError(f"cannot read {path}: {first_line(err)}") from None
        missing = [c for c in required if c not in names]
        if missing and all(c in RULE_COLUMNS for c in missing):
            shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
            raise ResultsError(
                f"{path} lacks rule column(s) {shown}: it was written before they existed; "
                f"add them with python {RULE_MIGRATION} {results_dir}"
            )
        if missing:
            raise ResultsError(f"{path} lacks column(s) {', '.join(missing)}")
    try:  # file by file: files written before a column existed (budget_sum, decide_s, ...) lack it
        parts = [pl.read_parquet(path) for path in files]
        frame = pl.concat(parts, how="diagonal_relaxed")
    except (pl.exceptions.PolarsError, OSError) as err:
        raise ResultsError(f"cannot read {results_dir / pattern}: {first_line(err)}") from None
    for path, part in zip(files, parts):
        nulls = [c for c in RULE_COLUMNS if c in required and part[c].null_count()]
        if nulls:
            raise ResultsError(f"{path} has rows without their rules: null in {', '.join(nulls[:3])}")
    if frame.height == 0:
        raise ResultsError(f"{results_dir / pattern} hold no rows")
    return frame


def first_line(err: BaseException) -> str:
    """The first line of an exception's message, or its type's name."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def load_dataset(results_dir: Path) -> tuple[pl.DataFrame, pl.DataFrame]:
    """(episodes, traces) of a results folder; :class:`ResultsError` naming what is missing."""
    results_dir = Path(results_dir)
    if not results_dir.exists():
        raise ResultsError(f"results folder {results_dir} does not exist; run gsparse sweep --out {results_dir} first")
    if not results_dir.is_dir():
        raise ResultsError(f"results folder {results_dir} is not a folder")
    episodes = read_kind(results_dir, "episodes", EPISODE_REQUIRED)
    traces = read_kind(results_dir, "traces", TRACE_REQUIRED)
    return episodes, traces


def drop_repeats(episodes: pl.DataFrame) -> tuple[pl.DataFrame, int]:
    """One row per (config, pruner, checkpoint, seed), the earliest run's; and how many were
    dropped. Repeats come from reruns of ``gsparse eval`` into one folder; counting them would
    weigh some worlds twice and pair every copy in the paired difference."""
    unique = episodes.sort("run_id", maintain_order=True).unique(subset=EPISODE_KEY, keep="first", maintain_order=True)
    return unique, episodes.height - unique.height


# ------------------------------------------------------------------------------------ configs


def ordered_pruners(seen: list[str]) -> list[str]:
    """:data:`PRUNER_ORDER` (each replaced by its checkpoint-labelled arms ``learned@<label>``
    where ``seen`` has those, :func:`~graphsparse_cli.experiments.summary.label_checkpoints`),
    followed by any other pruner in ``seen``, sorted."""
    rank = {p: i for i, p in enumerate(PRUNER_ORDER)}
    labelled = {base_pruner(p) for p in seen if p != base_pruner(p)}
    names = [p for p in PRUNER_ORDER if p not in labelled] + [p for p in set(seen) if p not in PRUNER_ORDER]
    return sorted(set(names), key=lambda p: (rank.get(base_pruner(p), len(rank)), p))


def pruner_colors(seen: list[str]) -> dict[str, Color]:
    """A distinct colour for every pruner in ``seen``, the same in every figure: the registry's
    for its names, a pruner's colour for its first checkpoint arm (``learned@a``), the next
    unused extra colour for later arms and unknown pruners."""
    out: dict[str, Color] = {}
    for p in ordered_pruners(seen):
        own = PRUNER_COLORS.get(p, PRUNER_COLORS.get(base_pruner(p)))
        free = [c for c in (own, *EXTRA_COLORS) if c is not None and c not in out.values()]
        out[p] = free[0] if free else EXTRA_COLORS[len(out) % len(EXTRA_COLORS)]
    return out


def config_frame(episodes: pl.DataFrame) -> pl.DataFrame:
    """One row per config (the :data:`CONFIG_KEYS` values), sorted, with a ``config`` label column.

    The label is ``"<density> <lambda_M>"``, followed by ``R<lambda_R>``, ``f<lambda_f>`` or
    ``<limit>s``: lambda_R when some config's differs from its lambda_M, the others when they
    vary between the dataset's configs.
    """
    configs = episodes.select(CONFIG_KEYS).unique()
    configs = configs.with_columns(
        pl.col("density").replace_strict(DENSITY_RANK, default=len(DENSITY_RANK), return_dtype=pl.Int64).alias("_rank")
    ).sort(["rules", "_rank", "density", "max_moves", "max_growth_attempts", "prune_frac", "time_limit_s"], nulls_last=False)
    varies = {k: configs[k].n_unique() > 1 for k in ("rules", "prune_frac", "time_limit_s")}
    varies["max_growth_attempts"] = bool((configs["max_growth_attempts"] != configs["max_moves"]).any())
    labels = [config_label(row, varies) for row in configs.iter_rows(named=True)]
    return configs.drop("_rank").with_columns(pl.Series("config", labels, dtype=pl.String))


def config_label(row: dict, varies: dict[str, bool]) -> str:
    """Short label of one config row; see :func:`config_frame`."""
    parts = [f"{row['density']} {row['max_moves']}"]
    if varies.get("rules"):
        parts.append(f"[{row['rules']}]")
    if varies.get("max_growth_attempts"):
        parts.append(f"R{row['max_growth_attempts']}")
    if varies.get("prune_frac"):
        parts.append(f"f{row['prune_frac']:g}")
    if varies.get("time_limit_s"):
        limit = row["time_limit_s"]
        parts.append("no limit" if limit is None else f"{limit:g}s")
    return " ".join(parts)


def figure_label(label: str) -> str:
    """A config label over two lines for figure axes: ``"dense\\n100 moves ..."``."""
    density, rest = label.split(" ", 1)
    moves, _, extra = rest.partition(" ")
    return f"{density}\n{moves} moves" + (f" {extra}" if extra else "")


def with_config_order(frame: pl.DataFrame, configs: pl.DataFrame) -> pl.DataFrame:
    """``frame`` (keyed by :data:`CONFIG_KEYS`) with each config's label and its rank ``_c`` in
    :func:`config_frame`'s order."""
    return frame.join(configs.select([*CONFIG_KEYS, "config"]).with_row_index("_c"), on=CONFIG_KEYS, nulls_equal=True)
