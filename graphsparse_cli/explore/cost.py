"""A cost model of the authors' explorer step, to emulate their 30 s timeout (docs/rules.md §5, issue 9).

Their step (``rrt_fast::RrtInc::step``) ends the episode when it has run more than 30 s, or when
the episode's finished steps add up to more than 30 whole seconds (each step's time truncated to
whole seconds). We cannot time their Rust code here, so the model counts the work of their loops
in our step and prices it. Every constant is OUR GUESS of their per-operation cost on one core,
documented, never fitted to Table I:

- nearest node: a scan of every node of their hash map per growth try (``util::closest``,
  two ``powf`` and a ``sqrt`` each): ``NEAREST_NS`` per node and try;
- invalidation: two passes per step over every node, each allocating a disk and a width-2 line
  (``update_knowledge``): ``INVALIDATE_NS`` per node and pass;
- frontier list: one pass over every node per search (``update_frontiers``): ``FRONTIER_NS``
  per node and search;
- a node their growth cannot place: their generator replays the same 500 samples after every
  500 tries (seeded reseed), so a node that needs more never succeeds and costs their 10 s
  per-node stop: ``STALL_S`` per growth failure, with the try bound set to ``STALL_TRIES``.

The model ignores line-of-sight checks and simulator commands (rendering, sensing), so it is a
lower bound of their time up to the guessed constants.
"""

from __future__ import annotations

import math

NEAREST_NS = 30.0
INVALIDATE_NS = 500.0
FRONTIER_NS = 50.0
STALL_S = 10.0
STALL_TRIES = 500
STEP_LIMIT_S = 30.0  # their TIMEOUT: a step over it, or an episode's whole seconds over it


def step_cost_s(nodes: int, tries: int, searches: int, failures: int) -> float:
    """Modelled seconds of one of their explorer steps with ``nodes`` alive nodes, ``tries``
    growth tries, ``searches`` destination searches (1 + growth attempts) and ``failures``
    nodes their growth could not place."""
    ns = nodes * (NEAREST_NS * tries + 2 * INVALIDATE_NS + FRONTIER_NS * searches)
    return ns * 1e-9 + STALL_S * failures


def times_out(step_s: float, whole_seconds_so_far: int) -> bool:
    """Their rule: a step over 30 s, or more than 30 whole seconds summed over the episode."""
    return step_s > STEP_LIMIT_S or whole_seconds_so_far + math.floor(step_s) > STEP_LIMIT_S
