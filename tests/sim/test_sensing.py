from __future__ import annotations

import math

import numpy as np
import pytest
from naive import dilate, pix

from graphsparse_cli.config import PROFILES, make_sim_config
from graphsparse_cli.sim.collision import collides
from graphsparse_cli.sim.knownmap import (
    C_NEW_OBSTACLES,
    CORRIDOR,
    FREE_SEEN,
    NEAR_EXPLORED,
    NEAR_FREE,
    NEAR_OBSTACLE,
    OBSTACLE_KNOWN,
    new_known_map,
)
from graphsparse_cli.sim.sensing import cast_fov, fov_mask, sense
from graphsparse_cli.sim.world import make_world

CLEAN = PROFILES["clean"]


def _poses(world, rng, n):
    free = np.argwhere(world.obstacles == 0)
    for _ in range(n):
        y, x = free[rng.integers(len(free))]
        yield float(x) + rng.uniform(-0.4, 0.4), float(y) + rng.uniform(-0.4, 0.4), rng.uniform(0, 2 * np.pi)


def _behind_obstacle(obstacles, rx, ry, px, py) -> bool:
    """Some obstacle pixel centre lies within 0.35 px of the open segment robot -> p: every
    pixel line would pass through it, so p is hidden behind it."""
    ys, xs = np.nonzero(obstacles)
    vx, vy = px - rx, py - ry
    L2 = vx * vx + vy * vy
    t = ((xs - rx) * vx + (ys - ry) * vy) / L2
    perp = np.abs((xs - rx) * vy - (ys - ry) * vx) / math.sqrt(L2)
    between = (t > 0) & (t < 1) & ~((xs == px) & (ys == py)) & ~((xs == rx) & (ys == ry))
    return bool(np.any(between & (perp < 0.35)))


@pytest.mark.parametrize("density", ["sparse", "dense"])
def test_fov_never_marks_a_pixel_behind_an_obstacle(density):
    rng = np.random.default_rng(7)
    for seed in range(3):
        world = make_world(seed, make_sim_config(density).world, CLEAN)
        for x, y, heading in _poses(world, rng, 6):
            km = new_known_map(world.obstacles, rules=CLEAN)
            sense(km, x, y, heading)
            rx, ry = pix(x), pix(y)
            seen = np.argwhere(km.flags & (FREE_SEEN | OBSTACLE_KNOWN))
            assert len(seen) > 0
            for py, px in seen:
                if (px, py) == (rx, ry):
                    continue
                d = math.hypot(px - rx, py - ry)
                assert d <= 21 + 1e-9
                if km.flags[py, px] & FREE_SEEN:
                    cos = ((px - rx) * math.cos(heading) + (py - ry) * math.sin(heading)) / d
                    assert cos >= math.cos(math.radians(60)) - 1e-9, "observed outside the cone"
                    assert world.obstacles[py, px] == 0
                    assert not _behind_obstacle(world.obstacles, rx, ry, px, py)
                else:  # a known obstacle: the first obstacle on some ray of the cone
                    assert world.obstacles[py, px] == 1


def test_open_field_sees_the_whole_cone():
    world = make_world(0, make_sim_config("open").world, CLEAN)
    empty = np.zeros_like(world.obstacles)
    km = new_known_map(empty, rules=CLEAN)
    sense(km, 125.0, 125.0, 0.0)
    ys, xs = np.nonzero(km.flags & FREE_SEEN)
    d = np.hypot(xs - 125, ys - 125)
    expected = sum(
        1
        for dy in range(-21, 22)
        for dx in range(-21, 22)
        if dx * dx + dy * dy <= 441 and (dx == dy == 0 or dx >= 0.5 * math.hypot(dx, dy) - 1e-9)
    )
    assert len(xs) == expected and d.max() <= 21
    assert np.array_equal(fov_mask(km, 125.0, 125.0, 0.0).astype(bool), (km.flags & FREE_SEEN) > 0)


@pytest.mark.parametrize("profile", ["paper", "clean"])
def test_masks_equal_brute_force_dilation(profile):
    rules = PROFILES[profile]
    world = make_world(4, rules=rules)
    km = new_known_map(world.obstacles, rules=rules)
    rng = np.random.default_rng(1)
    for x, y, h in _poses(world, rng, 25):
        sense(km, x, y, h)
    free = (km.flags & FREE_SEEN) > 0
    obst = (km.flags & OBSTACLE_KNOWN) > 0
    assert obst.any() and free.any()
    lop = rules.disks == "authors"
    assert np.array_equal((km.flags & NEAR_OBSTACLE) > 0, dilate(obst, rules.node_clearance, lop))
    assert np.array_equal((km.flags & CORRIDOR) > 0, dilate(obst, 1))
    assert np.array_equal((km.flags & NEAR_EXPLORED) > 0, dilate(free, 7, lop))
    assert np.array_equal((km.flags & NEAR_FREE) > 0, dilate(free, 2, lop))
    assert km.counters[1] == free.sum()


