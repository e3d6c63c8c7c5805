"""The pruner interface and the patch-wise retention rule shared by every pruner (docs/rules.md §5).

A pruner only *scores*: it returns a retention score for every prunable node. Which nodes go is
decided here, identically for all pruners:

- the budget of a timestep is ``B = floor(lambda_f * g)``, ``g = size now - size right after
  the last prune``, capped at the number of prunable nodes (every alive node but the root and
  the robot's node);
- the map is split into the tokenizer's ``patch_size`` (25 px) patches; how many nodes patch
  ``p`` (holding ``n_p`` of the ``N`` prunable nodes) deletes is the rule ``patch_count``:
  ``largest_remainder`` gives it the share ``B * n_p / N`` rounded by the largest remainder
  method (floors first, then one more to the patches with the largest remainders, lower patch
  index first on ties), so the shares sum to ``B`` exactly; ``floor`` (the authors' learned
  arm) deletes ``floor(pf * n_p)`` with ``pf = lambda_f * g / n_alive`` in float32 (``n_alive``
  counts every alive node) and drops the remainders, so fewer than ``B`` go;
- inside a patch the lowest-score nodes go; equal scores go in the order of a *tie key*
  (lowest first: the rule ``tie_order``, :mod:`graphsparse_cli.episode` computes
  it), then oldest (lowest id) first.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit

from graphsparse_cli.config import Rules
from graphsparse_cli.sim.world import STREAM_PRUNER, episode_streams

#: How many nodes a patch deletes (the rule ``patch_count``, docs/rules.md §5).
FLOOR, LARGEST_REMAINDER = "floor", "largest_remainder"


@dataclass(frozen=True)
class MapGraph:
    """The known map and the tree as arrays, for pruners that read them (``frontier``); the
    learned pruner sees only the frame.

    flags : uint8[H, W]   known-map bit flags (:mod:`graphsparse_cli.sim.knownmap`) without the
                          ground-truth ``OBSTACLE`` bit: a copy, so a pruner sees only what the
                          robot has (writing to it changes nothing)
    mode : int64[3]       the known map's ray / touch / corridor rule (``km.mode``)
    xy : float64[cap, 2]; parent, first_child, next_sibling : int32[cap]   the tree, by node id
    """

    flags: np.ndarray
    mode: np.ndarray
    xy: np.ndarray
    parent: np.ndarray
    first_child: np.ndarray
    next_sibling: np.ndarray


@dataclass(frozen=True)
class PruneView:
    """What a pruner may look at when it scores.

    node_ids : int64[n]      ids of the prunable nodes (ascending)
    node_xy : float64[n, 2]  their positions (x, y) in px
    map_size : (width, height) in px
    budget : int             how many of them will be pruned
    frame : (state="rgb") -> uint8[H, W, C]   the rendered known map with the graph (the agent's
                             state, RGB or gray: :func:`~graphsparse_cli.explore.render.render_frame`);
                             rendered on demand, so pruners that do not look pay nothing
    graph : MapGraph | None  the known map and the tree (None in hand-made views without them)
    robot_xy : (x, y)        the robot's position in px
    n_total : int            nodes the tree has ever held (ids are 0 .. n_total - 1)
    destination : (ids) -> float64[n] in [0, 1)   where each node stands in the explorer's
                             destination order (0 = tried first; ``candidate_order``), None in
                             hand-made views
    progress : float         the episode's progress in [0, 1]: moves made / lambda_M (under the one-counter
                             budget: the counter / lambda)
    """

    node_ids: np.ndarray
    node_xy: np.ndarray
    map_size: tuple[int, int]
    budget: int
    frame: Callable[..., np.ndarray]
    graph: MapGraph | None = None
    robot_xy: tuple[float, float] = (0.0, 0.0)
    n_total: int = 0
    destination: Callable[[np.ndarray], np.ndarray] | None = None
    progress: float = 0.0


class Pruner(ABC):
    """Scores prunable nodes; higher score = keep. Stateless across episodes except via reset."""

    name: str = "pruner"
    #: Recorded in result rows (e.g. a checkpoint path); None when not applicable.
    checkpoint: str | None = None
    #: The rules a trained pruner learned under (rows record it and flag a mismatch); None if untrained.
    trained_rules: Rules | None = None
    #: False for the unpruned baseline: its budget is zero and it is never asked to score.
    prunes: bool = True
    #: True for the random pruner: the ``random_scope`` rule decides whether its lowest scores
    #: are taken over the whole tree (the authors' later random arm) or patch-wise.
    follows_random_scope: bool = False

    def reset(self, seed: int) -> None:
        """Start of an episode on world seed ``seed``."""

    def observe(self, view: PruneView) -> None:
        """Every timestep, before any scoring (also when the budget is 0): a pruner with memory
        (the learned one) takes its decision here, so it sees every timestep as in training."""

    @abstractmethod
    def retention_scores(self, view: PruneView) -> np.ndarray:
        """float64[n]: one finite score per node of ``view.node_ids``."""


class NonePruner(Pruner):
    """The unpruned baseline: never asked to score, since its budget is always zero."""

    name = "none"
    prunes = False

    def retention_scores(self, view: PruneView) -> np.ndarray:
        return np.ones(len(view.node_ids))


class RandomPruner(Pruner):
    """Uniform random retention scores, from the episode seed's pruner stream."""

    name = "random"
    follows_random_scope = True

    def __init__(self) -> None:
        self._rng = np.random.default_rng(0)

    def reset(self, seed: int) -> None:
        self._rng = np.random.default_rng(episode_streams(seed)[STREAM_PRUNER])

    def retention_scores(self, view: PruneView) -> np.ndarray:
        return self._rng.random(len(view.node_ids))


