"""The agent: tokenizer -> GTrXL -> per-token compression -> actor (GMM parameters) and critic.

Split as ``encode`` (frames and memory -> tokens, new memory states) and what reads the tokens,
so the memory module sits between the image and the MLPs. Each token is compressed with
Linear -> tanh -> Linear -> LayerNorm (the authors' layer, with the MLPs' activation). The GMM
policy is a diagonal Gaussian with state-independent learned log-stds around the actor's
*mean action*, the squashed GMM values (:mod:`graphsparse_cli.agent.gmm`); log-prob and entropy
are of that Gaussian (docs/rules.md §6). How an action is taken from these is the action head's
job (:mod:`graphsparse_cli.agent.heads`).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import torch
from torch import nn

from graphsparse_cli.agent.config import AgentConfig
from graphsparse_cli.agent.gmm import LOG_STD_LOW, LOG_STD_SPAN, MU, SIGMA, WEIGHT, WEIGHT_SHIFT, authors_initial_bias
from graphsparse_cli.agent.gtrxl import GTrXL
from graphsparse_cli.agent.heads import make_head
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


def squash(raw: torch.Tensor) -> torch.Tensor:
    """The authors' squash of raw actor outputs [..., 5K] (docs/rules.md §6, :mod:`graphsparse_cli.agent.gmm`)."""
    p = raw.unflatten(-1, (-1, 5))
    mean = torch.sigmoid(p[..., MU])
    log_std = LOG_STD_LOW + LOG_STD_SPAN * torch.sigmoid(p[..., SIGMA])
    weight = torch.sigmoid(p[..., WEIGHT : WEIGHT + 1] + WEIGHT_SHIFT)
    return torch.cat([mean, log_std, weight], dim=-1).flatten(-2)


class Agent(nn.Module):
    """The network: :meth:`encode` (frames and memory -> tokens, the memory entries), then the
    per-token compression, the critic and the GMM actor; the action head
    (:mod:`graphsparse_cli.agent.heads`, ``cfg.action``) reads them and adds its own modules.
    The GMM actor and its log-stds are part of every agent, whatever its head, so that one
    checkpoint layout serves all heads."""

    def __init__(self, cfg: AgentConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.head = make_head(cfg)
        self.tokenizer = PatchTokenizer(cfg)
        self.encoder = GTrXL(cfg)
        self.compress = nn.Sequential(
            nn.Linear(cfg.d_model, 4 * cfg.d_comp), nn.Tanh(), nn.Linear(4 * cfg.d_comp, cfg.d_comp), nn.LayerNorm(cfg.d_comp)
        )
        self.actor = mlp(cfg.features, cfg.hidden, cfg.action_dim, out_std=0.0)  # output weights exactly 0
        # The jitter of the initial GMM from torch's generator: the run seed decides it.
        seed = int(torch.randint(0, 2**62, (1,)))
        with torch.no_grad():
            self.actor[-1].bias.copy_(torch.from_numpy(authors_initial_bias(cfg.components, np.random.default_rng(seed))))
        self.critic = mlp(cfg.features, cfg.hidden, 1, out_std=1.0)
        self.log_std = nn.Parameter(torch.full((cfg.action_dim,), cfg.init_log_std))
        for name, module in self.head.modules().items():
            self.add_module(name, module)

    def encode(self, frames: torch.Tensor, memory: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """uint8[B, H, W, C], [B, L, M, d], bool[B, M] -> (tokens [B, T, d], entered [B, L, T, d])."""
        traced = self.__dict__.get("_traced")
        if traced is not None and frames.shape[0] == 1 and not torch.is_grad_enabled():
            return traced(frames, memory, valid)
        return self.encoder(self.tokenizer(frames), memory, valid)

    def trace_encoder(self) -> None:
        """Run :meth:`encode` of one state without autograd (a pruning decision) through a
        TorchScript trace of the tokenizer and the GTrXL: the same operations on the same
        weights, values identical to the bit, without Python's call of every module. Batches
        of more than one state and anything under autograd keep the eager path. The trace is no
        submodule (``state_dict`` is unchanged); :meth:`load_state_dict` afterwards needs a new
        trace."""
        cfg = self.cfg
        device = self.log_std.device
        example = (
            torch.zeros(1, cfg.image_size, cfg.image_size, cfg.channels, dtype=torch.uint8, device=device),
            torch.zeros(1, cfg.layers, cfg.mem_len, cfg.d_model, device=device),
            torch.zeros(1, cfg.mem_len, dtype=torch.bool, device=device),
        )
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", torch.jit.TracerWarning)  # the fixed loops and shapes are meant
            traced = torch.jit.trace(_Encode(self.tokenizer, self.encoder), example, check_trace=False)
        self.__dict__["_traced"] = traced  # not a registered submodule

    def features(self, tokens: torch.Tensor) -> torch.Tensor:
        """[B, T, d] -> the compressed features the actor and critic read, [B, T * d_comp]."""
        return self.compress(tokens).flatten(1)

    def value_of(self, features: torch.Tensor) -> torch.Tensor:
        return self.critic(features).squeeze(-1)

    def mean_action(self, features: torch.Tensor) -> torch.Tensor:
        """The GMM policy's mean action for ``features``: the squashed GMM values [B, 5K]."""
        return squash(self.actor(features))

    def get_value(self, frames: torch.Tensor, memory: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        return self.value_of(self.features(self.encode(frames, memory, valid)[0]))


class _Encode(nn.Module):
    """The tokenizer, then the GTrXL: what :meth:`Agent.trace_encoder` traces."""

    def __init__(self, tokenizer: nn.Module, encoder: nn.Module) -> None:
        super().__init__()
        self.tokenizer, self.encoder = tokenizer, encoder

    def forward(self, frames: torch.Tensor, memory: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.encoder(self.tokenizer(frames), memory, valid)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
