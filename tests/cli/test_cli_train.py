"""``gsparse train`` and the learned pruner through ``eval``: runs and one-line errors."""

from __future__ import annotations

import json

import polars as pl
import pytest
import torch

from graphsparse_cli.agent.checkpoint import model_checkpoint, save_atomic
from graphsparse_cli.agent.policy import Agent
from graphsparse_cli.cli.app import main
from graphsparse_cli.train.config import PRESETS


def run(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    out, err = capsys.readouterr()
    return exit_info.value.code, out, err


def one_line_error(code, err, says):
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("gsparse: error:") and says in lines[0], lines


@pytest.mark.parametrize(
    "args, says",
    [
        (["--preset", "huge"], "accepted: paper, cpu, tiny"),
        (["--timesteps", "0"], "positive"),
        (["--timesteps", "-3"], "positive"),
        (["--envs", "0"], "positive"),
        (["--envs", "3"], "must divide"),
        (["--device", "tpu"], "auto, cpu or cuda"),
        (["--seed", "-1"], "non-negative"),
        (["--set", "ppo.lr=1"], "unknown setting ppo.lr"),
        (["--set", "ppo.epochs=zero"], "integer"),
        (["--resume"], "does not exist"),
        (["--density", "foggy"], "sparse"),
    ],
)
def test_bad_train_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, args, says):
    run_dir = tmp_path / "run"
    code, _, err = run(["train", "--preset", "tiny", "--run-dir", str(run_dir), "--no-progress", *args], capsys)
    one_line_error(code, err, says)
    assert not run_dir.exists()


def test_train_then_resume_with_another_preset_or_setting_is_refused(tmp_path, capsys):
    run_dir = tmp_path / "run"
    code, out, err = run(["train", "--preset", "tiny", "--run-dir", str(run_dir), "--no-progress", "--device", "cpu"], capsys)
    assert code == 0, err
    assert "parameters" in out and (run_dir / "latest.pt").is_file()
    before = (run_dir / "latest.pt").read_bytes()
    code, _, err = run(["train", "--preset", "tiny", "--run-dir", str(run_dir), "--no-progress"], capsys)
    one_line_error(code, err, "--resume")
    code, _, err = run(["train", "--preset", "cpu", "--run-dir", str(run_dir), "--resume", "--no-progress"], capsys)
    one_line_error(code, err, "whose agent differs")
    code, _, err = run(["train", "--preset", "tiny", "--run-dir", str(run_dir), "--resume", "--set", "ppo.epochs=3"], capsys)
    one_line_error(code, err, "other ppo settings (epochs)")
    for rules in ("fair", "clean"):  # a resume under other rules would train on another task
        code, _, err = run(["train", "--preset", "tiny", "--run-dir", str(run_dir), "--resume", "--rules", rules], capsys)
        one_line_error(code, err, "under other rules")
    assert (run_dir / "latest.pt").read_bytes() == before
    # Raising the budget and resuming continues the run.
    code, out, err = run(
        ["train", "--preset", "tiny", "--run-dir", str(run_dir), "--resume", "--timesteps", "96", "--no-progress"], capsys
    )
    assert code == 0, err
    assert pl.read_parquet(run_dir / "train_log.parquet")["update"].to_list() == [1, 2, 3]


def _tiny_checkpoint(path, preset="tiny"):
    torch.manual_seed(0)
    save_atomic(model_checkpoint(Agent(PRESETS["tiny"].agent), PRESETS[preset].to_json(), {}), path)


def test_eval_learned_with_a_checkpoint(tmp_path, capsys):
    _tiny_checkpoint(tmp_path / "m.pt")
    out = tmp_path / "res"
    argv = ["eval", "--pruner", "none,learned", "--checkpoint", str(tmp_path / "m.pt"), "--episodes", "2",
            "--moves", "8", "--workers", "1", "--out", str(out), "--no-progress"]  # fmt: skip
    code, stdout, err = run(argv, capsys)
    assert code == 0, err
    rows = pl.read_parquet(next(out.glob("episodes-*.parquet")))
    learned = rows.filter(pl.col("pruner") == "learned")
    assert learned.height == 2 and learned["checkpoint"].to_list() == [str(tmp_path / "m.pt")] * 2
    assert rows.filter(pl.col("pruner") == "none")["checkpoint"].null_count() == 2
    assert "learned" in stdout
    argv[2] = "random,learned"
    argv[argv.index("--out") + 1] = str(tmp_path / "res2")
    code, stdout, err = run(argv, capsys)
    assert code == 0 and "learned vs random (paired)" in stdout, err


#: Agent settings of the variants retired after graphsparse 0.1.0 (None: the key is absent).
RETIRED = {"v1-actor": {"actor": "v1"}, "rgb-state": {"state": "rgb"}, "before-variants": {"actor": None, "state": None}}


