from __future__ import annotations

import math

import numpy as np
from conftest import grown_tree, known_world, sensed_world
from hypothesis import given, settings
from hypothesis import strategies as st
from naive import brute_nearest_d2, check_tree, pix

from graphsparse_cli.explore import rrt
from graphsparse_cli.sim.knownmap import NEAR_EXPLORED, NEAR_OBSTACLE, mark_obstacle
from graphsparse_cli.sim.rng import make_state
from graphsparse_cli.sim.world import make_world

_, DENSE_KM = known_world(0, "dense")
DENSE_START = make_world(0).start


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(1, 3000),
    seed=st.integers(0, 2**32),
    cell=st.sampled_from([1, 3, 5, 17, 250]),
    kill=st.floats(0.0, 0.9),
    queries=st.lists(st.tuples(st.floats(-20, 270), st.floats(-20, 270)), min_size=1, max_size=40),
)
def test_nearest_equals_brute_force(n, seed, cell, kill, queries):
    tree = grown_tree(DENSE_KM, DENSE_START, n, seed, cell)
    rng = np.random.default_rng(seed)
    for i in rng.permutation(np.arange(1, tree.n_total))[: int(kill * (tree.n_total - 1))]:
        rrt.delete_node(tree, int(i))
    for qx, qy in queries:
        i = rrt.nearest(tree, qx, qy)
        assert tree.alive[i]
        d2 = (tree.xy[i, 0] - qx) ** 2 + (tree.xy[i, 1] - qy) ** 2
        assert math.isclose(d2, brute_nearest_d2(tree, qx, qy), rel_tol=0, abs_tol=1e-9)


@settings(max_examples=25, deadline=None)
@given(
    ops=st.lists(
        st.tuples(st.sampled_from(["grow", "delete", "path"]), st.integers(1, 200), st.integers(0, 10**6)),
        min_size=1,
        max_size=25,
    ),
    seed=st.integers(0, 1000),
)
def test_tree_stays_a_tree_under_growth_and_deletion(ops, seed):
    tree = grown_tree(DENSE_KM, DENSE_START, 1, seed)
    rng = make_state(np.random.SeedSequence(seed))
    for op, k, pick in ops:
        if op == "grow":
            tree = rrt.reserve(tree, k)
            rrt.grow(tree, DENSE_KM.flags, rng, k, 1.0, 1000)
        else:
            ids = tree.alive_ids()
            if len(ids) < 2:
                continue
            if op == "delete":
                for j in range(min(k, len(ids) - 1)):
                    victims = tree.alive_ids()[1:]
                    rrt.delete_node(tree, int(victims[(pick + j) % len(victims)]))
            else:
                a, b = int(ids[pick % len(ids)]), int(ids[(pick // 7) % len(ids)])
                n = rrt.tree_path(tree, a, b, tree.work)
                path = tree.work[:n]
                assert path[0] == a and path[-1] == b and len(set(path.tolist())) == n
                for u, v in zip(path[:-1], path[1:]):  # consecutive path nodes share an edge
                    assert tree.parent[u] == v or tree.parent[v] == u
        check_tree(tree)


def test_growth_obeys_the_acceptance_rules():
    world, km = sensed_world(5)
    tree = grown_tree(km, world.start, 2000, 1)
    ids = tree.alive_ids()[1:]
    assert tree.n_alive == 2001
    for i in ids:
        f = km.flags[pix(tree.xy[i, 1]), pix(tree.xy[i, 0])]
        assert not f & NEAR_OBSTACLE and f & NEAR_EXPLORED
        p = tree.parent[i]
        assert math.isclose(math.dist(tree.xy[i], tree.xy[p]), 1.0)


def test_invalidation_removes_every_violating_node_and_keeps_a_tree():
    world, km = sensed_world(2)
    tree = grown_tree(km, world.start, 3000, 4)
    rng = np.random.default_rng(0)
    # Make a patch of obstacles known in the middle of the tree, as a new map update would.
    xy = tree.xy[tree.alive_ids()[1:]]
    for cx, cy in xy[rng.choice(len(xy), 5, replace=False)]:
        for dx in range(-2, 3):
            mark_obstacle(km, pix(cx) + dx, pix(cy))
    before = tree.n_alive
    deleted = rrt.invalidate(tree, km, 5.0)
    assert deleted > 0 and tree.n_alive == before - deleted
    check_tree(tree)
    for i in tree.alive_ids()[1:]:
        assert not rrt.node_invalid(tree, km.flags, i)
    assert rrt.invalidate(tree, km, 5.0) == 0  # nothing left to do


def test_root_is_never_deleted_by_invalidation():
    world, km = sensed_world(1)
    tree = grown_tree(km, world.start, 200, 0)
    sx, sy = (pix(v) for v in world.start)
    mark_obstacle(km, sx + 1, sy)  # root now violates the clearance
    rrt.invalidate(tree, km, 5.0)
    assert tree.alive[rrt.ROOT]
    check_tree(tree)


def test_frontier_selection_prefers_the_newest_visible_node():
    world, km = sensed_world(3)
    tree = grown_tree(km, world.start, 1500, 2)
    rx, ry = world.start
    best = rrt.newest_visible_frontier(tree, km.flags, rx, ry)
    frontier = [i for i in tree.alive_ids() if rrt.is_frontier(tree, km.flags, i)]
    visible = [
        i for i in frontier
        if not rrt.segment_blocked(km.flags, rx, ry, tree.xy[i, 0], tree.xy[i, 1])
        and (pix(tree.xy[i, 0]), pix(tree.xy[i, 1])) != (pix(rx), pix(ry))
    ]
    assert best == (max(visible) if visible else rrt.NONE)
    # the stack still holds every frontier node after its lazy compaction
    stack = set(tree.frontier_stack[: tree.meta[rrt.M_STACK]].tolist())
    assert set(frontier) <= stack
    near = rrt.nearest_frontier(tree, km.flags, rx, ry)
    if frontier:
        d = [math.dist(tree.xy[i], (rx, ry)) for i in frontier if (pix(tree.xy[i, 0]), pix(tree.xy[i, 1])) != (pix(rx), pix(ry))]
        assert math.isclose(math.dist(tree.xy[near], (rx, ry)), min(d))
