"""The paper's action head: a Gaussian mixture over the map scores every node (docs/rules.md §6).

The action is the GMM parameter vector float[5K] (:mod:`graphsparse_cli.agent.gmm`); the policy
is a diagonal Gaussian with learned state-independent log-stds around the actor's mean action
(:meth:`graphsparse_cli.agent.policy.Agent.mean_action`). In the environment a node's retention
score is the mixture's density at it (:func:`~graphsparse_cli.agent.gmm.authors_scores`); an
action outside the finite action space (:func:`~graphsparse_cli.agent.gmm.action_bounds`) is
clipped into it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from graphsparse_cli.agent.gmm import action_bounds, authors_scores, require_finite
from graphsparse_cli.agent.heads.base import GREEDY, ActionHead, Decision, HeadEval, HeadScorer, RolloutStore, Teacher
from graphsparse_cli.prune.base import PruneView


def gaussian_log_prob(action: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """Sum over dimensions of log N(action; mean, exp(log_std)^2): [B]."""
    z = (action - mean) * torch.exp(-log_std)
    return (-0.5 * z * z - log_std - 0.5 * math.log(2.0 * math.pi)).sum(-1)


def gaussian_entropy(log_std: torch.Tensor, batch: int) -> torch.Tensor:
    """Entropy of the diagonal Gaussian, [B] (state-independent, so the same for every row)."""
    return (log_std + 0.5 * (1.0 + math.log(2.0 * math.pi))).sum().expand(batch)


def require_untempered(temperature: float) -> None:
    """The GMM head samples its Gaussian as it is: ``ppo.temperature`` is the node head's."""
    if temperature != 1.0:
        raise ValueError(
            f"the gmm head samples at temperature 1 only, got {temperature}; ppo.temperature needs agent.action=nodes"
        )


def check_finite(action: torch.Tensor) -> np.ndarray:
    """The action as float64 NumPy; raises ValueError if the actor produced NaN or inf."""
    return require_finite(action.detach().cpu().double().numpy())


class GMMScores(HeadScorer):
    """Retention scores = density of the GMM of the action at each node."""

    def __init__(self, components: int, threshold: float) -> None:
        self.bounds = action_bounds(components)
        self.threshold = threshold
        self.action = np.zeros(5 * components)

    def reset(self, seed: int) -> None:
        self.action = np.zeros_like(self.action)

    def set_action(self, action: np.ndarray, extra: Any) -> None:
        self.action = np.clip(require_finite(np.asarray(action, dtype=np.float64)), *self.bounds)

    def retention_scores(self, view: PruneView) -> np.ndarray:
        return authors_scores(self.action, view.node_xy, view.map_size[0], self.threshold)


class GMMStore(RolloutStore):
    def __init__(self, size: int, action_dim: int, device: torch.device | str) -> None:
        self.actions = torch.zeros(size, action_dim, device=device)
        self.log_probs = torch.zeros(size, device=device)

    def batch(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.actions[idx], self.log_probs[idx]


class GMMHead(ActionHead):
    name = "gmm"

    def scorer(self) -> GMMScores:
        return GMMScores(self.cfg.components, self.cfg.weight_threshold)

    def action_box(self) -> tuple[np.ndarray, np.ndarray]:
        return action_bounds(self.cfg.components)

    def decide(
        self, agent, frames, memory, valid, inputs, how=GREEDY, with_value=False, teacher: Teacher | None = None,
        temperature: float = 1.0,
    ) -> Decision:
        if teacher is not None:
            raise ValueError("the gmm head has no imitation teacher")
        require_untempered(temperature)
        tokens, entered = agent.encode(frames, memory, valid)
        features = agent.features(tokens)
        mean = agent.mean_action(features)
        action = mean if how == GREEDY else mean + torch.randn_like(mean) * torch.exp(agent.log_std)
        if not with_value:  # a decision to act on, not to train from: no critic, no log-probability
            return Decision(action, entered)
        return Decision(action, entered, agent.value_of(features), gaussian_log_prob(action, mean, agent.log_std))

    def env_actions(self, decision: Decision, extras: list[Any]) -> list[np.ndarray]:
        return list(check_finite(decision.action))

    def new_store(self, size: int, device: torch.device | str) -> GMMStore:
        return GMMStore(size, self.cfg.action_dim, device)

    def record(self, store: GMMStore, k: int, decision: Decision, row: int, inputs: Any, feedback: Any) -> torch.Tensor:
        store.actions[k] = decision.action[row]
        store.log_probs[k] = decision.log_prob[row]
        return decision.log_prob[row]

    def evaluate(self, agent, frames, memory, valid, stored, per_part: bool, temperature: float = 1.0) -> HeadEval:
        require_untempered(temperature)
        actions, old_log_prob = stored
        features = agent.features(agent.encode(frames, memory, valid)[0])
        mean = agent.mean_action(features)
        entropy = gaussian_entropy(agent.log_std, mean.shape[0])
        return HeadEval(gaussian_log_prob(actions, mean, agent.log_std), old_log_prob, entropy, agent.value_of(features), None)
