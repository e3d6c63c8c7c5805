"""The frontier pruner, the grayscale state, and the warning for a checkpoint used under other rules."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from graphsparse_cli.cli.app import main
from graphsparse_cli.config import make_sim_config
from graphsparse_cli.episode import Episode, run_episode
from graphsparse_cli.experiments.pruners import make_pruner
from graphsparse_cli.explore.render import GRAY_LEVELS, P_EDGE, P_NODE, P_ROBOT, PALETTES
from graphsparse_cli.prune.base import MapGraph, PruneView
from graphsparse_cli.prune.frontier import GUARD, KNOWN, FrontierPruner, unknown_near
from graphsparse_cli.sim.knownmap import CORRIDOR_AUTHORS, FREE_SEEN, MODE_CORRIDOR, N_MODES, OBSTACLE_KNOWN

NONE = -1


def hand_map() -> np.ndarray:
    """Columns 0..99 observed free, the rest unknown; a known wall at x 60..61, y 0..79."""
    flags = np.zeros((250, 250), dtype=np.uint8)
    flags[:, :100] = FREE_SEEN
    flags[:80, 60:62] = OBSTACLE_KNOWN
    return flags


def hand_graph(flags: np.ndarray, xy: list[tuple[float, float]], parent: list[int]) -> MapGraph:
    cap = len(xy)
    par = np.array(parent, dtype=np.int32)
    first = np.full(cap, NONE, dtype=np.int32)
    nxt = np.full(cap, NONE, dtype=np.int32)
    for i in range(cap - 1, -1, -1):  # child lists in id order
        p = par[i]
        if p != NONE:
            nxt[i] = first[p]
            first[p] = i
    mode = np.zeros(N_MODES, dtype=np.int64)
    mode[MODE_CORRIDOR] = CORRIDOR_AUTHORS
    return MapGraph(flags, mode, np.array(xy, dtype=np.float64), par, first, nxt)


def scores(pruner: FrontierPruner, graph: MapGraph, ids: list[int]) -> np.ndarray:
    pruner.reset(0)
    view = PruneView(np.array(ids), graph.xy[ids], (250, 250), 1, lambda state="rgb": None, graph)
    return pruner.retention_scores(view)


@pytest.mark.parametrize("nodes", [5, 3000])  # boxes counted one by one / the summed-area table
def test_unknown_near_counts_each_box_of_the_map(nodes):
    """Unknown pixels in each node's clipped box, on random maps, with nodes at the map's edges
    and corners (pixel 250 included) and the radius of the pruner and others."""
    rng = np.random.default_rng(nodes)
    for trial in range(6):
        flags = rng.choice(np.array([0, FREE_SEEN, OBSTACLE_KNOWN, FREE_SEEN | 8], dtype=np.uint8), (250, 250))
        xy = rng.uniform(-0.49, 250.49, (nodes, 2))
        xy[: min(nodes, 4)] = [[0, 0], [249.6, 249.6], [0, 249.9], [249.5, 0]][: min(nodes, 4)]
        ids = rng.permutation(nodes)
        for radius in (1, 4, 9):
            px = np.floor(xy[ids] + 0.5).astype(int)
            unknown = (flags & KNOWN) == 0
            want = [unknown[max(y - radius, 0) : y + radius + 1, max(x - radius, 0) : x + radius + 1].sum() for x, y in px]
            assert unknown_near(flags, xy, ids, radius).tolist() == want, (trial, radius)


def test_frontier_keeps_the_node_next_to_unknown_space_over_an_interior_one():
    flags = hand_map()
    # 0 root; 1 interior (x 30), 2 at the frontier (x 98), both children of the root
    g = hand_graph(flags, [(10.0, 120.0), (30.0, 120.0), (98.0, 120.0)], [NONE, 0, 0])
    s = scores(FrontierPruner(ancestors=False, guard=False), g, [1, 2])
    assert s[1] > s[0] + 10  # 9 x 9 box: 45 unknown pixels around x 98, none around x 30
    assert s[0] < 1.0  # only the tie-break


def test_ancestors_of_a_frontier_node_are_kept_over_an_interior_leaf():
    flags = hand_map()
    # 0 root; 1 interior, parent of 2 at the frontier; 3 an interior leaf
    g = hand_graph(flags, [(10.0, 120.0), (40.0, 120.0), (98.0, 120.0), (40.0, 200.0)], [NONE, 0, 1, 0])
    with_anc = scores(FrontierPruner(ancestors=True, guard=False), g, [1, 2, 3])
    without = scores(FrontierPruner(ancestors=False, guard=False), g, [1, 2, 3])
    assert with_anc[0] > with_anc[2] + 10 and without[0] < 1.0
    assert np.floor(with_anc[0]) == np.floor(with_anc[1])  # the ancestor inherits its descendant's count


def test_guard_keeps_a_node_whose_child_would_hang_across_a_known_obstacle():
    flags = hand_map()
    # root (50, 40) left of the wall; 1 at (58, 90) below the wall's end; its child 2 at (70, 40)
    # right of the wall: deleting 1 would re-parent 2 onto the root straight through the wall.
    # 3 at (20, 40) is a leaf that cuts nobody off.
    g = hand_graph(flags, [(50.0, 40.0), (58.0, 90.0), (70.0, 40.0), (20.0, 40.0)], [NONE, 0, 1, 0])
    s = scores(FrontierPruner(ancestors=False, guard=True), g, [1, 2, 3])
    assert s[0] >= GUARD and s[1] < GUARD and s[2] < GUARD


def test_frontier_is_a_first_class_pruner_and_prunes_in_an_episode():
    pruner = make_pruner("frontier")
    assert pruner.name == "frontier" and pruner.prunes
    row = run_episode(make_sim_config("dense", 100), pruner, 7).row
    assert row["pruner"] == "frontier" and row["nodes_pruned"] > 0
    again = run_episode(make_sim_config("dense", 100), make_pruner("frontier"), 7).row
    assert again["coverage_pct"] == row["coverage_pct"] and again["nodes_pruned"] == row["nodes_pruned"]


def test_frontier_needs_the_map_and_tree():
    view = PruneView(np.arange(2), np.zeros((2, 2)), (250, 250), 1, lambda state="rgb": None)
    with pytest.raises(ValueError, match="needs the known map"):
        FrontierPruner().retention_scores(view)


def test_grayscale_state_has_exactly_the_spec_levels():
    assert GRAY_LEVELS == (0, 40, 80, 120, 160, 200, 255)
    ep = Episode(make_sim_config("dense", 100), 3)
    seen: set[int] = set()
    for _ in range(30):  # every frame holds only the levels; together they hold all of them
        ep.advance()
        gray = ep.frame(state="gray")
        assert gray.shape == (250, 250, 1) and gray.dtype == np.uint8
        levels_now = set(np.unique(gray).tolist())
        assert levels_now <= set(GRAY_LEVELS)
        seen |= levels_now
        if seen == set(GRAY_LEVELS) and 40 in levels_now and 160 in levels_now:
            break
    assert seen == set(GRAY_LEVELS)
    rgb = ep.frame()
    # Same picture: every RGB colour but the graph's maps to one gray level; the graph's blue
    # pixels are edges (40) or nodes (80).
    palette = {tuple(PALETTES["rgb"][k]): int(PALETTES["gray"][k, 0]) for k in range(7) if k not in (P_EDGE, P_NODE)}
    colours = rgb.reshape(-1, 3)
    levels = gray.reshape(-1)
    for colour, level in palette.items():
        hit = np.all(colours == colour, axis=1)
        assert np.all(levels[hit] == level), colour
    blue = np.all(colours == PALETTES["rgb"][P_EDGE], axis=1)
    assert set(np.unique(levels[blue]).tolist()) == {40, 80}
    assert np.all(levels[levels == 255] == PALETTES["gray"][P_ROBOT, 0])


def run(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    out, err = capsys.readouterr()
    return exit_info.value.code, out, err


@pytest.mark.parametrize("rules", ["paper", "clean"])
def test_a_checkpoint_used_under_other_rules_warns_in_the_output_and_the_rows(tmp_path, capsys, rules):
    """The paper checkpoint (shipped in the package) was trained under paper: run under clean it warns."""
    out = tmp_path / "res"
    args = ["eval", "--density", "dense", "--moves", "10", "--episodes", "1", "--workers", "1", "--pruner", "random,learned"]
    label = "shipped:learned-dense-paper-authors-cpu.pt"
    code, stdout, err = run([*args, "--checkpoint", label, "--rules", rules, "--out", str(out), "--no-progress"], capsys)
    assert code == 0, err
    rows = pl.read_parquet(out / "episodes-*.parquet")
    learned = rows.filter(pl.col("pruner") == "learned")
    mismatch = rules != "paper"
    assert learned["checkpoint"].to_list() == [label] and learned["checkpoint_rules"].to_list() == ["paper"]
    assert learned["rules_mismatch"].to_list() == [mismatch]
    random = rows.filter(pl.col("pruner") == "random")
    assert random["rules_mismatch"].to_list() == [False] and random["checkpoint_rules"].to_list() == [None]
    said = [line for line in err.splitlines() if line.startswith("warning: checkpoint")]
    assert len(said) == int(mismatch)
    assert not said or f"{label} was trained under rules paper, this run uses clean" in said[0]
