"""The per-node action head's core (issue 18, an extension beyond the paper; the GMM head stays
the default): scores for the prunable nodes, deletions drawn without replacement inside each
patch's share (Gumbel-top-k), and the Plackett-Luce log-probability of a draw for PPO.

Layout: the nodes of one state are grouped by patch into a ``[T, M]`` block (T patches, up to M
nodes each; ``valid`` marks the slots that hold a node), a batch adds a leading B. A *draw*
is a rank per slot: ``rank[t, m] = i`` when the node was the i-th (from 0) drawn in its patch,
``NOT_DRAWN`` otherwise. Under Plackett-Luce a patch's ordered draw (c_0, .., c_{k-1}) has

    log p = sum_i ( s_{c_i} - log sum_{j not in c_0..c_{i-1}} exp s_j ),

the sum over the patch's valid nodes; Gumbel-top-k (perturb every score by an independent
standard Gumbel, take the k largest in order) samples exactly that distribution.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from graphsparse_cli.agent.config import EMPTY_SLOT, IMITATION_TEACHERS, NODE_FEATURES
from graphsparse_cli.prune.frontier import GUARD
from graphsparse_cli.prune.node_table import UNKNOWN_BOX
from graphsparse_cli.prune.tips import LATER_WEIGHTS, tips_retention

NOT_DRAWN = -1


class NodeScorer(nn.Module):
    """A small MLP scoring each node from its patch's token and its own features."""

    def __init__(self, d_model: int, features: int = len(NODE_FEATURES), hidden: int = 64) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(d_model + features, hidden), nn.Tanh(), nn.Linear(hidden, 1))

    def forward(self, tokens: torch.Tensor, feats: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """tokens [B, T, d], feats [B, T, M, F], valid bool[B, T, M] -> scores [B, T, M]
        (-inf on empty slots).

        The MLP of ``[token, features]``, computed as its first layer split in two: the token's
        part once per patch, the features' part once per occupied slot (empty slots, most of a
        padded block, cost nothing). The same function as ``self.net`` on the concatenation
        (up to rounding); 3.5x faster forward and backward than it was (``bench_node_head``)."""
        first, act, last = self.net
        d = tokens.shape[-1]
        per_patch = nn.functional.linear(tokens, first.weight[:, :d], first.bias)  # [B, T, H]
        b, t, m = valid.nonzero(as_tuple=True)
        hidden = act(per_patch[b, t] + nn.functional.linear(feats[b, t, m], first.weight[:, d:]))
        out = torch.full(valid.shape, float("-inf"), dtype=tokens.dtype, device=tokens.device)
        return out.index_put((b, t, m), last(hidden).squeeze(-1))


def gumbel_keys(scores: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """``scores`` plus independent standard Gumbel noise, drawn on the CPU (from ``generator``,
    or torch's default one, which a training run saves): the k largest keys of a patch, in
    order, are a Plackett-Luce draw of k."""
    u = torch.rand(scores.shape, generator=generator, dtype=scores.dtype).clamp_(1e-20, 1.0).to(scores.device)
    return scores - torch.log(-torch.log(u))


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


def frontier_keys(feats: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """The ``frontier`` pruner's choice as node-head keys [..., T, M] from the node features
    [..., T, M, F] (the imitation warm start, ``run.imitate_updates``): minus its retention
    score (unknown pixels + :data:`GUARD` x the guard test; integers) plus half the node's
    place in the explorer's destination order (< 0.5: it only orders equal scores, the
    explorer's last try first, which is the ``persistent`` tie order), 0 on empty slots. Handed
    to the environment they delete what the frontier pruner deletes (under ``fresh`` ties its
    ties are random draws instead), in the order the teacher's draw is scored."""
    unknown = feats[..., NODE_FEATURES.index("unknown_near")] * UNKNOWN_BOX
    guard = feats[..., NODE_FEATURES.index("reparent_blocked")]
    later = feats[..., NODE_FEATURES.index("destination_order")]
    return torch.where(valid, -(unknown.round() + GUARD * guard) + 0.5 * later, torch.zeros_like(unknown))


def teacher_keys(teacher: str, feats: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """The choice of the pruner ``teacher`` (one of
    :data:`~graphsparse_cli.agent.config.IMITATION_TEACHERS`) as node-head keys
    [..., T, M] (higher = deleted first), 0 on empty slots: :func:`frontier_keys`, or minus the
    ``tips`` (or ``tipsdest``) rule's retention (:func:`~graphsparse_cli.prune.tips.tips_retention`,
    in float64; age makes every key distinct, so the keys delete exactly what that pruner deletes)."""
    if teacher == "frontier":
        return frontier_keys(feats, valid)
    if teacher in LATER_WEIGHTS:
        retention = tips_retention(feats.double(), LATER_WEIGHTS[teacher])
        return torch.where(valid, -retention, torch.zeros_like(feats[..., 0].double()))
    raise ValueError(f"the imitation teacher takes one of {', '.join(IMITATION_TEACHERS)}, got {teacher!r}")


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
    occupied = pad_slots([torch.from_numpy(ids != EMPTY_SLOT) for ids, _ in tables], False).to(device)
    return feats, occupied


def pad_slots(blocks: list[torch.Tensor], fill: float | int | bool) -> torch.Tensor:
    """Stack per-state blocks [T, M_i, ...] into [B, T, max M_i, ...], ``fill`` in the new slots."""
    m = max(b.shape[1] for b in blocks)
    out = blocks[0].new_full((len(blocks), blocks[0].shape[0], m, *blocks[0].shape[2:]), fill)
    for i, b in enumerate(blocks):
        out[i, :, : b.shape[1]] = b
    return out
