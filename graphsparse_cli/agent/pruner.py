"""The learned pruner (docs/rules.md §6): the trained agent decides at every timestep.

At every pruning decision the agent reads the rendered state and its GTrXL memory of this
episode's earlier timesteps (emptied by :meth:`reset`); its action head
(:mod:`graphsparse_cli.agent.heads`) turns the decision into a retention score per node. Evaluation
takes the greedy decision (the policy's mode, no sampling noise), so an episode is a
deterministic function of the world seed and the checkpoint.

With no checkpoint given, the one shipped in the package for the given rules is used
(:mod:`.shipped`). :func:`load_pruner` builds whichever a checkpoint holds: this network, or the
linear rule of ``gsparse evolve`` (:class:`~graphsparse_cli.prune.linear.LinearPruner`); both
run as ``learned``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from graphsparse_cli.agent.checkpoint import RULE, agent_from, load_agent, read_checkpoint, rule_weights, rules_of
from graphsparse_cli.agent.config import STATE
from graphsparse_cli.agent.gtrxl import empty_memory, roll_memory
from graphsparse_cli.agent.heads.base import GREEDY
from graphsparse_cli.agent.shipped import SHIPPED_PREFIX, checkpoint_label, checkpoint_path, network_path
from graphsparse_cli.config import Rules
from graphsparse_cli.prune.base import Pruner, PruneView
from graphsparse_cli.prune.linear import LinearPruner


def load_pruner(checkpoint: str | Path | None = None, rules: Rules | None = None, label: str | None = None) -> Pruner:
    """The ``learned`` pruner of a checkpoint (None: the one shipped for ``rules``): a
    :class:`LearnedPruner` for a network, a :class:`~graphsparse_cli.prune.linear.LinearPruner`
    for a rule of ``gsparse evolve``. ``label`` as :class:`LearnedPruner` takes it. A bad file
    raises :class:`~graphsparse_cli.agent.checkpoint.CheckpointError`."""
    path = checkpoint_path(checkpoint, rules)
    ckpt = read_checkpoint(path)
    if ckpt.get("kind") != RULE:
        return LearnedPruner(path, label=label if label is not None else checkpoint_label(checkpoint, rules), ckpt=ckpt)
    shown = label if label is not None else checkpoint_label(checkpoint, rules)
    return LinearPruner(rule_weights(ckpt), LearnedPruner.name, shown, rules_of(ckpt))


class LearnedPruner(Pruner):
    name = "learned"

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        device: str = "cpu",
        label: str | None = None,
        threads: int | None = 1,
        rules: Rules | None = None,
        ckpt: dict | None = None,
    ) -> None:
        """``rules``: with ``checkpoint`` None, the shipped network of these rules is loaded
        (:func:`~graphsparse_cli.agent.shipped.network_checkpoint`; None: ``paper``'s).
        ``label``: what rows record as the checkpoint [default: the label of ``checkpoint``];
        the Ray executor loads a copy of the driver's file and keeps the driver's label.
        ``threads``: torch threads for this process (``torch.set_num_threads``,
        process-wide), 1 by default: a decision's forward is small, a second thread gains
        little and contends with a busy core, and in a pool every worker is one process on one
        core anyway (docs/findings.md). None leaves the process's setting. ``ckpt``: the
        checkpoint at ``checkpoint`` already read (:func:`load_pruner` reads it once)."""
        path = network_path(checkpoint, rules)
        if ckpt is None:
            agent, ckpt = load_agent(path, device)
        else:
            agent = agent_from(ckpt, path, device)
        agent.trace_encoder()  # every decision is one state without autograd
        self.agent = agent
        self.cfg = agent.cfg
        self.head = agent.head
        self.scorer = self.head.scorer()
        self.device = torch.device(device)
        shown = SHIPPED_PREFIX + path.name if checkpoint is None else str(checkpoint)
        self.checkpoint = label if label is not None else shown
        self.trained = ckpt["meta"]
        self.trained_rules = rules_of(ckpt)
        if threads is not None:
            torch.set_num_threads(threads)
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.scorer.reset(seed)
        self.memory, self.valid = empty_memory(1, self.cfg, self.device)

    @torch.inference_mode()  # no autograd bookkeeping at all (cheaper than no_grad)
    def observe(self, view: PruneView) -> None:
        """Every timestep: the agent decides (and remembers); the scores then follow its action."""
        extra = self.head.observe(view)
        frame = torch.from_numpy(np.ascontiguousarray(view.frame(state=STATE))).unsqueeze(0).to(self.device)
        inputs = self.head.batch([extra], self.device)
        decision = self.head.decide(self.agent, frame, self.memory, self.valid, inputs, GREEDY)
        self.memory, self.valid = roll_memory(self.memory, self.valid, decision.entered)
        self.scorer.set_action(self.head.env_actions(decision, [extra])[0], extra)

    def retention_scores(self, view: PruneView) -> np.ndarray:
        return self.scorer.retention_scores(view)
