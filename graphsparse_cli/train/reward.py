"""The paper's reward (``docs/rules.md``, section "Reward"): its constants and its formula, once.

    R_t = gain_coef * gain - lambda_A * N_a + c         (+ lambda_B * (e^C - 1) at the end)

``gain`` is the fraction of free space newly observed during the timestep, ``N_a`` the growth
attempts per move of the timestep, ``C`` the final coverage (a fraction), ``c`` a constant per
timestep: -2 in the authors' code (trainer/src/main.rs of c7232a2, ``reward_fn``), not in the
paper; runs saved before it existed had 0. Training normalises the rewards online
(:mod:`graphsparse_cli.train.welford`). The training run's
settings (``run.gain_coef``, ``run.lambda_a``, ``run.lambda_b``), the environment and the
Gymnasium factory all take their defaults from :class:`Reward`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Reward:
    """The reward's coefficients (the paper's values by default)."""

    gain_coef: float = 1.0
    lambda_a: float = 0.05
    lambda_b: float = 240.0
    constant: float = -2.0

    def __call__(self, gain: float, mean_attempts: float, done: bool, coverage: float) -> float:
        """R_t of one timestep; the terminal bonus when ``done``."""
        reward = self.gain_coef * gain - self.lambda_a * mean_attempts + self.constant
        if done:
            reward += self.lambda_b * (math.exp(coverage) - 1.0)
        return float(reward)
