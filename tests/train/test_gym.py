"""graphsparse/Prune-v0: the pruning MDP through Gymnasium is the one gsparse train steps."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from graphsparse_cli.agent.config import AgentConfig  # noqa: E402
from graphsparse_cli.agent.gmm import action_bounds  # noqa: E402
from graphsparse_cli.agent.heads.gmm import GMMScores  # noqa: E402
from graphsparse_cli.config import make_sim_config  # noqa: E402
from graphsparse_cli.episode import run_episode  # noqa: E402
from graphsparse_cli.gym import ENV_ID, make_prune_env  # noqa: E402
from graphsparse_cli.prune.base import PruneView  # noqa: E402
from graphsparse_cli.train.env import UNSEEDED_WORLDS, PruneEnv  # noqa: E402


def test_check_env_passes():
    env = gymnasium.make(ENV_ID, density="dense", moves=10)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_stable_baselines3_check_env_passes():
    """SB3 refused an unbounded action Box ("Continuous action space must have a finite lower and
    upper bound"); the authors' actor acts on squashed values, so the Box is finite."""
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = make_prune_env(moves=10)
    assert np.all(np.isfinite(env.action_space.low)) and np.all(np.isfinite(env.action_space.high))
    low, high = action_bounds(32)  # the GMM head's action space
    assert np.array_equal(env.action_space.low, low) and np.array_equal(env.action_space.high, high)
    with pytest.warns(UserWarning, match="symmetric"):  # SB3 only recommends [-1, 1]
        sb3_checker.check_env(env)


def test_the_gymnasium_env_is_the_class_the_trainer_steps():
    env = gymnasium.make("graphsparse_cli.gym:graphsparse/Prune-v0", moves=10)  # module:id imports it
    assert type(env.unwrapped) is PruneEnv and isinstance(env.unwrapped, gymnasium.Env)
    assert env.observation_space == gymnasium.spaces.Box(0, 255, (250, 250, 1), np.uint8)
    assert env.action_space.shape == (160,) and env.action_space.dtype == np.float32
    small = gymnasium.make(ENV_ID, components=4)
    assert small.observation_space.shape == (250, 250, 1) and small.action_space.shape == (20,)
    assert small.unwrapped.head.name == "gmm" and small.unwrapped.head.cfg.components == 4


class FixedAction(GMMScores):
    """The learned pruner's scoring with one fixed GMM action every timestep."""

    def __init__(self, action: np.ndarray) -> None:
        super().__init__(AgentConfig().components, AgentConfig().weight_threshold)
        self.fixed = action

    def observe(self, view: PruneView) -> None:
        self.action = self.fixed


@pytest.mark.parametrize("density, moves, seed", [("dense", 100, 4), ("moderate", 100, 11)])
def test_an_episode_through_gymnasium_make_gives_the_eval_row(density, moves, seed):
    action = np.random.default_rng(seed).normal(size=160).astype(np.float32)
    env = gymnasium.make(ENV_ID, density=density, moves=moves)
    frame, info = env.reset(seed=seed)
    assert env.observation_space.contains(frame) and info["world"] == seed
    steps, pruned, terminated = 0, 0, False
    while not terminated:
        frame, reward, terminated, truncated, info = env.step(action)
        assert not truncated and np.isfinite(reward)
        steps, pruned = steps + 1, pruned + info["pruned"]
    clipped = np.clip(action.astype(np.float64), *env.unwrapped.head.action_box())  # the env clips into its Box
    row = run_episode(make_sim_config(density, moves), FixedAction(clipped), seed).row
    assert 100.0 * info["coverage"] == pytest.approx(row["coverage_final_pct"], abs=1e-12)
    assert (steps, pruned, info["nodes"], info["growth_attempts"], info["end_reason"]) == (
        row["timesteps"], row["nodes_pruned"], row["nodes_end"], row["growth_attempts"], row["end_reason"]
    )
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(action)


def test_same_seed_same_world_and_unseeded_resets_draw_training_worlds():
    env = make_prune_env(moves=10)
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    assert np.array_equal(a, b)
    _, info = env.reset()
    assert UNSEEDED_WORLDS[0] <= info["world"] < UNSEEDED_WORLDS[1]


def test_bad_arguments_say_what_is_accepted():
    with pytest.raises(ValueError, match="accepted"):
        make_prune_env(rules="fancy")
    with pytest.raises(ValueError, match="agent.action takes one of gmm, nodes"):
        make_prune_env(action="pixels")
    with pytest.raises(TypeError, match="state"):  # one state (gray) and one actor: no such arguments
        make_prune_env(state="rgb")
    with pytest.raises(TypeError, match="actor"):
        make_prune_env(actor="v1")


def test_learned_policy_acts_as_the_learned_pruner_with_memory_across_steps():
    from graphsparse_cli.agent.pruner import LearnedPruner
    from graphsparse_cli.gym import LearnedPolicy

    policy = LearnedPolicy()
    pruner = LearnedPruner()
    env = make_prune_env(moves=30, **policy.env_kwargs)
    frame, _ = env.reset(seed=2)
    pruner.reset(2)
    state, start, terminated, steps = None, np.array([True]), False, 0
    while not terminated and steps < 8:
        action, state = policy.predict(frame[None], state, start, deterministic=True)
        view = env.episode.decision_view()
        assert np.array_equal(view.frame(state="gray"), frame)  # the pruner's state is the observation
        pruner.observe(view)  # its decision (and memory) at this timestep
        np.testing.assert_allclose(action[0], pruner.scorer.action, rtol=1e-5, atol=1e-5)
        frame, _, terminated, _, _ = env.step(action[0])
        start, steps = np.array([False]), steps + 1
    assert steps >= 3
    greedy, _ = policy.predict(frame[None], state, np.array([False]), deterministic=True)
    sampled, _ = policy.predict(frame[None], state, np.array([False]), deterministic=False)  # a draw from the policy
    assert sampled.shape == greedy.shape == (1, 160) and sampled.dtype == np.float32 and not np.array_equal(sampled, greedy)


def _node_checkpoint(path):
    """A node-head checkpoint (tiny agent, scores that differ between nodes) at ``path``."""
    from dataclasses import replace

    import torch

    from graphsparse_cli.agent.checkpoint import model_checkpoint, save_atomic
    from graphsparse_cli.agent.policy import Agent
    from graphsparse_cli.train.config import PRESETS

    cfg = replace(PRESETS["tiny"], agent=replace(PRESETS["tiny"].agent, action="nodes"))
    torch.manual_seed(4)
    agent = Agent(cfg.agent)
    with torch.no_grad():
        agent.node_scorer.net[-1].weight.normal_(0, 1.0)
    save_atomic(model_checkpoint(agent, cfg.to_json(), {"update": 0}), path)
    return path


def test_the_node_head_through_gymnasium_passes_check_env_and_gives_the_eval_row(tmp_path):
    from graphsparse_cli.agent.pruner import LearnedPruner
    from graphsparse_cli.config import PROFILES
    from graphsparse_cli.gym import LearnedPolicy, NodeHeadEnv

    ckpt = _node_checkpoint(tmp_path / "nodes.pt")
    policy = LearnedPolicy(str(ckpt))
    assert policy.env_kwargs["action"] == "nodes"
    made = gymnasium.make(ENV_ID, density="dense", moves=30, rules="fair", **policy.env_kwargs)
    with warnings.catch_warnings():  # the spaces are the wrapper's: it is the env to check
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        check_env(made.env.env, skip_render_check=True)  # inside gymnasium.make's own wrappers
    env = make_prune_env(density="dense", moves=30, rules="fair", **policy.env_kwargs)
    assert isinstance(env, NodeHeadEnv) and env.action_space.shape == (100, 64)
    obs, _ = env.reset(seed=2)
    state, start, done = None, np.array([True]), False
    while not done:
        assert env.observation_space.contains(obs)
        keys, state = policy.predict(obs, state, start, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(keys[0])
        start, done = np.array([False]), terminated or truncated
    row = run_episode(make_sim_config("dense", 30, rules=PROFILES["fair"]), LearnedPruner(ckpt), 2).row
    assert env.unwrapped.episode.coverage * 100 == pytest.approx(row["coverage_final_pct"], abs=1e-9)
    assert env.unwrapped.episode.tree.n_alive == row["nodes_end"] and row["nodes_pruned"] > 0
    with pytest.raises(ValueError, match="a key per slot"):
        env.step(np.zeros(3))