def test_collision_is_on_or_8_adjacent_to_an_obstacle():
    world = make_world(6, rules=CLEAN)
    km = new_known_map(world.obstacles, rules=CLEAN)
    rng = np.random.default_rng(3)
    h, w = world.obstacles.shape
    for _ in range(2000):
        x, y = rng.uniform(0, w - 1), rng.uniform(0, h - 1)
        px, py = pix(x), pix(y)
        block = world.obstacles[max(py - 1, 0) : py + 2, max(px - 1, 0) : px + 2]
        assert collides(km.flags, x, y) == bool(block.any())
    assert collides(km.flags, -1.0, 5.0) and collides(km.flags, 5.0, 250.0)


@pytest.mark.parametrize("density", ["moderate", "dense"])
def test_sensing_that_skips_settled_pixels_marks_what_the_full_walk_marks(density):
    """Under the touch rule a sensing cast skips cone pixels already observed free or obstacles;
    a cast that also writes the FOV walks the line to every cone pixel. Along a walk of
    overlapping poses both leave the same flags, counters and obstacle queue."""
    rules = PROFILES["paper"]
    world = make_world(3, make_sim_config(density).world, rules)
    skipping = new_known_map(world.obstacles, rules=rules)
    walking = new_known_map(world.obstacles, rules=rules)
    rng = np.random.default_rng(5)
    (x, y, heading), gained = next(_poses(world, rng, 1)), 0
    for _ in range(300):  # a random walk: each cast overlaps the last one
        a = cast_fov(skipping, x, y, heading, True, False)
        b = cast_fov(walking, x, y, heading, True, True)
        assert a == b
        gained += a
        heading += rng.normal(0.0, 0.3)
        nx, ny = x + math.cos(heading), y + math.sin(heading)
        if not collides(world.obstacles, nx, ny) and 1 <= nx < 249 and 1 <= ny < 249:
            x, y = nx, ny
    assert gained > 500
    assert np.array_equal(skipping.flags, walking.flags)
    assert np.array_equal(skipping.counters, walking.counters)
    n = skipping.counters[C_NEW_OBSTACLES]
    assert n > 0 and np.array_equal(skipping.new_obstacles[:n], walking.new_obstacles[:n])


def _authors_cone(x, y, heading, radius, half_angle, size):
    """The authors' cone by its definition (atan2 at every pixel): the oracle of the sensing
    kernel's dot-product shortcut."""
    ox, oy = int(x), int(y)
    two_pi = 2.0 * math.pi
    facing = heading % two_pi
    lo, hi = facing - half_angle, facing + half_angle
    if lo < 0.0:
        lo, hi = lo + two_pi, hi + two_pi
    out = np.zeros((size, size), dtype=bool)
    x_lo, y_lo = max(ox - radius, 0), max(oy - radius, 0)
    for ty in range(y_lo, min(y_lo + 2 * radius, size)):
        for tx in range(x_lo, min(x_lo + 2 * radius, size)):
            if (tx - ox) ** 2 + (ty - oy) ** 2 > radius * radius:
                continue
            ddx, ddy = tx - x, ty - y
            if ddx * ddx + ddy * ddy > radius * radius:
                continue
            angle = math.atan2(ddy, ddx)
            if ddy < 0.0 or hi > two_pi:
                angle += two_pi
            out[ty, tx] = lo <= angle <= hi
    return out


def test_authors_cone_equals_its_atan2_definition():
    """On an open map every cone pixel is visible, so the FOV is the cone: at random poses,
    integer ones, and headings at and around 0, 2 pi and the cone's own edges."""
    rules = PROFILES["paper"]
    km = new_known_map(np.zeros((250, 250), dtype=np.uint8), rules=rules)
    radius, half = int(km.fov[0]), float(km.fov[2])
    rng = np.random.default_rng(9)
    headings = [0.0, -0.0, 2 * math.pi, -2 * math.pi, math.pi, half, -half, 1e-17, -1e-17, 2 * math.pi - 1e-12]
    headings += list(rng.uniform(-10, 10, 40)) + [math.atan2(dy, dx) + e for dx, dy in ((3, 5), (7, -4)) for e in (0, 1e-9)]
    for k, heading in enumerate(headings):
        x, y = (125.0, 125.0) if k % 3 == 0 else tuple(rng.uniform(0, 249, 2))
        got = fov_mask(km, x, y, heading).astype(bool)
        assert np.array_equal(got, _authors_cone(x, y, heading, radius, half, 250)), (x, y, heading)
