"""Online reward normalisation (docs/rules.md §6): Welford's running mean and variance.

The authors' trainer (pysparse/py/welford.py and runner.py of c7232a2) passes every training
reward through it: the statistics take the reward in first, then the reward is returned as
``(r - mean) / (std + eps)``, std with ddof 1, and 1 while fewer than two rewards were seen.
A reward that is not centred (:attr:`graphsparse_cli.train.reward.PotentialReward.centred`)
goes through :meth:`Welford.rescale` instead, ``r / (std + eps)``, the same statistics without
the mean subtraction. Evaluation does not touch it. The state is three numbers, saved with the run so that a resumed
run normalises as one never stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Welford:
    """Running mean / variance of a scalar stream."""

    count: int = 0
    mean: float = 0.0
    m2: float = 0.0
    eps: float = 1e-8

    def update(self, x: float) -> None:
        self.count += 1
        delta = x - self.mean
        self.mean += delta / self.count
        self.m2 += delta * (x - self.mean)

    def std(self) -> float:
        return (math.sqrt(self.m2 / (self.count - 1)) if self.count >= 2 else 1.0) + self.eps

    def normalise(self, x: float) -> float:
        """Take ``x`` into the statistics, then return it normalised by them."""
        self.update(x)
        return (x - self.mean) / self.std()

    def rescale(self, x: float) -> float:
        """Take ``x`` into the statistics, then return it divided by their std (not centred)."""
        self.update(x)
        return x / self.std()
