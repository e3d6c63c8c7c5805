"""Bring the committed results into the docs' results pages: figures by copy, tables by snippet.

The pages under ``docs/results/`` carry no number of their own. Their tables are included at build
time from the committed files (``results/report/``, ``results/report-fair/``,
``results/benchmarks/``) by pymdownx.snippets; their figures are PNGs, which mkdocs only serves
from inside ``docs/``, so this script copies them to ``docs/results/img/``. Two jobs:

1. **Figures.** :data:`FIGURES` maps each copy under ``docs/results/img/`` to its source; the
   copy is byte-for-byte the source.
2. **Section ranges.** A page includes a part of a committed Markdown file by a line range
   (``--8<-- "results/report/report.md:75:96"``). So that the range follows the file when it
   is regenerated, the line before it names what it is::

       <!-- section: results/report/report.md "## Fig. 3: difference from none" -->
       --8<-- "results/report/report.md:77:77,79:96"

   The range is the body of that heading (up to the next heading of its level or above), its
   image lines left out (the page shows the copy from ``img/``), blank lines trimmed at both
   ends. With ``table`` after the heading (``... "## Heading" table``) it is the first
   Markdown table of that body only, with ``table N`` the N-th. This script rewrites the range line from the marker.

Run from the repository root (``base_path: ["."]`` in mkdocs.yml reads paths from there)::

    python docs/results/sync_figures.py           # copy figures, rewrite ranges
    python docs/results/sync_figures.py --check   # change nothing; exit 1 and list what is stale

``--check`` fails on a copy that differs from its source or is missing, a PNG under ``img/``
that no source maps to, a marker whose heading is not found exactly once, and a range line
that is not what the marker gives. Exit 0: the pages show what the committed files hold.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGES = ROOT / "docs" / "results"
IMG = PAGES / "img"

#: The figures each report page shows (``gsparse report`` writes them; PNG for the site).
REPORT_FIGURES = ("fig3_pp_difference", "fig4_speedup", "graph_size", "time_split")
#: The shipped checkpoints' training runs whose curves docs/results/checkpoints.md shows.
TRAIN_RUNS = (
    "cpu-authors-dense-s1",
    "cpu-fair-nodes-tips-moderate-s1",
    "cpu-fair-nodes-tips-long-moderate-s2",
    "cpu-fair-nodes-tipsdest-moderate-s3",
)
#: copy (relative to docs/results/img/) -> source (relative to the repository root).
FIGURES: dict[str, str] = {
    **{f"paper/{s}.png": f"results/report/{s}.png" for s in (*REPORT_FIGURES, "decomposition", "ablation_none", "ablation_gap")},
    **{f"fair/{s}.png": f"results/report-fair/{s}.png" for s in REPORT_FIGURES},
    **{f"train/{run}.png": f"results/train/{run}/learning_curve.png" for run in TRAIN_RUNS},
    "evolve/fair-s1.png": "results/evolve/fair-s1/learning_curve.png",
    "ppo-mended/learning_curve.png": "results/ppo-mended/train/learning_curve.png",
}

MARKER = re.compile(r'^<!-- section: (?P<path>\S+) "(?P<heading>#+ [^"]+)"(?: table(?P<nth> \d+)?(?P<table>))? -->$')
SNIPPET = re.compile(r'^--8<-- "(?P<path>[^":]+)(?::[-0-9:,]*)?"$')
IMAGE = re.compile(r"^!\[[^\]]*\]\([^)]*\)\s*$")
HEADING = re.compile(r"^(#+) ")


def section_lines(path: str, heading: str, table: int = 0) -> list[int]:
    """The 1-based line numbers of ``path`` that a marker for ``heading`` stands for: its body,
    or with ``table`` = N > 0 the N-th table of the body."""
    lines = (ROOT / path).read_text(encoding="utf-8").splitlines()
    found = [i for i, line in enumerate(lines) if line.rstrip() == heading]
    if len(found) != 1:
        raise ValueError(f'{path}: heading "{heading}" found {len(found)} times, not once')
    level = len(HEADING.match(heading).group(1))
    body = []
    for i in range(found[0] + 1, len(lines)):
        m = HEADING.match(lines[i])
        if m and len(m.group(1)) <= level:
            break
        body.append(i)
    if table:
        is_row = [lines[i].startswith("|") for i in body]
        starts = [k for k, row in enumerate(is_row) if row and (k == 0 or not is_row[k - 1])]
        if len(starts) < table:
            raise ValueError(f'{path}: {len(starts)} table(s) under "{heading}", not {table}')
        first = end = starts[table - 1]
        while end < len(body) and lines[body[end]].startswith("|"):
            end += 1
        body = body[first:end]
    body = [i for i in body if not IMAGE.match(lines[i])]
    while body and not lines[body[0]].strip():
        body.pop(0)
    while body and not lines[body[-1]].strip():
        body.pop()
    if not body:
        raise ValueError(f'{path}: nothing under "{heading}"')
    return [i + 1 for i in body]


def range_text(numbers: list[int]) -> str:
    """``[3, 4, 5, 7]`` -> ``3:5,7:7`` (pymdownx.snippets' line ranges, inclusive)."""
    runs, start = [], numbers[0]
    for prev, cur in zip(numbers, numbers[1:] + [None]):
        if cur != prev + 1:
            runs.append(f"{start}:{prev}")
            start = cur
    return ",".join(runs)


def sync_page(page: Path, write: bool) -> list[str]:
    """Rewrite (or with ``write=False`` only compare) the range lines under the page's markers."""
    lines = page.read_text(encoding="utf-8").splitlines(keepends=True)
    problems, changed = [], False
    for k, line in enumerate(lines):
        m = MARKER.match(line.rstrip("\n"))
        if not m:
            continue
        where = f"{page.relative_to(ROOT)}:{k + 1}"
        nxt = lines[k + 1].rstrip("\n") if k + 1 < len(lines) else ""
        s = SNIPPET.match(nxt)
        if not s or s.group("path") != m.group("path"):
            problems.append(f'{where}: the line after the marker is not --8<-- "{m.group("path")}:..."')
            continue
        try:
            nth = 0 if m.group("table") is None else int(m.group("nth") or 1)
            numbers = section_lines(m.group("path"), m.group("heading"), nth)
            want = f'--8<-- "{m.group("path")}:{range_text(numbers)}"'
        except (OSError, ValueError) as err:
            problems.append(f"{where}: {err}")
            continue
        if nxt != want:
            if write:
                lines[k + 1] = want + "\n"
                changed = True
            else:
                problems.append(f"{where}: range is {nxt[7:]}, the marker gives {want[7:]}")
    if changed:
        page.write_text("".join(lines), encoding="utf-8")
    return problems


def sync_figures(write: bool) -> list[str]:
    """Copy (or only compare) every figure of :data:`FIGURES`; list orphans under img/."""
    problems = []
    for copy, source in FIGURES.items():
        src, dst = ROOT / source, IMG / copy
        if not src.is_file():
            problems.append(f"{source}: source missing (for img/{copy})")
        elif not dst.is_file() or dst.read_bytes() != src.read_bytes():
            if write:
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
            else:
                problems.append(f"img/{copy}: {'missing' if not dst.is_file() else 'differs from'} {source}")
    for png in sorted(IMG.rglob("*.png")) if IMG.is_dir() else []:
        name = png.relative_to(IMG).as_posix()
        if name not in FIGURES:
            problems.append(f"img/{name}: no source in FIGURES (remove it or map it)")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 when a copy or a range is stale")
    args = parser.parse_args(argv)
    problems = sync_figures(write=not args.check)
    for page in sorted(PAGES.glob("*.md")):
        problems += sync_page(page, write=not args.check)
    for p in problems:
        print(p, file=sys.stderr)
    if problems:
        hint = "; run python docs/results/sync_figures.py" if args.check else ""
        print(f"{len(problems)} problem(s){hint}", file=sys.stderr)
        return 1
    print("docs/results: figures and section ranges match the committed results")
    return 0


if __name__ == "__main__":
    sys.exit(main())
