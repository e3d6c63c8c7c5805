"""The paper rules of docs/rules.md §1-5, checked against independent references.

Every test here recomputes what the rule says in plain numpy / Python (or counts what the
implementation did through a thin wrapper) and compares; episodes are short (moves <= 30).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import graphsparse_cli.explore.explorer as explorer_mod
from graphsparse_cli.config import PROFILES, Rules, WorldConfig, make_sim_config
from graphsparse_cli.episode import END_COUNTER, END_COVERAGE, END_GROWTH, Episode, run_episode
from graphsparse_cli.experiments.results import TIMING_COLUMNS
from graphsparse_cli.explore.deletion import delete_subtree, invalidate
from graphsparse_cli.explore.explorer import Explorer
from graphsparse_cli.explore.frontiers import hash_priority, hashed_visible_frontier, newest_visible_frontier
from graphsparse_cli.explore.growth import add_node, grow, new_tree
from graphsparse_cli.explore.paths import tree_path
from graphsparse_cli.explore.spatial_index import alive_nodes, nearest
from graphsparse_cli.explore.travel import BLOCKED, R_COLLISIONS, R_DISTANCE, R_HEADING, R_X, R_Y, WEDGED, travel_authors
from graphsparse_cli.explore.tree import NONE, ROOT, reserve
from graphsparse_cli.sim.collision import corridor_blocked
from graphsparse_cli.sim.geometry import authors_line, authors_line_blocked, disk_offsets, pixel_of
from graphsparse_cli.sim.knownmap import NEAR_FREE, NEAR_OBSTACLE, OBSTACLE, OBSTACLE_KNOWN, new_known_map
from graphsparse_cli.sim.sensing import mark_free, mark_obstacle, sense
from graphsparse_cli.prune.base import NonePruner, RandomPruner, select_global
from graphsparse_cli.experiments.pruners import make_pruner
from graphsparse_cli.sim.rng import make_state
from graphsparse_cli.sim.world import STREAM_WORLD, episode_streams, make_world, spicy_walls, wall_length

SIZE = 250
PAPER = Rules()
CLEAN = make_sim_config("dense", rules="clean").rules
# timing columns differ between two runs of the same episode


# --- references ----------------------------------------------------------------------------------


def walls_grid(walls: np.ndarray, size: int = SIZE) -> np.ndarray:
    """The raw wall grid, rebuilt from the walls (x, y, w, h)."""
    grid = np.zeros((size, size), dtype=np.uint8)
    for x, y, w, h in walls:
        grid[y : y + h, x : x + w] = 1
    return grid


def reference_closing(grid: np.ndarray, k: int = 5) -> np.ndarray:
    """Closing with a k x k square in plain numpy: dilate with the outside free, then erode with
    the outside obstacle."""
    r = k // 2
    h, w = grid.shape
    pad = np.pad(grid, r, constant_values=0)
    dilated = np.zeros_like(grid)
    for dy in range(k):
        for dx in range(k):
            dilated |= pad[dy : dy + h, dx : dx + w]
    pad = np.pad(dilated, r, constant_values=1)
    eroded = np.ones_like(grid)
    for dy in range(k):
        for dx in range(k):
            eroded &= pad[dy : dy + h, dx : dx + w]
    return eroded


def reference_line(ax: int, ay: int, bx: int, by: int) -> list[tuple[int, int]]:
    """The authors' ``gen_line`` (width 1) in plain Python with numpy float32 arithmetic."""
    p, q = ((bx, by), (ax, ay)) if ax > bx else ((ax, ay), (bx, by))
    if q[0] == p[0] and q[1] < p[1]:
        p, q = q, p
    dx, dy = q[0] - p[0], q[1] - p[1]
    f32 = np.float32
    cells = []
    if abs(dy) > abs(dx):
        step = f32(f32(dx) / f32(dy))
        hz, lo, hi = (f32(p[0]), p[1], q[1]) if q[1] > p[1] else (f32(q[0]), q[1], p[1])
        for i in range(lo, hi + 1):
            cells.append((max(int(hz), 0), i))
            hz = f32(hz + step)
    else:
        step = f32(f32(dy) / f32(dx)) if dx else f32(0.0)
        vt = f32(p[1])
        for i in range(p[0], q[0] + 1):
            cells.append((i, max(int(vt), 0)))
            vt = f32(vt + step)
    return cells


