"""The training rewards, once: the paper's (``run.reward = paper``, the default) and a
potential-based coverage reward (``run.reward = potential``, our rule, issue 31).

The paper's (``docs/rules.md``, section "Reward"), :class:`Reward`::

    R_t = gain_coef * gain - lambda_A * N_a + c         (+ lambda_B * (e^C - 1) at the end)

``gain`` is the fraction of free space newly observed during the timestep, ``N_a`` the growth
attempts per move of the timestep, ``C`` the final coverage (a fraction), ``c`` a constant per
timestep: -2 in the authors' code (trainer/src/main.rs of c7232a2, ``reward_fn``), not in the
paper; runs saved before it existed had 0. Training normalises the rewards online
(:mod:`graphsparse_cli.train.welford`). The training run's
settings (``run.gain_coef``, ``run.lambda_a``, ``run.lambda_b``), the environment and the
Gymnasium factory all take their defaults from :class:`Reward`.

The potential-based one, :class:`PotentialReward` (shaping of Ng, Harada and Russell 1999, with
the coverage as the potential and no other term)::

    Phi(s) = scale * 100 * coverage(s)              (percent points of the free space)
    R_t    = gamma_Phi * Phi(s_{t+1}) - Phi(s_t) - lambda_A' * N_a

With ``gamma_Phi = 1`` (the default) the undiscounted return telescopes to
``scale * (C_T - C_0)`` in pp, the final coverage less the coverage at the first decision: no
per-timestep constant and no terminal bonus, so a timestep more or less costs nothing by itself
and every cell optimises the same thing (the coverage). ``gamma_Phi = ppo.gamma`` is Ng et al.'s
form to the letter, whose discounted return telescopes instead (``gamma^T Phi(s_T) - Phi(s_0)``,
which charges ``(1 - gamma) Phi`` for each timestep more). The attempts term is off unless
``run.potential_lambda_a`` is set.

Each reward says whether the online normalisation centres it (:attr:`Reward.centred`): the
paper's is centred, as the authors' trainer does; the potential reward is only divided by the
running standard deviation, because a subtracted running mean is a per-timestep constant,
which is what the potential reward leaves out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

#: run.reward: the paper's reward, or the potential-based coverage reward.
REWARDS = ("paper", "potential")


@dataclass(frozen=True)
class Reward:
    """The reward's coefficients (the paper's values by default)."""

    gain_coef: float = 1.0
    lambda_a: float = 0.05
    lambda_b: float = 240.0
    constant: float = -2.0
    #: Welford normalisation subtracts the running mean (``ppo.reward_norm = welford``).
    centred: ClassVar[bool] = True

    def __call__(self, gain: float, mean_attempts: float, done: bool, coverage: float) -> float:
        """R_t of one timestep; the terminal bonus when ``done``."""
        reward = self.gain_coef * gain - self.lambda_a * mean_attempts + self.constant
        if done:
            reward += self.lambda_b * (math.exp(coverage) - 1.0)
        return float(reward)


@dataclass(frozen=True)
class PotentialReward:
    """The potential-based coverage reward (module docstring): ``scale`` per pp of coverage,
    the shaping discount ``gamma`` (gamma_Phi), the attempts coefficient ``lambda_a``."""

    scale: float = 1.0
    gamma: float = 1.0
    lambda_a: float = 0.0
    #: Welford normalisation only scales it: a subtracted mean is a per-timestep constant.
    centred: ClassVar[bool] = False

    def potential(self, coverage: float) -> float:
        """Phi of a state whose coverage (a fraction) is ``coverage``."""
        return self.scale * 100.0 * coverage

    def __call__(self, gain: float, mean_attempts: float, done: bool, coverage: float) -> float:
        """R_t of the timestep that took the coverage to ``coverage`` (its ``gain`` is the
        increment: both count observed free pixels over the free pixels); ``done`` adds nothing."""
        before = coverage - gain
        return float(self.gamma * self.potential(coverage) - self.potential(before) - self.lambda_a * mean_attempts)


#: Either reward (what :class:`~graphsparse_cli.train.env.PruneEnv` calls, chosen once by
#: ``run.reward``: :meth:`~graphsparse_cli.train.config.RunConfig.make_reward`).
TrainingReward = Reward | PotentialReward