class StickyPruner(Pruner):
    """Random retention scores drawn once per node at its birth and kept for the episode (our
    baseline, docs/rules.md §5): the persistence of a fixed per-node order without any coupling
    to the explorer and without training. The draws come from the episode seed's pruner stream
    in birth (id) order: node ids are never reused within an episode, so the score of node ``i``
    is the ``i``-th draw whichever timestep first shows it."""

    name = "sticky"

    def __init__(self) -> None:
        self.reset(0)

    def reset(self, seed: int) -> None:
        self._rng = np.random.default_rng(episode_streams(seed)[STREAM_PRUNER])
        self._score = np.empty(0)

    def retention_scores(self, view: PruneView) -> np.ndarray:
        ids = np.asarray(view.node_ids, dtype=np.int64)
        if len(ids) == 0:
            return np.empty(0)
        need = int(ids.max()) + 1
        if need > len(self._score):
            self._score = np.concatenate([self._score, self._rng.random(need - len(self._score))])
        return self._score[ids]


def prune_budget(size_now: int, size_after_last_prune: int, prune_frac: float, prunable: int) -> int:
    """``floor(lambda_f * growth)`` since the last prune, within ``[0, prunable]`` (docs/rules.md §5)."""
    growth = size_now - size_after_last_prune
    if growth <= 0 or prune_frac <= 0.0:
        return 0
    # The small epsilon keeps e.g. 0.96 * 25 = 24 from flooring to 23 on float error.
    return min(int(math.floor(prune_frac * growth + 1e-9)), prunable)


def patch_of(node_xy: np.ndarray, patch_size: int, patches_per_row: int) -> np.ndarray:
    """int64[n]: patch index ``row * patches_per_row + col`` of each position (px float[n, 2]):
    column and row ``(v + 0.5) // patch_size`` (the rounded pixel's patch), clamped to the map."""
    return _patch_index(np.asarray(node_xy, dtype=np.float64), int(patch_size), int(patches_per_row))


@njit(cache=True, inline="always")
def _floor_div(v, d):
    """``v // d`` for an integer ``d > 0``: ``floor(v / d)``, one less where the rounded quotient
    reached the next integer (``q * d`` is exact), without ``//``'s fmod."""
    q = math.floor(v / d)
    return q - 1.0 if q * d > v else q


@njit(cache=True)
def _patch_index(xy, patch_size, per_row):
    out = np.empty(xy.shape[0], dtype=np.int64)
    top = float(per_row - 1)
    for i in range(xy.shape[0]):
        col = min(max(_floor_div(xy[i, 0] + 0.5, patch_size), 0.0), top)
        row = min(max(_floor_div(xy[i, 1] + 0.5, patch_size), 0.0), top)
        out[i] = int(row) * per_row + int(col)
    return out


def patch_shares(counts: np.ndarray, budget: int) -> np.ndarray:
    """int64[P]: budget split over patches in proportion to ``counts`` (largest remainder)."""
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum())
    if budget <= 0 or total == 0:
        return np.zeros_like(counts)
    if budget > total:
        raise ValueError(f"budget {budget} exceeds the {total} prunable nodes")
    exact = budget * counts  # share p = exact[p] / total, kept in integers
    shares = exact // total
    left = budget - int(shares.sum())
    if left:
        remainder = exact % total
        order = np.lexsort((np.arange(len(counts)), -remainder))
        shares[order[:left]] += 1
    return shares


def floor_shares(counts: np.ndarray, growth: int, alive: int, prune_frac: float) -> np.ndarray:
    """int64[P]: ``floor(pf * n_p)`` per patch with ``pf = prune_frac * growth / alive``, in
    float32 as the authors compute it (the ``floor`` count: remainders are dropped)."""
    if growth <= 0 or alive <= 0:
        return np.zeros(len(counts), dtype=np.int64)
    pf = np.float32(np.float32(prune_frac) * np.float32(growth)) / np.float32(alive)
    return np.floor(pf * np.asarray(counts, dtype=np.float32)).astype(np.int64)


