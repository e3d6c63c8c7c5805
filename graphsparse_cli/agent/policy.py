"""The agent: tokenizer -> GTrXL -> per-token compression -> actor (GMM parameters) and critic.

Split as ``encode`` (frames and memory -> features, new memory states) and the heads, so the
memory module sits between the image and the MLPs. The policy is a diagonal Gaussian with
state-independent learned log-stds around the actor's *mean action*: the squashed GMM values
under the ``authors`` actor, the raw ones under ``v1`` (:mod:`graphsparse_cli.agent.gmm`);
log-prob and entropy are of that Gaussian (docs/rules.md §6). The ``authors`` actor compresses
each token with Linear -> tanh -> Linear -> LayerNorm (the authors' layer, with the MLPs'
activation), ``v1`` with one Linear.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from graphsparse_cli.agent.config import NODE_FEATURES, AgentConfig
from graphsparse_cli.agent.gmm import (
    LOG_STD_LOW,
    LOG_STD_SPAN,
    MU,
    SIGMA,
    WEIGHT,
    WEIGHT_SHIFT,
    authors_initial_bias,
    initial_action_bias,
    require_finite,
)
from graphsparse_cli.agent.gtrxl import GTrXL
from graphsparse_cli.agent.nodes import NodeScorer
from graphsparse_cli.agent.tokenizer import PatchTokenizer


def layer_init(layer: nn.Linear, std: float = math.sqrt(2.0), bias: float = 0.0) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias)
    return layer


def mlp(inputs: int, hidden: tuple[int, ...], outputs: int, out_std: float) -> nn.Sequential:
    """Linear + tanh for every hidden width, then a linear output layer."""
    layers: list[nn.Module] = []
    width = inputs
    for h in hidden:
        layers += [layer_init(nn.Linear(width, h)), nn.Tanh()]
        width = h
    layers.append(layer_init(nn.Linear(width, outputs), std=out_std))
    return nn.Sequential(*layers)


class Step(NamedTuple):
    action: torch.Tensor  # [B, 5K] raw GMM parameters
    log_prob: torch.Tensor  # [B]
    entropy: torch.Tensor  # [B]
    value: torch.Tensor  # [B]
    entered: torch.Tensor  # [B, L, T, d] layer inputs, detached: the memory to append


def gaussian_log_prob(action: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """Sum over dimensions of log N(action; mean, exp(log_std)^2): [B]."""
    z = (action - mean) * torch.exp(-log_std)
    return (-0.5 * z * z - log_std - 0.5 * math.log(2.0 * math.pi)).sum(-1)


def gaussian_entropy(log_std: torch.Tensor, batch: int) -> torch.Tensor:
    """Entropy of the diagonal Gaussian, [B] (state-independent, so the same for every row)."""
    return (log_std + 0.5 * (1.0 + math.log(2.0 * math.pi))).sum().expand(batch)


def squash(raw: torch.Tensor) -> torch.Tensor:
    """The authors' squash of raw actor outputs [..., 5K] (docs/rules.md §6, :mod:`graphsparse_cli.agent.gmm`)."""
    p = raw.unflatten(-1, (-1, 5))
    mean = torch.sigmoid(p[..., MU])
    log_std = LOG_STD_LOW + LOG_STD_SPAN * torch.sigmoid(p[..., SIGMA])
    weight = torch.sigmoid(p[..., WEIGHT : WEIGHT + 1] + WEIGHT_SHIFT)
    return torch.cat([mean, log_std, weight], dim=-1).flatten(-2)


