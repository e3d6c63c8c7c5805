"""The headroom benchmark's hand-written pruners do what its docstring (and the README) say."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from graphsparse_cli.agent import gmm
from graphsparse_cli.prune.base import PruneView
from graphsparse_cli.sim.render import FREE, GRAPH, KNOWN_OBSTACLE

_spec = importlib.util.spec_from_file_location("bench_headroom", Path(__file__).parents[1] / "benchmarks" / "bench_headroom.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def half_known_frame() -> np.ndarray:
    """Left 100 columns observed free (an obstacle block in them), the rest unknown."""
    frame = np.zeros((250, 250, 3), dtype=np.uint8)
    frame[:, :100] = FREE
    frame[10:20, 90:100] = KNOWN_OBSTACLE  # touches unknown space, but is no frontier
    frame[60:64, 30:34] = GRAPH
    return frame


def test_frontier_pixels_are_known_free_next_to_unknown():
    f = bench.frontier_pixels(half_known_frame())
    assert f[:, 99].sum() == 240  # column 99, less the 10 obstacle rows
    assert not f[10:20].any() and f.sum() == 240


def test_frontier_points_sit_on_the_boundary_one_per_patch():
    pts = bench.frontier_points(half_known_frame(), bench.AGENT)
    assert pts.shape == (10, 2)  # patch column 3 (x 75..99) of the 10 patch rows
    np.testing.assert_allclose(pts[:, 0], 99.5 / 250)


def test_points_action_puts_narrow_active_components_on_the_points():
    a = bench.AGENT
    points = np.array([[0.2, 0.3], [0.7, 0.9]])
    pi, mu, sigma = gmm.decode(bench.points_action(points, a), a.weight_threshold, a.sigma_min, a.sigma_max)
    np.testing.assert_allclose(mu[:2], points, atol=1e-9)
    np.testing.assert_allclose(sigma[:2], a.sigma_min, atol=1e-3 * (a.sigma_max - a.sigma_min) + 1e-12)
    assert np.all(sigma[2:] == gmm.DEACTIVATED_SIGMA) and pi[:2].sum() > 0.999


def test_frontier_nodes_keeps_the_nodes_next_to_unknown_space():
    frame = half_known_frame()
    xy = np.array([[50.0, 100.0], [98.0, 100.0], [80.0, 100.0]])
    view = PruneView(np.arange(3), xy, (250, 250), 1, lambda: frame)
    pruner = bench.FrontierNodes()
    pruner.reset(0)
    scores = pruner.retention_scores(view)
    assert np.argmax(scores) == 1 and np.argmin(scores) in (0, 2)


def test_frontier_kmeans_puts_every_component_on_the_frontier():
    frame = half_known_frame()
    view = PruneView(np.arange(1), np.array([[50.0, 50.0]]), (250, 250), 0, lambda: frame)
    pruner = bench.make("frontier-kmeans")
    pruner.reset(0)
    pruner.observe(view)
    a = bench.AGENT
    pi, mu, sigma = gmm.decode(pruner.action, a.weight_threshold, a.sigma_min, a.sigma_max)
    assert np.all(sigma < 0.02) and np.allclose(mu[:, 0], 99.5 / 250, atol=1e-3)


def test_make_rejects_unknown_pruners():
    with pytest.raises(ValueError):
        bench.make("frontier-foo")
    assert bench.make("frontier-gmm+j4").jitter == 4 / 250
