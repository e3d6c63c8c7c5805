"""The action as a Gaussian mixture over the map (paper Methodology, "Action"; docs/rules.md §6).

An action lays out per component ``[mu_x, mu_y, s_x, s_y, w]`` (5 K values) over the normalised
map ``[0, 1]^2``, in the parameterisation of the authors' later revision (pysparse/py/gmm.py and
ppo.py of c7232a2). The actor's raw output ``r`` is squashed first, :func:`squash` (in
:mod:`graphsparse_cli.agent.policy`): mean ``sigmoid(r_mu)``, log-std ``3.5 sigmoid(r_s) - 4``
(std 0.018 .. 0.61 of the map), weight ``sigmoid(r_w + 2)``; the policy noise is added to these
*squashed* values, and the action is the noisy squashed vector. A component with
``w < lambda_w`` is off: its mixture logit is -1e10 (weight exactly 0 after the softmax) and its
log-std 13; the mixture weights are ``softmax(w)`` over the components on.

A node's score is ``exp(log_prob)`` of the mixture in float32 (:func:`authors_scores`): far from
every active component it underflows to exactly 0.0, and with every component off all nodes
score the same (:func:`all_off_score`), so the patch rule's tie order decides (docs/rules.md
§5): the untrained policy, whose components all start off, *is* the tie-order pruner. Initial output
(:func:`authors_initial_bias`, with the output layer's weights exactly 0): means on a 4 x 8
grid of cell centres jittered by 0.3 cell (clamped inside the cell), stds 1.5 x 0.125 = 0.19
with 10 % jitter, written through the inverse of the log-std squash (our reading of the rule;
the authors' code writes log(std) into the raw bias, which the squash maps to a std of 0.032),
weights ``log(1/32)``, so ``w = sigmoid(log(1/32) + 2) = 0.19``: all off, and the noise (std
e^-1 = 0.37) switches about 20 % of the components on in a sampled action.
"""

from __future__ import annotations

import functools
import math

import numpy as np

#: Offset of a packed component: mean x, mean y, std x, std y, weight.
MU, SIGMA, WEIGHT = slice(0, 2), slice(2, 4), 4


