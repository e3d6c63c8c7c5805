"""Gated Transformer-XL (Parisotto et al. 2020) over the tokens of one timestep plus a memory.

Each layer (pre-LayerNorm, GRU-type gating in place of both residual connections)::

    y = MHA(query = LN(x), keys/values = LN([memory; x]))     # relative position bias
    x = gate_1(x, relu(y))
    y = FF(LN(x))
    x = gate_2(x, relu(y))

Memory: per layer, the last ``mem_len`` hidden states that entered that layer, carried across the
timesteps of an episode, zeroed and masked out at its start, and detached (no gradient flows
into the past). ``forward`` returns the new hidden states; :func:`roll_memory` appends them.

Relative positions (our rule): a learned bias per head added to the attention logits, indexed by
how many timesteps ago a key was observed (0 = this frame, 1 = the previous one, ...). Within a
frame, spatial position is carried by the tokenizer's learned position embedding, so the
Transformer-XL sinusoidal token-distance term would only repeat it; the lag bias is what lets
attention tell a remembered frame from the current one.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from graphsparse_cli.agent.config import AgentConfig


class GRUGate(nn.Module):
    """g(x, y) = (1 - z) * x + z * h, z = sigmoid(W_z y + U_z x - b_g), h = tanh(W_g y + U_g (r * x)).

    ``b_g`` starts at 2 so that every layer starts close to the identity (the paper's
    stabilisation argument for GTrXL)."""

    def __init__(self, d: int, bias: float = 2.0) -> None:
        super().__init__()
        self.w = nn.Linear(d, 3 * d, bias=False)
        self.u_rz = nn.Linear(d, 2 * d, bias=False)
        self.u_g = nn.Linear(d, d, bias=False)
        self.b_g = nn.Parameter(torch.full((d,), bias))

    def forward(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        wr, wz, wg = self.w(y).chunk(3, dim=-1)
        ur, uz = self.u_rz(x).chunk(2, dim=-1)
        r = torch.sigmoid(wr + ur)
        z = torch.sigmoid(wz + uz - self.b_g)
        h = torch.tanh(wg + self.u_g(r * x))
        return (1.0 - z) * x + z * h


def biased_attention(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, key_bias: torch.Tensor, blocked: torch.Tensor
) -> torch.Tensor:
    """softmax(q k^T / sqrt(hd) + key_bias + blocked) v for q [B, h, T, hd], k, v [B, h, K, hd],
    a per-head, per-key bias [h, K] that needs a gradient, and a constant additive mask.

    The bias rides in one extra key dimension: with q' = [q, sqrt(hd)] and k' = [k, bias],
    q' k'^T / sqrt(hd) = q k^T / sqrt(hd) + bias. The same function as an attention mask, but
    a mask with a gradient sends torch's CPU attention to its unfused path (a full softmax and
    its backward in memory), while this keeps the fused kernel (values equal to float32
    rounding; docs/findings.md has the measurement). Only the training forward on the CPU takes
    it (on a GPU the odd head size could rule out the fused kernels there); rollouts and
    evaluation keep the mask form."""
    b, h, t, hd = q.shape
    scale = 1.0 / math.sqrt(hd)
    q_ext = torch.cat([q, q.new_full((b, h, t, 1), math.sqrt(hd))], dim=-1)
    k_ext = torch.cat([k, key_bias[None, :, :, None].expand(b, -1, -1, 1)], dim=-1)
    v_ext = torch.cat([v, v.new_zeros(b, h, v.shape[2], 1)], dim=-1)
    return nn.functional.scaled_dot_product_attention(q_ext, k_ext, v_ext, attn_mask=blocked, scale=scale)[..., :hd]


class GatedLayer(nn.Module):
    def __init__(self, cfg: AgentConfig, lags: int) -> None:
        super().__init__()
        self.heads = cfg.heads
        self.head_dim = cfg.head_dim
        inner = cfg.heads * cfg.head_dim
        self.norm_attn = nn.LayerNorm(cfg.d_model)
        self.norm_ff = nn.LayerNorm(cfg.d_model)
        self.q = nn.Linear(cfg.d_model, inner)
        self.kv = nn.Linear(cfg.d_model, 2 * inner)
        self.out = nn.Linear(inner, cfg.d_model)
        self.ff = nn.Sequential(nn.Linear(cfg.d_model, cfg.ff_dim), nn.ReLU(), nn.Linear(cfg.ff_dim, cfg.d_model))
        self.gate_attn = GRUGate(cfg.d_model)
        self.gate_ff = GRUGate(cfg.d_model)
        self.lag_bias = nn.Parameter(torch.zeros(cfg.heads, lags))

    def forward(self, x: torch.Tensor, memory: torch.Tensor, key_mask: torch.Tensor, key_lag: torch.Tensor) -> torch.Tensor:
        """x: [B, T, d]; memory: [B, M, d]; key_mask: bool[B, M + T] (True = attend);
        key_lag: int64[M + T]. Returns [B, T, d]."""
        b, t, _ = x.shape
        q_in = self.norm_attn(x)
        kv_in = torch.cat([self.norm_attn(memory), q_in], dim=1) if memory.shape[1] else q_in
        q = self.q(q_in).view(b, t, self.heads, self.head_dim).transpose(1, 2)  # [B, h, T, hd]
        k, v = self.kv(kv_in).view(b, -1, 2, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)  # [B, h, M+T, hd]
        # [B, 1, 1, M+T], broadcast over heads and queries: -inf on invalid memory slots
        blocked = torch.zeros(key_mask.shape, dtype=x.dtype, device=x.device).masked_fill_(~key_mask, float("-inf"))
        lag = self.lag_bias[:, key_lag]  # [h, M+T]
        if torch.is_grad_enabled() and self.lag_bias.requires_grad and x.device.type == "cpu":
            y = biased_attention(q, k, v, lag, blocked[:, None, None, :])
        else:
            y = nn.functional.scaled_dot_product_attention(q, k, v, attn_mask=lag[None, :, None, :] + blocked[:, None, None, :])
        y = self.out(y.transpose(1, 2).reshape(b, t, self.heads * self.head_dim))
        x = self.gate_attn(x, torch.relu(y))
        return self.gate_ff(x, torch.relu(self.ff(self.norm_ff(x))))


class GTrXL(nn.Module):
    def __init__(self, cfg: AgentConfig) -> None:
        super().__init__()
        self.mem_len = cfg.mem_len
        self.tokens = cfg.tokens
        lags = 1 + math.ceil(cfg.mem_len / cfg.tokens)
        self.layers = nn.ModuleList(GatedLayer(cfg, lags) for _ in range(cfg.layers))
        self.norm = nn.LayerNorm(cfg.d_model)
        m = cfg.mem_len
        mem_lag = (m - 1 - torch.arange(m)) // cfg.tokens + 1  # slot j of M was seen that many timesteps ago
        self.register_buffer("key_lag", torch.cat([mem_lag, torch.zeros(cfg.tokens, dtype=torch.long)]), persistent=False)

    def forward(self, x: torch.Tensor, memory: torch.Tensor, memory_valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x: [B, T, d] tokens; memory: [B, L, M, d]; memory_valid: bool[B, M].

        Returns (output [B, T, d], layer inputs [B, L, T, d] detached, to append to memory)."""
        b, t, _ = x.shape
        key_mask = torch.cat([memory_valid, torch.ones(b, t, dtype=torch.bool, device=x.device)], dim=1)
        entered = []
        for i, layer in enumerate(self.layers):
            entered.append(x.detach())
            x = layer(x, memory[:, i].detach(), key_mask, self.key_lag)
        return self.norm(x), torch.stack(entered, dim=1)


def empty_memory(batch: int, cfg: AgentConfig, device: torch.device | str = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
    """Memory at the start of an episode: zeros [B, L, M, d], all slots invalid bool[B, M]."""
    return (
        torch.zeros(batch, cfg.layers, cfg.mem_len, cfg.d_model, device=device),
        torch.zeros(batch, cfg.mem_len, dtype=torch.bool, device=device),
    )


def roll_memory(memory: torch.Tensor, valid: torch.Tensor, entered: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Append a timestep's layer inputs [B, L, T, d] and keep the last M: (memory, valid)."""
    m = memory.shape[2]
    if m == 0:
        return memory, valid
    memory = torch.cat([memory, entered.detach()], dim=2)[:, :, -m:]
    valid = torch.cat([valid, torch.ones(valid.shape[0], entered.shape[2], dtype=torch.bool, device=valid.device)], dim=1)
    return memory, valid[:, -m:]
