"""Checkpoint files: one ``torch.save`` dict, written atomically, read with ``weights_only``.

Layout (``FORMAT`` 1)::

    format   "graphsparse-checkpoint"     version  1
    kind     "model" (weights only: what eval needs), "train" (everything --resume needs) or
             "rule" (a linear rule of ``gsparse evolve``, no network)
    config   JSON text of the resolved training config (its "agent" section builds the network;
             for "rule": "terms" and "weights" of :mod:`graphsparse_cli.prune.linear`, "sim",
             "training")
    model    the agent's state_dict (not in "rule")
    meta     JSON text: update, timesteps, validation coverage, ... (and RNG states for "train")
    + for "train": optimizer, torch_rng, env states, GTrXL memory, current frames

Everything that is not a tensor travels as JSON text, so loading never unpickles code.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from graphsparse_cli.agent.config import AgentConfig
from graphsparse_cli.agent.policy import Agent
from graphsparse_cli.config import RetiredError, Rules, rules_from_dict
from graphsparse_cli.prune.linear import TERMS, check_weights

FORMAT = "graphsparse-checkpoint"
VERSION = 1
#: The kind of a checkpoint that holds a linear rule (:mod:`graphsparse_cli.prune.linear`).
RULE = "rule"


class CheckpointError(Exception):
    """A checkpoint that is missing, unreadable, of another format or of another architecture."""


def save_atomic(obj: dict, path: Path) -> None:
    """Write ``obj`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        torch.save(obj, tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def model_checkpoint(agent: Agent, config_json: str, meta: dict) -> dict:
    return {"format": FORMAT, "version": VERSION, "kind": "model", "config": config_json,
            "model": agent.state_dict(), "meta": json.dumps(meta)}  # fmt: skip


def rule_checkpoint(weights: np.ndarray, rules: Rules, training: dict, meta: dict) -> dict:
    """A checkpoint of the linear rule ``weights`` (as :data:`~graphsparse_cli.prune.linear.TERMS`)
    found under ``rules``; ``training`` says how (the search's settings), ``meta`` what it scored."""
    config = {"policy": "linear", "terms": list(TERMS), "weights": [float(w) for w in check_weights(weights)],
              "sim": asdict(rules), "training": training}  # fmt: skip
    return {"format": FORMAT, "version": VERSION, "kind": RULE, "config": json.dumps(config), "meta": json.dumps(meta)}


def rule_weights(ckpt: dict) -> np.ndarray:
    """The weights of a ``rule`` checkpoint (read by :func:`read_checkpoint`)."""
    return np.asarray(ckpt["config"]["weights"], dtype=np.float64)


def read_checkpoint(path: Path, map_location: str | torch.device = "cpu") -> dict:
    """The checkpoint dict, validated; raises CheckpointError with a one-line reason."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # noqa: BLE001 - torch raises many types for a bad file
        raise CheckpointError(
            f"checkpoint {path} is not readable ({type(err).__name__}); expected a file written by gsparse train"
        ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a graphsparse checkpoint; expected a file written by gsparse train")
    if ckpt.get("version") != VERSION:
        raise CheckpointError(f"checkpoint {path} has format version {ckpt.get('version')}; this gsparse reads version {VERSION}")
    try:
        ckpt["config"] = json.loads(ckpt["config"])
        ckpt["meta"] = json.loads(ckpt["meta"])
        if ckpt.get("kind") == RULE:
            if tuple(ckpt["config"]["terms"]) != TERMS:
                raise ValueError(f"its rule weighs {ckpt['config']['terms']}, this gsparse weighs {list(TERMS)}")
            check_weights(rule_weights(ckpt))
        else:
            AgentConfig.from_dict(ckpt["config"]["agent"])
        rules_of(ckpt)
    except RetiredError as err:
        raise CheckpointError(f"checkpoint {path} holds {err}") from None
    except (KeyError, TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {path} has a broken config ({err})") from None
    return ckpt


def rules_of(ckpt: dict) -> Rules:
    """The simulation rules the checkpoint was trained under."""
    return rules_from_dict(ckpt["config"].get("sim"))


def rules_warning(label: str, trained: Rules, used: Rules) -> str | None:
    """The one-line warning when a checkpoint runs under other rules than it learned, else None."""
    if trained == used:
        return None
    return (
        f"warning: checkpoint {label} was trained under rules {trained.label()}, this run uses {used.label()}; "
        "its learned rows are flagged (rules_mismatch, checkpoint_rules)"
    )


def agent_config_of(ckpt: dict) -> AgentConfig:
    return AgentConfig.from_dict(ckpt["config"]["agent"])


def load_weights(agent: Agent, ckpt: dict, path: Path) -> None:
    """Load the checkpoint's weights into ``agent``; a shape or key mismatch is a CheckpointError."""
    try:
        agent.load_state_dict(ckpt["model"])
    except (RuntimeError, KeyError) as err:
        first = str(err).strip().splitlines()
        reason = first[1].strip() if len(first) > 1 else (first[0] if first else "")
        raise CheckpointError(f"checkpoint {path} does not match the agent architecture: {reason}") from None


def load_agent(path: Path, device: str | torch.device = "cpu") -> tuple[Agent, dict]:
    """(agent in eval mode, checkpoint dict) from any checkpoint kind."""
    ckpt = read_checkpoint(path, device)
    return agent_from(ckpt, path, device), ckpt


def agent_from(ckpt: dict, path: Path, device: str | torch.device = "cpu") -> Agent:
    """The agent, in eval mode, of a checkpoint already read by :func:`read_checkpoint` from ``path``."""
    if ckpt.get("kind") == RULE:
        raise CheckpointError(f"checkpoint {path} holds a linear rule of gsparse evolve, not a network")
    agent = Agent(agent_config_of(ckpt)).to(device)
    load_weights(agent, ckpt, path)
    agent.eval()
    return agent
