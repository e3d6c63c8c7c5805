from __future__ import annotations

import math

import numpy as np

from graphsparse_cli.config import make_sim_config
from graphsparse_cli.explore.explorer import Explorer
from graphsparse_cli.explore.growth import add_node, new_tree
from graphsparse_cli.explore.travel import ARRIVED, BLOCKED, COLLIDED, R_COLLISIONS, R_DISTANCE, R_X, R_Y, follow_path, travel
from graphsparse_cli.explore.tree import ROOT, reserve
from graphsparse_cli.sim.knownmap import FREE_SEEN, new_known_map
from graphsparse_cli.sim.sensing import mark_obstacle
from graphsparse_cli.sim.world import make_world


def _robot(x, y):
    return np.array([x, y, 0.0, 0.0, 0.0])


def test_travel_in_open_space_arrives_and_senses_along_the_way():
    km = new_known_map(np.zeros((250, 250), dtype=np.uint8))
    robot = _robot(20.0, 125.0)
    assert travel(km, robot, 80.0, 125.0, 2.0) == ARRIVED
    assert (robot[R_X], robot[R_Y]) == (80.0, 125.0)
    assert math.isclose(robot[R_DISTANCE], 60.0) and robot[R_COLLISIONS] == 0
    assert km.flags[125, 100] & FREE_SEEN and km.flags[125, 50] & FREE_SEEN  # seen on the way


def test_collision_backs_off_2_px_counts_and_ends_the_move():
    grid = np.zeros((250, 250), dtype=np.uint8)
    grid[100:150, 60] = 1  # a wall across the path at x = 60
    km = new_known_map(grid)
    for y in range(100, 150):  # already known: no new obstacle, so only a collision can stop it
        mark_obstacle(km, 60, y)
    robot = _robot(55.0, 125.0)
    assert travel(km, robot, 70.0, 125.0, 2.0) == COLLIDED
    # 56, 57, 58 are clear; landing on 59 is 8-adjacent to the wall: back off 2 px to 57
    assert robot[R_COLLISIONS] == 1
    assert (robot[R_X], robot[R_Y]) == (57.0, 125.0)
    assert math.isclose(robot[R_DISTANCE], 4.0 + 2.0)


def test_a_newly_seen_obstacle_blocks_the_line_and_stops_the_move():
    grid = np.zeros((250, 250), dtype=np.uint8)
    grid[120:131, 100:103] = 1  # a block 60 px ahead, beyond the 21 px field of view
    km = new_known_map(grid)
    robot = _robot(40.0, 125.0)
    assert travel(km, robot, 140.0, 125.0, 2.0) == BLOCKED
    assert robot[R_COLLISIONS] == 0 and 70.0 < robot[R_X] < 99.0  # stopped once it saw the block


def test_follow_path_cuts_corners_around_a_known_wall():
    grid = np.zeros((250, 250), dtype=np.uint8)
    km = new_known_map(grid)
    for y in range(100, 161):  # a known wall at x = 100 from y = 100 to 160
        mark_obstacle(km, 100, y)
    tree = new_tree((80.0, 150.0), 250, 250)
    tree = reserve(tree, 8)
    chain = [(80.0, 120.0), (80.0, 90.0), (100.0, 90.0), (120.0, 90.0), (120.0, 120.0), (120.0, 150.0)]
    parent = ROOT
    ids = [ROOT]
    for x, y in chain:
        parent = add_node(tree, km.flags, x, y, parent)
        ids.append(parent)
    path = np.array(ids, dtype=np.int32)
    robot = _robot(80.0, 150.0)
    assert follow_path(km, tree, path, len(path), robot, 2.0) == (ARRIVED, ids[-1])
    assert (robot[R_X], robot[R_Y]) == (120.0, 150.0)
    straight = sum(math.dist(a, b) for a, b in zip([(80.0, 150.0)] + chain[:-1], chain))
    assert robot[R_DISTANCE] < straight - 1.0  # corners were cut
    assert robot[R_COLLISIONS] == 0


def test_every_fifth_growth_attempt_follows_a_tree_path():
    config = make_sim_config("dense", 400)
    ex = Explorer(make_world(7, config.world), config)
    fallbacks = 0
    for _ in range(150):
        result = ex.step()
        if not result.moved:
            break
        assert result.fallback == (result.attempts > 0 and result.attempts % 5 == 0)
        fallbacks += result.fallback
    assert fallbacks > 0
