"""The paper rules of docs/rules.md §1-5 for whole episodes: the one-counter budget, the initial
scan, visited nodes, the coverage columns, and the golden paper rows; checked against
independent references (tests/paper_refs.py) or by counting what the implementation did
through a thin wrapper. Episodes are short (moves <= 30) but for the golden rows."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from paper_refs import CLEAN, PAPER, _record_dests

import graphsparse_cli.explore.explorer as explorer_mod
from graphsparse_cli.config import PROFILES, WorldConfig, make_sim_config
from graphsparse_cli.episode import END_COUNTER, END_COVERAGE, END_GROWTH, Episode, run_episode
from graphsparse_cli.experiments.pruners import make_pruner
from graphsparse_cli.explore.explorer import Explorer
from graphsparse_cli.explore.travel import R_HEADING
from graphsparse_cli.prune.base import NonePruner, RandomPruner
from graphsparse_cli.sim.knownmap import NEAR_FREE, new_known_map
from graphsparse_cli.sim.sensing import sense
from graphsparse_cli.sim.world import make_world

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


GOLDEN_PAPER = json.loads((Path(__file__).parents[1] / "data" / "golden_paper_v3.json").read_text())["rows"]


@pytest.mark.parametrize("golden", GOLDEN_PAPER, ids=lambda g: f"{g['density']}-{g['max_moves']}-{g['pruner']}-{g['seed']}")
def test_paper_rows_are_those_of_before_the_sensing_skip(golden):
    """The authors' travel skips the cast after a collision (the pose of the last cast); every
    row of these episodes, collisions included, is the one the unskipped travel gave."""
    config = make_sim_config(golden["density"], golden["max_moves"], rules=PROFILES["paper"])
    row = run_episode(config, make_pruner(golden["pruner"]), golden["seed"]).row
    for key, want in golden.items():
        got = row[key]
        assert (round(got, 9) if isinstance(got, float) else got) == want, key