def line(ax: int, ay: int, bx: int, by: int) -> list[tuple[int, int]]:
    out = np.empty((max(abs(bx - ax), abs(by - ay)) + 1, 2), dtype=np.int32)
    n = authors_line(ax, ay, bx, by, out)
    return [(int(x), int(y)) for x, y in out[:n]]


def descendants(parent: np.ndarray, n: int, node: int) -> set[int]:
    """``node`` and every node below it, from the parent array alone."""
    out = {node}
    changed = True
    while changed:
        changed = False
        for i in range(n):
            if i not in out and parent[i] in out:
                out.add(i)
                changed = True
    return out


def free_map(rules: Rules = PAPER, obstacles: np.ndarray | None = None):
    grid = np.zeros((SIZE, SIZE), dtype=np.uint8) if obstacles is None else obstacles
    return new_known_map(grid, rules=rules)


def robot_at(x: float, y: float, heading: float = 0.0) -> np.ndarray:
    return np.array([x, y, heading, 0.0, 0.0])


# --- 1. spicy world ------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 7])
def test_spicy_walls_are_thin_in_range_and_fill_15_percent_before_the_closing(seed):
    cfg = WorldConfig(density="dense")
    grid, walls = spicy_walls(np.random.default_rng(seed), cfg)
    assert walls.ndim == 2 and walls.shape[1] == 4 and len(walls) > 50
    x, y, w, h = walls.T
    assert np.all(np.minimum(w, h) == 2), "walls are 2 px thick"
    length = np.maximum(w, h)
    assert length.min() >= 6 and length.max() <= 90
    # U(-0.15, 0.15) + 0.15 stays within [0, 0.3]: lengths 6 .. 6 + floor(84 * 0.3) = 31
    assert length.max() <= 31 and len(np.unique(length)) > 10
    assert np.all(x >= 0) and np.all(y >= 0) and np.all(x + w <= SIZE) and np.all(y + h <= SIZE)
    assert (w > h).any() and (h > w).any(), "both orientations"
    raw = walls_grid(walls)
    goal = math.ceil(0.15 * SIZE * SIZE)
    assert goal == 9375
    assert int(raw.sum()) >= goal, "walls are added until 15 % of the cells are obstacle"
    assert int(walls_grid(walls[:-1]).sum()) < goal, "and no wall after that"
    # the closing only adds cells, and is the 5 x 5 closing of the raw walls
    assert grid.dtype == np.uint8 and set(np.unique(grid)) <= {0, 1}
    assert np.all(grid >= raw), "final grid contains every raw wall cell"
    expected = raw | reference_closing(raw)
    assert np.array_equal(grid, expected)
    added = int(grid.sum()) - int(raw.sum())
    assert added > 0 and 0.155 < grid.mean() < 0.21


class ScriptedRng:
    """Stands in for the generator in :func:`spicy_walls`: draws the given walls (x, y, w, h)."""

    def __init__(self, walls):
        self.draws = []
        for x, y, w, h in walls:
            length = max(w, h)
            self.draws += [0.25 if w > h else 0.75, (length - 6 + 0.5) / 84 - 0.15, x, y]
        self.draws.reverse()

    def random(self):
        return self.draws.pop()

    def uniform(self, lo, hi):
        u = self.draws.pop()
        assert lo <= u < hi
        return u

    def integers(self, lo, hi):
        v = self.draws.pop()
        assert lo <= v < hi
        return v


