"""The action-head interface: what rollouts, PPO, evaluation and the Gym env need of a head.

A head is one class (the model: Stable-Baselines3's ``Distribution`` classes, which its
algorithms never branch on). It has two halves:

- **the environment's half** (NumPy only, runs in the environment's process):
  :meth:`ActionHead.scorer` turns the head's action into retention scores (a
  :class:`HeadScorer`, which the patch rule of docs/rules.md §5 then selects from);
  :meth:`ActionHead.observe` adds what the head reads besides the frame (the node head's node
  table); :meth:`ActionHead.feedback` reports what the prune did with the action;
  :meth:`ActionHead.action_box` is the fixed action space, if it has one.
- **the network's half** (torch, batched over environments): :meth:`ActionHead.decide` takes a
  decision (greedy, sampled, or a teacher's), :meth:`ActionHead.env_actions` hands it to the
  environments, :meth:`ActionHead.record` stores what was done for the update, and
  :meth:`ActionHead.evaluate` re-scores the stored actions under the current weights for PPO.

Heads are looked up by name in :data:`graphsparse_cli.agent.heads.HEADS` (``AgentConfig.action``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, NamedTuple

import numpy as np
import torch
from torch import nn

from graphsparse_cli.agent.config import AgentConfig
from graphsparse_cli.prune.base import Pruner, PruneView

#: The network a head acts with: :class:`graphsparse_cli.agent.policy.Agent`, which builds its
#: head (so this module does not import it).
Agent = nn.Module

#: How a decision is taken: the policy's mode (evaluation) or a draw from it (rollouts).
GREEDY, SAMPLE = "greedy", "sample"
#: A teacher for imitation: (node features [B, T, M, F], occupied [B, T, M]) -> keys [B, T, M].
Teacher = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


@dataclass
class Decision:
    """One batched decision of B environments.

    action : the head's action, batched (the GMM's [B, 5K], the node head's keys [B, T, M])
    entered : [B, L, T, d] the GTrXL layer inputs, to append to the memory
    value : [B] the critic's value, when asked for (``with_value``)
    log_prob : [B] the action's log-probability, where the action alone decides it (``with_value``)
    scores : the head's own scores, when its log-probability needs the environment's feedback
    """

    action: torch.Tensor
    entered: torch.Tensor
    value: torch.Tensor | None = None
    log_prob: torch.Tensor | None = None
    scores: torch.Tensor | None = None


class HeadEval(NamedTuple):
    """The stored actions of a minibatch re-scored by the current weights (:meth:`ActionHead.evaluate`).

    ``weights`` None: one ratio per sample ([B] log-probabilities); else one ratio per part of
    the action, the log-probabilities [B, P] and ``weights`` [B, P] (1 where the part counts).
    """

    new_log_prob: torch.Tensor
    old_log_prob: torch.Tensor
    entropy: torch.Tensor  # [B]
    value: torch.Tensor  # [B]
    weights: torch.Tensor | None


class HeadScorer(Pruner):
    """The environment's half of a head as a pruner: :meth:`set_action` takes the action of this
    timestep (validated, clipped into the action space), :meth:`retention_scores` scores by it."""

    name = "learned"

    @abstractmethod
    def set_action(self, action: np.ndarray, extra: Any) -> None:
        """``action`` of the head for the decision whose extra observation is ``extra``."""


class RolloutStore(ABC):
    """A head's part of a rollout: per sample (flat index ``t * envs + i``) what PPO re-scores."""

    @abstractmethod
    def batch(self, idx: torch.Tensor) -> Any:
        """The samples ``idx``, as :meth:`ActionHead.evaluate` reads them."""


class ActionHead(ABC):
    """One action head (module docstring)."""

    name: ClassVar[str]
    #: Whether :meth:`observe` reads anything (else the environment skips building the view).
    observes: ClassVar[bool] = False

    def __init__(self, cfg: AgentConfig) -> None:
        self.cfg = cfg

    # ------------------------------------------------------------------ the environment's half

    @abstractmethod
    def scorer(self) -> HeadScorer:
        """A fresh environment-side scorer."""

    def observe(self, view: PruneView) -> Any:
        """What the head reads at this decision besides the frame (None: nothing)."""
        return None

    def feedback(self, alive: np.ndarray, extra: Any) -> Any:
        """After the prune, what became of the action (``alive`` uint8[cap] of the tree), for
        :meth:`record`; None: nothing to report."""
        return None

    def action_box(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(low, high) of a fixed-shape action space, or None when the shape varies by state."""
        return None

    # ---------------------------------------------------------------------- the network's half

    def modules(self) -> dict[str, nn.Module]:
        """Submodules the head adds to the agent, by attribute name (checkpoint keys)."""
        return {}

    def batch(self, extras: list[Any], device: torch.device | str) -> Any:
        """The extra observations of B environments as the network's input (None: none)."""
        return None

    @abstractmethod
    def decide(
        self,
        agent: Agent,
        frames: torch.Tensor,
        memory: torch.Tensor,
        valid: torch.Tensor,
        inputs: Any,
        how: str = GREEDY,
        with_value: bool = False,
        teacher: Teacher | None = None,
        temperature: float = 1.0,
    ) -> Decision:
        """A decision for frames uint8[B, H, W, C] and memory ([B, L, M, d], bool[B, M]);
        ``how`` is :data:`GREEDY` or :data:`SAMPLE`; ``teacher`` (imitation) takes the action
        instead of the policy; ``with_value`` also runs the critic and gives what a rollout
        stores (:meth:`record`); ``temperature`` (``ppo.temperature``) tempers a
        :data:`SAMPLE` draw, whose log-probability is then the tempered distribution's (a head
        without tempering refuses any but 1)."""

    @abstractmethod
    def env_actions(self, decision: Decision, extras: list[Any]) -> list[np.ndarray]:
        """Each environment's action of ``decision``, as its :meth:`HeadScorer.set_action` takes it."""

    @abstractmethod
    def new_store(self, size: int, device: torch.device | str) -> RolloutStore:
        """Storage for ``size`` samples of a rollout."""

    @abstractmethod
    def record(self, store: RolloutStore, k: int, decision: Decision, row: int, inputs: Any, feedback: Any) -> torch.Tensor:
        """Store sample ``k`` (row ``row`` of ``decision``) with the environment's ``feedback``;
        returns the log-probability of what was done under the rollout's policy."""

    @abstractmethod
    def evaluate(self, agent: Agent, frames, memory, valid, stored: Any, per_part: bool, temperature: float = 1.0) -> HeadEval:
        """The stored actions of a minibatch (``stored`` = :meth:`RolloutStore.batch`) under the
        current weights, at the ``temperature`` they were drawn at (:meth:`decide`);
        ``per_part``: one ratio per part of the action where the head has parts."""

    def imitation_loss(self, agent: Agent, frames, memory, valid, stored: Any) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean negative log-likelihood of the stored draws, value [B]): behaviour cloning."""
        raise ValueError(f"the {self.name} head has no imitation warm start")
