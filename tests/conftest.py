from __future__ import annotations

import numpy as np
import pytest

from graphsparse_cli.config import PROFILES, SimConfig, make_sim_config
from graphsparse_cli.explore.growth import grow, new_tree
from graphsparse_cli.explore.tree import Tree, reserve
from graphsparse_cli.sim.knownmap import C_NEW_OBSTACLES, new_known_map
from graphsparse_cli.sim.rng import make_state
from graphsparse_cli.sim.sensing import mark_free, mark_obstacle, sense
from graphsparse_cli.sim.world import make_world

CLEAN = PROFILES["clean"]
PAPER = PROFILES["paper"]
#: The kernel oracle tests run under both profiles (the rules change the disks, clearance,
#: bounds and invalidation that the oracles recompute).
BOTH = pytest.mark.parametrize("rules", [PAPER, CLEAN], ids=["paper", "clean"])


def known_world(seed: int = 0, density: str = "moderate", rules=CLEAN):
    """A world whose every pixel is known: (world, known map)."""
    world = make_world(seed, make_sim_config(density).world, rules)
    km = new_known_map(world.obstacles, rules=rules)
    h, w = world.obstacles.shape
    for y in range(h):
        for x in range(w):
            if world.obstacles[y, x]:
                mark_obstacle(km, x, y)
            else:
                mark_free(km, x, y)
    km.counters[C_NEW_OBSTACLES] = 0
    return world, km


@pytest.fixture(scope="session")
def dense_known():
    return known_world(0, "dense")


def sensed_world(seed: int, density: str = "moderate", rules=CLEAN):
    """A world and its known map after one sensing from the start: (world, known map)."""
    world = make_world(seed, make_sim_config(density).world, rules)
    km = new_known_map(world.obstacles, rules=rules)
    sense(km, *world.start, world.heading)
    return world, km


def grown_tree(km, start, n: int, seed: int = 0, cell_size: int = 5, rules=CLEAN) -> Tree:
    h, w = km.flags.shape
    tree = new_tree(start, w, h, cell_size, 64, authors_bounds=rules.bounds == "authors")
    rng = make_state(np.random.SeedSequence(seed))
    # in chunks of 50, as the explorer grows: reserve(k) gives every grid cell room for k more
    # nodes, so one reserve(6000) on 1 px cells would allocate 62,500 x 8,192 slots (10 GB)
    for k in [50] * (n // 50) + [n % 50]:
        tree = reserve(tree, k)
        grow(tree, km.flags, rng, k, 1.0, 1000)
    return tree


@pytest.fixture
def sim_config() -> SimConfig:
    return make_sim_config("dense", 30)


#: The test files that drive the Numba kernels; ``-m kernels`` selects them, and the README's
#: test command reruns them under ``NUMBA_BOUNDSCHECK=1`` (Numba does not bounds-check otherwise).
KERNEL_FILES = {
    "test_rrt.py", "test_sensing.py", "test_explorer.py", "test_world.py", "test_episode.py",
    "test_paper_world.py", "test_paper_explorer.py", "test_paper_episode.py", "test_paper_pruning.py",
    "test_rule_combinations.py", "test_prune.py", "test_frontier_state.py", "test_boundscheck.py", "test_node_head.py",
}  # fmt: skip


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in KERNEL_FILES:
            item.add_marker(pytest.mark.kernels)
