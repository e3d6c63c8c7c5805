from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import BOTH, CLEAN, PAPER, grown_tree, known_world, sensed_world
from hypothesis import given, settings
from hypothesis import strategies as st
from naive import brute_nearest_d2, check_tree, pix, visible_frontier

from graphsparse_cli.explore.deletion import delete_node, invalidate, node_invalid
from graphsparse_cli.explore.frontiers import is_frontier, nearest_frontier, newest_visible_frontier
from graphsparse_cli.explore.growth import add_node, grow, new_tree
from graphsparse_cli.explore.paths import tree_path
from graphsparse_cli.explore.spatial_index import _nearest, nearest
from graphsparse_cli.explore.tree import (
    M_GRID,
    M_GROWTH_FAILURES,
    M_LEVELS,
    M_STACK,
    M_TRIES,
    NO_HINT,
    NONE,
    P_CELL,
    ROOT,
    Tree,
    reserve,
)
from graphsparse_cli.sim.collision import corridor_blocked
from graphsparse_cli.sim.knownmap import NEAR_EXPLORED, NEAR_OBSTACLE, new_known_map
from graphsparse_cli.sim.rng import make_state
from graphsparse_cli.sim.sensing import mark_free, mark_obstacle, sense
from graphsparse_cli.sim.world import make_world

# The dense world known whole, under each profile's map rules: (known map, start, rules).
DENSE = {r.label(): (known_world(0, "dense", r)[1], make_world(0, rules=r).start, r) for r in (PAPER, CLEAN)}


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(1, 3000),
    seed=st.integers(0, 2**32),
    cell=st.sampled_from([1, 3, 5, 17, 250]),
    kill=st.floats(0.0, 0.9),
    queries=st.lists(st.tuples(st.floats(-20, 270), st.floats(-20, 270)), min_size=1, max_size=40),
    profile=st.sampled_from(sorted(DENSE)),
)
def test_nearest_equals_brute_force(n, seed, cell, kill, queries, profile):
    km, start, rules = DENSE[profile]
    tree = grown_tree(km, start, n, seed, cell, rules)
    rng = np.random.default_rng(seed)
    for i in rng.permutation(np.arange(1, tree.n_total))[: int(kill * (tree.n_total - 1))]:
        delete_node(tree, int(i))
    for qx, qy in queries:
        i = nearest(tree, qx, qy)
        assert tree.alive[i]
        d2 = (tree.xy[i, 0] - qx) ** 2 + (tree.xy[i, 1] - qy) ** 2
        assert math.isclose(d2, brute_nearest_d2(tree, qx, qy), rel_tol=0, abs_tol=1e-9)


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(1, 3000),
    seed=st.integers(0, 2**32),
    cell=st.sampled_from([1, 5, 17]),
    kill=st.floats(0.0, 0.9),
    queries=st.lists(st.tuples(st.floats(-20, 270), st.floats(-20, 270)), min_size=1, max_size=40),
)
def test_nearest_from_any_alive_start_is_the_same_node(n, seed, cell, kill, queries):
    """grow's hint: starting the search from any alive node changes nothing, ties included."""
    km, start, rules = DENSE[PAPER.label()]
    tree = grown_tree(km, start, n, seed, cell, rules)
    rng = np.random.default_rng(seed)
    for i in rng.permutation(np.arange(1, tree.n_total))[: int(kill * (tree.n_total - 1))]:
        delete_node(tree, int(i))
    alive = tree.alive_ids()
    g, levels, cs = tree.meta[M_GRID], tree.meta[M_LEVELS], tree.params[P_CELL]
    arrays = (tree.cell_count, tree.cell_ids, tree.cell_xy, tree.pyramid, tree.search, g, levels, cs)
    for qx, qy in queries:
        plain = nearest(tree, qx, qy)
        for s in [*rng.choice(alive, size=min(5, len(alive)), replace=False), plain]:  # the answer itself too
            d2 = (tree.xy[s, 0] - qx) ** 2 + (tree.xy[s, 1] - qy) ** 2
            assert _nearest(*arrays, qx, qy, int(s), d2) == plain


