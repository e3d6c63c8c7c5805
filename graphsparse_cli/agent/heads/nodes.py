"""The node head (an extension beyond the paper; the GMM head stays the default): a small MLP
scores each prunable node from its patch's GTrXL token and its own features, and each patch
deletes its share of the best-scored nodes (docs/rules.md §5).

The head reads the node table (:func:`graphsparse_cli.prune.node_table.node_table`: every
prunable node grouped by patch, ``[T, M]``, with :data:`~graphsparse_cli.prune.node_table.NODE_FEATURES`).
Its action is a *deletion key* per slot, float[T, M]: in the environment a node's retention score
is minus its key, so each patch deletes its largest keys within its share. Greedy keys are the
scores (the deterministic action); sampled keys are the scores plus Gumbel noise, a
Plackett-Luce draw of deletions inside each patch (:mod:`graphsparse_cli.agent.plackett_luce`),
scored for PPO against what the environment reports it deleted (:meth:`NodeHead.feedback`). At
a temperature T (``ppo.temperature``) the noise is T x Gumbel and the draw is scored over
scores / T; T -> 0 is the greedy draw.
There is no closed-form entropy; the entropy term is 0 (our rule).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from graphsparse_cli.agent.gmm import require_finite
from graphsparse_cli.agent.heads.base import GREEDY, ActionHead, Decision, HeadEval, HeadScorer, RolloutStore, Teacher
from graphsparse_cli.agent.plackett_luce import (
    NOT_DRAWN,
    gumbel_keys,
    node_batch,
    pad_slots,
    plackett_luce_log_prob,
    ranks_from_keys,
)
from graphsparse_cli.explore.tree import NONE
from graphsparse_cli.prune.base import PruneView
from graphsparse_cli.prune.node_table import NODE_FEATURES, by_node, node_table

#: A node table: (ids int64[T, M], feats float32[T, M, F]).
Table = tuple[np.ndarray, np.ndarray]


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
        (up to rounding)."""
        first, act, last = self.net
        d = tokens.shape[-1]
        per_patch = nn.functional.linear(tokens, first.weight[:, :d], first.bias)  # [B, T, H]
        b, t, m = valid.nonzero(as_tuple=True)
        hidden = act(per_patch[b, t] + nn.functional.linear(feats[b, t, m], first.weight[:, d:]))
        out = torch.full(valid.shape, float("-inf"), dtype=tokens.dtype, device=tokens.device)
        return out.index_put((b, t, m), last(hidden).squeeze(-1))


class KeyScores(HeadScorer):
    """The node head's action as a pruner: ``keys`` [T, M] over the node table ``ids`` [T, M]; a
    node's retention score is minus its key."""

    def __init__(self) -> None:
        self.ids = np.full((1, 1), NONE, dtype=np.int64)
        self.keys = np.zeros((1, 1))

    def set_action(self, action: np.ndarray, extra: Table) -> None:
        ids = extra[0]
        keys = np.asarray(action, dtype=np.float64)
        if keys.shape != ids.shape:
            raise ValueError(f"the node head's action is a key per slot of shape {ids.shape}, got {keys.shape}")
        self.ids, self.keys = ids, require_finite(np.where(ids != NONE, keys, 0.0))

    def retention_scores(self, view: PruneView) -> np.ndarray:
        return by_node(view.node_ids, self.ids, -self.keys)


class NodeStore(RolloutStore):
    """Per sample the node table's features [T, M, F], its occupied slots [T, M], the draw's
    ranks [T, M] (M varies from state to state) and each patch's log-probability of the draw
    under the rollout's policy [T]."""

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


