"""Rollouts: the environments stepped by the agent's action head, batched over environments.

:func:`collect` gathers one update's rollout (PPO's samples, or the teacher's during the
imitation warm start), :func:`play_episodes` plays the validation episodes greedily, and
:func:`warm_up_critic` the optional warm-up of ``ppo.warmup_episodes``. None of them knows which
head acts: every head-specific step is a call of :class:`~graphsparse_cli.agent.heads.base.ActionHead`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable

import numpy as np
import torch

from graphsparse_cli.agent.gtrxl import empty_memory, roll_memory
from graphsparse_cli.agent.heads.base import GREEDY, SAMPLE, RolloutStore, Teacher
from graphsparse_cli.agent.policy import Agent
from graphsparse_cli.config import TRAIN_SEED_BASE, TRAIN_SEED_END, SimConfig
from graphsparse_cli.train.buffer import RolloutBuffer
from graphsparse_cli.train.config import TrainConfig
from graphsparse_cli.train.env import PruneEnv, VecEnv
from graphsparse_cli.train.gae import compute_gae
from graphsparse_cli.train.ppo import fit_value
from graphsparse_cli.train.reward import TrainingReward


class WorldSeeds:
    """Training world seeds: uniform in [TRAIN_SEED_BASE, TRAIN_SEED_END), from the run seed."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng([seed, 0x7E57])

    def next(self) -> int:
        return int(TRAIN_SEED_BASE + self.rng.integers(0, TRAIN_SEED_END - TRAIN_SEED_BASE))


@dataclass
class Actors:
    """The environments as the trainer holds them between updates: each one's frame and the
    head's extra observation of its next decision, and the GTrXL memory."""

    frames: list[np.ndarray]
    extras: list
    memory: torch.Tensor
    valid: torch.Tensor


def unzip_observations(pairs: Iterable[tuple[np.ndarray, Any]]) -> tuple[list[np.ndarray], list]:
    """(frames, extras) of the environments' (frame, the head's extra observation) pairs."""
    frames, extras = [], []
    for frame, extra in pairs:
        frames.append(frame)
        extras.append(extra)
    return frames, extras


def collect(
    agent: Agent,
    envs: VecEnv,
    actors: Actors,
    buffer: RolloutBuffer,
    store: RolloutStore,
    on_result: Callable[[int, float, bool, float], tuple[float, int]],
    device: torch.device,
    teacher: Teacher | None = None,
    lap: Callable[[str], None] = lambda name: None,
    on_step: Callable[[], None] = lambda: None,
    temperature: float = 1.0,
) -> None:
    """Fill ``buffer`` (but its rewards) and ``store`` with one update's rollout.

    After every step ``on_result(i, reward, done, coverage)`` takes environment i's outcome and
    returns (the reward the critic sees, the world of its next episode: read when ``done``);
    ``teacher`` takes the actions instead of the policy; ``lap(name)`` books the time since
    the last lap (the trainer's clock); ``on_step()`` runs after each step of all environments;
    the policy's draws are at ``temperature`` (``ppo.temperature``)."""
    head, n = agent.head, envs.n
    for t in range(buffer.steps):
        lap("other")
        fr = torch.from_numpy(np.stack(actors.frames)).to(device)
        inputs = head.batch(actors.extras, device)
        with torch.no_grad():
            decision = head.decide(
                agent, fr, actors.memory, actors.valid, inputs, SAMPLE, with_value=True, teacher=teacher, temperature=temperature
            )
        buffer.add(t, fr, actors.memory, actors.valid, decision.value)
        actors.memory, actors.valid = roll_memory(actors.memory, actors.valid, decision.entered)
        lap("policy")
        results = envs.step(head.env_actions(decision, actors.extras))
        for i, (f, r, info) in enumerate(results):
            feedback, actors.extras[i] = info.head
            head.record(store, t * n + i, decision, i, inputs, feedback)
            buffer.dones[t, i] = float(info.done)
            buffer.rewards[t, i], world = on_result(i, r, info.done, info.coverage)
            if info.done:
                f, actors.extras[i] = envs.call_one(i, "reset", world)
                actors.memory[i] = 0.0  # a new episode starts with an empty memory
                actors.valid[i] = False
            actors.frames[i] = f
        lap("env_wait")
        on_step()