def test_spicy_closing_borders_and_gaps():
    """Designed walls through the real spicy_walls: gaps of <= 4 px between walls close, 5 px do
    not; a 2 px gap to the border closes (erosion: outside is obstacle), a 3 px one does not
    (dilation: outside is free)."""
    walls = [
        (50, 100, 20, 2), (50, 104, 20, 2),  # gap 2 (rows 102-103)
        (120, 100, 20, 2), (120, 106, 20, 2),  # gap 4 (rows 102-105)
        (180, 100, 20, 2), (180, 107, 20, 2),  # gap 5 (rows 102-106)
        (60, 2, 20, 2),  # 2 px to the top border (rows 0-1)
        (120, 3, 20, 2),  # 3 px to the top border (rows 0-2)
        (247, 150, 2, 20),  # 1 px to the right border (column 249)
    ]
    total = sum(w * h for _, _, w, h in walls)
    cfg = WorldConfig(density="dense", wall_fraction=(total - 0.5) / SIZE**2)
    grid, drawn = spicy_walls(ScriptedRng(walls), cfg)
    assert drawn.tolist() == [list(w) for w in walls]
    raw = walls_grid(drawn)
    assert np.array_equal(grid, raw | reference_closing(raw))
    assert grid[102:104, 50:70].all() and grid[102:106, 120:140].all()
    assert not grid[102:107, 180:200].any()
    assert grid[0:2, 60:80].all(), "erosion counts the outside as obstacle"
    assert not grid[0:3, 120:140].any(), "dilation counts the outside as free"
    assert grid[150:170, 249].all()
    assert not grid[101:104, 70:120].any() and not grid[:, 0:40].any()


def test_make_world_dense_is_spicy_walls_of_the_world_stream_plus_the_start_clearing():
    cfg = WorldConfig(density="dense")
    for seed in (0, 5):
        world = make_world(seed, cfg, PAPER)
        grid, walls = spicy_walls(np.random.default_rng(episode_streams(seed)[STREAM_WORLD]), cfg)
        assert np.array_equal(world.rectangles, walls)
        ys, xs = np.mgrid[0:SIZE, 0:SIZE]
        near = (xs - 132) ** 2 + (ys - 36) ** 2 < 21**2
        assert np.array_equal(world.obstacles[~near], grid[~near])
        assert not world.obstacles[near].any()


@pytest.mark.parametrize(
    "u, expected",
    [(-0.15, 6), (-0.2, 6), (-1.0, 6), (0.0, 6 + 12), (0.1, 6 + 21), (0.15, 6 + 25), (0.85, 90), (3.0, 90), (0.05, 6 + 16)],
)
def test_wall_length_formula(u, expected):
    assert wall_length(u) == expected == 6 + math.floor(84 * min(max(0.15 + u, 0.0), 1.0))


# --- 2. fixed start ------------------------------------------------------------------------------


def test_paper_start_is_fixed_heading_pi_4_and_cleared_below_21_px():
    ys, xs = np.mgrid[0:SIZE, 0:SIZE]
    d2 = (xs - 132) ** 2 + (ys - 36) ** 2
    rims = 0
    for density in ("dense", "sparse", "moderate"):
        for seed in (0, 1, 2):
            world = make_world(seed, WorldConfig(density=density), PAPER)
            assert world.start == (132.0, 36.0)
            assert world.heading == pytest.approx(math.pi / 4)
            assert not world.obstacles[d2 < 21**2].any(), "no obstacle at distance < 21 px"
            rims += int(world.obstacles[d2 == 21**2].sum())
    # the clearing is strict (< 21): in dense worlds the rim at exactly 21 px keeps its obstacles
    assert rims > 0


def test_random_start_differs_from_the_fixed_one():
    cfg = WorldConfig(density="dense")
    starts = []
    for seed in range(4):
        world = make_world(seed, cfg, Rules(start="random"))
        fixed = make_world(seed, cfg, PAPER)
        sx, sy = world.start
        assert 10 <= sx <= 240 and 10 <= sy <= 240 and sx == int(sx) and sy == int(sy)
        assert 0.0 <= world.heading < 2 * math.pi
        assert (world.start, world.heading) != (fixed.start, fixed.heading)
        ys, xs = np.mgrid[0:SIZE, 0:SIZE]
        assert not world.obstacles[(xs - sx) ** 2 + (ys - sy) ** 2 <= 21**2].any()
        assert np.array_equal(world.rectangles, fixed.rectangles), "the start is drawn after the obstacles"
        starts.append(world.start)
    assert len(set(starts)) == 4


# --- 3. density classes --------------------------------------------------------------------------


@pytest.mark.parametrize("density, lo, hi", [("open", 7, 9), ("sparse", 20, 39), ("moderate", 50, 56)])
def test_rectangle_counts_per_density_class(density, lo, hi):
    cfg = WorldConfig(density=density)
    counts = []
    for seed in range(30):
        world = make_world(seed, cfg, PAPER)
        rects = world.rectangles
        counts.append(len(rects))
        x, y, w, h = rects.T
        assert np.all((x >= 30) & (x < SIZE) & (y >= 30) & (y < SIZE))
        assert np.all((w >= 3) & (w < 30) & (h >= 3) & (h < 30))
        assert not world.obstacles[:30, :].any() and not world.obstacles[:, :30].any()
    assert lo <= min(counts) and max(counts) <= hi
    assert len(set(counts)) > 1, "a uniform count, not a constant"