def require_finite(action: np.ndarray) -> np.ndarray:
    """``action`` as float64; ValueError if the actor produced NaN or inf, so a broken policy
    stops instead of pruning at random."""
    a = np.asarray(action, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError("the actor produced non-finite GMM parameters (NaN or inf); the checkpoint or its inputs are broken")
    return a


#: log-std = LOG_STD_LOW + LOG_STD_SPAN * sigmoid(r_s): [-4, -0.5].
LOG_STD_LOW, LOG_STD_SPAN = -4.0, 3.5
#: w = sigmoid(r_w + WEIGHT_SHIFT).
WEIGHT_SHIFT = 2.0
#: An off component: log-std and mixture logit.
OFF_LOG_STD, OFF_LOGIT = 13.0, -1e10
#: Initial stds: STD_CELLS x the smaller grid cell, jittered by STD_JITTER; mean jitter in cells.
STD_CELLS, STD_JITTER, MEAN_JITTER = 1.5, 0.1, 0.3
#: The finite action space of the authors' actor (:func:`action_bounds`): the squashed ranges
#: widened by this much on each side (3 noise stds at e^-1); a sampled value outside is clipped.
BOUND_MARGIN = 1.0


def _grid(components: int) -> tuple[int, int]:
    """(rows, columns) of the initial means: 2^(floor(log2 K) // 2) rows (4 x 8 for K = 32)."""
    rows = 2 ** (int(math.log2(components)) // 2)
    return rows, math.ceil(components / rows)


def authors_initial_bias(components: int, rng: np.random.Generator) -> np.ndarray:
    """float32[5K]: the raw output the untrained authors' actor gives for every state (module
    docstring); ``rng`` draws the jitter."""
    rows, cols = _grid(components)
    cell_w, cell_h = 1.0 / cols, 1.0 / rows
    k = np.arange(components)
    r, c = k // cols, k % cols
    lo = np.stack([c * cell_w, r * cell_h], axis=1)
    size = np.array([cell_w, cell_h])
    mu = lo + size / 2 + rng.standard_normal((components, 2)) * MEAN_JITTER * size
    mu = np.clip(mu, lo + 0.1 * size, lo + 0.9 * size)
    std = STD_CELLS * min(cell_w, cell_h) * (1.0 + STD_JITTER * rng.standard_normal((components, 2)))
    # sigmoid of the raw value, kept inside the squash's range (a coarse grid, K < 8, asks for more)
    unit = np.clip((np.log(std) - LOG_STD_LOW) / LOG_STD_SPAN, 0.01, 0.99)
    bias = np.zeros((components, 5))
    bias[:, MU] = np.log(mu / (1.0 - mu))
    bias[:, SIGMA] = np.log(unit / (1.0 - unit))
    bias[:, WEIGHT] = math.log(1.0 / components)
    return bias.ravel().astype(np.float32)


def authors_scores(action: np.ndarray, node_xy: np.ndarray, map_size: float, threshold: float) -> np.ndarray:
    """float64[n]: ``exp(log_prob)`` of the authors' mixture of ``action`` (squashed values
    float[5K]) at each node (px float[n, 2]), computed in float32 as their torch code does:
    off components (``w < threshold``) get logit -1e10 and log-std 13.

    Only the components that are on are evaluated at the nodes: an off component's term is
    about -1e10, so its share of the mixture, ``exp(term - max)``, is exactly 0.0 and it is
    never the maximum; the shares are summed over all K columns in their places, as the full
    computation sums them, so the result is the same to the bit. With every component off every
    node scores the same constant of K, whatever the means (:func:`all_off_score`)."""
    a = require_finite(action)
    if a.ndim != 1 or a.shape[0] % 5:
        raise ValueError(f"a GMM action has 5 values per component, got shape {a.shape}")
    p = a.reshape(-1, 5).astype(np.float32)
    on = p[:, WEIGHT] >= np.float32(threshold)
    if not on.any():
        return np.full(len(node_xy), all_off_score(len(on)))
    return _mixture(p, on, np.asarray(node_xy, dtype=np.float32) / np.float32(map_size))


def _mixture(p: np.ndarray, on: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """float64[n]: the mixture of the components ``p`` float32[K, 5] (``on`` bool[K]) at the
    normalised points ``pts`` float32[n, 2], evaluating the components that are on (all K if none is)."""
    logits = np.where(on, p[:, WEIGHT], np.float32(OFF_LOGIT)).astype(np.float32)
    log_std = np.where(on[:, None], p[:, SIGMA], np.float32(OFF_LOG_STD)).astype(np.float32)
    shifted = logits - logits.max()
    log_w = shifted - np.log(np.exp(shifted).sum(dtype=np.float32))  # log_softmax, as torch orders it
    log_norm = np.float32(-math.log(2.0 * math.pi)) - log_std.sum(axis=1)  # [K]
    k = np.flatnonzero(on) if on.any() else np.arange(len(on))
    z = (pts[:, None, :] - p[None, k][:, :, MU]) * np.exp(-log_std[k])[None]  # [n, K_on, 2]
    terms = log_w[None, k] + log_norm[None, k] - np.float32(0.5) * (z * z).sum(axis=2, dtype=np.float32)
    top = terms.max(axis=1, keepdims=True) if len(pts) else np.zeros((0, 1), np.float32)
    shares = np.zeros((len(pts), len(on)), dtype=np.float32)
    shares[:, k] = np.exp(terms - top)
    log_p = top[:, 0] + np.log(shares.sum(axis=1, dtype=np.float32))
    return np.exp(log_p.astype(np.float32)).astype(np.float64)


@functools.lru_cache(maxsize=None)
def all_off_score(components: int) -> float:
    """The score of every node when all ``components`` are off. Each has logit -1e10 and
    log-std 13, so ``z = (x - mu) e^-13`` is at most 3 x 2.3e-6 for means inside the action
    space and nodes on the map, and ``z^2 / 2`` (below 1e-10) vanishes in float32 beside the rest
    of the term (about -31, whose resolution is 2e-6): the value is that of any one node under
    any all-off mixture, computed here at the origin."""
    p = np.zeros((components, 5), dtype=np.float32)
    return float(_mixture(p, np.zeros(components, dtype=bool), np.zeros((1, 2), dtype=np.float32))[0])


def action_bounds(components: int) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32[5K] of the finite action space: the squashed ranges (means and
    weights [0, 1], log-std [-4, -0.5]) widened by :data:`BOUND_MARGIN`. Actions outside are
    clipped (the Gymnasium environment)."""
    low = np.array([0.0, 0.0, LOG_STD_LOW, LOG_STD_LOW, 0.0]) - BOUND_MARGIN
    high = np.array([1.0, 1.0, LOG_STD_LOW + LOG_STD_SPAN, LOG_STD_LOW + LOG_STD_SPAN, 1.0]) + BOUND_MARGIN
    return np.tile(low, components).astype(np.float32), np.tile(high, components).astype(np.float32)
