"""``graphsparse/Prune-v0``: the pruning MDP for Gymnasium (the optional ``[gym]`` extra).

The environment is :class:`graphsparse_cli.train.env.PruneEnv`, the class ``gsparse train``
steps; this module only builds it from plain keyword arguments and registers the id::

    import gymnasium
    env = gymnasium.make("graphsparse_cli.gym:graphsparse/Prune-v0", density="dense", moves=100)
    # or, once graphsparse_cli.gym is imported:  gymnasium.make("graphsparse/Prune-v0", ...)
    frame, info = env.reset(seed=3)      # world 3: episode 0 of `gsparse eval --seed 3`

Gymnasium 1.x has no plugin entry points (``gymnasium.make`` imports the module named before
the colon), so the id is registered when this module is imported; the ``module:id`` form above
does that by itself.

Keyword arguments: ``density`` (sparse, moderate, dense, open), ``moves`` (lambda, docs/rules.md §5),
``rules`` (profile name, default ``paper``), ``sets`` (``["sim.FIELD=VALUE", ...]``), ``state``
(``gray`` or ``rgb``), ``components`` (K), ``actor`` (``authors`` or ``v1``: the action's
parameterisation, docs/rules.md §6), ``prune_frac`` and the reward's ``gain_coef``,
``lambda_a``, ``lambda_b``, ``reward_constant``.

The action space is a finite Box (:func:`graphsparse_cli.agent.gmm.action_bounds`): under the
authors' actor an action holds squashed values (means and weights near [0, 1], log-stds in
[-4, -0.5]) and the Box is those ranges widened by 1 on each side; an action outside it is
clipped. Stable-Baselines3 takes it as it is (README, "Gymnasium")::

    from stable_baselines3 import PPO
    PPO("CnnPolicy", gymnasium.make("graphsparse/Prune-v0", moves=100)).learn(384)

The episode ends (``terminated``) by docs/rules.md §5; Gymnasium's ``max_episode_steps`` is not
set, since the budget ends every episode.
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium
import numpy as np

from graphsparse_cli.agent.config import AgentConfig
from graphsparse_cli.config import make_rules, make_sim_config, parse_sim_sets
from graphsparse_cli.train.env import PruneEnv
from graphsparse_cli.train.reward import Reward

ENV_ID = "graphsparse/Prune-v0"


def make_prune_env(
    density: str = "dense",
    moves: int = 100,
    rules: str = "paper",
    sets: list[str] | None = None,
    state: str = "gray",
    components: int = 32,
    actor: str = "authors",
    prune_frac: float = 0.96,
    gain_coef: float = Reward.gain_coef,
    lambda_a: float = Reward.lambda_a,
    lambda_b: float = Reward.lambda_b,
    reward_constant: float = Reward.constant,
    render_mode: str | None = None,
) -> PruneEnv:
    """The pruning environment for one config; bad values raise ValueError naming what is accepted."""
    if render_mode is not None:
        raise ValueError(f"Prune-v0 renders nothing itself (the observation is the frame); got render_mode={render_mode!r}")
    sim_rules = make_rules(rules, parse_sim_sets(sets or []))
    sim = make_sim_config(density, moves, prune_frac=prune_frac, rules=sim_rules)
    agent = replace(AgentConfig(), state=state, components=components, actor=actor)
    return PruneEnv(sim, agent, Reward(gain_coef, lambda_a, lambda_b, reward_constant))


class LearnedPolicy:
    """A trained checkpoint as a policy for other libraries' loops: ``predict(obs, state,
    episode_start, deterministic)`` as Stable-Baselines3 calls it (``evaluate_policy``), batched
    over environments, the GTrXL memory carried in ``state`` and emptied where ``episode_start``.
    ``deterministic=True`` is the mean action, as ``gsparse eval`` takes it. Loads torch."""

    def __init__(self, checkpoint: str | None = None) -> None:
        import torch  # here, not at module level: registering the env needs no torch

        from graphsparse_cli.agent.checkpoint import load_agent
        from graphsparse_cli.agent.gtrxl import empty_memory, roll_memory
        from graphsparse_cli.prune.shipped import checkpoint_path

        self._torch, self._empty_memory, self._roll_memory = torch, empty_memory, roll_memory
        self.agent, _ = load_agent(checkpoint_path(checkpoint))
        self.cfg = self.agent.cfg

    @property
    def env_kwargs(self) -> dict:
        """What ``make_prune_env`` needs to match this policy's state and action."""
        return {"state": self.cfg.state, "components": self.cfg.components, "actor": self.cfg.actor}

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        torch = self._torch
        frames = torch.from_numpy(np.ascontiguousarray(observation))
        if frames.dim() == 3:
            frames = frames.unsqueeze(0)
        n = frames.shape[0]
        memory, valid = state if state is not None else self._empty_memory(n, self.cfg)
        if episode_start is not None:
            fresh = torch.as_tensor(np.asarray(episode_start, dtype=bool).reshape(n))
            memory, valid = memory.clone(), valid.clone()
            memory[fresh], valid[fresh] = 0.0, False
        with torch.inference_mode():
            if deterministic:
                action, entered = self.agent.act(frames, memory, valid)
            else:
                step = self.agent.get_action_and_value(frames, memory, valid)
                action, entered = step.action, step.entered
        memory, valid = self._roll_memory(memory, valid, entered)
        return action.numpy().astype(np.float32), (memory, valid)


def register() -> None:
    """Register :data:`ENV_ID` (again harmlessly)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=make_prune_env, disable_env_checker=False)


register()