# --- 4. one-counter budget -----------------------------------------------------------------------


def _record_steps(monkeypatch) -> list:
    """Wrap Explorer.step: returns a list that fills with (explorer, MoveResult, counter after)."""
    log = []
    original = Explorer.step

    def step(self):
        result = original(self)
        log.append((self, result, self.counter))
        return result

    monkeypatch.setattr(Explorer, "step", step)
    return log


@pytest.mark.parametrize("density, seed, moves", [("dense", 0, 20), ("sparse", 1, 20), ("moderate", 2, 25)])
def test_counter_is_the_sum_of_one_plus_attempts_and_ends_the_episode(monkeypatch, density, seed, moves):
    log = _record_steps(monkeypatch)
    config = make_sim_config(density, moves=moves)
    ep = Episode(config, seed)
    assert len(log) == 1, "paper: one unpruned explorer step before the first timestep"
    after_timestep = []
    pruner = RandomPruner()
    pruner.reset(seed)
    while not ep.done:
        ep.prune(pruner)
        ep.advance()
        after_timestep.append((ep.explorer.counter, ep.timesteps, ep.end_reason))
    ex = ep.explorer
    assert all(e is ex for e, _, _ in log)
    assert ex.counter == sum(1 + r.attempts for _, r, _ in log)
    assert ex.growth_attempts == sum(r.attempts for _, r, _ in log if r.moved)
    assert ex.moves == sum(r.moved for _, r, _ in log)
    # the counter is checked after each timestep only: every earlier timestep left it below lambda
    for counter, timesteps, _ in after_timestep[:-1]:
        assert counter < moves and timesteps < moves
    counter, timesteps, reason = after_timestep[-1]
    if reason == END_COUNTER:
        assert counter >= moves or timesteps >= moves
    elif reason == END_GROWTH:
        assert not log[-1][1].moved and ex.gave_up
    else:
        assert reason == END_COVERAGE and ex.coverage >= 0.95
    assert reason == END_COUNTER, "a 20-25 move episode of these seeds ends on the counter"
    # the counter passes lambda only by the steps of the last timestep (a timestep may take more
    # than one step when invalidation shrinks the tree): before them it was below lambda
    before_last = after_timestep[-2][0] if len(after_timestep) > 1 else log[0][2]
    assert before_last < moves and log[-1][2] == counter


def test_run_episode_row_reports_the_counter(monkeypatch):
    log = _record_steps(monkeypatch)
    row = run_episode(make_sim_config("dense", moves=20), NonePruner(), 4).row
    assert row["budget_counter"] == sum(1 + r.attempts for _, r, _ in log) >= 20
    assert row["end_reason"] == END_COUNTER
    assert row["moves"] == len(log) and row["growth_attempts"] == row["budget_counter"] - row["moves"]


def test_giving_up_adds_to_the_counter_and_ends_the_episode(monkeypatch):
    """A step that gives up (our rule) still counts 1 + its attempts and ends the episode."""
    log = _record_steps(monkeypatch)
    config = make_sim_config("dense", moves=20)
    ep = Episode(config, 0)
    ex = ep.explorer
    # hide every frontier: all node pixels count as near an observed free pixel from now on
    ex.km.flags[:] |= NEAR_FREE
    before = ex.counter
    while not ep.done:
        ep.prune(NonePruner())
        ep.advance()
    last = log[-1][1]
    assert not last.moved and ex.gave_up and ep.end_reason == END_GROWTH
    assert last.attempts >= config.episode.giveup_attempts
    assert ex.counter == before + sum(1 + r.attempts for _, r, _ in log[1:])
    assert ex.counter >= 20 or last.attempts >= config.episode.max_step_attempts


# --- 5. initial scan -----------------------------------------------------------------------------


def _count_sense(monkeypatch) -> list:
    calls = []
    original = explorer_mod.sense

    def counting(km, x, y, heading):
        calls.append((x, y, heading))
        return original(km, x, y, heading)

    monkeypatch.setattr(explorer_mod, "sense", counting)
    return calls


