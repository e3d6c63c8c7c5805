"""One-off migration: give every episode row under results/ every rule column.

What it does
    Rewrites each ``episodes-*.parquet`` below the given folders (default: the ``results/``
    folder this script lives in) that lacks a rule column (``rules`` and ``rule_<field>`` for
    each field of :class:`graphsparse_cli.config.Rules`, as ``SimConfig.rule_columns()`` writes
    them), adding the columns with the values the report's reader filled in when it read such a
    file until this migration (``graphsparse_cli.experiments.dataset.with_rules``, graphsparse-cli 0.1.0):

    - files written before the rule profiles (no ``rules`` column; results/v1/, results/learned-eval/)
      ran the v1 rules, the ``clean`` profile: ``rules`` = ``clean`` and every ``rule_<field>``
      takes ``clean``'s value;
    - files written before ``rule_patch_count`` and ``rule_tie_order`` existed: where the patch
      rule does not act (pruner ``none``, and ``random`` ranking the whole tree,
      ``rule_random_scope`` = ``global``) the value of the row's profile (the part of ``rules``
      before ``+``); for every other (patch-wise) pruner the rule it ran then, the exact count
      and fresh ties (``largest_remainder``, ``fresh``), and its ``rules`` label is recomputed
      from its rule columns (a frontier row labelled ``paper`` becomes ``fair+tie_order=fresh``).

    Every other column and value (``config_hash`` included) is kept as stored; the columns
    are ordered as the writer's schema (:data:`graphsparse_cli.experiments.results.EPISODE_SCHEMA`)
    orders them, added ones in their place. ``traces-*.parquet`` files carry no rule columns
    and are not touched. Each file is written to a temporary file in its own folder and moved
    over the original with ``os.replace``, so a file is either the old one or the new one.

When it was run
    2026-12-19, over the committed results/: 347 of the 733 episode files were rewritten
    (78 from before the rule profiles, 269 from before the patch count and tie order); the
    reports of every dataset (``gsparse report``, Markdown, CSV and figures) are the same before
    and after. The reader then stopped filling rule columns: a file without them is an error that
    names this script.

How to rerun
    ``python results/migrations/add_rule_columns.py [FOLDER ...]`` from the repository root,
    with the project's environment active; ``--check`` lists the files that need it and
    writes nothing (exit status 1 if any). It is idempotent: a file that has every rule
    column is left alone, so a second run rewrites nothing. It knows the rule fields as they
    were when it was written and refuses to run if they have changed since (then check out
    the commit that added it, or write the next migration).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from graphsparse_cli.config import PROFILES, Rules, rule_types
from graphsparse_cli.experiments.results import EPISODE_SCHEMA, temp_path
from graphsparse_cli.experiments.summary import base_pruner

#: The rule fields this migration knows (the ``Rules`` fields when it was written), in order.
RULE_FIELDS = (
    "start", "start_clearing", "ray", "known_obstacles", "initial_scan", "reported_coverage", "node_clearance",
    "disks", "bounds", "first_step_skips_reach", "invalidation", "reanchor", "visited_exclusion",
    "candidate_order", "corridor", "fallback_target", "fallback_path", "travel", "walk_off", "budget",
    "random_scope", "patch_count", "tie_order", "preloop_step", "timeout_model",
)  # fmt: skip
#: What the two fields added last were before they existed: rows of a patch-wise pruner ran this.
BEFORE_FIELDS = {"patch_count": "largest_remainder", "tie_order": "fresh"}
#: The profile of rows written before the rule profiles existed: the v1 rules.
V1_PROFILE = "clean"
RULE_COLUMNS = ("rules", *(f"rule_{f}" for f in RULE_FIELDS))


def missing_rule_columns(names: list[str]) -> list[str]:
    return [c for c in RULE_COLUMNS if c not in names]


def column(table: pa.Table, name: str) -> list:
    return table.column(name).to_pylist()


def patchwise(pruner: str, scope: str) -> bool:
    """Whether a pruner deletes patch by patch, i.e. whether the patch count and tie order act."""
    base = base_pruner(pruner)
    return not (base == "none" or (base == "random" and scope == "global"))


def new_columns(table: pa.Table, path: Path) -> dict[str, list]:
    """Column name -> values for each rule column ``table`` lacks (``rules`` too where it changes)."""
    names = table.column_names
    missing = missing_rule_columns(names)
    n = table.num_rows
    if "rules" not in names:  # before the rule profiles
        if missing != list(RULE_COLUMNS):
            raise SystemExit(f"{path}: has rule_* columns but no rules column; not a layout this migration knows")
        clean = PROFILES[V1_PROFILE]
        return {"rules": [V1_PROFILE] * n, **{f"rule_{f}": [getattr(clean, f)] * n for f in RULE_FIELDS}}
    if sorted(missing) != sorted(f"rule_{f}" for f in BEFORE_FIELDS):
        raise SystemExit(f"{path}: lacks {', '.join(missing)}; not a layout this migration knows")
    rules = column(table, "rules")
    if any(r is None for r in rules):
        raise SystemExit(f"{path}: null in the rules column; not a layout this migration knows")
    pruners, scopes = column(table, "pruner"), column(table, "rule_random_scope")
    present = {f: column(table, f"rule_{f}") for f in RULE_FIELDS if f not in BEFORE_FIELDS}
    out: dict[str, list] = {f"rule_{f}": [] for f in BEFORE_FIELDS}
    labels = []
    for i in range(n):
        acts = patchwise(pruners[i], scopes[i])
        profile = PROFILES.get(rules[i].split("+")[0])
        row = {f: values[i] for f, values in present.items()}
        for f, before in BEFORE_FIELDS.items():
            row[f] = before if acts or profile is None else getattr(profile, f)
            out[f"rule_{f}"].append(row[f])
        labels.append(Rules(**row).label() if acts else rules[i])
    out["rules"] = labels
    return out


def migrated(table: pa.Table, path: Path) -> pa.Table:
    """``table`` with every rule column, ordered as the writer's schema orders its columns."""
    added = new_columns(table, path)
    columns = {name: table.column(name) for name in table.column_names}
    for name, values in added.items():
        columns[name] = pa.chunked_array([pa.array(values, type=EPISODE_SCHEMA.field(name).type)])
    order = [n for n in EPISODE_SCHEMA.names if n in columns] + [n for n in columns if n not in EPISODE_SCHEMA.names]
    return pa.table({name: columns[name] for name in order})


def write_atomic(table: pa.Table, path: Path) -> None:
    """Write ``table`` over ``path``: a temporary file in the same folder, then ``os.replace``."""
    tmp = temp_path(path)
    try:
        pq.write_table(table, tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("folders", nargs="*", type=Path, default=[Path(__file__).resolve().parent.parent])
    parser.add_argument("--check", action="store_true", help="list the files that need migrating; write nothing")
    args = parser.parse_args(argv)
    if tuple(rule_types()) != RULE_FIELDS:
        print("the rule fields changed since this migration was written; run it from the commit that added it",
              file=sys.stderr)  # fmt: skip
        return 2
    files = sorted({p for folder in args.folders for p in Path(folder).rglob("episodes-*.parquet")})
    todo = [p for p in files if missing_rule_columns(pq.read_schema(p).names)]
    for path in todo:
        if args.check:
            print(f"needs migrating: {path}")
            continue
        write_atomic(migrated(pq.read_table(path), path), path)
        print(f"migrated: {path}")
    verb = "need migrating" if args.check else "rewritten"
    print(f"{len(todo)} of {len(files)} episode files {verb}; the others have every rule column")
    return 1 if args.check and todo else 0


if __name__ == "__main__":
    sys.exit(main())
