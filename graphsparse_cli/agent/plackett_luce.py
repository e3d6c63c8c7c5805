"""The node head's distribution (:mod:`graphsparse_cli.agent.heads.nodes`): deletions drawn
without replacement inside each patch's share (Gumbel-top-k) from scores of the prunable nodes,
and the Plackett-Luce log-probability of a draw for PPO.

Layout: the nodes of one state are grouped by patch into a ``[T, M]`` block (T patches, up to M
nodes each; ``valid`` marks the slots that hold a node), a batch adds a leading B. A *draw*
is a rank per slot: ``rank[t, m] = i`` when the node was the i-th (from 0) drawn in its patch,
``NOT_DRAWN`` otherwise. Under Plackett-Luce a patch's ordered draw (c_0, .., c_{k-1}) has

    log p = sum_i ( s_{c_i} - log sum_{j not in c_0..c_{i-1}} exp s_j ),

the sum over the patch's valid nodes; Gumbel-top-k (perturb every score by an independent
standard Gumbel, take the k largest in order) samples exactly that distribution. At a
temperature T the draw is over ``s / T``: the noise is T x Gumbel (:func:`gumbel_keys`).
"""

from __future__ import annotations

import numpy as np
import torch

from graphsparse_cli.explore.tree import NONE

NOT_DRAWN = -1


def gumbel_keys(scores: torch.Tensor, generator: torch.Generator | None = None, temperature: float = 1.0) -> torch.Tensor:
    """``scores`` plus ``temperature`` x independent standard Gumbel noise, drawn on the CPU
    (from ``generator``, or torch's default one, which a training run saves): the k largest
    keys of a patch, in order, are a Plackett-Luce draw of k over ``scores / temperature``
    (the keys divided by the temperature are those scores plus standard Gumbel noise, in the
    same order), so its log-probability is :func:`plackett_luce_log_prob` of ``scores /
    temperature``. The same uniforms at any temperature."""
    u = torch.rand(scores.shape, generator=generator, dtype=scores.dtype).clamp_(1e-20, 1.0).to(scores.device)
    return scores - temperature * torch.log(-torch.log(u))


def gumbel_top_k(scores: torch.Tensor, shares: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """A Plackett-Luce draw of ``shares[..., t]`` nodes in every patch: ranks [..., T, M].

    ``scores`` [..., T, M] (-inf on empty slots), ``shares`` int[..., T]; a patch asked for more
    nodes than it holds gives all it holds. With ``generator`` None the draw is the greedy one
    (the k best scores in order: the deterministic action)."""
    keys = scores if generator is None else gumbel_keys(scores, generator)
    order = torch.argsort(keys, dim=-1, descending=True, stable=True)
    position = torch.empty_like(order)
    position.scatter_(-1, order, torch.arange(order.shape[-1]).expand_as(order).contiguous())
    drawn = (position < shares[..., None]) & torch.isfinite(scores)
    return torch.where(drawn, position, torch.full_like(position, NOT_DRAWN))


def plackett_luce_log_prob(scores: torch.Tensor, rank: torch.Tensor, per_patch: bool = False) -> torch.Tensor:
    """log p of the draw ``rank`` [..., T, M] under ``scores`` [..., T, M] (-inf on empty
    slots), summed over patches: [...] (``per_patch``: each patch's, [..., T]; 0 where a patch
    drew nothing). Differentiable in ``scores``."""
    big = rank.shape[-1] + 1
    # Within a patch, the slots in descending order of "how late they were drawn" (undrawn
    # first, empty slots last): the nodes still in the running at draw i are then the prefix
    # up to and including the node drawn i-th, and the denominators are prefix logsumexps.
    key = torch.where(rank == NOT_DRAWN, torch.full_like(rank, big), rank)
    key = torch.where(torch.isfinite(scores), key, torch.full_like(rank, -1))
    order = torch.argsort(key, dim=-1, descending=True, stable=True)
    sorted_scores = torch.gather(scores, -1, order)
    denominators = torch.logcumsumexp(sorted_scores, dim=-1)
    drawn = torch.gather(rank, -1, order) != NOT_DRAWN
    terms = torch.where(drawn, sorted_scores - denominators, torch.zeros_like(sorted_scores))
    return terms.sum(dim=-1) if per_patch else terms.sum(dim=(-1, -2))


def ranks_from_keys(keys: torch.Tensor, drawn: torch.Tensor) -> torch.Tensor:
    """The draw ``rank`` [..., T, M] of the slots ``drawn`` (bool) taken in descending order of
    ``keys`` within each patch (what the environment deleted for these keys)."""
    masked = torch.where(drawn, keys, torch.full_like(keys, float("-inf")))
    order = torch.argsort(masked, dim=-1, descending=True, stable=True)
    position = torch.empty_like(order)
    position.scatter_(-1, order, torch.arange(order.shape[-1]).expand_as(order).contiguous())
    return torch.where(drawn, position, torch.full_like(position, NOT_DRAWN))


def node_batch(
    tables: list[tuple[np.ndarray, np.ndarray]], device: torch.device | str = "cpu"
) -> tuple[torch.Tensor, torch.Tensor]:
    """Node tables (ids int64[T, M_i], feats float32[T, M_i, F]) of several states as padded
    tensors: (feats [B, T, M, F], occupied bool[B, T, M])."""
    feats = pad_slots([torch.from_numpy(f) for _, f in tables], 0.0).to(device)
    occupied = pad_slots([torch.from_numpy(ids != NONE) for ids, _ in tables], False).to(device)
    return feats, occupied


def pad_slots(blocks: list[torch.Tensor], fill: float | int | bool) -> torch.Tensor:
    """Stack per-state blocks [T, M_i, ...] into [B, T, max M_i, ...], ``fill`` in the new slots;
    one block needs no padding and is viewed, not copied (a decision of the learned pruner)."""
    if len(blocks) == 1:
        return blocks[0].unsqueeze(0)
    m = max(b.shape[1] for b in blocks)
    out = blocks[0].new_full((len(blocks), blocks[0].shape[0], m, *blocks[0].shape[2:]), fill)
    for i, b in enumerate(blocks):
        out[i, :, : b.shape[1]] = b
    return out
