"""Decision cost per timestep of the two action heads, cpu preset, one torch thread, the same
states: the GMM head (forward with the mean action, then the mixture density at every node) and
the node head (the node table, then the forward with the node scores).

Checks: docs/results/performance.md, "The learned pruner's decision": a node-head decision
costs what a GMM one does (moderate 100 under ``fair``, cpu preset, one torch thread).

States: the decision points of a few episodes of ``--density`` / ``--moves`` under ``--rules``
(the pruner that plays them is random; its deletions do not matter here). Each head is timed on
every state, heads interleaved state by state; untrained weights (the cost does not depend on
them).

Run with the package installed (``pip install -e .``; from any folder, no ``sys.path`` edit):
      python benchmarks/bench_node_head.py [--density moderate] [--moves 100] [--episodes 3] [--rules fair]
Smallest run: ``python benchmarks/bench_node_head.py --moves 20 --episodes 1``.
Last line: ``node_over_gmm_decision: <node / gmm> (gmm <A> ms, node <B> ms per decision, medians)``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

import numpy as np
import torch

from graphsparse_cli.agent.config import STATE
from graphsparse_cli.agent.gtrxl import empty_memory
from graphsparse_cli.agent.heads.base import GREEDY
from graphsparse_cli.agent.policy import Agent
from graphsparse_cli.config import PROFILES, make_sim_config
from graphsparse_cli.episode import Episode
from graphsparse_cli.experiments.pruners import make_pruner
from graphsparse_cli.train.config import PRESETS


def decide_and_score(agent: Agent, scorer, view, memory, valid) -> np.ndarray:
    """One decision of ``agent``'s head on ``view``, as the learned pruner takes it, and its scores."""
    head = agent.head
    extra = head.observe(view)
    frame = torch.from_numpy(np.ascontiguousarray(view.frame(state=STATE))).unsqueeze(0)
    decision = head.decide(agent, frame, memory, valid, head.batch([extra], "cpu"), GREEDY)
    scorer.set_action(head.env_actions(decision, [extra])[0], extra)
    return scorer.retention_scores(view)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density", default="moderate")
    ap.add_argument("--moves", type=int, default=100)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--rules", default="fair", choices=sorted(PROFILES))
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    gmm_cfg = PRESETS["cpu"].agent
    node_cfg = replace(gmm_cfg, action="nodes")
    agents = {"gmm": Agent(gmm_cfg).eval(), "node": Agent(node_cfg).eval()}
    scorers = {name: agent.head.scorer() for name, agent in agents.items()}
    memory, valid = empty_memory(1, gmm_cfg)
    sim = make_sim_config(args.density, args.moves, rules=PROFILES[args.rules])
    player = make_pruner("random")
    times: dict[str, list[float]] = {name: [] for name in agents}
    nodes_seen = []
    for seed in range(args.episodes):
        ep = Episode(sim, seed)
        player.reset(seed)
        while not ep.done:
            view = ep.decision_view()
            with torch.inference_mode():
                for name, agent in agents.items():  # interleaved, state by state
                    t0 = time.perf_counter()
                    decide_and_score(agent, scorers[name], view, memory, valid)
                    times[name].append(time.perf_counter() - t0)
            nodes_seen.append(len(view.node_ids))
            ep.prune(player)
            ep.advance()
    gmm_ms, node_ms = (1e3 * statistics.median(times[k]) for k in ("gmm", "node"))
    print(f"{args.density} {args.moves}, rules {args.rules}, {len(times['gmm'])} decisions of {args.episodes} episodes, "
          f"{int(np.median(nodes_seen))} prunable nodes (median), cpu preset, 1 torch thread")  # fmt: skip
    print(f"node_over_gmm_decision: {node_ms / gmm_ms:.2f} (gmm {gmm_ms:.2f} ms, node {node_ms:.2f} ms per decision, medians)")


if __name__ == "__main__":
    main()
