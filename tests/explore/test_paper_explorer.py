"""The paper rules of docs/rules.md §1-5 for the explorer: travel, subtree deletion and
invalidation, the candidate order and the authors' fallback path, checked against independent
references (tests/paper_refs.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from paper_refs import CLEAN, PAPER, SIZE, _record_dests, descendants, free_map, robot_at

from graphsparse_cli.config import PROFILES, Rules, make_sim_config
from graphsparse_cli.episode import run_episode
from graphsparse_cli.experiments.results import TIMING_COLUMNS
from graphsparse_cli.explore.deletion import delete_subtree, invalidate
from graphsparse_cli.explore.explorer import Explorer
from graphsparse_cli.explore.frontiers import hash_priority, hashed_visible_frontier, newest_visible_frontier
from graphsparse_cli.explore.growth import add_node, grow, new_tree
from graphsparse_cli.explore.paths import tree_path
from graphsparse_cli.explore.spatial_index import alive_nodes, nearest
from graphsparse_cli.explore.travel import BLOCKED, R_COLLISIONS, R_DISTANCE, R_HEADING, R_X, R_Y, WEDGED, travel_authors
from graphsparse_cli.explore.tree import NONE, ROOT, reserve
from graphsparse_cli.prune.base import RandomPruner
from graphsparse_cli.sim.collision import corridor_blocked
from graphsparse_cli.sim.geometry import authors_line_blocked, pixel_of
from graphsparse_cli.sim.knownmap import NEAR_FREE, OBSTACLE_KNOWN, new_known_map
from graphsparse_cli.sim.rng import make_state
from graphsparse_cli.sim.sensing import mark_free, mark_obstacle
from graphsparse_cli.sim.world import make_world

# --- 6. travel -----------------------------------------------------------------------------------


@pytest.mark.parametrize("r", [4, 10, 20])
def test_authors_travel_in_free_space_goes_about_three_times_the_distance(r):
    km = free_map()
    robot = robot_at(100.0, 100.0)
    outcome = travel_authors(km, robot, 100.0, 100.0, 100.0 + r, 100.0, True)
    assert outcome != WEDGED
    assert 2.5 * r <= robot[R_DISTANCE] <= 3.5 * r
    assert robot[R_X] == pytest.approx(100.0 + 3 * r, abs=1.0) and robot[R_Y] == pytest.approx(100.0, abs=1e-9)
    assert robot[R_COLLISIONS] == 0 and robot[R_HEADING] == pytest.approx(0.0)
    assert km.coverage > 0, "senses on the way"


def test_authors_travel_diagonal_overshoots_along_the_line():
    km = free_map()
    robot = robot_at(100.0, 100.0)
    travel_authors(km, robot, 100.0, 100.0, 106.0, 108.0, True)  # r = 10
    assert robot[R_DISTANCE] == pytest.approx(30.0)
    assert robot[R_X] == pytest.approx(118.0) and robot[R_Y] == pytest.approx(124.0)


def test_authors_travel_wiggles_around_a_wall_then_stops_on_the_blocked_line():
    obstacles = np.zeros((SIZE, SIZE), dtype=np.uint8)
    obstacles[80:121, 102:104] = 1  # a vertical wall 2 px ahead on +x
    km = free_map(obstacles=obstacles)
    robot = robot_at(100.0, 100.0)
    outcome = travel_authors(km, robot, 100.0, 100.0, 110.0, 100.0, True)
    assert robot[R_COLLISIONS] > 0, "steps onto the wall are undone and counted"
    assert robot[R_X] < 102.0, "never entered the wall"
    # the retries turn by +15, +30, ... deg (toward +y here); +75 deg gets one step, then +90 deg
    # (along the wall) gets the full try from where +75 stopped: (101.26, 100.97) -> y + 3
    assert robot[R_X] == pytest.approx(101.0 + math.cos(math.radians(75)))
    assert robot[R_Y] == pytest.approx(100.0 + math.sin(math.radians(75)) + 3.0), "a retry at another angle moved it"
    assert robot[R_DISTANCE] > 1.5
    # after a retried angle the line to the target is re-checked; the wall is known by now
    assert outcome == BLOCKED
    assert authors_line_blocked(km.flags, OBSTACLE_KNOWN, int(robot[R_X]), int(robot[R_Y]), 110, 100, True)


def test_authors_travel_boxed_in_is_wedged():
    obstacles = np.ones((SIZE, SIZE), dtype=np.uint8)
    obstacles[100, 100] = 0  # a one-pixel pocket: every unit step lands on an obstacle pixel
    km = free_map(obstacles=obstacles)
    robot = robot_at(100.0, 100.0)
    assert travel_authors(km, robot, 100.0, 100.0, 110.0, 100.0, True) == WEDGED
    assert (robot[R_X], robot[R_Y]) == (100.0, 100.0) and robot[R_DISTANCE] == 0.0
    assert robot[R_COLLISIONS] == 24 * 3, "every step of every one of the 24 angles was tried"


def test_authors_travel_a_pocket_that_allows_2_px_counts_as_moving():
    """The wiggle test is per try: > 1.5 px in either axis is a move, even inside a 3 x 3 pocket."""
    obstacles = np.ones((SIZE, SIZE), dtype=np.uint8)
    obstacles[99:102, 99:102] = 0
    km = free_map(obstacles=obstacles)
    robot = robot_at(100.0, 100.0)
    assert travel_authors(km, robot, 100.0, 100.0, 110.0, 100.0, True) != WEDGED
    assert 98.5 <= robot[R_X] <= 101.5 and 98.5 <= robot[R_Y] <= 101.5 and robot[R_DISTANCE] > 1.5


# --- 7. subtree deletion -------------------------------------------------------------------------


def _random_tree(n: int, seed: int):
    rng = np.random.default_rng(seed)
    flags = np.zeros((SIZE, SIZE), dtype=np.uint8)
    tree = new_tree((125.0, 125.0), SIZE, SIZE, 5, 16)
    tree = reserve(tree, n)
    for i in range(1, n):
        p = int(rng.integers(0, i))
        x, y = rng.uniform(5, 245, size=2)
        assert add_node(tree, flags, x, y, p) == i
    return tree


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_delete_subtree_removes_exactly_the_subtree(seed):
    n = 60
    tree = _random_tree(n, seed)
    parent = tree.parent[:n].copy()
    # a middle node: neither the root nor a leaf
    inner = [i for i in range(1, n) if (parent == i).any() and descendants(parent, n, i) != {i}]
    node = inner[len(inner) // 2]
    gone = descendants(parent, n, node)
    assert 1 < len(gone) < n - 1
    deleted = delete_subtree(tree, node)
    assert deleted == len(gone)
    assert set(tree.alive_ids().tolist()) == set(range(n)) - gone
    assert tree.n_alive == n - len(gone) == int(tree.alive[:n].sum()) == int(tree.cell_count.sum())
    # the rest keep their parents; the grid index holds only alive nodes
    for i in set(range(n)) - gone:
        assert tree.parent[i] == parent[i]
    out = np.empty(tree.capacity, dtype=np.int32)
    k = alive_nodes(tree, out)
    assert sorted(out[:k].tolist()) == sorted(set(range(n)) - gone)
    # the node's old parent lost it from its child list
    kids = []
    c = tree.first_child[parent[node]]
    while c != NONE:
        kids.append(int(c))
        c = tree.next_sibling[c]
    assert node not in kids and sorted(kids) == sorted(int(i) for i in np.flatnonzero(parent == parent[node]) if i != node)
    for q in rng_points(seed):
        assert nearest(tree, *q) not in gone


def rng_points(seed: int):
    return [tuple(p) for p in np.random.default_rng(100 + seed).uniform(0, SIZE, size=(20, 2))]


def _branch_tree(km):
    """root (50, 50) -> east branch every 2 px along y = 50, x = 52 .. 70; the node at (60, 50) has
    a child 10 px south (60, 60) with two children further south; a south branch from the root."""
    tree = new_tree((50.0, 50.0), SIZE, SIZE, 5, 64)
    tree = reserve(tree, 40)
    flags = km.flags
    ids = {}
    p = ROOT
    for x in range(52, 72, 2):
        p = ids[(x, 50)] = int(add_node(tree, flags, float(x), 50.0, p))
    side = ids[(60, 60)] = int(add_node(tree, flags, 60.0, 60.0, ids[(60, 50)]))
    ids[(60, 62)] = int(add_node(tree, flags, 60.0, 62.0, side))
    ids[(62, 62)] = int(add_node(tree, flags, 62.0, 62.0, side))
    p = ROOT
    for y in range(52, 70, 2):
        p = ids[(50, y)] = int(add_node(tree, flags, 50.0, float(y), p))
    return tree, ids


def test_paper_invalidation_deletes_the_invalid_node_with_its_whole_subtree():
    km = free_map()
    tree, ids = _branch_tree(km)
    n = tree.n_total
    bad = ids[(60, 50)]
    expected_gone = descendants(tree.parent[:n].copy(), n, bad)
    assert {ids[(60, 60)], ids[(62, 62)], ids[(70, 50)]} <= expected_gone
    mark_obstacle(km, 61, 50)  # within the 2 px clearance of (60, 50) only
    deleted = invalidate(tree, km, 2.0, True)
    assert deleted == len(expected_gone)
    assert set(tree.alive_ids().tolist()) == set(range(n)) - expected_gone
    assert tree.n_alive == n - len(expected_gone)


def test_clean_invalidation_reparents_the_valid_children_instead():
    km = free_map(CLEAN)
    tree, ids = _branch_tree(km)
    n = tree.n_total
    mark_obstacle(km, 60, 46)  # within the 5 px clearance of (58, 50), (60, 50), (62, 50) only
    bad = {ids[(58, 50)], ids[(60, 50)], ids[(62, 50)]}
    deleted = invalidate(tree, km, 5.0, False)
    assert deleted == 3
    assert set(tree.alive_ids().tolist()) == set(range(n)) - bad
    # their children move up to the nearest valid ancestor; the grandchildren keep their parent
    assert tree.parent[ids[(60, 60)]] == ids[(56, 50)] and tree.parent[ids[(64, 50)]] == ids[(56, 50)]
    assert tree.parent[ids[(60, 62)]] == ids[(60, 60)]
    # the same obstacle under paper rules (2 px lopsided clearance) deletes nothing
    km_paper = free_map()
    tree_paper, _ = _branch_tree(km_paper)
    mark_obstacle(km_paper, 60, 46)
    assert invalidate(tree_paper, km_paper, 2.0, True) == 0


def test_paper_bounds_never_grow_a_node_onto_a_known_obstacle_at_the_right_border():
    """The authors' bounds accept nodes with 0 < x < 250; a node at x = 249.6 lies on pixel 249
    (truncation), or on pixel 250 outside the map (rounding). Either way a node 0.6 px from a
    known obstacle is within the 2 px clearance and must be rejected."""
    obstacles = np.zeros((SIZE, SIZE), dtype=np.uint8)
    obstacles[:, SIZE - 1] = 1
    km = new_known_map(obstacles, rules=PAPER)
    for y in range(SIZE):
        for x in range(SIZE - 1):
            mark_free(km, x, y)
        mark_obstacle(km, SIZE - 1, y)
    tree = new_tree((248.7, 125.0), SIZE, SIZE, 5, 64, authors_bounds=True)
    tree = reserve(tree, 20)
    grow(tree, km.flags, make_state(np.random.SeedSequence(1)), 20, 1.0, 1000, True)
    xy = tree.xy[1 : tree.n_total]
    on_obstacle = [(x, y) for x, y in xy if km.flags[int(y), int(x)] & OBSTACLE_KNOWN]
    assert on_obstacle == [], f"{len(on_obstacle)} nodes grown on known obstacle pixels, e.g. {on_obstacle[:2]}"


# --- 8. candidate order --------------------------------------------------------------------------


def test_hash_priority_is_a_fixed_order_per_salt():
    ids = range(200)
    a = [int(hash_priority(i, np.uint64(12345))) for i in ids]
    b = [int(hash_priority(i, np.uint64(12345))) for i in ids]
    c = [int(hash_priority(i, np.uint64(777))) for i in ids]
    assert a == b
    order_a, order_c = np.argsort(a), np.argsort(c)
    assert not np.array_equal(order_a, order_c)
    assert not np.array_equal(order_a, np.arange(200)) and not np.array_equal(order_a, np.arange(200)[::-1])
    assert len(set(a)) == 200, "distinct priorities: a strict order"
    # the order is far from the newest-first order (rank correlation near zero)
    assert abs(np.corrcoef(np.argsort(order_a), np.arange(200))[0, 1]) < 0.3


def test_hashed_search_takes_the_first_clear_unvisited_candidate_in_hash_order():
    km = free_map()
    tree = new_tree((50.0, 50.0), SIZE, SIZE, 5, 64)
    tree = reserve(tree, 16)
    ring = []
    for k in range(8):  # 8 nodes on a circle of 15 px around the robot; no pixel is observed yet,
        a = k * math.pi / 4  # so every node is a frontier node
        ring.append(int(add_node(tree, km.flags, 50 + 15 * math.cos(a), 50 + 15 * math.sin(a), ROOT)))
    salt = np.uint64(42)
    order = sorted(ring, key=lambda i: int(hash_priority(i, salt)))
    assert order != ring and order != ring[::-1]

    def search(robot_node=ROOT):
        return int(hashed_visible_frontier(tree, km.flags, km.mode, 50.0, 50.0, robot_node, True, salt))

    assert search() == order[0]
    # a known obstacle halfway to the first one blocks its corridor: the next one is taken
    mx, my = tree.xy[order[0]]
    mark_obstacle(km, pixel_of((50 + mx) / 2), pixel_of((50 + my) / 2))
    assert search() == order[1]
    tree.visited[order[1]] = 1
    assert search() == order[2]
    assert search(robot_node=order[2]) == order[3]
    # the newest-first order of the clean rules ignores the salt
    newest = int(newest_visible_frontier(tree, km.flags, km.mode, 50.0, 50.0, ROOT, False))
    assert newest == max(i for i in ring if i != order[0])


def test_same_seed_same_destinations_and_rows(monkeypatch):
    log = _record_dests(monkeypatch)
    config = make_sim_config("dense", moves=20)
    row_a = run_episode(config, RandomPruner(), 3).row
    dests_a = [d for _, d, _, _ in log]
    log.clear()
    row_b = run_episode(config, RandomPruner(), 3).row
    dests_b = [d for _, d, _, _ in log]
    assert len(dests_a) >= 3 and dests_a == dests_b
    assert {k: v for k, v in row_a.items() if k not in TIMING_COLUMNS} == {
        k: v for k, v in row_b.items() if k not in TIMING_COLUMNS
    }


def test_first_destination_is_the_first_candidate_in_hash_order():
    """Independent reference: the alive frontier candidates with a clear corridor, sorted by
    their hash priority; the search returns the first."""
    config = make_sim_config("dense", moves=20)
    world = make_world(0, config.world, config.rules)
    firsts, sets = [], []
    for salt in (np.uint64(1), np.uint64(2**40 + 17), None):
        ex = Explorer(world, config)
        if salt is not None:
            ex.salt = salt
        ex.invalidate()
        ex.grow(50, check_reach=False)
        ex._reanchor()
        fx, fy = ex._origin()
        flags = ex.km.flags
        tree = ex.tree
        rpx, rpy = pixel_of(fx), pixel_of(fy)
        cands = []
        for i in tree.alive_ids():
            x, y = tree.xy[i]
            if flags[pixel_of(y), pixel_of(x)] & NEAR_FREE or i == ex.node or tree.visited[i]:
                continue
            if (pixel_of(x), pixel_of(y)) == (rpx, rpy):
                continue
            if corridor_blocked(flags, ex.km.mode, fx, fy, x, y):
                continue
            cands.append(int(i))
        cands.sort(key=lambda i: int(hash_priority(i, ex.salt)))
        got = ex._search(fx, fy, ex.node)
        assert got == (cands[0] if cands else NONE)
        assert len(cands) > 1, "the first step has several candidates (the check is not vacuous)"
        firsts.append(got)
        sets.append(sorted(cands))
        # a visited node is skipped: the next one in the hash order is taken
        tree.visited[cands[0]] = 1
        assert ex._search(fx, fy, ex.node) == cands[1]
    assert sets[0] == sets[1] == sets[2], "the salt changes only the order"
    assert len(set(firsts)) > 1, "another salt, another first candidate"


def test_another_salt_changes_the_destinations(monkeypatch):
    log = _record_dests(monkeypatch)
    config = make_sim_config("dense", moves=20)
    world = make_world(0, config.world, config.rules)
    runs = []
    for salt in (None, np.uint64(99991)):
        ex = Explorer(world, config)
        if salt is not None:
            ex.salt = salt
        log.clear()
        for _ in range(4):
            ex.step()
        runs.append([d for _, d, _, _ in log])
    assert runs[0] != runs[1]


# --- the authors' fallback path ---------------------------------------------------------------


def _chain_tree(points_parents):
    tree = new_tree((10.0, 10.0), 250, 250, 5, 64)
    tree = reserve(tree, len(points_parents))
    flags = np.zeros((250, 250), dtype=np.uint8)
    ids = [add_node(tree, flags, float(x), float(y), p) for (x, y), p in points_parents]
    return tree, ids


def test_authors_fallback_path_runs_through_the_root_not_the_lca():
    from graphsparse_cli.explore.paths import authors_fallback_path

    # root (10, 10) -> a (40, 10) -> b (70, 10) -> c (100, 10); a -> d (40, 40) -> e (40, 70)
    tree, (a, b, c, d, e) = _chain_tree([((40, 10), 0), ((70, 10), 1), ((100, 10), 2), ((40, 40), 1), ((40, 70), 4)])
    km = new_known_map(np.zeros((250, 250), dtype=np.uint8), rules=Rules())
    out = np.zeros(2 * tree.capacity, dtype=np.int32)
    n = authors_fallback_path(tree, km.flags, km.mode, c, e, out)
    # nothing blocks a line of sight: each half path keeps only its end and the root, so the
    # two are joined at the root although the lowest common ancestor is a
    assert out[:n].tolist() == [c, ROOT, e]
    n_lca = tree_path(tree, c, e, out)
    assert out[:n_lca].tolist() == [c, b, a, d, e]
    # a known wall between the root and both c and e (but not between them and a): both half
    # paths keep a, where their sight line breaks, so they are joined there, not at the root
    for y in range(0, 40):
        mark_obstacle(km, 25, y)
    n = authors_fallback_path(tree, km.flags, km.mode, c, e, out)
    assert out[:n].tolist() == [c, a, e]


def test_fallback_path_is_a_rule_field():
    assert Rules().fallback_path == "authors" and PROFILES["clean"].fallback_path == "lca"
