"""The action as a Gaussian mixture over the map (paper Methodology, "Action"; docs/rules.md §6).

The policy's action is a raw vector ``a`` of ``5 K`` reals, laid out per component as
``[mu_x, mu_y, sigma_x, sigma_y, w]``. It becomes a GMM over the normalised map ``[0, 1]^2`` by

- mean ``mu = sigmoid(a_mu)``;
- std ``sigma = sigma_min + (sigma_max - sigma_min) * sigmoid(a_sigma)`` per axis (diagonal);
- mixing weight ``w = sigmoid(a_w)``. Components with ``w < lambda_w`` are *deactivated*:
  std ``DEACTIVATED_SIGMA`` (variance 10^10 map areas) and mixing coefficient
  ``DEACTIVATED_PI``; the active ones share ``1 - K_off * DEACTIVATED_PI`` in proportion to
  their ``w``.

A node's retention score is the mixture density at its normalised coordinates ``(x, y) / size``,
compared at float32 resolution (the network's precision), equal scores ordered uniformly at
random (our rule; see :func:`retention_scores`). A deactivated component is flat to far below
float32 resolution, so wherever no active component reaches (beyond roughly 10 of its stds) all
nodes tie and are pruned uniformly at random: the policy chooses, region by region, between
learned and random pruning -- the mechanism of the paper's Appendix B (GMM expressivity). With
every component off the learned pruner *is* the random pruner. Ordering by a smooth density
where nothing is active would instead prune one side of every patch, and that measured 41 % vs
random's 54 % coverage on dense 100-move worlds (seeds 5000-5039), far below what a policy
starts from if it starts from random.
"""

from __future__ import annotations

import numpy as np

DEACTIVATED_SIGMA = 1e5
DEACTIVATED_PI = 1e-9
#: Offset of a packed component: mean x, mean y, std x, std y, weight.
MU, SIGMA, WEIGHT = slice(0, 2), slice(2, 4), 4


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def require_finite(action: np.ndarray) -> np.ndarray:
    """``action`` as float64; ValueError if the actor produced NaN or inf, so a broken policy
    stops instead of pruning at random."""
    a = np.asarray(action, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError("the actor produced non-finite GMM parameters (NaN or inf); the checkpoint or its inputs are broken")
    return a


def decode(action: np.ndarray, threshold: float, sigma_min: float, sigma_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """float[5K] raw action -> (pi float64[K], mu float64[K, 2], sigma float64[K, 2]).

    Raises ValueError on a non-finite action, so a broken policy stops instead of pruning at
    random."""
    a = require_finite(action)
    if a.ndim != 1 or a.shape[0] % 5:
        raise ValueError(f"a GMM action has 5 values per component, got shape {a.shape}")
    p = a.reshape(-1, 5)
    mu = _sigmoid(p[:, MU])
    sigma = sigma_min + (sigma_max - sigma_min) * _sigmoid(p[:, SIGMA])
    w = _sigmoid(p[:, WEIGHT])
    active = w >= threshold
    pi = np.full(len(w), DEACTIVATED_PI)
    if active.any():
        pi[active] = (1.0 - DEACTIVATED_PI * (~active).sum()) * w[active] / w[active].sum()
    sigma[~active] = DEACTIVATED_SIGMA
    return pi, mu, sigma


def density(points: np.ndarray, pi: np.ndarray, mu: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """float64[n]: mixture density at ``points`` float[n, 2] (normalised coordinates)."""
    d = (points[:, None, :] - mu[None, :, :]) / sigma[None, :, :]  # [n, K, 2]
    norm = pi / (2.0 * np.pi * sigma[:, 0] * sigma[:, 1])  # [K]
    return np.exp(-0.5 * (d * d).sum(axis=2)) @ norm


def retention_scores(
    action: np.ndarray,
    node_xy: np.ndarray,
    map_size: float,
    threshold: float,
    sigma_min: float,
    sigma_max: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """float64[n]: retention score of each node (px coordinates float[n, 2]) under the GMM of
    ``action``.

    The density is rounded to float32 and then moved up by less than half a float32 step, by a
    uniform draw from ``rng``: nodes with different float32 densities keep their order, nodes
    with equal ones are ordered at random (instead of by age, the patch rule's default)."""
    pi, mu, sigma = decode(action, threshold, sigma_min, sigma_max)
    d = density(np.asarray(node_xy, dtype=np.float64) / map_size, pi, mu, sigma).astype(np.float32)
    step = np.spacing(d).astype(np.float64)  # float32 ulp at each score
    return d.astype(np.float64) + 0.49 * step * rng.random(d.shape[0])


def initial_action_bias(components: int, threshold: float) -> np.ndarray:
    """float32[5K]: the raw action the untrained actor centres on (our rule).

    Means on a lattice covering the map (cell centres of the smallest square grid with >= K
    cells), stds 0.033 of the map, weights sigmoid(-1) = 0.27 < lambda_w: every component
    starts *off*, so the untrained policy prunes like random, and the policy's noise (std
    exp(-0.5) = 0.61 on the raw weight) switches a component on in ~5 % of decisions, exploring
    where learned pruning beats random. The small std keeps such a trial local: an active
    component orders nodes out to ~12 stds (where it falls below float32 resolution of the
    deactivated floor); at std 0.1 that is the whole map, and five random components on cost
    5.8 pp of coverage against random, at std 0.033 1.7 pp (dense 100, seeds 5000-5019)."""
    side = int(np.ceil(np.sqrt(components)))
    cells = (np.arange(side) + 0.5) / side
    gx, gy = np.meshgrid(cells, cells)
    mu = np.stack([gx.ravel(), gy.ravel()], axis=1)[:components]
    bias = np.zeros((components, 5), dtype=np.float64)
    bias[:, MU] = np.log(mu / (1.0 - mu))
    bias[:, SIGMA] = -3.0  # sigmoid(-3) = 0.047 of the std range: std 0.033, about a third of a patch
    bias[:, WEIGHT] = np.log(threshold / (1.0 - threshold)) - 1.0
    return bias.ravel().astype(np.float32)
