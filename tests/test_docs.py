"""The docs stay honest: generated pages current, every path they name real, the command
listing whole, and the site builds under ``mkdocs build --strict`` (broken links and anchors
fail it: ``validation`` in mkdocs.yml)."""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "graphsparse_cli"


def _generate():
    spec = importlib.util.spec_from_file_location("docs_generate", ROOT / "docs" / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --- (a) the generated pages -----------------------------------------------------------------


def test_generated_pages_are_current(capsys):
    """``python docs/generate.py --check``: every generated page is what the code gives today."""
    assert _generate().main(["--check"]) == 0, capsys.readouterr().err


def test_results_figures_and_ranges_match_the_committed_reports():
    """``python docs/results/sync_figures.py --check``: the results pages' figures are the
    committed reports' and every ranged snippet still starts at its heading."""
    done = subprocess.run([sys.executable, str(ROOT / "docs" / "results" / "sync_figures.py"), "--check"],
                          capture_output=True, text=True, cwd=ROOT)  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr


def test_check_names_each_stale_page(tmp_path, monkeypatch, capsys):
    gen = _generate()
    monkeypatch.setattr(gen, "DOCS", tmp_path)
    (tmp_path / "reference").mkdir()
    (tmp_path / "reference" / "cli.md").write_text("# stale\n")
    assert gen.main(["--check"]) == 1
    err = capsys.readouterr().err
    assert "cli.md" in err and "schema.md" in err
    assert (tmp_path / "reference" / "cli.md").read_text() == "# stale\n"  # --check writes nothing
    assert gen.main([]) == 0 and gen.main(["--check"]) == 0


def test_the_cli_page_names_every_command_and_option():
    import typer

    from graphsparse_cli.cli.app import app

    page = (ROOT / "docs" / "reference" / "cli.md").read_text()
    group = typer.main.get_command(app)
    for name, command in group.commands.items():
        assert f"## gsparse {name}\n" in page
        section = page.split(f"## gsparse {name}\n", 1)[1].split("\n## ", 1)[0]
        for param in command.params:
            for opt in [*param.opts, *param.secondary_opts]:
                assert f"`{opt}`" in section, (name, opt)


def test_the_schema_page_names_every_column():
    from graphsparse_cli.experiments.results import EPISODE_SCHEMA, TRACE_SCHEMA

    page = (ROOT / "docs" / "reference" / "schema.md").read_text()
    episodes, traces = page.split("## `traces-*.parquet`")
    for name in EPISODE_SCHEMA.names:
        assert f"| `{name}` |" in episodes
    for name in TRACE_SCHEMA.names:
        assert f"| `{name}` |" in traces
    assert {"budget_sum", "rule_patch_count", "rule_tie_order"} <= set(EPISODE_SCHEMA.names)


# --- (b) every path the docs name exists ---------------------------------------------------------

#: File names a path must end in to be checked without a "/" (and with one outside the repo's own folders).
SUFFIXES = (".py", ".md", ".toml", ".pt", ".parquet")
#: The top-level names of the authors' code (commit c7232a2) that docs/rules.md cites: not this repo's paths.
AUTHORS_CODE = {"rrt_fast", "trainer", "pysparse"}
_PLACEHOLDER = re.compile(r"[*?\[\]<>{}]|\.\.\.|(^|/)[A-Z][A-Z0-9_]*(\.\w+)?(/|$)")
_FENCE = re.compile(r"^\s*(`{3,}|~{3,})")
_SPAN = re.compile(r"(?<!`)(`+)(?!`)(.+?)(?<!`)\1(?!`)", re.S)
_LINK = re.compile(r"\]\(([^)\s]+)\)")
_NEW = re.compile(r"<!--\s*new:(.*?)-->", re.S)


def doc_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def prose(text: str) -> str:
    """``text`` without its fenced code blocks (the lines are blanked, so line numbers stay)."""
    lines, fence = [], None
    for line in text.splitlines():
        m = _FENCE.match(line)
        if fence is None and m:
            fence = m.group(1)[0]
            lines.append("")
        elif fence is not None:
            if m and m.group(1)[0] == fence:
                fence = None
            lines.append("")
        else:
            lines.append(line)
    return "\n".join(lines)


def code_spans(text: str) -> list[tuple[int, str]]:
    """(line, text) of every inline code span outside fenced blocks; a span may wrap lines."""
    body = prose(text)
    return [(body.count("\n", 0, m.start()) + 1, " ".join(m.group(2).split())) for m in _SPAN.finditer(body)]


@cache
def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout


@cache
def known_names() -> frozenset[str]:
    """The name of every file tracked now or at any commit of the history."""
    return frozenset(Path(p).name for p in _git("log", "--all", "--format=", "--name-only").split() if p)


@cache
def output_names() -> re.Pattern:
    """File (and folder) names the commands write (``gsparse train``'s checkpoints, log and
    TensorBoard folder, the report's pages)."""
    from graphsparse_cli.experiments import report
    from graphsparse_cli.train import loop, tensorboard

    names = [loop.INITIAL, loop.LATEST, loop.BEST, loop.LOG, loop.CURVE, tensorboard.TENSORBOARD_DIR]
    names += [report.TABLE_MD, report.REPORT_MD, report.ABLATION_MD, report.DECOMPOSITION_MD]
    return re.compile("|".join([*map(re.escape, names), r"update\d+\.pt"]))


@cache
def ignored(path: str) -> bool:
    """Whether git ignores ``path`` (existing or not; a trailing "/" makes it a folder): an
    output folder or file of a command."""
    return subprocess.run(["git", "check-ignore", "-q", "--no-index", path], cwd=ROOT).returncode == 0


@cache
def _repo_entries() -> frozenset[str]:
    top = {p.name for p in ROOT.iterdir()} | {p.name for p in PACKAGE.iterdir() if p.is_dir()}
    return frozenset(top - {".git"})


def _module_attribute(path: str) -> bool:
    """``agent/gtrxl.biased_attention``: a module path with an attribute, the module defining it."""
    module, _, attr = path.rpartition(".")
    for base in (ROOT, PACKAGE):
        source = base / f"{module}.py"
        if attr.isidentifier() and source.is_file():
            if re.search(rf"^\s*(def|class)\s+{attr}\b|^{attr}\s*[:=]", source.read_text(), re.M):
                return True
    return False


def path_problem(token: str) -> str | None:
    """Why ``token`` (one code span) names a path that does not exist, or None (fine, or not a
    path). The rule, in order:

    1. A path is a code span with no whitespace (a span with a space is a command or an
       expression) that holds a "/" or ends in .py, .md, .toml, .pt or .parquet (and is more
       than the suffix: ``.pt`` names a file type).
    2. Not checked: a URL ("://"), an absolute or home path ("/", "~": not in the repo), an
       option ("-..."), a qualified name with ":" (``shipped:NAME.pt`` checkpoint labels,
       ``REV:path``), a pattern or placeholder (any of ``* ? [ ] < > { }``, "...", or a segment
       in capitals: ``FILE.toml``, ``RUN_DIR/x``), an output of a command (a path git ignores:
       ``runs/...``, ``.numba-boundscheck/``; a file name the commands write: ``best.pt``,
       ``update50.pt``, ``tensorboard/``), the authors' code (first segment rrt_fast, trainer or pysparse), and a
       name with a "/" that is no path of this repo: its first segment is neither a top-level
       entry of the repo nor a subpackage of graphsparse_cli, and it ends neither in "/" nor in
       one of the suffixes (``graphsparse/Prune-v0``, ``validation/coverage_pct``).
    3. A page may name paths it has the reader create (the new pruner of a guide) in a comment
       of its own, ``<!-- new: graphsparse_cli/prune/nearby.py tests/prune/test_nearby.py -->``:
       those are not checked on that page.
    4. Then it must exist: with a "/", at the repo root or inside graphsparse_cli/ (the docs
       write module paths package-relative, ``prune/tips.py``; ``agent/gtrxl.biased_attention``
       is a module and an attribute it defines); a bare file name, as the name of a file that
       is tracked now or was at some commit (``bench_speedup.py``; the retired probes that
       docs/findings.md names are in the history). A folder is written with its "/"
       (``benchmarks/``) and checked as a path.
    """
    if any(c.isspace() for c in token):
        return None
    bare = token.rstrip("/")
    if not ("/" in token or bare.endswith(SUFFIXES)) or token in SUFFIXES:  # `.pt`: a file type
        return None
    if "://" in token or token.startswith(("/", "~", "-")) or ":" in token or _PLACEHOLDER.search(token):
        return None
    first = bare.split("/")[0]
    if first in AUTHORS_CODE or ("/" not in bare and output_names().fullmatch(bare)):
        return None
    if "/" in token and first not in _repo_entries() and not (token.endswith("/") or bare.endswith(SUFFIXES)):
        return None
    if "/" not in token:
        if token in known_names() or _git("rev-parse", "--is-shallow-repository").strip() == "true":
            return None  # a shallow clone lacks the history that names the retired files
        return None if ignored(token) else "no file of this name in the repo or its history"
    if (ROOT / bare).exists() or (PACKAGE / bare).exists() or _module_attribute(bare):
        return None
    # git is asked last, for the few names that are no file: one subprocess each
    return None if ignored(token) else "no such file or folder (from the repo root or graphsparse_cli/)"


def link_problem(target: str) -> str | None:
    """A relative link target of README.md (docs/ pages' links are mkdocs' to check) that does
    not exist."""
    path = target.split("#", 1)[0]
    if not path or re.match(r"^[a-z][a-z0-9+.-]*:", path):  # an anchor, a URL, mailto:
        return None
    return None if (ROOT / path).exists() else "link to a missing file"


def test_every_path_the_docs_name_exists():
    problems = []
    for path in doc_files():
        text = path.read_text()
        new = {p for m in _NEW.finditer(text) for p in m.group(1).split()}  # rule 3 of path_problem
        for line, token in code_spans(text):
            if token not in new and (why := path_problem(token)) is not None:
                problems.append(f"{path.relative_to(ROOT)}:{line}: `{token}`: {why}")
        if path.name == "README.md" and path.parent == ROOT:
            body = prose(text)
            for m in _LINK.finditer(body):
                if (why := link_problem(m.group(1))) is not None:
                    problems.append(f"README.md:{body.count(chr(10), 0, m.start()) + 1}: ({m.group(1)}): {why}")
    hint = "\n(a path the page has the reader create goes in a <!-- new: PATH ... --> comment of that page)"
    assert problems == [], "\n".join(problems) + hint


@pytest.mark.parametrize(
    "token, checked_and_missing",
    [
        ("docs/rules.md", False),
        ("prune/tips.py", False),  # package-relative
        ("agent/gtrxl.biased_attention", False),  # module and attribute
        ("bench_speedup.py", False),  # a bare name of a tracked file
        ("runs/cpu-dense-s1/", False),  # git ignores runs/
        ("best.pt", False),  # gsparse train writes it
        ("tensorboard/", False),  # and this folder in its --run-dir
        ("graphsparse/Prune-v0", False),  # an environment id, not a path
        ("results/<name>/", False),
        ("python docs/generate.py", False),  # a command
        (".pt", False),  # a file type
        ("docs/rulez.md", True),
        ("prune/nothere.py", True),
        ("results/no-such-folder/", True),
        ("no_such_module_anywhere.py", True),
        ("agent/gtrxl.no_such_function", True),
    ],
)
def test_the_path_rule(token, checked_and_missing):
    assert (path_problem(token) is not None) is checked_and_missing


def test_code_spans_skip_fences_and_may_wrap():
    text = "a `one/x.py` b\n```sh\n`not/this.py`\n```\nc `two\nwords` d `three.md`\n"
    assert code_spans(text) == [(1, "one/x.py"), (5, "two words"), (6, "three.md")]


# --- (c) the command listing -------------------------------------------------------------------


def test_no_command_summary_is_cut_off_in_the_help(capsys):
    """click cuts a docstring's first sentence at its first period or at 45 characters
    ("Write Table I (md, csv), Fig."); every command's summary is a whole sentence instead."""
    import typer

    from graphsparse_cli.cli.app import app, main

    with pytest.raises(SystemExit):
        main(["--help"])
    listing = capsys.readouterr().out.split("Commands:", 1)[1]
    entries = re.findall(r"^  (\w+)\s+(.*(?:\n {4,}.*)*)", listing, re.M)
    shown = {name: " ".join(text.split()) for name, text in entries}
    group = typer.main.get_command(app)
    assert set(shown) == set(group.commands)
    for name, command in group.commands.items():
        summary = command.get_short_help_str(limit=45)
        assert summary == command.short_help and summary.endswith(".") and not summary.endswith("..."), name
        assert shown[name] == summary, name


# --- (d) the site builds -----------------------------------------------------------------------


@pytest.mark.docs
@pytest.mark.skipif(importlib.util.find_spec("mkdocs") is None, reason="needs the [docs] extra (mkdocs)")
def test_the_site_builds_strictly(tmp_path):
    """``mkdocs build --strict``: any warning (a broken link or anchor, a missing snippet, a
    page not in the nav, a docstring mkdocstrings cannot read) fails."""
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    site = tmp_path / "site"
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert (site / "reference" / "cli" / "index.html").is_file()
    shutil.rmtree(site)
