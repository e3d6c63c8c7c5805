"""The paper rules of docs/rules.md §1-5 for the world and the map: the spicy world, the fixed
start, the density classes, the authors' line and the lopsided disks, checked against
independent references (tests/paper_refs.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from paper_refs import CLEAN, PAPER, SIZE, free_map, line, reference_closing, reference_line, walls_grid

from graphsparse_cli.config import Rules, WorldConfig
from graphsparse_cli.sim.collision import corridor_blocked
from graphsparse_cli.sim.geometry import authors_line_blocked, disk_offsets
from graphsparse_cli.sim.knownmap import NEAR_OBSTACLE, OBSTACLE, OBSTACLE_KNOWN
from graphsparse_cli.sim.sensing import mark_obstacle
from graphsparse_cli.sim.world import STREAM_WORLD, episode_streams, make_world, spicy_walls, wall_length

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