@pytest.mark.parametrize("profile", [PAPER, CLEAN], ids=lambda r: r.label())
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_grow_with_search_hints_grows_the_same_tree_as_without(profile, seed):
    """The same seeded tree with and without hints (a tree saved before them has none), through
    rounds of growth and deletion that leave hints pointing at dead and far nodes."""
    world, km = known_world(seed, "dense", profile)
    authors = profile.bounds == "authors"
    trees = [new_tree(world.start, 250, 250, 5, 64, authors_bounds=authors) for _ in range(2)]
    trees[1] = trees[1]._replace(hint=NO_HINT)
    rngs = [make_state(np.random.SeedSequence(seed)), make_state(np.random.SeedSequence(seed))]
    kill = np.random.default_rng(seed)
    for _ in range(12):
        trees = [reserve(t, 100) for t in trees]
        fails = [grow(t, km.flags, r, 100, 1.0, 1000) for t, r in zip(trees, rngs)]
        assert fails[0] == fails[1]
        ids = trees[0].alive_ids()[1:]
        for i in kill.permutation(ids)[: len(ids) // 2]:
            for t in trees:
                delete_node(t, int(i))
    a, b = trees
    assert a.hint.shape[0] > 0 and (a.hint != NONE).any() and b.hint.shape[0] == 0
    for name in Tree._fields:
        if name != "hint":
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(rngs[0], rngs[1])


def test_a_tree_pickled_before_hints_loads_without_them():
    import pickle

    world, km = known_world(0, "dense", PAPER)
    tree = grown_tree(km, world.start, 300, 0, 5, PAPER)
    old = pickle.dumps(tuple(tree)[: len(Tree._fields) - 1])  # the fields a tree had before
    loaded = Tree(*pickle.loads(old))
    assert loaded.hint is NO_HINT
    loaded = reserve(loaded, 50)
    assert grow(loaded, km.flags, make_state(np.random.SeedSequence(1)), 50, 1.0, 1000) == 0
    assert NO_HINT.shape == (0,)  # never written
    check_tree(loaded)


@settings(max_examples=25, deadline=None)
@given(
    ops=st.lists(
        st.tuples(st.sampled_from(["grow", "delete", "path"]), st.integers(1, 200), st.integers(0, 10**6)),
        min_size=1,
        max_size=25,
    ),
    seed=st.integers(0, 1000),
    profile=st.sampled_from(sorted(DENSE)),
)
def test_tree_stays_a_tree_under_growth_and_deletion(ops, seed, profile):
    km, start, rules = DENSE[profile]
    tree = grown_tree(km, start, 1, seed, rules=rules)
    rng = make_state(np.random.SeedSequence(seed))
    for op, k, pick in ops:
        if op == "grow":
            tree = reserve(tree, k)
            grow(tree, km.flags, rng, k, 1.0, 1000)
        else:
            ids = tree.alive_ids()
            if len(ids) < 2:
                continue
            if op == "delete":
                for j in range(min(k, len(ids) - 1)):
                    victims = tree.alive_ids()[1:]
                    delete_node(tree, int(victims[(pick + j) % len(victims)]))
            else:
                a, b = int(ids[pick % len(ids)]), int(ids[(pick // 7) % len(ids)])
                n = tree_path(tree, a, b, tree.path)
                path = tree.path[:n]
                assert path[0] == a and path[-1] == b and len(set(path.tolist())) == n
                for u, v in zip(path[:-1], path[1:]):  # consecutive path nodes share an edge
                    assert tree.parent[u] == v or tree.parent[v] == u
        check_tree(tree)


@BOTH
def test_growth_obeys_the_acceptance_rules(rules):
    world, km = sensed_world(5, rules=rules)
    tree = grown_tree(km, world.start, 2000, 1, rules=rules)
    ids = tree.alive_ids()[1:]
    assert tree.n_alive == 2001
    for i in ids:
        f = km.flags[pix(tree.xy[i, 1]), pix(tree.xy[i, 0])]
        assert not f & NEAR_OBSTACLE and f & NEAR_EXPLORED
        p = tree.parent[i]
        assert math.isclose(math.dist(tree.xy[i], tree.xy[p]), 1.0)


@BOTH
def test_invalidation_removes_every_violating_node_and_keeps_a_tree(rules):
    world, km = sensed_world(2, rules=rules)
    tree = grown_tree(km, world.start, 3000, 4, rules=rules)
    clearance, subtree = float(rules.node_clearance), rules.invalidation == "subtree"
    rng = np.random.default_rng(0)
    # Make a patch of obstacles known in the middle of the tree, as a new map update would.
    xy = tree.xy[tree.alive_ids()[1:]]
    for cx, cy in xy[rng.choice(len(xy), 5, replace=False)]:
        for dx in range(-2, 3):
            mark_obstacle(km, pix(cx) + dx, pix(cy))
    before = tree.n_alive
    deleted = invalidate(tree, km, clearance, subtree)
    assert deleted > 0 and tree.n_alive == before - deleted
    check_tree(tree)
    # the oracle: every node the map makes invalid, found by scanning the whole tree
    for i in tree.alive_ids()[1:]:
        x, y = tree.xy[i]
        assert not km.flags[min(pix(y), 249), min(pix(x), 249)] & NEAR_OBSTACLE
        p = tree.parent[i]
        assert not corridor_blocked(km.flags, km.mode, x, y, tree.xy[p, 0], tree.xy[p, 1])
    assert invalidate(tree, km, clearance, subtree) == 0  # nothing left to do


@BOTH
def test_root_is_never_deleted_by_invalidation(rules):
    world, km = sensed_world(1, rules=rules)
    tree = grown_tree(km, world.start, 200, 0, rules=rules)
    sx, sy = (pix(v) for v in world.start)
    mark_obstacle(km, sx + 1, sy)  # root now violates the clearance
    invalidate(tree, km, float(rules.node_clearance), rules.invalidation == "subtree")
    assert tree.alive[ROOT]
    check_tree(tree)


def test_frontier_selection_prefers_the_newest_visible_node():
    world, km = sensed_world(3)
    tree = grown_tree(km, world.start, 1500, 2)
    rx, ry = world.start
    best = newest_visible_frontier(tree, km.flags, km.mode, rx, ry)
    frontier, visible = visible_frontier(tree, km.flags, rx, ry)
    assert best == (max(visible) if visible else NONE)
    # the stack still holds every frontier node after its lazy compaction
    stack = set(tree.frontier_stack[: tree.meta[M_STACK]].tolist())
    assert set(frontier) <= stack
    near = nearest_frontier(tree, km.flags, rx, ry)
    if frontier:
        d = [math.dist(tree.xy[i], (rx, ry)) for i in frontier if (pix(tree.xy[i, 0]), pix(tree.xy[i, 1])) != (pix(rx), pix(ry))]
        assert math.isclose(math.dist(tree.xy[near], (rx, ry)), min(d))


def _free_known_map():
    km = new_known_map(np.zeros((250, 250), dtype=np.uint8), rules=CLEAN)
    for y in range(250):
        for x in range(250):
            mark_free(km, x, y)
    return km


FREE_KM = _free_known_map()


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**32),
    cell=st.sampled_from([1, 3, 5, 17]),
    queries=st.lists(st.tuples(st.floats(-30, 280), st.floats(-30, 280)), min_size=1, max_size=60),
)
def test_nearest_equals_brute_force_on_trees_that_touch_the_border(seed, cell, queries):
    tree = grown_tree(FREE_KM, (125.0, 125.0), 6000, seed, cell)
    xy = tree.xy[tree.alive_ids()]
    assert xy.min() >= 0.0 and xy.max() <= 249.0  # nodes stay inside the map
    for qx, qy in queries + [(-0.3, 5.0), (249.4, 0.0), (-25.0, -25.0), (260.0, 125.0)]:
        i = nearest(tree, qx, qy)
        d2 = (tree.xy[i, 0] - qx) ** 2 + (tree.xy[i, 1] - qy) ** 2
        assert math.isclose(d2, brute_nearest_d2(tree, qx, qy), rel_tol=0, abs_tol=1e-9)


def test_frontier_stack_compaction_after_the_map_grows():
    world, km = sensed_world(3)
    tree = grown_tree(km, world.start, 1500, 2)
    rng = np.random.default_rng(4)
    ids = tree.alive_ids()
    stale_seen = 0
    for _ in range(8):
        i = int(ids[rng.integers(len(ids))])  # reveal more of the map around a random node
        sense(km, tree.xy[i, 0], tree.xy[i, 1], rng.uniform(0, 2 * np.pi))
        stack = tree.frontier_stack[: tree.meta[M_STACK]].copy()
        stale_seen += sum(not is_frontier(tree, km.flags, j) for j in stack)
        rx, ry = world.start
        best = newest_visible_frontier(tree, km.flags, km.mode, rx, ry)
        frontier, visible = visible_frontier(tree, km.flags, rx, ry)
        assert best == (max(visible) if visible else NONE)
        after = tree.frontier_stack[: tree.meta[M_STACK]]
        assert set(frontier) <= set(after.tolist())  # still a superset of the frontier
        assert np.all(np.diff(after) > 0)  # birth order kept
        assert len(after) <= len(stack)
    assert stale_seen > 0  # the map update made entries stale, so compaction ran


def test_invalidation_catches_long_re_parented_edges():
    violators = 0
    longest = 0.0
    for trial in range(6):
        km = FREE_KM._replace(flags=FREE_KM.flags.copy(), counters=FREE_KM.counters.copy(),
                              new_obstacles=FREE_KM.new_obstacles.copy())
        rng = np.random.default_rng(trial)
        tree = grown_tree(km, (125.0, 125.0), 4000, trial)
        ids = tree.alive_ids()[1:]
        for i in rng.permutation(ids)[: int(0.97 * len(ids))]:  # prune 97 %: long edges
            delete_node(tree, int(i))
        invalidate(tree, km, 5.0, False)
        alive = tree.alive_ids()[1:]
        lengths = np.hypot(*(tree.xy[alive] - tree.xy[tree.parent[alive]]).T)
        longest = max(longest, lengths.max())
        for j in np.argsort(-lengths)[:5]:  # a new obstacle at the middle of the longest edges
            i = alive[j]
            mx, my = (tree.xy[i] + tree.xy[tree.parent[i]]) / 2
            mark_obstacle(km, pix(mx), pix(my))
        invalidate(tree, km, 5.0, False)
        check_tree(tree)
        violators += sum(node_invalid(tree, km.flags, km.mode, i) for i in tree.alive_ids()[1:])
    assert longest > 30 and violators == 0


def test_grow_appends_exactly_like_add_node():
    world, km = sensed_world(8)
    grown = grown_tree(km, world.start, 1200, 5)
    replay = new_tree(world.start, 250, 250, 5, 64)
    replay = reserve(replay, grown.n_total)
    for i in range(1, grown.n_total):
        assert add_node(replay, km.flags, grown.xy[i, 0], grown.xy[i, 1], grown.parent[i]) == i
    for name in Tree._fields:
        a, b = getattr(grown, name), getattr(replay, name)
        if name in ("work", "stamp", "search", "cell_stamp", "hint"):
            continue  # scratch, and grow's search hints (add_node sets none)
        if name in ("cell_ids", "cell_xy"):
            width = min(a.shape[1], b.shape[1])
            a, b = a[:, :width], b[:, :width]
        elif a.ndim and a.shape[0] != b.shape[0]:
            a, b = a[: grown.n_total], b[: grown.n_total]
        if name == "meta":
            a, b = a.copy(), b.copy()
            a[M_GROWTH_FAILURES] = b[M_GROWTH_FAILURES] = 0
            a[M_TRIES] = b[M_TRIES] = 0  # grow counts its tries, add_node has none
        assert np.array_equal(a, b), name
