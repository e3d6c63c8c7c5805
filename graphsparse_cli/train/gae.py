"""Advantage estimators: generalised advantage estimation (Schulman et al. 2016), and the
episode-level advantage against a teacher's return on the same world (``ppo.advantage =
teacher``, issue 31, our rule)."""

from __future__ import annotations

import torch


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    dones: torch.Tensor,
    last_value: torch.Tensor,
    gamma: float,
    gae_lambda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Advantages and returns, both [S, N].

    rewards, values, dones : [S, N]; ``dones[t]`` is 1 where the episode ended with step ``t``
        (so ``values[t + 1]`` belongs to a new episode and is not bootstrapped from).
    last_value : [N], the value of the state after the last step.
    """
    steps = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    last = torch.zeros_like(last_value)
    for t in reversed(range(steps)):
        next_value = last_value if t == steps - 1 else values[t + 1]
        alive = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_value * alive - values[t]
        last = delta + gamma * gae_lambda * alive * last
        advantages[t] = last
    return advantages, advantages + values


def episode_advantages(dones: torch.Tensor, gaps: list[list[float]]) -> tuple[torch.Tensor, torch.Tensor]:
    """The episode-level advantage: (advantages [S, N], kept bool[S, N]).

    dones : [S, N] as in :func:`compute_gae`.
    gaps : per environment n, one number per episode that ended in column n, in order: that
        episode's return minus the teacher's on its world.

    Every step of the k-th episode that ends in column n, from the step after the previous end
    (or the rollout's first step) to its end, gets ``gaps[n][k]`` and is kept; the steps after
    a column's last end belong to an episode the rollout's end cuts: advantage 0, not kept.
    """
    steps, envs = dones.shape
    if len(gaps) != envs:
        raise ValueError(f"episode_advantages takes one list of gaps per environment ({envs}), got {len(gaps)}")
    advantages = torch.zeros(steps, envs, dtype=torch.float32, device=dones.device)
    kept = torch.zeros(steps, envs, dtype=torch.bool, device=dones.device)
    for n in range(envs):
        ends = dones[:, n].nonzero(as_tuple=True)[0].tolist()
        if len(ends) != len(gaps[n]):
            raise ValueError(f"environment {n} ended {len(ends)} episodes in the rollout, but {len(gaps[n])} gaps were given")
        start = 0
        for end, gap in zip(ends, gaps[n]):
            advantages[start : end + 1, n] = gap
            kept[start : end + 1, n] = True
            start = end + 1
    return advantages, kept
