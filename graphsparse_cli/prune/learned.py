"""The learned pruner (docs/rules.md §6): the trained agent's GMM, scored at each node.

At every pruning decision the agent reads the rendered state, its GTrXL memory of this episode's
earlier timesteps (emptied by :meth:`reset`), and outputs GMM parameters; the retention score of
a node is the mixture density at its normalised coordinates (equal scores in random order, from
the episode seed's pruner stream: see :mod:`graphsparse_cli.agent.gmm`). Evaluation uses the
policy's mean action (no sampling noise), so an episode is a deterministic function of the
world seed and the checkpoint.

With no checkpoint given, the one shipped in the package for the given rules is used (the
``paper`` one without rules: :mod:`.shipped`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from graphsparse_cli.agent.checkpoint import load_agent, rules_of
from graphsparse_cli.agent.gtrxl import empty_memory, roll_memory
from graphsparse_cli.agent.nodes import node_batch
from graphsparse_cli.agent.policy import check_finite
from graphsparse_cli.config import Rules
from graphsparse_cli.prune.base import PruneView
from graphsparse_cli.prune.gmm import GMMScores
from graphsparse_cli.prune.node_table import by_node, node_table
from graphsparse_cli.prune.shipped import checkpoint_label, checkpoint_path


class LearnedPruner(GMMScores):
    name = "learned"

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        device: str = "cpu",
        label: str | None = None,
        threads: int | None = 1,
        rules: Rules | None = None,
    ) -> None:
        """``rules``: with ``checkpoint`` None, the shipped default of these rules is loaded
        (None: ``paper``'s). ``label``: what rows record as the checkpoint [default: the label of ``checkpoint``];
        the Ray executor loads a copy of the driver's file and keeps the driver's label.
        ``threads``: torch threads for this process (``torch.set_num_threads``, process-wide),
        1 by default: one decision of the shipped checkpoint takes about as long on one thread
        as on two when the machine is quiet (1.8 vs 1.6 ms on 2 cores) and a third as long
        beside a busy core (2.1 vs 6.2 ms; ``benchmarks/bench_decision_load.py``); in a pool
        every worker is one process on one core anyway. None leaves the process's setting."""
        agent, ckpt = load_agent(checkpoint_path(checkpoint, rules), device)
        super().__init__(agent.cfg)
        self.agent = agent
        self.device = torch.device(device)
        self.checkpoint = label if label is not None else checkpoint_label(checkpoint, rules)
        self.trained = ckpt["meta"]
        self.trained_rules = rules_of(ckpt)
        if threads is not None:
            torch.set_num_threads(threads)
        self.reset(0)

    def reset(self, seed: int) -> None:
        super().reset(seed)
        self.memory, self.valid = empty_memory(1, self.cfg, self.device)

    @torch.inference_mode()  # no autograd bookkeeping at all (cheaper than no_grad)
    def gmm_action(self, frame: np.ndarray) -> np.ndarray:
        """The raw GMM parameter vector float64[5K] for one rendered state; updates the memory."""
        fr = torch.from_numpy(np.ascontiguousarray(frame)).unsqueeze(0).to(self.device)
        action, entered = self.agent.act(fr, self.memory, self.valid)  # the mean action; no critic
        self.memory, self.valid = roll_memory(self.memory, self.valid, entered)
        return check_finite(action)[0]

    def observe(self, view: PruneView) -> None:
        """Every timestep: the agent decides (and remembers); the scores then use its GMM, or
        with the node head (``agent.action = nodes``) its score of every node."""
        if self.cfg.action == "nodes":
            self.node_retention = self.node_decision(view)
        else:
            self.action = self.gmm_action(view.frame(state=self.cfg.state))

    def retention_scores(self, view: PruneView) -> np.ndarray:
        if self.cfg.action == "nodes":
            return self.node_retention
        return super().retention_scores(view)

    @torch.inference_mode()
    def node_decision(self, view: PruneView) -> np.ndarray:
        """The node head's retention score of each node of ``view.node_ids`` (minus its deletion
        score: the patch rule then deletes each patch's best-scored nodes, the greedy draw);
        updates the memory."""
        table, feats = node_table(view, view.robot_xy, self.cfg.patch_size, view.n_total)
        fr = torch.from_numpy(np.ascontiguousarray(view.frame(state=self.cfg.state))).unsqueeze(0).to(self.device)
        node_feats, occupied = node_batch([(table, feats)], self.device)
        scores, _, entered = self.agent.node_scores(fr, self.memory, self.valid, node_feats, occupied)
        self.memory, self.valid = roll_memory(self.memory, self.valid, entered)
        return by_node(np.asarray(view.node_ids, dtype=np.int64), table, -scores[0].double().cpu().numpy())