class NodeHead(ActionHead):
    name = "nodes"
    observes = True

    def scorer(self) -> KeyScores:
        return KeyScores()

    def observe(self, view: PruneView) -> Table:
        return node_table(view, view.robot_xy, self.cfg.patch_size, view.n_total)

    def feedback(self, alive: np.ndarray, extra: Table) -> np.ndarray:
        """bool[T, M]: the slots whose node the prune deleted (invalidation comes after)."""
        ids = extra[0]
        return (ids != NONE) & (alive[np.maximum(ids, 0)] == 0)

    def modules(self) -> dict[str, nn.Module]:
        return {"node_scorer": NodeScorer(self.cfg.d_model, len(NODE_FEATURES), self.cfg.node_hidden)}

    def batch(self, extras: list[Table], device: torch.device | str) -> tuple[torch.Tensor, torch.Tensor]:
        """(feats [B, T, M, F], occupied bool[B, T, M])."""
        return node_batch(extras, device)

    def scores(self, agent, frames, memory, valid, inputs, with_value: bool):
        """(deletion scores [B, T, M] (-inf on empty slots), value [B] or None, entered)."""
        feats, occupied = inputs
        tokens, entered = agent.encode(frames, memory, valid)
        value = agent.value_of(agent.features(tokens)) if with_value else None
        return agent.node_scorer(tokens, feats, occupied), value, entered

    def decide(
        self, agent, frames, memory, valid, inputs, how=GREEDY, with_value=False, teacher: Teacher | None = None,
        temperature: float = 1.0,
    ) -> Decision:
        """``Decision.scores`` are the logits of the draw's distribution: the scores, divided
        by ``temperature`` under :data:`SAMPLE` (what :meth:`record` scores the draw by)."""
        scores, value, entered = self.scores(agent, frames, memory, valid, inputs, with_value)
        feats, occupied = inputs
        if teacher is not None:
            keys = teacher(feats, occupied)
        elif how == GREEDY:  # each patch's best scores
            keys = scores.masked_fill(~occupied, 0.0)
        else:  # Gumbel-top-k at the temperature: a Plackett-Luce draw over scores / temperature
            keys = gumbel_keys(scores, temperature=temperature).masked_fill(~occupied, 0.0)
            scores = scores / temperature
        return Decision(keys, entered, value, scores=scores)

    def env_actions(self, decision: Decision, extras: list[Table]) -> list[np.ndarray]:
        keys = decision.action
        return [keys[i, :, : table[0].shape[1]].double().cpu().numpy() for i, table in enumerate(extras)]

    def new_store(self, size: int, device: torch.device | str) -> NodeStore:
        return NodeStore(size)

    def record(self, store: NodeStore, k: int, decision: Decision, row: int, inputs, feedback: np.ndarray) -> torch.Tensor:
        """The draw the environment made (the deleted slots, in descending key order), scored
        as PPO will score it."""
        feats, occupied = inputs
        m = feedback.shape[1]
        rank = ranks_from_keys(decision.action[row, :, :m], torch.from_numpy(feedback).to(feats.device))
        with torch.no_grad():
            patch_lp = plackett_luce_log_prob(decision.scores[row, :, :m], rank, per_patch=True)
        store.add(k, feats[row, :, :m].cpu(), occupied[row, :, :m].cpu(), rank.cpu(), patch_lp.cpu())
        return patch_lp.sum()

    def evaluate(self, agent, frames, memory, valid, stored, per_part: bool, temperature: float = 1.0) -> HeadEval:
        """``per_part``: every patch that deleted has its own ratio (``ppo.node_ratio = patch``);
        the draws are scored over ``scores / temperature``, the distribution they were drawn from."""
        feats, occupied, rank, patch_lp = (x.to(frames.device) for x in stored)
        scores, value, _ = self.scores(agent, frames, memory, valid, (feats, occupied), with_value=True)
        scores = scores / temperature
        entropy = torch.zeros_like(value)
        if per_part:
            weights = (rank != NOT_DRAWN).any(dim=-1).float()  # [B, T]: the patches that deleted
            return HeadEval(plackett_luce_log_prob(scores, rank, per_patch=True), patch_lp, entropy, value, weights)
        return HeadEval(plackett_luce_log_prob(scores, rank), patch_lp.sum(-1), entropy, value, None)

    def imitation_loss(self, agent, frames, memory, valid, stored) -> tuple[torch.Tensor, torch.Tensor]:
        feats, occupied, rank, _ = (x.to(frames.device) for x in stored)
        scores, value, _ = self.scores(agent, frames, memory, valid, (feats, occupied), with_value=True)
        return -plackett_luce_log_prob(scores, rank).mean(), value
