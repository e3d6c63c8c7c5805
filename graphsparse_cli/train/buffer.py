"""Rollout storage for one PPO update: flat tensors allocated once and filled in place. What an
action was, and its log-probability, is the action head's to store
(:meth:`graphsparse_cli.agent.heads.base.ActionHead.new_store`)."""

from __future__ import annotations

from typing import NamedTuple

import torch

from graphsparse_cli.agent.config import AgentConfig
from graphsparse_cli.train.gae import compute_gae


class Batch(NamedTuple):
    """One minibatch (or the whole flattened rollout), B rows."""

    frames: torch.Tensor  # uint8[B, H, W, C]
    memory: torch.Tensor  # [B, L, M, d] the GTrXL memory the action was taken with
    valid: torch.Tensor  # bool[B, M]
    index: torch.Tensor  # int64[B] the samples' flat indices (the head's store is read by them)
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
        self.values = torch.zeros(s, n, device=device)
        self.rewards = torch.zeros(s, n, device=device)
        self.dones = torch.zeros(s, n, device=device)
        self.advantages = torch.zeros(s, n, device=device)
        self.returns = torch.zeros(s, n, device=device)

    def add(self, t: int, frames, memory, valid, values) -> None:
        self.frames[t] = frames
        self.memory[t] = memory
        self.valid[t] = valid
        self.values[t] = values

    def compute_returns_and_advantage(self, last_value: torch.Tensor, gamma: float, gae_lambda: float) -> None:
        self.advantages, self.returns = compute_gae(self.rewards, self.values, self.dones, last_value, gamma, gae_lambda)

    def flat(self, kept: torch.Tensor | None = None) -> Batch:
        """The rollout as one batch of S x N samples (sample ``t * envs + i`` at row ``t * envs
        + i``); ``kept`` bool[S, N]: only those samples, in the same order, their flat indices
        kept in ``index`` (the teacher advantage leaves out the steps of cut episodes)."""

        def f(x: torch.Tensor) -> torch.Tensor:
            return x.reshape(self.steps * self.envs, *x.shape[2:])

        index = torch.arange(self.steps * self.envs, device=self.values.device)
        batch = Batch(f(self.frames), f(self.memory), f(self.valid), index,
                      *(f(x) for x in (self.values, self.advantages, self.returns)))  # fmt: skip
        if kept is None:
            return batch
        rows = f(kept).nonzero(as_tuple=True)[0]
        return Batch(*(x[rows] for x in batch))
