"""Training speed: ``gsparse train``'s loop for ``--timesteps`` with ``--preset``, and the same
environments stepped bare, in one run.

Checks: docs/results/performance.md, "Training speed" (timesteps/s of the cpu preset, where the
time goes, ``train_over_env``).

1. Train (a fresh run in a temporary folder, the preset's warm-up left out of the figures) with
   the loop's ``timings``: the wall time of the updates split into the trainer's policy
   forwards during the rollout, its wait for the environments (steps and resets), the PPO
   update (GAE included) and the rest (validation, checkpoints, log), and each environment's
   simulation, state rendering and idle time (waiting for the trainer), averaged over the
   environments.
2. The bare environment rate: the same ``VecEnv`` (same processes, worlds drawn the same way)
   stepped with no learner for the same number of timesteps (the untrained policy's greedy
   decisions, their forward left out of the time).

Run with the package installed (``pip install -e .``; from any folder, no ``sys.path`` edit):
      python benchmarks/bench_train.py [--preset cpu] [--timesteps 2048] [--density dense] [--moves 100]
      [--rules paper] [--set agent.action=nodes]
Smallest run: ``python benchmarks/bench_train.py --preset tiny --timesteps 256``.
Last line: ``train_over_env: <train/env> (train <X> timesteps/s, env <Y> timesteps/s)``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from graphsparse_cli.agent.gtrxl import empty_memory
from graphsparse_cli.agent.heads.base import GREEDY
from graphsparse_cli.agent.policy import Agent
from graphsparse_cli.train.config import resolve
from graphsparse_cli.train.env import VecEnv
from graphsparse_cli.train.loop import reward_of, sim_config_of, train
from graphsparse_cli.train.rollout import WorldSeeds, unzip_observations


def bare_env_rate(cfg, timesteps: int) -> tuple[float, dict[str, float]]:
    """(timesteps/s, per-environment mean times) of the training environments with no learner:
    each step takes the untrained policy's greedy decision (one batched forward, with an empty
    memory), and only the environments' steps and resets are timed."""
    n = cfg.run.envs
    envs = VecEnv(n, sim_config_of(cfg), cfg.agent, reward_of(cfg), n > 1)
    try:
        seeds = WorldSeeds(cfg.run.seed)
        frames, extras = unzip_observations(envs.call_one(i, "reset", seeds.next()) for i in range(n))
        torch.manual_seed(cfg.run.seed)
        agent = Agent(cfg.agent)
        head = agent.head
        memory, valid = empty_memory(n, cfg.agent)
        before = envs.times()
        wall = 0.0
        done = 0
        while done < timesteps:
            with torch.inference_mode():
                fr = torch.from_numpy(np.stack(frames))
                decision = head.decide(agent, fr, memory, valid, head.batch(extras, "cpu"), GREEDY)
            actions = head.env_actions(decision, extras)
            t0 = time.perf_counter()
            for i, (frame, _, info) in enumerate(envs.step(actions)):
                frames[i], extras[i] = frame, info.head[1]
                if info.done:
                    frames[i], extras[i] = envs.call_one(i, "reset", seeds.next())
            wall += time.perf_counter() - t0
            done += n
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
    print(f"env alone: {result.timesteps} timesteps, no learner: {env_rate:.1f} timesteps/s; per env (mean): "
          f"simulation {env_times['sim']:.1f} s, rendering {env_times['render']:.1f} s, idle {env_times['idle']:.1f} s "
          f"of {env_wall:.1f} s")  # fmt: skip
    print(f"train_over_env: {rate / env_rate:.2f} (train {rate:.1f} timesteps/s, env {env_rate:.1f} timesteps/s)")


if __name__ == "__main__":
    main()
