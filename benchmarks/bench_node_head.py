"""Decision cost per timestep of the two action heads, cpu preset, one torch thread, the same
states: the GMM head (forward with the mean action, then the mixture density at every node) and
the node head (the node table, then the forward with the node scores).

States: the decision points of a few episodes of ``--density`` / ``--moves`` under ``--rules``
(the pruner that plays them is random; its deletions do not matter here). Each head is timed on
every state, heads interleaved state by state; untrained weights (the cost does not depend on
them).

Run:  python benchmarks/bench_node_head.py [--density moderate] [--moves 100] [--episodes 3] [--rules fair]
Last line: ``node_over_gmm_decision: <node / gmm> (gmm <A> ms, node <B> ms per decision, medians)``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from dataclasses import replace

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # repo root

import numpy as np  # noqa: E402
import torch  # noqa: E402

from graphsparse_cli.agent.gtrxl import empty_memory  # noqa: E402
from graphsparse_cli.agent.nodes import node_batch  # noqa: E402
from graphsparse_cli.agent.policy import Agent  # noqa: E402
from graphsparse_cli.config import PROFILES, make_sim_config  # noqa: E402
from graphsparse_cli.experiments.episode import Episode  # noqa: E402
from graphsparse_cli.prune.gmm import GMMScores  # noqa: E402
from graphsparse_cli.prune.node_table import node_table  # noqa: E402
from graphsparse_cli.prune.registry import make_pruner  # noqa: E402
from graphsparse_cli.train.config import PRESETS  # noqa: E402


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
    gmm_agent, node_agent = Agent(gmm_cfg).eval(), Agent(node_cfg).eval()
    scorer = GMMScores(gmm_cfg)
    memory, valid = empty_memory(1, gmm_cfg)
    sim = make_sim_config(args.density, args.moves, rules=PROFILES[args.rules])
    player = make_pruner("random")
    times: dict[str, list[float]] = {"gmm": [], "node": []}
    nodes_seen = []
    for seed in range(args.episodes):
        ep = Episode(sim, seed)
        player.reset(seed)
        while not ep.done:
            view = ep.decision_view()
            frame = torch.from_numpy(np.ascontiguousarray(view.frame(state=gmm_cfg.state))).unsqueeze(0)
            with torch.inference_mode():
                t0 = time.perf_counter()
                scorer.action = gmm_agent.act(frame, memory, valid)[0][0].double().numpy()
                scorer.retention_scores(view)
                t1 = time.perf_counter()
                ids, feats = node_table(view, view.robot_xy, node_cfg.patch_size, view.n_total)
                node_agent.node_scores(frame, memory, valid, *node_batch([(ids, feats)]))
                t2 = time.perf_counter()
            times["gmm"].append(t1 - t0)
            times["node"].append(t2 - t1)
            nodes_seen.append(len(view.node_ids))
            ep.prune(player)
            ep.advance()
    gmm_ms, node_ms = (1e3 * statistics.median(times[k]) for k in ("gmm", "node"))
    print(f"{args.density} {args.moves}, rules {args.rules}, {len(times['gmm'])} decisions of {args.episodes} episodes, "
          f"{int(np.median(nodes_seen))} prunable nodes (median), cpu preset, 1 torch thread")  # fmt: skip
    print(f"node_over_gmm_decision: {node_ms / gmm_ms:.2f} (gmm {gmm_ms:.2f} ms, node {node_ms:.2f} ms per decision, medians)")


if __name__ == "__main__":
    main()
