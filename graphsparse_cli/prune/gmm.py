"""The GMM half of the learned pruner, without the network (and without torch).

:class:`GMMScores` scores nodes with the mixture of one action (:mod:`graphsparse_cli.agent.gmm`)
in the actor's parameterisation: the ``authors`` density as it is (float32; equal scores are
left to the patch rule's tie order, docs/rules.md §5), or the ``v1`` density with its own
random tie-breaking from the episode seed's pruner stream, so a v1 checkpoint scores exactly
as it did before the tie order existed. The training environment sets ``action``
from the policy each timestep; :class:`~graphsparse_cli.prune.learned.LearnedPruner` sets it from
the trained agent in :meth:`observe`.
"""

from __future__ import annotations

import numpy as np

from graphsparse_cli.agent.config import AgentConfig
from graphsparse_cli.agent.gmm import authors_scores, retention_scores
from graphsparse_cli.prune.base import Pruner, PruneView
from graphsparse_cli.sim.world import STREAM_PRUNER, episode_streams


class GMMScores(Pruner):
    """Retention scores = density of the GMM of ``self.action`` (float64[5K]) at each node."""

    name = "learned"

    def __init__(self, agent: AgentConfig) -> None:
        self.cfg = agent
        self.action = np.zeros(agent.action_dim)
        self.rng = np.random.default_rng(episode_streams(0)[STREAM_PRUNER])

    def reset(self, seed: int) -> None:
        """A v1 actor breaks ties between equal scores from the episode seed's pruner stream."""
        self.action = np.zeros(self.cfg.action_dim)
        self.rng = np.random.default_rng(episode_streams(seed)[STREAM_PRUNER])

    def retention_scores(self, view: PruneView) -> np.ndarray:
        a = self.cfg
        if a.actor == "authors":
            return authors_scores(self.action, view.node_xy, view.map_size[0], a.weight_threshold)
        return retention_scores(
            self.action, view.node_xy, view.map_size[0], a.weight_threshold, a.sigma_min, a.sigma_max, self.rng
        )
