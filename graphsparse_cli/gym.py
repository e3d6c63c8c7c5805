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
``rules`` (profile name, default ``paper``), ``sets`` (``["sim.FIELD=VALUE", ...]``),
``components`` (K), ``action`` (the head: ``gmm`` or ``nodes``), ``max_slots`` (the node head's),
``prune_frac`` and the reward's ``gain_coef``, ``lambda_a``, ``lambda_b``, ``reward_constant``.

The GMM head's action space is a finite Box (:func:`graphsparse_cli.agent.gmm.action_bounds`):
an action holds squashed values (means and weights near [0, 1], log-stds in [-4, -0.5]) and
the Box is those ranges widened by 1 on each side; an action outside it is clipped.
Stable-Baselines3 takes it as it is (docs/guides/gym.md)::

    from stable_baselines3 import PPO
    PPO("CnnPolicy", gymnasium.make("graphsparse/Prune-v0", moves=100)).learn(384)

The episode ends (``terminated``) by docs/rules.md §5; Gymnasium's ``max_episode_steps`` is not
set, since the budget ends every episode.

The node head (``action="nodes"``): the same MDP with fixed shapes
(:class:`NodeHeadEnv`, our rule). The observation is a Dict: ``frame`` (the state image),
``nodes`` (float32[T, max_slots, F]: each patch's prunable nodes in ascending id with the
features of :data:`~graphsparse_cli.prune.node_table.NODE_FEATURES`, zeros after them) and
``occupied`` (int8[T, max_slots]: 1 where a slot holds a node); the action is a deletion key
per slot (float32[T, max_slots] in [-KEY_BOUND, KEY_BOUND]): each patch deletes its share of
largest keys. A patch holding more than ``max_slots`` (64) nodes shows its first 64; the rest
take a key below the Box (they go only when a share exceeds what is shown).
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium
import numpy as np

from graphsparse_cli.agent.config import AgentConfig
from graphsparse_cli.config import PROFILES, make_rules, make_sim_config, parse_sim_sets
from graphsparse_cli.explore.tree import NONE
from graphsparse_cli.prune.node_table import NODE_FEATURES
from graphsparse_cli.train.env import PruneEnv
from graphsparse_cli.train.reward import Reward

ENV_ID = "graphsparse/Prune-v0"
#: The node head's keys lie in [-KEY_BOUND, KEY_BOUND]; slots beyond ``max_slots`` get less.
KEY_BOUND = 1.0e3
MAX_SLOTS = 64


class NodeHeadEnv(gymnasium.Wrapper):
    """:class:`PruneEnv` under the node head with fixed observation and action shapes (module
    docstring): the node table padded or cut to ``max_slots`` slots per patch."""

    def __init__(self, env: PruneEnv, max_slots: int = MAX_SLOTS) -> None:
        if env.head.action_box() is not None:
            raise ValueError(f"NodeHeadEnv wraps a PruneEnv of the node head, not of the {env.head.name} head")
        if max_slots < 1:
            raise ValueError(f"max_slots must be a positive integer, got {max_slots}")
        super().__init__(env)
        size = env.sim.world.size
        self.patches = (size // env.head.cfg.patch_size) ** 2
        self.max_slots = max_slots
        shape = (self.patches, max_slots)
        frame = gymnasium.spaces.Box(0, 255, env._frame.shape, np.uint8)
        self.observation_space = gymnasium.spaces.Dict({
            "frame": frame,
            "nodes": gymnasium.spaces.Box(0.0, 1.0, (*shape, len(NODE_FEATURES)), np.float32),
            "occupied": gymnasium.spaces.Box(0, 1, shape, np.int8),
        })  # fmt: skip
        self.action_space = gymnasium.spaces.Box(-KEY_BOUND, KEY_BOUND, shape, np.float32)

    def _observation(self, frame: np.ndarray) -> dict[str, np.ndarray]:
        ids, feats = self.env.unwrapped.extra
        m = min(ids.shape[1], self.max_slots)
        nodes = np.zeros((self.patches, self.max_slots, len(NODE_FEATURES)), dtype=np.float32)
        occupied = np.zeros((self.patches, self.max_slots), dtype=np.int8)
        nodes[:, :m] = feats[:, :m]
        occupied[:, :m] = ids[:, :m] != NONE
        return {"frame": frame, "nodes": nodes, "occupied": occupied}

    @staticmethod
    def policy_inputs(observation: dict, batch: int) -> tuple[np.ndarray, np.ndarray]:
        """The node head's network inputs (feats float32[B, T, S, F], occupied bool[B, T, S]) of
        one or a batch of observations."""
        feats = np.asarray(observation["nodes"], dtype=np.float32)
        feats = feats.reshape(batch, *feats.shape[-3:])
        return feats, np.asarray(observation["occupied"]).reshape(feats.shape[:3]) != 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        frame, info = self.env.reset(seed=seed, options=options)
        return self._observation(frame), info

    def step(self, action: np.ndarray):
        ids = self.env.unwrapped.extra[0]
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"the node head's action is a key per slot of shape {self.action_space.shape}, got {action.shape}")
        keys = np.full(ids.shape, -KEY_BOUND - 1.0)
        m = min(ids.shape[1], self.max_slots)
        keys[:, :m] = np.clip(action[:, :m], -KEY_BOUND, KEY_BOUND)
        frame, reward, terminated, truncated, info = self.env.step(keys)
        return self._observation(frame), reward, terminated, truncated, info


def make_prune_env(
    density: str = "dense",
    moves: int = 100,
    rules: str = "paper",
    sets: list[str] | None = None,
    components: int = 32,
    prune_frac: float = 0.96,
    gain_coef: float = Reward.gain_coef,
    lambda_a: float = Reward.lambda_a,
    lambda_b: float = Reward.lambda_b,
    reward_constant: float = Reward.constant,
    render_mode: str | None = None,
    action: str = "gmm",
    max_slots: int = MAX_SLOTS,
) -> PruneEnv | NodeHeadEnv:
    """The pruning environment for one config (a head without a fixed action shape, the node
    head, gets :class:`NodeHeadEnv`); bad values raise ValueError naming what is accepted."""
    if render_mode is not None:
        raise ValueError(f"Prune-v0 renders nothing itself (the observation is the frame); got render_mode={render_mode!r}")
    sim_rules = make_rules(rules, parse_sim_sets(sets or []))
    sim = make_sim_config(density, moves, prune_frac=prune_frac, rules=sim_rules)
    agent = replace(AgentConfig(), components=components, action=action)
    env = PruneEnv(sim, agent, Reward(gain_coef, lambda_a, lambda_b, reward_constant))
    return env if env.head.action_box() is not None else NodeHeadEnv(env, max_slots)


class LearnedPolicy:
    """A trained checkpoint as a policy for other libraries' loops: ``predict(obs, state,
    episode_start, deterministic)`` as Stable-Baselines3 calls it (``evaluate_policy``), batched
    over environments, the GTrXL memory carried in ``state`` and emptied where ``episode_start``.
    ``deterministic=True`` is the greedy decision, as ``gsparse eval`` takes it; otherwise a
    draw from the policy. A node-head checkpoint reads :class:`NodeHeadEnv`'s Dict
    observations and gives its keys. Loads torch. ``rules``: without ``checkpoint``, the
    shipped network of that profile (under ``fair`` the node-head network, not the linear
    rule that is its default pruner)."""

    def __init__(self, checkpoint: str | None = None, rules: str = "paper") -> None:
        import torch  # here, not at module level: registering the env needs no torch

        from graphsparse_cli.agent.checkpoint import load_agent
        from graphsparse_cli.agent.gtrxl import empty_memory, roll_memory
        from graphsparse_cli.agent.heads.base import GREEDY, SAMPLE
        from graphsparse_cli.agent.shipped import network_path

        self._torch, self._empty_memory, self._roll_memory = torch, empty_memory, roll_memory
        self._how = {True: GREEDY, False: SAMPLE}
        if rules not in PROFILES:
            raise ValueError(f"rules takes a profile name: {', '.join(PROFILES)}; got {rules!r}")
        self.agent, _ = load_agent(network_path(checkpoint, PROFILES[rules]))
        self.cfg = self.agent.cfg

    @property
    def env_kwargs(self) -> dict:
        """What ``make_prune_env`` needs to match this policy's state and action."""
        return {"components": self.cfg.components, "action": self.cfg.action}

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        torch = self._torch
        keyed = isinstance(observation, dict)  # NodeHeadEnv's observation
        frames = torch.from_numpy(np.ascontiguousarray(observation["frame"] if keyed else observation))
        if frames.dim() == 3:
            frames = frames.unsqueeze(0)
        n = frames.shape[0]
        memory, valid = state if state is not None else self._empty_memory(n, self.cfg)
        if episode_start is not None:
            fresh = torch.as_tensor(np.asarray(episode_start, dtype=bool).reshape(n))
            memory, valid = memory.clone(), valid.clone()
            memory[fresh], valid[fresh] = 0.0, False
        inputs = None
        if keyed:
            feats, occupied = NodeHeadEnv.policy_inputs(observation, n)
            inputs = (torch.from_numpy(feats), torch.from_numpy(occupied))
        with torch.inference_mode():
            decision = self.agent.head.decide(self.agent, frames, memory, valid, inputs, self._how[bool(deterministic)])
        action = decision.action
        if keyed:
            action = action.masked_fill(~inputs[1], 0.0).clamp(-KEY_BOUND, KEY_BOUND)
        memory, valid = self._roll_memory(memory, valid, decision.entered)
        return action.numpy().astype(np.float32), (memory, valid)


def register() -> None:
    """Register :data:`ENV_ID` (again harmlessly)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=make_prune_env, disable_env_checker=False)


register()