class Agent(nn.Module):
    def __init__(self, cfg: AgentConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.tokenizer = PatchTokenizer(cfg)
        self.encoder = GTrXL(cfg)
        if cfg.actor == "authors":
            self.compress = nn.Sequential(
                nn.Linear(cfg.d_model, 4 * cfg.d_comp), nn.Tanh(), nn.Linear(4 * cfg.d_comp, cfg.d_comp), nn.LayerNorm(cfg.d_comp)
            )
            self.actor = mlp(cfg.features, cfg.hidden, cfg.action_dim, out_std=0.0)  # output weights exactly 0
            # The jitter of the initial GMM from torch's generator: the run seed decides it.
            seed = int(torch.randint(0, 2**62, (1,)))
            bias = authors_initial_bias(cfg.components, np.random.default_rng(seed))
        else:
            self.compress = nn.Linear(cfg.d_model, cfg.d_comp)
            self.actor = mlp(cfg.features, cfg.hidden, cfg.action_dim, out_std=0.01)
            bias = initial_action_bias(cfg.components, cfg.weight_threshold)
        with torch.no_grad():
            self.actor[-1].bias.copy_(torch.from_numpy(bias))
        self.critic = mlp(cfg.features, cfg.hidden, 1, out_std=1.0)
        self.log_std = nn.Parameter(torch.full((cfg.action_dim,), cfg.init_log_std))
        # The node head (agent.action = "nodes") beside the GMM actor: the same encoder and
        # critic; the GMM actor is then unused (kept so that one checkpoint layout serves both).
        self.node_scorer = NodeScorer(cfg.d_model, len(NODE_FEATURES), cfg.node_hidden) if cfg.action == "nodes" else None

    def mean_action(self, features: torch.Tensor) -> torch.Tensor:
        """The policy's mean action for ``features``: squashed (authors) or raw (v1) GMM values."""
        raw = self.actor(features)
        return squash(raw) if self.cfg.actor == "authors" else raw

    def encode(self, frames: torch.Tensor, memory: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """uint8[B, H, W, C], [B, L, M, d], bool[B, M] -> (features [B, T * d_comp], entered [B, L, T, d])."""
        h, entered = self.encoder(self.tokenizer(frames), memory, valid)
        return self.compress(h).flatten(1), entered

    def node_scores(
        self, frames: torch.Tensor, memory: torch.Tensor, valid: torch.Tensor, node_feats: torch.Tensor, node_valid: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The node head: (deletion scores [B, T, M] (-inf on empty slots), value [B], entered
        [B, L, T, d]) for node tables ``node_feats`` [B, T, M, F], ``node_valid`` bool[B, T, M]
        (:func:`graphsparse_cli.prune.node_table.node_table`)."""
        if self.node_scorer is None:
            raise ValueError("this agent has no node head (agent.action is gmm)")
        h, entered = self.encoder(self.tokenizer(frames), memory, valid)
        value = self.critic(self.compress(h).flatten(1)).squeeze(-1)
        return self.node_scorer(h, node_feats, node_valid), value, entered

    def act(self, frames: torch.Tensor, memory: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The mean action and the memory entries, nothing else (no critic, no log-prob): what a
        pruning decision in evaluation needs. Equals ``get_action_and_value(..., deterministic=True)``."""
        features, entered = self.encode(frames, memory, valid)
        return self.mean_action(features), entered

    def get_value(self, frames: torch.Tensor, memory: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        return self.critic(self.encode(frames, memory, valid)[0]).squeeze(-1)

    def get_action_and_value(
        self,
        frames: torch.Tensor,
        memory: torch.Tensor,
        valid: torch.Tensor,
        action: torch.Tensor | None = None,
        deterministic: bool = False,
    ) -> Step:
        """Sample (or, given ``action``, re-score) an action; ``deterministic`` takes the mean."""
        features, entered = self.encode(frames, memory, valid)
        mean = self.mean_action(features)
        if action is None:
            action = mean if deterministic else mean + torch.randn_like(mean) * torch.exp(self.log_std)
        log_prob = gaussian_log_prob(action, mean, self.log_std)
        entropy = gaussian_entropy(self.log_std, mean.shape[0])
        value = self.critic(features).squeeze(-1)
        return Step(action, log_prob, entropy, value, entered)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def check_finite(action: torch.Tensor) -> np.ndarray:
    """The action as float64 NumPy; raises ValueError if the actor produced NaN or inf."""
    return require_finite(action.detach().cpu().double().numpy())
