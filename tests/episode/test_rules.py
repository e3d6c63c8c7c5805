"""Rule profiles (docs/rules.md §0): the bundles, overrides, and the clean profile's regression."""

from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path

import pytest

from graphsparse_cli.config import PROFILES, RULE_CHOICES, Rules, make_rules, make_sim_config, parse_sim_sets
from graphsparse_cli.episode import run_episode
from graphsparse_cli.experiments.pruners import make_pruner

GOLDEN = json.loads((Path(__file__).parents[1] / "data" / "golden_clean_v1.json").read_text())["rows"]
VALUE_COLUMNS = [
    "coverage_pct", "moves", "growth_attempts", "timesteps", "end_reason", "nodes_end", "nodes_peak",
    "nodes_mean", "nodes_grown", "nodes_pruned", "nodes_invalidated", "growth_failures", "collisions", "distance_px",
]  # fmt: skip


def test_paper_profile_is_the_default_and_exactly_its_bundle():
    paper = PROFILES["paper"]
    assert make_sim_config("dense").rules == paper == Rules()
    assert paper.label() == "paper" and PROFILES["clean"].label() == "clean"
    expected_paper = {
        "start": "fixed", "start_clearing": 21.0, "ray": "authors", "known_obstacles": "touch", "initial_scan": True,
        "reported_coverage": "gain", "node_clearance": 2, "disks": "authors", "bounds": "authors",
        "first_step_skips_reach": True, "invalidation": "subtree", "reanchor": True, "visited_exclusion": True,
        "candidate_order": "hash", "corridor": "authors", "fallback_target": "farthest", "fallback_path": "authors",
        "travel": "authors",
        "walk_off": True, "budget": "counter", "random_scope": "global", "patch_count": "floor",
        "tie_order": "persistent", "preloop_step": True,
        "timeout_model": False,
    }  # fmt: skip
    assert asdict(paper) == expected_paper
    clean = asdict(PROFILES["clean"])
    # every rule field but the opt-in timeout model differs between the two bundles, and clean
    # takes the second choice of each named rule
    assert all(clean[k] != v for k, v in expected_paper.items() if k != "timeout_model")
    assert clean["timeout_model"] is False
    assert all(clean[k] == RULE_CHOICES[k][1] for k in RULE_CHOICES)
    assert clean["node_clearance"] == 5 and clean["start_clearing"] == 40.0


def test_override_one_field_and_the_label_says_so():
    rules = make_rules("paper", parse_sim_sets(["sim.node_clearance=5", "sim.walk_off=false"]))
    assert rules.node_clearance == 5 and rules.walk_off is False
    assert rules.label() == "paper+node_clearance=5,walk_off=false"
    row_cols = make_sim_config("dense", rules=rules).rule_columns()
    assert row_cols["rules"] == rules.label() and row_cols["rule_node_clearance"] == 5
    assert {f"rule_{f.name}" for f in fields(Rules)} <= set(row_cols)
    assert make_sim_config("dense", rules=rules).digest() != make_sim_config("dense").digest()


@pytest.mark.parametrize(
    "profile, sets, message",
    [
        ("fancy", {}, "unknown rules profile 'fancy'; accepted: paper, clean"),
        ("paper", {"warp": "1"}, "unknown setting sim.warp"),
        ("paper", {"node_clearance": "two"}, "sim.node_clearance takes an integer"),
        ("paper", {"walk_off": "maybe"}, "sim.walk_off takes true or false"),
        ("paper", {"travel": "teleport"}, "sim.travel takes one of authors, substep"),
    ],
)
def test_bad_rules_raise_what_is_accepted(profile, sets, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        make_rules(profile, sets)


def test_parse_sim_sets_rejects_other_sections():
    with pytest.raises(ValueError, match="--set takes sim.field=value"):
        parse_sim_sets(["ppo.learning_rate=1"])


@pytest.mark.parametrize("density_clean, moves", [("open", 100), ("sparse", 100), ("sparse", 400)])
def test_clean_profile_reproduces_v1_rows(density_clean, moves):
    """--rules clean --density open / sparse gives today's (v1) --density sparse / moderate rows."""
    rows = [r for r in GOLDEN if r["density_clean"] == density_clean and r["max_moves"] == moves and r["pruner"] != "learned"]
    rows = [r for r in rows if r["seed"] < 4]
    assert rows
    config = make_sim_config(density_clean, moves, rules="clean")
    for golden in rows:
        got = run_episode(config, make_pruner(golden["pruner"]), golden["seed"]).row
        for col in VALUE_COLUMNS:
            expected = golden[col] if isinstance(golden[col], str) else pytest.approx(golden[col], rel=1e-12, abs=1e-9)
            assert got[col] == expected, (golden["pruner"], golden["seed"], col)