def select_global(node_ids: np.ndarray, scores: np.ndarray, budget: int) -> np.ndarray:
    """Ids to prune ranking the whole tree: the ``budget`` lowest scores (oldest first on ties)."""
    scores = np.asarray(scores, dtype=np.float64)
    if scores.shape != (len(node_ids),):
        raise ValueError(f"pruner returned {scores.shape} scores for {len(node_ids)} nodes")
    if budget <= 0 or len(node_ids) == 0:
        return np.empty(0, dtype=np.int64)
    order = np.lexsort((node_ids, scores))
    return np.sort(np.asarray(node_ids)[order[:budget]])


def select_prune(
    node_ids: np.ndarray,
    node_xy: np.ndarray,
    scores: np.ndarray,
    budget: int,
    patch_size: int,
    map_size: int,
    *,
    count: str = LARGEST_REMAINDER,
    growth: int = 0,
    alive: int = 0,
    prune_frac: float = 0.0,
    tie_key: np.ndarray | None = None,
) -> np.ndarray:
    """Ids to prune under the patch-wise rule: per patch, its count of lowest-score nodes.

    count : ``largest_remainder`` (``budget`` split over patches, exactly) or ``floor``
        (:func:`floor_shares` of ``growth``, ``alive`` and ``prune_frac``; at most ``budget``).
    tie_key : one value per node (any numeric dtype), lowest pruned first among equal scores;
        None = oldest (lowest id) first.
    """
    scores = np.asarray(scores, dtype=np.float64)
    if scores.shape != (len(node_ids),):
        raise ValueError(f"pruner returned {scores.shape} scores for {len(node_ids)} nodes")
    if not np.all(np.isfinite(scores)):
        raise ValueError("pruner returned non-finite retention scores (NaN or inf)")
    if count not in (FLOOR, LARGEST_REMAINDER):
        raise ValueError(f"patch count takes {FLOOR} or {LARGEST_REMAINDER}, got {count!r}")
    if budget <= 0 or len(node_ids) == 0:
        return np.empty(0, dtype=np.int64)
    per_row = int(math.ceil(map_size / patch_size))
    patch = patch_of(node_xy, patch_size, per_row)
    counts = np.bincount(patch, minlength=per_row * per_row)
    if count == FLOOR:
        shares = floor_shares(counts, growth, alive, prune_frac)
    else:
        shares = patch_shares(counts, budget)
    ties = np.zeros(len(node_ids), dtype=np.int64) if tie_key is None else np.asarray(tie_key)
    if ties.shape != (len(node_ids),):
        raise ValueError(f"tie key has shape {ties.shape} for {len(node_ids)} nodes")
    return _lowest_per_patch(patch, counts, shares, scores, ties, np.asarray(node_ids, dtype=np.int64))


@njit(cache=True, inline="always")
def _before(a, b, scores, ties, ids):
    """Whether node ``a`` goes before node ``b``: lower score, then lower tie key, then lower id."""
    if scores[a] != scores[b]:
        return scores[a] < scores[b]
    if ties[a] != ties[b]:
        return ties[a] < ties[b]
    return ids[a] < ids[b]


@njit(cache=True)
def _lowest_per_patch(patch, counts, shares, scores, ties, ids):
    """int64[k] ascending: the ids of each patch's ``shares[p]`` first nodes in the order of
    :func:`_before`. The nodes are bucketed by patch (a counting sort by ``counts``, the nodes
    per patch); in a patch with a share the first ``s`` are kept in a sorted list of ``s`` (one
    pass, O(n_p * s)); patches without a share are skipped."""
    n = patch.shape[0]
    start = np.zeros(shares.shape[0] + 1, dtype=np.int64)
    start[1:] = np.cumsum(counts)
    fill = start[:-1].copy()
    members = np.empty(n, dtype=np.int64)
    for i in range(n):
        members[fill[patch[i]]] = i
        fill[patch[i]] += 1
    out = np.empty(n, dtype=np.int64)
    taken = 0
    for p in range(shares.shape[0]):
        s = min(shares[p], start[p + 1] - start[p])
        if s <= 0:
            continue
        kept = 0  # out[taken : taken + kept] holds the first `kept` so far, in order
        for j in range(start[p], start[p + 1]):
            i = members[j]
            if kept == s and not _before(i, out[taken + s - 1], scores, ties, ids):
                continue
            k = min(kept, s - 1)  # insert i at its place, dropping the last when full
            while k > 0 and _before(i, out[taken + k - 1], scores, ties, ids):
                out[taken + k] = out[taken + k - 1]
                k -= 1
            out[taken + k] = i
            kept = min(kept + 1, s)
        taken += s
    return np.sort(ids[out[:taken]])