@torch.no_grad()
def play_episodes(
    agent: Agent, sim: SimConfig, reward: TrainingReward, seeds: list[int], device: torch.device, how: str = GREEDY
) -> tuple[list[float], list[float]]:
    """Play one episode per seed in lockstep in this process, batching the forward passes (the
    validation); returns (coverage fractions, returns)."""
    cfg, head = agent.cfg, agent.head
    envs = [PruneEnv(sim, cfg, reward) for _ in seeds]
    frames = [env.reset(seed=s)[0] for env, s in zip(envs, seeds)]
    memory, valid = empty_memory(len(seeds), cfg, device)
    returns = [0.0] * len(seeds)
    coverage = [0.0] * len(seeds)
    active = list(range(len(seeds)))
    while active:
        idx = torch.tensor(active, device=device)
        fr = torch.from_numpy(np.stack([frames[i] for i in active])).to(device)
        extras = [envs[i].extra for i in active]
        decision = head.decide(agent, fr, memory[idx], valid[idx], head.batch(extras, device), how)
        actions = head.env_actions(decision, extras)
        m, v = roll_memory(memory[idx], valid[idx], decision.entered)
        memory[idx], valid[idx] = m, v
        still = []
        for row, i in enumerate(active):
            frames[i], r, terminated, truncated, info = envs[i].step(actions[row])
            returns[i] += r
            if terminated or truncated:
                coverage[i] = info["coverage"]
            else:
                still.append(i)
        active = still
    return coverage, returns


def warm_up_critic(agent, optimizer, envs: VecEnv, seeds: WorldSeeds, cfg: TrainConfig, device, bar) -> float:
    """Play ``warmup_episodes`` episodes with the initial policy (its draws at
    ``ppo.temperature``), set the reward scale to the
    std of their discounted returns, start the critic's output at their mean and fit it to them;
    unfinished episodes are dropped. Returns the reward scale."""
    ppo, acfg = cfg.ppo, cfg.agent
    n = envs.n
    head = agent.head
    frames, extras = unzip_observations(envs.call_one(i, "reset", seeds.next()) for i in range(n))
    memory, valid = empty_memory(n, acfg, device)
    open_eps: list[list] = [[] for _ in range(n)]
    done_eps: list[list] = []
    while len(done_eps) < ppo.warmup_episodes:
        fr = torch.from_numpy(np.stack(frames)).to(device)
        with torch.no_grad():
            decision = head.decide(agent, fr, memory, valid, head.batch(extras, device), SAMPLE, temperature=ppo.temperature)
        results = envs.step(head.env_actions(decision, extras))
        seen, seen_valid = memory, valid  # what each action was taken with
        memory, valid = roll_memory(memory, valid, decision.entered)
        for i, (f, r, info) in enumerate(results):
            open_eps[i].append((fr[i].cpu(), seen[i].cpu(), seen_valid[i].cpu(), r))
            extras[i] = info.head[1]
            if info.done:
                done_eps.append(open_eps[i])
                open_eps[i] = []
                f, extras[i] = envs.call_one(i, "reset", seeds.next())
                memory[i] = 0
                valid[i] = False
            frames[i] = f
        bar.set_postfix_str(f"warm-up {len(done_eps)}/{ppo.warmup_episodes} episodes")
    rows = [t for ep in done_eps[: ppo.warmup_episodes] for t in ep]
    # Discounted returns = GAE with lambda 1 against a zero critic, episode ends marked done.
    rewards = torch.tensor([[t[3]] for t in rows], dtype=torch.float32)
    ends = torch.zeros_like(rewards)
    ends[np.cumsum([len(ep) for ep in done_eps[: ppo.warmup_episodes]]) - 1] = 1.0
    _, returns = compute_gae(rewards, torch.zeros_like(rewards), ends, torch.zeros(1), ppo.gamma, 1.0)
    returns = returns[:, 0].to(device)
    std = float(returns.std()) if len(rows) > 1 else 0.0
    scale = std if std > 1e-6 else max(float(returns.abs().mean()), 1.0)
    returns = returns / scale
    with torch.no_grad():
        agent.critic[-1].bias.fill_(float(returns.mean()))
    frames_t, memory_t, valid_t = (torch.stack([r[k] for r in rows]).to(device) for k in range(3))
    mb = max(ppo.update_timesteps // ppo.minibatches, 1)
    fit_value(agent, optimizer, frames_t, memory_t, valid_t, returns, ppo.warmup_value_epochs, mb, ppo.max_grad_norm)
    return scale


