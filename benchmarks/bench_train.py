"""Training speed: ``gsparse train``'s loop for ``--timesteps`` with ``--preset``, and the same
environments stepped bare, in one run.

1. Train (a fresh run in a temporary folder, the preset's warm-up left out of the figures) with
   the loop's ``timings``: the wall time of the updates split into the trainer's policy
   forwards during the rollout, its wait for the environments (steps and resets), the PPO
   update (GAE included) and the rest (validation, checkpoints, log), and each environment's
   simulation, state rendering and idle time (waiting for the trainer), averaged over the
   environments.
2. The bare environment rate: the same ``VecEnv`` (same processes, worlds drawn the same way)
   stepped with one fixed action (the untrained policy's mean action on a first state) and no
   learner, for the same number of timesteps.

Run:  python benchmarks/bench_train.py [--preset cpu] [--timesteps 2048] [--density dense] [--moves 100]
      [--rules paper] [--set agent.action=nodes]
Last line: ``train_over_env: <train/env> (train <X> timesteps/s, env <Y> timesteps/s)``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # repo root

import numpy as np  # noqa: E402
import torch  # noqa: E402

from graphsparse_cli.agent.gtrxl import empty_memory  # noqa: E402
from graphsparse_cli.agent.policy import Agent  # noqa: E402
from graphsparse_cli.train.config import resolve  # noqa: E402
from graphsparse_cli.train.env import VecEnv  # noqa: E402
from graphsparse_cli.train.loop import WorldSeeds, reward_of, sim_config_of, train  # noqa: E402


def bare_env_rate(cfg, timesteps: int) -> tuple[float, dict[str, float]]:
    """(timesteps/s, per-environment mean times) of the training environments under one fixed action."""
    n = cfg.run.envs
    envs = VecEnv(n, sim_config_of(cfg), cfg.agent, reward_of(cfg), n > 1)
    try:
        seeds = WorldSeeds(cfg.run.seed)
        frames = [envs.call_one(i, "reset", seeds.next()) for i in range(n)]
        torch.manual_seed(cfg.run.seed)
        agent = Agent(cfg.agent)
        memory, valid = empty_memory(1, cfg.agent)
        with torch.inference_mode():
            action, _ = agent.act(torch.from_numpy(frames[0]).unsqueeze(0), memory, valid)
        actions = np.repeat(action.numpy().astype(np.float64), n, axis=0)
        nodes = cfg.agent.action == "nodes"  # the node head's fixed action: equal keys (the patch rule's tie order)
        tables = [table for _, table in envs.node_info()] if nodes else None
        before = envs.times()
        t0 = time.perf_counter()
        done = 0
        while done < timesteps:
            if nodes:
                actions = [np.zeros(ids.shape) for ids, _ in tables]
            for i, (_, _, info) in enumerate(envs.step(actions)):
                if nodes:
                    tables[i] = info.nodes[1]
                if info.done:
                    envs.call_one(i, "reset", seeds.next())
                    if nodes:
                        tables[i] = envs.call_one(i, "node_info")[1]
            done += n
        wall = time.perf_counter() - t0
        after = envs.times()
    finally:
        envs.close()
    means = {k: sum(a[k] - b[k] for a, b in zip(after, before)) / n for k in after[0]}
    return done / wall, means


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--timesteps", type=int, default=2048)
    ap.add_argument("--density", default="dense")
    ap.add_argument("--moves", type=int, default=100)
    ap.add_argument("--rules", default="paper", help="rule profile: paper, clean or fair")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="extra section.field=value (repeatable)")
    args = ap.parse_args()
    sets = [f"run.timesteps={args.timesteps}", f"run.density={args.density}", f"run.moves={args.moves}", *args.sets]
    cfg = resolve(args.preset, sets=sets, rules=args.rules)
    n = cfg.run.envs
    print(f"preset {cfg.preset}, head {cfg.agent.action}, rules {args.rules}, {args.density} {args.moves}, {n} envs, "
          f"update {cfg.ppo.update_timesteps} timesteps, "
          f"{os.cpu_count()} cores, torch threads {torch.get_num_threads()} in the trainer")  # fmt: skip
    timings: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        result = train(cfg, Path(tmp) / "run", device="cpu", progress=False, timings=timings)
    wall = sum(timings[k] for k in ("policy", "env_wait", "update", "other"))
    rate = result.timesteps / wall
    print(f"train: {result.timesteps} timesteps in {result.updates} updates, {wall:.1f} s (warm-up left out): "
          f"{rate:.1f} timesteps/s")
    print("  trainer:        " + ", ".join(
        f"{name} {timings[key]:.1f} s ({100 * timings[key] / wall:.0f} %)"
        for name, key in (
            ("policy forward", "policy"), ("waits for envs", "env_wait"), ("PPO update", "update"), ("other", "other")
        )
    ))  # fmt: skip
    print("  per env (mean): " + ", ".join(
        f"{name} {timings[key] / n:.1f} s ({100 * timings[key] / n / wall:.0f} %)"
        for name, key in (("simulation", "env_sim"), ("rendering", "env_render"), ("waits for trainer", "env_idle"))
    ))  # fmt: skip
    env_rate, env_times = bare_env_rate(cfg, result.timesteps)
    env_wall = result.timesteps / env_rate
    print(f"env alone: {result.timesteps} timesteps, fixed action, no learner: {env_rate:.1f} timesteps/s; per env (mean): "
          f"simulation {env_times['sim']:.1f} s, rendering {env_times['render']:.1f} s, idle {env_times['idle']:.1f} s "
          f"of {env_wall:.1f} s")  # fmt: skip
    print(f"train_over_env: {rate / env_rate:.2f} (train {rate:.1f} timesteps/s, env {env_rate:.1f} timesteps/s)")


if __name__ == "__main__":
    main()