@pytest.mark.parametrize("kind", ["missing", "corrupt", "foreign", "mismatch", *RETIRED, "no-rules"])
def test_bad_checkpoint_is_one_line_exit_2(tmp_path, capsys, kind):
    path = tmp_path / "m.pt"
    if kind in RETIRED or kind == "no-rules":
        config = PRESETS["tiny"].to_dict()
        for key, value in RETIRED.get(kind, {}).items():
            if value is None:
                del config["agent"][key]
            else:
                config["agent"][key] = value
        if kind == "no-rules":  # saved before the rule profiles existed
            del config["sim"]
        save_atomic(model_checkpoint(Agent(PRESETS["tiny"].agent), json.dumps(config), {}), path)
    elif kind == "corrupt":
        _tiny_checkpoint(path)
        path.write_bytes(path.read_bytes()[:500])
    elif kind == "foreign":
        torch.save({"state_dict": {}}, path)
    elif kind == "mismatch":
        _tiny_checkpoint(path, preset="cpu")  # tiny weights, cpu architecture in its config
    out = tmp_path / "res"
    argv = ["eval", "--pruner", "learned", "--checkpoint", str(path), "--episodes", "1", "--out", str(out)]
    code, _, err = run(argv, capsys)
    says = {"missing": "does not exist", "corrupt": "not readable", "foreign": "not a graphsparse checkpoint",
            "mismatch": "does not match the agent architecture"}  # fmt: skip
    says = says.get(kind, "graphsparse 0.1.0 is the last release to read")  # the retired formats
    one_line_error(code, err, says)
    assert not out.exists()


def test_clean_rules_take_the_paper_checkpoint_and_flag_its_rows(tmp_path, capsys):
    """``--rules clean --pruner learned``: clean has no checkpoint of its own, so paper's is loaded
    and its rows are flagged (with the one warning line) as run under other rules."""
    from graphsparse_cli.agent.shipped import SHIPPED_LABEL

    out = tmp_path / "res"
    argv = ["eval", "--rules", "clean", "--pruner", "learned", "--episodes", "1", "--moves", "10", "--workers", "1",
            "--out", str(out), "--no-progress"]  # fmt: skip
    code, _, err = run(argv, capsys)
    assert code == 0, err
    rows = pl.read_parquet(next(out.glob("episodes-*.parquet")))
    assert rows["checkpoint"].to_list() == [SHIPPED_LABEL] == ["shipped:learned-dense-paper-authors-cpu.pt"]
    assert rows["checkpoint_rules"].to_list() == ["paper"] and rows["rules_mismatch"].to_list() == [True]
    said = [line for line in err.splitlines() if line.startswith("warning: checkpoint")]
    assert len(said) == 1 and f"{SHIPPED_LABEL} was trained under rules paper, this run uses clean" in said[0]


def test_checkpoint_without_learned_is_refused(tmp_path, capsys):
    _tiny_checkpoint(tmp_path / "m.pt")
    code, _, err = run(["eval", "--pruner", "none", "--checkpoint", str(tmp_path / "m.pt"), "--out", str(tmp_path / "r")], capsys)
    one_line_error(code, err, "add learned to --pruner")


def test_ctrl_c_keeps_the_last_update_and_resume_finishes(tmp_path):
    """A real SIGINT to `gsparse train`: exit 130, a loadable latest.pt, and --resume completes."""
    import os
    import signal
    import subprocess
    import sys
    import time

    run_dir = tmp_path / "run"
    cmd = [sys.executable, "-m", "graphsparse_cli.cli.app", "train", "--preset", "tiny", "--timesteps", "100000",
           "--run-dir", str(run_dir), "--no-progress", "--device", "cpu"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline = time.time() + 240
    while time.time() < deadline and not (run_dir / "train_log.parquet").exists():
        time.sleep(0.5)
    assert (run_dir / "train_log.parquet").exists(), proc.stderr.read().decode() if proc.poll() is not None else "no log"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err.decode()
    assert "rerun with --resume" in err.decode()
    from graphsparse_cli.agent.checkpoint import read_checkpoint

    saved = read_checkpoint(run_dir / "latest.pt")
    done = saved["meta"]["update"]
    assert done >= 1 and pl.read_parquet(run_dir / "train_log.parquet").height == done
    resumed = subprocess.run([*cmd[:7], str((done + 1) * 32), *cmd[8:], "--resume"], capture_output=True, timeout=240)
    assert resumed.returncode == 0, resumed.stderr.decode()
    assert pl.read_parquet(run_dir / "train_log.parquet")["update"].to_list() == list(range(1, done + 2))
