"""Rollout storage for one PPO update: flat tensors allocated once and filled in place."""

from __future__ import annotations

from typing import NamedTuple

import torch

from graphsparse_cli.agent.config import AgentConfig
from graphsparse_cli.agent.nodes import NOT_DRAWN, pad_slots
from graphsparse_cli.train.gae import compute_gae


class Batch(NamedTuple):
    """One minibatch (or the whole flattened rollout), B rows."""

    frames: torch.Tensor  # uint8[B, H, W, C]
    memory: torch.Tensor  # [B, L, M, d] the GTrXL memory the action was taken with
    valid: torch.Tensor  # bool[B, M]
    actions: torch.Tensor  # [B, 5K]
    log_probs: torch.Tensor  # [B]
    values: torch.Tensor  # [B]
    advantages: torch.Tensor  # [B]
    returns: torch.Tensor  # [B]


class RolloutBuffer:
    def __init__(self, steps: int, envs: int, cfg: AgentConfig, device: torch.device) -> None:
        s, n = steps, envs
        self.steps, self.envs = steps, envs
        self.frames = torch.zeros(s, n, cfg.image_size, cfg.image_size, cfg.channels, dtype=torch.uint8, device=device)
        self.memory = torch.zeros(s, n, cfg.layers, cfg.mem_len, cfg.d_model, device=device)
        self.valid = torch.zeros(s, n, cfg.mem_len, dtype=torch.bool, device=device)
        self.actions = torch.zeros(s, n, cfg.action_dim, device=device)
        self.log_probs = torch.zeros(s, n, device=device)
        self.values = torch.zeros(s, n, device=device)
        self.rewards = torch.zeros(s, n, device=device)
        self.dones = torch.zeros(s, n, device=device)
        self.advantages = torch.zeros(s, n, device=device)
        self.returns = torch.zeros(s, n, device=device)

    def add(self, t: int, frames, memory, valid, actions, log_probs, values) -> None:
        self.frames[t] = frames
        self.memory[t] = memory
        self.valid[t] = valid
        self.actions[t] = actions
        self.log_probs[t] = log_probs
        self.values[t] = values

    def compute_returns_and_advantage(self, last_value: torch.Tensor, gamma: float, gae_lambda: float) -> None:
        self.advantages, self.returns = compute_gae(self.rewards, self.values, self.dones, last_value, gamma, gae_lambda)

    def flat(self) -> Batch:
        def f(x: torch.Tensor) -> torch.Tensor:
            return x.reshape(self.steps * self.envs, *x.shape[2:])

        return Batch(*(f(x) for x in (self.frames, self.memory, self.valid, self.actions, self.log_probs,
                                      self.values, self.advantages, self.returns)))  # fmt: skip


class NodeRollout:
    """The node head's part of a rollout (agent.action = nodes): per sample (flat index
    ``t * envs + i``, as :meth:`RolloutBuffer.flat`) the node table's features [T, M, F], its
    occupied slots [T, M], the draw's ranks [T, M] (M varies from state to state) and each
    patch's log-probability of the draw under the rollout's policy [T]."""

    def __init__(self, size: int) -> None:
        self.feats: list[torch.Tensor | None] = [None] * size
        self.valid: list[torch.Tensor | None] = [None] * size
        self.rank: list[torch.Tensor | None] = [None] * size
        self.log_prob: list[torch.Tensor | None] = [None] * size

    def add(self, k: int, feats: torch.Tensor, valid: torch.Tensor, rank: torch.Tensor, log_prob: torch.Tensor) -> None:
        self.feats[k], self.valid[k], self.rank[k], self.log_prob[k] = feats, valid, rank, log_prob

    def batch(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(feats, valid, rank, per-patch log-probability) of the samples ``idx``, padded to
        their largest M."""
        ks = idx.tolist()
        return (pad_slots([self.feats[k] for k in ks], 0.0), pad_slots([self.valid[k] for k in ks], False),
                pad_slots([self.rank[k] for k in ks], NOT_DRAWN), torch.stack([self.log_prob[k] for k in ks]))  # fmt: skip
