from __future__ import annotations

import numpy as np
import pytest

from graphsparse_cli.config import PROFILES, make_sim_config
from graphsparse_cli.sim.world import make_world

CLEAN = PROFILES["clean"]


def test_same_seed_same_world_and_different_seeds_differ():
    a, b, c = make_world(11), make_world(11), make_world(12)
    assert np.array_equal(a.obstacles, b.obstacles) and a.start == b.start and a.heading == b.heading
    assert not np.array_equal(a.obstacles, c.obstacles)


@pytest.mark.parametrize("density", ["open", "sparse", "moderate"])
def test_world_follows_spec_1(density):
    """The clean (v1) start rule on the rectangle classes."""
    cfg = make_sim_config(density).world
    for seed in range(20):
        world = make_world(seed, cfg, CLEAN)
        g = world.obstacles
        assert g.shape == (250, 250) and g.dtype == np.uint8
        sx, sy = world.start
        assert 10 <= sx <= 240 and 10 <= sy <= 240 and sx == int(sx)
        ys, xs = np.mgrid[0:250, 0:250]
        assert not g[(xs - sx) ** 2 + (ys - sy) ** 2 <= 40**2].any(), "start not cleared"
        assert not g[:30, :30].any(), "no rectangle starts left of / above 30 px"
        assert world.free_pixels == int((g == 0).sum())
    open_area = np.mean([make_world(s, make_sim_config("open").world).obstacles.mean() for s in range(20)])
    dense_area = np.mean([make_world(s, make_sim_config("moderate").world).obstacles.mean() for s in range(20)])
    assert dense_area > 3 * open_area


def test_bad_density_is_rejected():
    with pytest.raises(ValueError, match="accepted: sparse, moderate, dense, open"):
        make_sim_config("foggy")


@pytest.mark.parametrize("density", ["open", "sparse", "moderate"])
def test_rectangles_follow_spec_1(density):
    cfg = make_sim_config(density).world
    lo, hi = cfg.obstacle_count_range
    counts = set()
    for seed in range(60):
        rects = make_world(seed, cfg).rectangles
        counts.add(len(rects))
        assert lo <= len(rects) <= hi
        x, y, w, h = rects.T
        assert x.min() >= 30 and y.min() >= 30 and x.max() < 250 and y.max() < 250
        assert w.min() >= 3 and h.min() >= 3 and w.max() < 30 and h.max() < 30
    assert min(counts) < max(counts)  # the count is drawn, not fixed