def test_paper_initial_scan_turns_ten_times_36_degrees_sensing_after_each(monkeypatch):
    world = make_world(0, WorldConfig(density="dense"), PAPER)
    calls = _count_sense(monkeypatch)
    ex = Explorer(world, make_sim_config("dense", moves=20))
    assert len(calls) == 10
    for k, (x, y, heading) in enumerate(calls, start=1):
        assert (x, y) == world.start
        assert heading == pytest.approx(world.heading + k * math.radians(36))
    assert ex.robot[R_HEADING] == pytest.approx(world.heading + 2 * math.pi)
    assert math.remainder(ex.robot[R_HEADING] - world.heading, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    # the scan sees all around: more than one cone, and the initial coverage is that of the scan
    one = new_known_map(world.obstacles, rules=PAPER)
    sense(one, world.start[0], world.start[1], world.heading)
    assert ex.coverage_initial == ex.km.coverage > 2.5 * one.coverage
    ref = new_known_map(world.obstacles, rules=PAPER)
    for k in range(1, 11):
        sense(ref, world.start[0], world.start[1], world.heading + k * 2 * math.pi / 10)
    assert np.array_equal(ref.flags, ex.km.flags)


def test_clean_senses_once_without_a_scan(monkeypatch):
    world = make_world(0, WorldConfig(density="dense"), CLEAN)
    calls = _count_sense(monkeypatch)
    ex = Explorer(world, make_sim_config("dense", moves=20, rules="clean"))
    assert len(calls) == 1 and calls[0][2] == world.heading
    assert ex.robot[R_HEADING] == world.heading


@pytest.mark.parametrize("profile", ["paper", "clean"])
def test_coverage_columns(profile):
    config = make_sim_config("dense", moves=20, rules=profile)
    row = run_episode(config, NonePruner(), 1).row
    world = make_world(1, config.world, config.rules)
    initial = 100.0 * Explorer(world, config).coverage_initial
    assert row["coverage_initial_pct"] == pytest.approx(initial)
    assert row["coverage_gain_pct"] == pytest.approx(row["coverage_final_pct"] - row["coverage_initial_pct"])
    assert row["coverage_final_pct"] > row["coverage_initial_pct"] > 0
    if profile == "paper":
        assert row["coverage_pct"] == pytest.approx(row["coverage_gain_pct"])
        assert row["coverage_pct"] < row["coverage_final_pct"]
    else:
        assert row["coverage_pct"] == pytest.approx(row["coverage_final_pct"])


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


def _record_dests(monkeypatch) -> list:
    log = []
    original = Explorer._travel

    def _travel(self, dest, fx, fy):
        log.append((self, int(dest), bool(self.tree.visited[dest]), int(self.node)))
        return original(self, dest, fx, fy)

    monkeypatch.setattr(Explorer, "_travel", _travel)
    return log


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


# --- 9. visited nodes are never destinations -----------------------------------------------------


@pytest.mark.parametrize("density, seed, mark_half", [("dense", 0, False), ("sparse", 1, False), ("dense", 1, True)])
def test_visited_nodes_are_never_chosen(monkeypatch, density, seed, mark_half):
    """Destinations (direct and fallback) are never visited nodes nor the robot's node.
    ``mark_half``: before every search, every even node id is marked visited as well, so that
    the exclusion has to skip many candidates (a robot rarely ends a 3 px-try move on a node)."""
    log = _record_dests(monkeypatch)
    targets = []
    original_follow = Explorer._follow
    original_search = Explorer._search

    def _follow(self, target, fx, fy):
        targets.append((int(target), bool(self.tree.visited[target]), int(self.node)))
        return original_follow(self, target, fx, fy)

    def _search(self, fx, fy, exclude):
        if mark_half:
            self.tree.visited[: self.tree.n_total : 2] = 1
        return original_search(self, fx, fy, exclude)

    monkeypatch.setattr(Explorer, "_follow", _follow)
    monkeypatch.setattr(Explorer, "_search", _search)
    ep = Episode(make_sim_config(density, moves=30), seed)
    while not ep.done:
        ep.prune(RandomPruner())
        ep.advance()
    ex = ep.explorer
    assert len(log) >= 4
    assert all(not visited for _, _, visited, _ in log), "a visited node was chosen as destination"
    assert all(dest != node for _, dest, _, node in log), "the robot's own node was chosen"
    assert all(not visited and target != node for target, visited, node in targets)
    assert int(ex.tree.visited.sum()) > 0, "the robot did land on nodes (the check is not vacuous)"
    if mark_half:
        assert all(dest % 2 == 1 for _, dest, _, _ in log)


# --- 10. the authors' line -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "a, b, expected",
    [
        ((0, 0), (5, 0), [(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0)]),
        ((5, 2), (0, 2), [(0, 2), (1, 2), (2, 2), (3, 2), (4, 2), (5, 2)]),  # from the leftmost end
        ((0, 0), (4, 2), [(0, 0), (1, 0), (2, 1), (3, 1), (4, 2)]),  # exact slope: both ends
        ((4, 2), (0, 0), [(0, 0), (1, 0), (2, 1), (3, 1), (4, 2)]),
        ((0, 0), (3, 3), [(0, 0), (1, 1), (2, 2), (3, 3)]),
        ((2, 5), (2, 1), [(2, 1), (2, 2), (2, 3), (2, 4), (2, 5)]),  # vertical: from the lower y
        ((0, 0), (7, 1), [(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (6, 0), (7, 1)]),
        ((1, 1), (1, 1), [(1, 1)]),
        # f32 truncation: 7 steps of 1/7 fall short of 4, so the end pixel (4, 7) is dropped
        ((3, 0), (4, 7), [(3, 0), (3, 1), (3, 2), (3, 3), (3, 4), (3, 5), (3, 6), (3, 7)]),
        ((4, 7), (3, 0), [(3, 0), (3, 1), (3, 2), (3, 3), (3, 4), (3, 5), (3, 6), (3, 7)]),
        # steep, going up from the leftmost end: the DDA runs from the lower y (the right end)
        ((0, 7), (3, 0), [(3, 0), (2, 1), (2, 2), (1, 3), (1, 4), (0, 5), (0, 6), (0, 7)]),
    ],
)
def test_authors_line_examples(a, b, expected):
    assert line(*a, *b) == expected == reference_line(*a, *b)


def test_authors_line_matches_the_f32_reference_on_random_pairs():
    rng = np.random.default_rng(5)
    dropped = 0
    for _ in range(400):
        ax, ay, bx, by = (int(v) for v in rng.integers(0, 60, size=4))
        cells = line(ax, ay, bx, by)
        assert cells == reference_line(ax, ay, bx, by)
        assert len(cells) == max(abs(bx - ax), abs(by - ay)) + 1
        if abs(by - ay) <= abs(bx - ax):  # x-major: the DDA starts at the leftmost end, exactly
            assert cells[0] == ((ax, ay) if ax <= bx else (bx, by))
        dropped += (bx, by) not in cells or (ax, ay) not in cells
    assert dropped > 0, "some end pixels are dropped by the f32 truncation"


def test_authors_line_width_2_sees_one_row_off_a_horizontal_line_but_not_two():
    flags = np.zeros((SIZE, SIZE), dtype=np.uint8)
    flags[21, 20] = OBSTACLE_KNOWN  # one row below the line y = 20
    assert authors_line_blocked(flags, OBSTACLE_KNOWN, 10, 20, 30, 20, True)
    assert not authors_line_blocked(flags, OBSTACLE_KNOWN, 10, 20, 30, 20, False)
    flags[:] = 0
    flags[19, 20] = OBSTACLE_KNOWN  # one row above
    assert authors_line_blocked(flags, OBSTACLE_KNOWN, 10, 20, 30, 20, True)
    assert not authors_line_blocked(flags, OBSTACLE_KNOWN, 10, 20, 30, 20, False)
    flags[:] = 0
    flags[18, 20] = OBSTACLE_KNOWN  # two rows above
    assert not authors_line_blocked(flags, OBSTACLE_KNOWN, 10, 20, 30, 20, True)
    flags[22, 20] = OBSTACLE_KNOWN  # two rows below
    assert not authors_line_blocked(flags, OBSTACLE_KNOWN, 10, 20, 30, 20, True)
    flags[20, 31] = OBSTACLE_KNOWN  # past the end
    assert not authors_line_blocked(flags, OBSTACLE_KNOWN, 10, 20, 30, 20, True)
    flags[20, 30] = OBSTACLE_KNOWN  # on the end pixel
    assert authors_line_blocked(flags, OBSTACLE_KNOWN, 10, 20, 30, 20, False)
    # only the bit asked for counts
    flags[:] = 0
    flags[20, 20] = OBSTACLE
    assert not authors_line_blocked(flags, OBSTACLE_KNOWN, 10, 20, 30, 20, True)
    assert authors_line_blocked(flags, OBSTACLE, 10, 20, 30, 20, True)


def test_authors_line_width_2_vertical_adds_columns_steep_is_in_effect_1_px():
    flags = np.zeros((SIZE, SIZE), dtype=np.uint8)
    flags[20, 21] = OBSTACLE_KNOWN  # one column right of the vertical x = 20
    assert authors_line_blocked(flags, OBSTACLE_KNOWN, 20, 10, 20, 30, True)
    assert not authors_line_blocked(flags, OBSTACLE_KNOWN, 20, 10, 20, 30, False)
    # a steep, non-vertical line gets rows +-1, which lie on the line itself: a pixel one column
    # off is not seen
    steep = line(20, 10, 21, 30)
    assert all(x == 20 for x, y in steep if y < 30)
    flags[:] = 0
    flags[15, 19] = OBSTACLE_KNOWN
    flags[15, 21] = OBSTACLE_KNOWN
    assert not authors_line_blocked(flags, OBSTACLE_KNOWN, 20, 10, 21, 30, True)
    flags[9, 20] = OBSTACLE_KNOWN  # the row before the start: in the +-1 rows
    assert authors_line_blocked(flags, OBSTACLE_KNOWN, 20, 10, 21, 30, True)


def test_paper_corridor_is_the_width_2_line_between_rounded_pixels():
    km = free_map()
    assert km.mode[2] == 1  # CORRIDOR_AUTHORS
    mark_obstacle(km, 20, 21)
    # y = 19.5 rounds to row 20 (truncation would give 19): rows 19..21 hold the obstacle
    assert corridor_blocked(km.flags, km.mode, 10.0, 19.5, 30.0, 19.5)
    # y = 19.4 rounds to row 19: rows 18..20, the obstacle two rows off is not seen
    assert not corridor_blocked(km.flags, km.mode, 10.0, 19.4, 30.0, 19.4)
    # under clean the 2 px corridor (obstacle within 1 px of the segment) misses it as well
    km_clean = free_map(CLEAN)
    mark_obstacle(km_clean, 20, 21)
    assert not corridor_blocked(km_clean.flags, km_clean.mode, 10.0, 19.4, 30.0, 19.4)
    assert corridor_blocked(km_clean.flags, km_clean.mode, 10.0, 20.4, 30.0, 20.4)


# --- 11. lopsided disks --------------------------------------------------------------------------


def test_lopsided_disk_offsets():
    disk = {tuple(map(int, d)) for d in disk_offsets(2, lopsided=True)}
    assert len(disk_offsets(2, lopsided=True)) == len(disk) == 11
    assert (-2, 0) in disk and (0, -2) in disk
    assert (2, 0) not in disk and (0, 2) not in disk
    expected = {(dx, dy) for dx in range(-2, 2) for dy in range(-2, 2) if dx * dx + dy * dy <= 4}
    assert disk == expected
    full = {tuple(map(int, d)) for d in disk_offsets(2)}
    assert len(full) == 13 and disk < full
    # nearest first
    d2 = [dx * dx + dy * dy for dx, dy in disk_offsets(2, lopsided=True)]
    assert d2 == sorted(d2)


def test_paper_clearance_test_uses_the_lopsided_disk():
    """A node pixel p is near an obstacle o when o = p + d for some d of the lopsided disk."""
    km = free_map()
    mark_obstacle(km, 100, 100)
    disk = {tuple(map(int, d)) for d in disk_offsets(2, lopsided=True)}
    near = {(x, y) for y in range(95, 106) for x in range(95, 106) if km.flags[y, x] & NEAR_OBSTACLE}
    assert near == {(100 - dx, 100 - dy) for dx, dy in disk}
    assert (102, 100) in near and (98, 100) not in near
    km_clean = free_map(CLEAN)
    mark_obstacle(km_clean, 100, 100)
    assert km_clean.flags[100, 95] & NEAR_OBSTACLE and km_clean.flags[100, 105] & NEAR_OBSTACLE


# --- 12. global random pruning -------------------------------------------------------------------


@pytest.mark.parametrize("budget", [0, 1, 7, 30, 50])
def test_select_global_prunes_exactly_the_lowest_scores(budget):
    rng = np.random.default_rng(budget)
    ids = np.sort(rng.choice(10_000, size=50, replace=False)).astype(np.int64)
    scores = rng.random(50)
    chosen = select_global(ids, scores, budget)
    expected = np.sort(ids[np.argsort(scores)[:budget]])
    assert np.array_equal(chosen, expected)
    assert len(chosen) == budget
    if 0 < budget < 50:
        kept = np.setdiff1d(ids, chosen)
        score_of = dict(zip(ids.tolist(), scores.tolist()))
        assert max(score_of[i] for i in chosen) < min(score_of[i] for i in kept)


def test_select_global_breaks_ties_oldest_first_and_checks_the_score_count():
    ids = np.array([3, 9, 12, 40, 41], dtype=np.int64)
    scores = np.array([0.5, 0.2, 0.5, 0.5, 0.9])
    assert select_global(ids, scores, 2).tolist() == [3, 9]
    assert select_global(ids, scores, 3).tolist() == [3, 9, 12]
    with pytest.raises(ValueError):
        select_global(ids, scores[:3], 2)


class _Recorder(RandomPruner):
    """Random scores, and what each timestep's view held: (ids, xy, scores, budget)."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]] = []

    def retention_scores(self, view):
        scores = super().retention_scores(view)
        self.calls.append((view.node_ids.copy(), view.node_xy.copy(), np.asarray(scores).copy(), view.budget))
        return scores


@pytest.mark.parametrize("profile", ["paper", "clean"])
def test_random_pruner_scope_follows_the_rules(profile):
    """What was deleted, against an oracle written here: ``global`` (paper) deletes the budget's
    lowest scores over the whole tree (oldest first on ties); ``patch`` (clean) deletes in each
    25 px patch only that patch's lowest scores, so it differs from the global choice."""
    config = make_sim_config("moderate", moves=60, rules=profile)
    ep = Episode(config, 0)
    pruner = _Recorder()
    pruner.reset(0)
    differs = 0
    while not ep.done and len(pruner.calls) < 8:
        alive_before = set(ep.tree.alive_ids().tolist())
        ep.prune(pruner)
        deleted = alive_before - set(ep.tree.alive_ids().tolist())
        ep.advance()
        if not pruner.calls or len(deleted) == 0:
            continue
        ids, xy, scores, budget = pruner.calls[-1]
        assert len(deleted) == budget
        ranked = sorted(range(len(ids)), key=lambda k: (scores[k], ids[k]))
        global_pick = {int(ids[k]) for k in ranked[:budget]}
        if profile == "paper":
            assert deleted == global_pick
            continue
        patch = [(int((x + 0.5) // 25), int((y + 0.5) // 25)) for x, y in xy]
        for p in set(patch):
            mine = [k for k in ranked if patch[k] == p]  # this patch's nodes, lowest score first
            gone = [int(ids[k]) in deleted for k in mine]
            assert gone == sorted(gone, reverse=True), f"patch {p}: a kept node scored below a deleted one"
        differs += deleted != global_pick
    assert len(pruner.calls) >= 3
    assert profile == "paper" or differs > 0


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


GOLDEN_PAPER = json.loads((Path(__file__).parent / "data" / "golden_paper_v3.json").read_text())["rows"]


@pytest.mark.parametrize("golden", GOLDEN_PAPER, ids=lambda g: f"{g['density']}-{g['max_moves']}-{g['pruner']}-{g['seed']}")
def test_paper_rows_are_those_of_before_the_sensing_skip(golden):
    """The authors' travel skips the cast after a collision (the pose of the last cast); every
    row of these episodes, collisions included, is the one the unskipped travel gave."""
    config = make_sim_config(golden["density"], golden["max_moves"], rules=PROFILES["paper"])
    row = run_episode(config, make_pruner(golden["pruner"]), golden["seed"]).row
    for key, want in golden.items():
        got = row[key]
        assert (round(got, 9) if isinstance(got, float) else got) == want, key
