from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import polars as pl
import pytest

from graphsparse_cli.cli.app import main
from graphsparse_cli.experiments.results import NULLABLE_EPISODE_COLUMNS, TIMING_COLUMNS, TRACE_SCHEMA


def run(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    out, err = capsys.readouterr()
    return exit_info.value.code, out, err


@pytest.mark.parametrize(
    "args, says",
    [
        (["--density", "foggy"], "sparse"),
        (["--moves", "0"], "positive"),
        (["--moves", "-5"], "positive"),
        (["--episodes", "0"], "positive"),
        (["--prune-frac", "1.0"], "[0, 1)"),
        (["--prune-frac", "-0.1"], "[0, 1)"),
        (["--growth-budget", "0"], "positive"),
        (["--pruner", "magic"], "accepted"),
        (["--time-limit", "0"], "> 0"),
        (["--moves", "abc"], "integer"),
        (["--rules", "fancy"], "accepted: paper, clean"),
        (["--set", "sim.warp=1"], "unknown setting sim.warp"),
        (["--set", "sim.node_clearance=two"], "takes an integer"),
        (["--set", "sim.walk_off=maybe"], "true or false"),
        (["--set", "node_clearance=5"], "sim.field=value"),
    ],
)
def test_bad_eval_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, args, says):
    out = tmp_path / "res"
    code, stdout, err = run(["eval", "--out", str(out), "--episodes", "1", *args], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gsparse: error:") and says in lines[0]
    assert not out.exists()


def test_unwritable_out_is_rejected(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    code, _, err = run(["eval", "--out", str(blocker / "sub"), "--episodes", "1"], capsys)
    assert code == 2 and "not a folder" in err and len(err.strip().splitlines()) == 1
    assert blocker.read_text() == "x"


def _files(folder: Path, prefix: str) -> list[Path]:
    return sorted(folder.glob(f"{prefix}-*.parquet"))


def test_eval_writes_episodes_and_traces_and_never_overwrites(tmp_path, capsys):
    out = tmp_path / "res"
    argv = ["eval", "--out", str(out), "--episodes", "2", "--moves", "8", "--workers", "1", "--no-progress"]
    code, stdout, _ = run(argv, capsys)
    assert code == 0 and "random" in stdout and "vs none" in stdout
    episodes, traces = _files(out, "episodes"), _files(out, "traces")
    assert episodes and traces
    rows = pl.read_parquet(episodes)
    assert rows.height == 6 and set(rows["pruner"]) == {"none", "random", "learned"}  # the shipped checkpoint
    # every column the episode and the run fill is there with a value (a renamed key would leave a null column)
    assert [c for c in rows.columns if rows[c].null_count() and c not in NULLABLE_EPISODE_COLUMNS] == []
    assert rows.filter(pl.col("pruner") == "learned")["checkpoint"].null_count() == 0
    assert sorted(rows.filter(pl.col("pruner") == "none")["seed"]) == [0, 1]
    assert pl.read_parquet(traces).columns == TRACE_SCHEMA.names
    before = {p: p.read_bytes() for p in out.iterdir()}
    code, _, _ = run(argv, capsys)
    assert code == 0
    after = {p: p.read_bytes() for p in out.iterdir()}
    assert len(after) > len(before) and all(after[p] == b for p, b in before.items())
    both = pl.read_parquet(_files(out, "episodes"))
    assert both.height == 12 and both["run_id"].n_unique() == 2
    timing = {*TIMING_COLUMNS, "run_id", "timestamp"}
    first, second = (both.filter(pl.col("run_id") == r).drop(timing).sort("pruner", "seed") for r in both["run_id"].unique())
    assert first.equals(second)  # same seed, same config: same rows


def test_ctrl_c_keeps_finished_episodes(tmp_path):
    out = tmp_path / "res"
    total = 3 * 5000  # the default pruners: none, random, learned
    cmd = [sys.executable, "-m", "graphsparse_cli.cli.app", "eval", "--out", str(out),
           "--episodes", "5000", "--moves", "30", "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    seen = ""
    done = 0
    deadline = time.monotonic() + 180
    while done < 3 and time.monotonic() < deadline:  # wait until a few episodes finished
        chunk = os.read(proc.stderr.fileno(), 4096).decode()
        if not chunk:
            break
        seen += chunk
        counts = [int(c) for c in re.findall(rf"(\d+)/{total}", seen)]
        done = max(counts, default=0)
    assert proc.poll() is None, "eval ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "interrupted" in stderr and str(out) in stderr
    rows = pl.read_parquet(_files(out, "episodes"))
    assert done <= rows.height < total


def test_render_writes_the_panels_and_refuses_to_overwrite(tmp_path, capsys):
    argv = ["render", "--density", "sparse", "--seed", "1", "--moves", "15", "--out", str(tmp_path), "--scale", "2"]
    code, stdout, _ = run(argv, capsys)
    assert code == 0
    pngs = sorted(tmp_path.glob("*.png"))
    assert [p.name.rsplit("-", 1)[1] for p in pngs] == ["none.png", "random.png", "world.png"]
    for p in pngs:
        image = cv2.imread(str(p))
        assert image.shape == (500 + 30, 500, 3)
    code, _, err = run(argv, capsys)
    assert code == 2 and "exists" in err


def test_render_video(tmp_path, capsys):
    code, _, _ = run(["render", "--moves", "6", "--pruner", "random", "--video", "--out", str(tmp_path), "--scale", "1"], capsys)
    assert code == 0
    (mp4,) = tmp_path.glob("*.mp4")
    cap = cv2.VideoCapture(str(mp4))
    ok, frame = cap.read()
    assert ok and frame.shape == (280, 250, 3)


def test_publish_never_replaces_a_file(tmp_path):
    from graphsparse_cli.experiments.results import write_bytes_new

    target = tmp_path / "f.bin"
    write_bytes_new(b"first", target)
    with pytest.raises(FileExistsError):
        write_bytes_new(b"second", target)
    assert target.read_bytes() == b"first" and [p.name for p in tmp_path.iterdir()] == ["f.bin"]


@pytest.mark.parametrize(
    "args, says",
    [
        (["--seed", str(2**63)], "--seed"),
        (["--seed", "-1"], "--seed"),
        (["--time-limit", "nan"], "finite"),
        (["--out", "/proc/gsparse-cannot-be-here"], "cannot write"),
    ],
)
def test_more_bad_input(tmp_path, capsys, args, says):
    argv = ["eval", "--episodes", "1", "--out", str(tmp_path / "res")]
    code, _, err = run(argv + args, capsys)
    assert code == 2 and says in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "res").exists()


@pytest.mark.parametrize("rules", ["fancy", "fiar", "Fair", "fair+"])
@pytest.mark.parametrize("command", [["render"], ["sweep", "--grid", "table1"], ["eval", "--episodes", "1"]])
def test_bad_rules_on_render_sweep_and_eval(tmp_path, capsys, command, rules):
    out = tmp_path / "res"
    code, _, err = run([*command, "--out", str(out), "--rules", rules], capsys)
    assert code == 2 and "accepted: paper, clean, fair" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("rules", ["fiar", "unfair"])
def test_bad_rules_on_train(tmp_path, capsys, rules):
    run_dir = tmp_path / "run"
    code, _, err = run(["train", "--preset", "tiny", "--run-dir", str(run_dir), "--rules", rules, "--no-progress"], capsys)
    assert code == 2 and "accepted: paper, clean, fair" in err and len(err.strip().splitlines()) == 1
    assert not run_dir.exists()


def test_fair_rows_delete_the_budget_and_paper_learned_less(tmp_path, capsys):
    """--rules fair: every pruner deletes exactly the budget; under paper the patch-wise floor
    count deletes less (sticky), the global random arm exactly."""
    got = {}
    for rules in ("fair", "paper"):
        out = tmp_path / rules
        args = ["eval", "--out", str(out), "--episodes", "2", "--moves", "40", "--pruner", "random,sticky",
                "--workers", "1", "--no-progress", "--density", "dense", "--rules", rules]  # fmt: skip
        code, _, _ = run(args, capsys)
        assert code == 0
        rows = pl.read_parquet(out / "episodes-*.parquet")
        assert rows["rules"].unique().to_list() == [rules]
        got[rules] = {p: (g["nodes_pruned"].sum(), g["budget_sum"].sum()) for (p,), g in rows.group_by("pruner")}
    assert all(pruned == budget > 0 for pruned, budget in got["fair"].values())
    assert got["paper"]["random"][0] == got["paper"]["random"][1]
    assert 0 < got["paper"]["sticky"][0] < got["paper"]["sticky"][1]


def test_eval_rows_carry_the_rules(tmp_path, capsys):
    out = tmp_path / "res"
    args = ["eval", "--out", str(out), "--episodes", "2", "--moves", "8", "--pruner", "none", "--workers", "1",
            "--no-progress", "--density", "sparse", "--set", "sim.node_clearance=3"]  # fmt: skip
    code, stdout, _ = run(args, capsys)
    assert code == 0 and "rules paper+node_clearance=3" in stdout
    rows = pl.read_parquet(out / "episodes-*.parquet")
    assert rows["rules"].to_list() == ["paper+node_clearance=3"] * 2
    assert rows["rule_node_clearance"].to_list() == [3, 3] and rows["rule_travel"].to_list() == ["authors"] * 2


@pytest.mark.parametrize(
    "rules, file, trained",
    [("fair", "learned-fair-es.pt", "fair"), ("paper", "learned-dense-paper-authors-cpu.pt", "paper"),
     ("fair+node_clearance=3", "learned-fair-es.pt", "fair")],  # fmt: skip
)
def test_the_default_checkpoint_follows_the_run_s_rules(tmp_path, capsys, rules, file, trained):
    """Without --checkpoint, a fair run takes the checkpoint shipped for fair and a paper run
    the paper one (rules near a profile: that profile's); rows say which, and under what rules
    it was trained."""
    profile, _, change = rules.partition("+")
    out = tmp_path / "res"
    sets = ["--set", f"sim.{change}"] if change else []
    args = ["eval", "--out", str(out), "--episodes", "1", "--moves", "6", "--pruner", "learned", "--workers", "1",
            "--no-progress", "--density", "dense", "--rules", profile, *sets]  # fmt: skip
    code, _, err = run(args, capsys)
    assert code == 0
    rows = pl.read_parquet(out / "episodes-*.parquet")
    assert rows["checkpoint"].to_list() == [f"shipped:{file}"]
    assert rows["checkpoint_rules"].to_list() == [trained]
    assert rows["rules_mismatch"].to_list() == [bool(change)] and ("warning" in err) == bool(change)


def test_paper_and_fair_ship_a_checkpoint_trained_under_them_and_clean_takes_papers():
    from graphsparse_cli.agent.checkpoint import read_checkpoint, rules_of
    from graphsparse_cli.agent.pruner import LearnedPruner
    from graphsparse_cli.agent.shipped import SHIPPED_CHECKPOINT, network_checkpoint, shipped_checkpoint
    from graphsparse_cli.config import PROFILES

    assert shipped_checkpoint(None) == SHIPPED_CHECKPOINT == shipped_checkpoint(PROFILES["paper"])
    for name in ("paper", "fair"):
        assert rules_of(read_checkpoint(shipped_checkpoint(PROFILES[name]))) == PROFILES[name], name
    assert shipped_checkpoint(PROFILES["clean"]) == SHIPPED_CHECKPOINT  # none of its own (the v1 one is retired)
    # fair's default is a linear rule; the network a run under fair takes where it needs one is the node head's
    assert LearnedPruner(rules=PROFILES["fair"]).checkpoint == "shipped:learned-fair-cpu.pt"
    assert rules_of(read_checkpoint(network_checkpoint(PROFILES["fair"]))) == PROFILES["fair"]


ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").is_file())


def _default_outputs() -> dict[str, Path]:
    import typer

    from graphsparse_cli.cli.app import app

    group = typer.main.get_command(app)
    return {
        name: Path(param.default)
        for name, command in group.commands.items()
        for param in command.params
        if param.name in ("out", "run_dir")
    }


def test_every_default_output_is_a_folder_git_ignores():
    """Each command's default output is runs/<command>, which git ignores, so running on the
    defaults never dirties the checkout; report's input default is the committed results/sweep."""
    outs = _default_outputs()
    assert outs == {name: Path("runs") / name for name in ("train", "evolve", "eval", "render", "sweep", "report")}
    for name, out in outs.items():
        probe = str(out / "episodes-x-part0000.parquet")
        assert subprocess.run(["git", "check-ignore", "-q", "--no-index", probe], cwd=ROOT).returncode == 0, name
    from graphsparse_cli.cli.report import DEFAULT_RESULTS

    tracked = subprocess.run(["git", "ls-files", str(DEFAULT_RESULTS)], cwd=ROOT, capture_output=True, text=True).stdout
    assert DEFAULT_RESULTS == Path("results") / "sweep" and "episodes-" in tracked


def test_eval_on_its_defaults_leaves_a_clone_clean(tmp_path, capsys, monkeypatch):
    """``gsparse eval --episodes 2 --moves 10`` run in a checkout (here a repository holding the
    project's .gitignore) leaves ``git status --porcelain`` empty."""
    git = ["git", "-c", "user.email=ci@example.invalid", "-c", "user.name=ci"]
    (tmp_path / ".gitignore").write_text((ROOT / ".gitignore").read_text())
    for args in (["init", "-q"], ["add", ".gitignore"], ["commit", "-q", "-m", "ignore"]):
        subprocess.run([*git, *args], cwd=tmp_path, check=True)
    monkeypatch.chdir(tmp_path)
    code, _, _ = run(["eval", "--episodes", "2", "--moves", "10", "--workers", "1", "--no-progress"], capsys)
    assert code == 0 and list((tmp_path / "runs" / "eval").glob("episodes-*.parquet"))
    status = ["git", "status", "--porcelain", "--untracked-files=all"]
    assert subprocess.run(status, cwd=tmp_path, capture_output=True, text=True, check=True).stdout == ""
