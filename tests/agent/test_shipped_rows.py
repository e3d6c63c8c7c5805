"""The shipped checkpoints give the rows they gave before the decision was made faster: every
column but the timings, to the last digit, for the learned pruner under ``paper`` and ``fair``
(``tests/data/golden_shipped_learned.json``: rows of ``gsparse eval --pruner learned`` written
by the code of eac30ec; dense 150 moves, seeds 11-13, and moderate 100 moves, seeds 3-4)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from graphsparse_cli.agent.pruner import LearnedPruner
from graphsparse_cli.config import PROFILES, make_sim_config
from graphsparse_cli.episode import run_episode

GOLDEN = json.loads((Path(__file__).parents[1] / "data" / "golden_shipped_learned.json").read_text())["rows"]
PRUNERS: dict[str, LearnedPruner] = {}


@pytest.mark.parametrize("golden", GOLDEN, ids=lambda g: f"{g['rules']}-{g['density']}-{g['max_moves']}-{g['seed']}")
def test_the_shipped_checkpoint_rows_are_unchanged(golden):
    rules = golden["rules"]
    if rules not in PRUNERS:
        PRUNERS[rules] = LearnedPruner(rules=PROFILES[rules])
    config = make_sim_config(golden["density"], golden["max_moves"], rules=PROFILES[rules])
    row = run_episode(config, PRUNERS[rules], golden["seed"], golden["episode"]).row
    assert {k: row[k] for k in golden} == golden
