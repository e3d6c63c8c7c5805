"""Steps/s of the pruning MDP: through ``gymnasium.make`` vs the class directly, and vectorised by
``gymnasium.vector.AsyncVectorEnv`` vs our ``VecEnv`` (worker processes, the trainer's).

Checks: docs/results/performance.md, "The Gymnasium environment" (steps/s through ``gymnasium.make``
and directly; AsyncVectorEnv against ``VecEnv``). Needs the ``[gym]`` extra.

Every variant steps the same fixed random GMM action on ``--density`` / ``--moves`` episodes of
training-range worlds for ``--steps`` steps after a warm-up; the vector variants run ``--envs``
environments, one process each, in ``--repeats`` interleaved rounds (the median is printed). Two AsyncVectorEnv protocols:

- ``gym_async``: like for like with our ``VecEnv`` (and the trainer): autoreset off, the
  finished environments reset after the step (``reset_mask``), on the same world sequence.
- ``gym_same_step``: gymnasium's SAME_STEP autoreset, the reset inside the step's round trip
  (overlapping the other environments' steps), on worlds drawn by the environments' own RNG.

Run with the package installed (``pip install -e .``; from any folder, no ``sys.path`` edit):
      python benchmarks/bench_gym.py [--density dense] [--moves 100] [--steps 600] [--envs 2] [--repeats 5]
Smallest run: ``python benchmarks/bench_gym.py --steps 60 --repeats 1``.
Last line: ``steps_per_s: make=<> direct=<> gym_async=<> gym_same_step=<> vecenv=<>``.
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np

from graphsparse_cli.agent.config import AgentConfig
from graphsparse_cli.config import make_sim_config
from graphsparse_cli.gym import ENV_ID, make_prune_env
from graphsparse_cli.train.env import VecEnv
from graphsparse_cli.train.reward import Reward

WORLD0 = 1 << 40


def single(env, action: np.ndarray, steps: int) -> float:
    world = [WORLD0]
    env.reset(seed=world[0])

    def run(n: int) -> None:
        for _ in range(n):
            if env.step(action)[2]:
                world[0] += 1
                env.reset(seed=world[0])

    run(20)  # warm-up: kernels loaded, first frames drawn
    t0 = time.perf_counter()
    run(steps)
    return steps / (time.perf_counter() - t0)


def gym_async(args, action: np.ndarray, same_step: bool) -> float:
    fns = [lambda: make_prune_env(args.density, args.moves) for _ in range(args.envs)]
    mode = gymnasium.vector.AutoresetMode.SAME_STEP if same_step else gymnasium.vector.AutoresetMode.DISABLED
    env = gymnasium.vector.AsyncVectorEnv(fns, autoreset_mode=mode)
    actions = np.stack([action] * args.envs)
    worlds = [WORLD0 + i for i in range(args.envs)]
    env.reset(seed=list(worlds))

    def run(n: int) -> None:
        for _ in range(n):
            _, _, terminated, truncated, _ = env.step(actions)
            done = terminated | truncated
            if not same_step and done.any():  # as VecEnv: reset the finished ones, next worlds
                for i in np.flatnonzero(done):
                    worlds[i] += args.envs
                env.reset(seed=list(worlds), options={"reset_mask": done})

    run(20)
    t0 = time.perf_counter()
    run(args.steps // args.envs)
    wall = time.perf_counter() - t0
    env.close()
    return args.envs * (args.steps // args.envs) / wall


def vecenv(args, action: np.ndarray) -> float:
    env = VecEnv(args.envs, make_sim_config(args.density, args.moves), AgentConfig(), Reward(), processes=True)
    actions = np.stack([action] * args.envs)
    worlds = [WORLD0 + i for i in range(args.envs)]
    for i in range(args.envs):
        env.call_one(i, "reset", worlds[i])

    def run(n: int) -> None:
        for _ in range(n):
            for i, (_, _, info) in enumerate(env.step(actions)):
                if info.done:
                    worlds[i] += args.envs
                    env.call_one(i, "reset", worlds[i])

    run(20)
    t0 = time.perf_counter()
    run(args.steps // args.envs)
    wall = time.perf_counter() - t0
    env.close()
    return args.envs * (args.steps // args.envs) / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density", default="dense")
    ap.add_argument("--moves", type=int, default=100)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--envs", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5, help="interleaved rounds of the vector variants (median)")
    args = ap.parse_args()
    action = np.random.default_rng(0).normal(size=AgentConfig().action_dim).astype(np.float32)
    made = single(gymnasium.make(ENV_ID, density=args.density, moves=args.moves), action, args.steps)
    direct = single(make_prune_env(args.density, args.moves), action, args.steps)
    runs: dict[str, list[float]] = {"a": [], "same": [], "v": []}
    for _ in range(args.repeats):  # interleaved: a drifting machine hits every variant alike
        runs["a"].append(gym_async(args, action, same_step=False))
        runs["same"].append(gym_async(args, action, same_step=True))
        runs["v"].append(vecenv(args, action))
    a, same, v = (float(np.median(runs[k])) for k in ("a", "same", "v"))
    print(f"{args.density} {args.moves}, {args.steps} steps each; vectorised with {args.envs} processes, "
          f"median of {args.repeats} interleaved rounds")  # fmt: skip
    print(f"gymnasium.make (checker + order wrappers): {made:8.1f} steps/s")
    print(f"PruneEnv directly:                         {direct:8.1f} steps/s")
    print(f"AsyncVectorEnv, reset after the step:      {a:8.1f} steps/s")
    print(f"AsyncVectorEnv, SAME_STEP autoreset:       {same:8.1f} steps/s")
    print(f"our VecEnv (the trainer's):                {v:8.1f} steps/s")
    print(f"steps_per_s: make={made:.1f} direct={direct:.1f} gym_async={a:.1f} gym_same_step={same:.1f} vecenv={v:.1f}")


if __name__ == "__main__":
    main()
