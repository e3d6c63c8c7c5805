"""Learned-pruner figures: parameter counts, policy time per pruning decision, training SPS.

Checks: docs/results/performance.md, "The learned pruner's decision" (ms per decision at batch 1
and batch 8, per preset, on one thread and on the default threads, and the parameter counts).

- parameters of each preset's agent (``paper`` should be ~117 M, the Table II architecture);
- policy time per decision: one forward pass (tokenizer, GTrXL with a full memory, heads,
  mean action) at batch 1 (what ``gsparse eval`` pays per timestep) and batch N (one batched
  forward serving N environments in training), on the rendered frame of a real episode;
- training SPS of the ``tiny`` preset: a short real run (``--tiny-timesteps``), processes as in
  ``gsparse train``; for ``cpu`` and ``paper`` read the ``sps`` column of a run's
  ``train_log.parquet`` (``--log``), since one of their updates takes tens of seconds.

Run with the package installed (``pip install -e .``; from any folder, no ``sys.path`` edit):
      python benchmarks/bench_policy.py [--presets tiny,cpu,paper] [--batch 8] [--log RUN/train_log.parquet]
Smallest run: ``python benchmarks/bench_policy.py --presets tiny --repeats 2 --tiny-timesteps 64``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from graphsparse_cli.agent.config import STATE
from graphsparse_cli.agent.heads.base import GREEDY
from graphsparse_cli.agent.policy import Agent, parameter_count
from graphsparse_cli.config import make_sim_config
from graphsparse_cli.episode import Episode
from graphsparse_cli.train.config import PRESETS, resolve
from graphsparse_cli.train.loop import train


def decision_ms(
    agent: Agent, frame: torch.Tensor, batch: int, device: torch.device, repeats: int, mode: str = "inference"
) -> float:
    """ms per GMM-head decision at ``batch``; ``mode``: ``no_grad`` (actor, critic and log-prob
    under torch.no_grad), ``inference`` (the same under torch.inference_mode) or ``act``
    (inference mode, no critic: what the learned pruner runs)."""
    cfg = agent.cfg
    x = frame.expand(batch, -1, -1, -1).contiguous().to(device)
    memory = torch.randn(batch, cfg.layers, cfg.mem_len, cfg.d_model, device=device)
    valid = torch.ones(batch, cfg.mem_len, dtype=torch.bool, device=device)
    def forward():
        agent.head.decide(agent, x, memory, valid, None, GREEDY, with_value=mode != "act")

    with torch.no_grad() if mode == "no_grad" else torch.inference_mode():
        for _ in range(2):
            forward()
        if device.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        for _ in range(repeats):
            forward()
        if device.type == "cuda":
            torch.cuda.synchronize()
    return 1e3 * (time.perf_counter() - t0) / repeats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="tiny,cpu,paper")
    ap.add_argument("--batch", type=int, default=8, help="N of the batched forward")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--tiny-timesteps", type=int, default=256)
    ap.add_argument("--log", type=Path, action="append", default=[], help="train_log.parquet of a run (repeatable)")
    args = ap.parse_args()
    device = torch.device(args.device)
    ep = Episode(make_sim_config("dense", 100), seed=3)
    for _ in range(20):
        ep.advance()
    frame = torch.from_numpy(ep.frame(state=STATE)).unsqueeze(0)
    threads = torch.get_num_threads()
    print(f"device {device}, torch threads {threads}; ms per decision (b = batch; act = actor only, what the learned "
          "pruner runs; 1t = one torch thread, as in a pool worker)")
    print(f"{'preset':<7} {'parameters':>12} {'b=1 no_grad':>12} {'b=1 infer':>10} {'b=1 act':>8} "
          f"{'b=1 act 1t':>11} {f'b={args.batch} infer':>11} {'per env':>8}")  # fmt: skip
    for name in args.presets.split(","):
        torch.manual_seed(0)
        agent = Agent(PRESETS[name].agent).to(device).eval()
        reps = max(2, args.repeats // (10 if name == "paper" and device.type == "cpu" else 1))
        plain = decision_ms(agent, frame, 1, device, reps, "no_grad")
        one = decision_ms(agent, frame, 1, device, reps)
        act = decision_ms(agent, frame, 1, device, reps, "act")
        torch.set_num_threads(1)
        single = decision_ms(agent, frame, 1, device, reps, "act")
        torch.set_num_threads(threads)
        many = decision_ms(agent, frame, args.batch, device, reps)
        print(f"{name:<7} {parameter_count(agent):>12,} {plain:>12.2f} {one:>10.2f} {act:>8.2f} "
              f"{single:>11.2f} {many:>11.2f} {many / args.batch:>8.2f}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        cfg = resolve("tiny", sets=[f"run.timesteps={args.tiny_timesteps}"])
        t0 = time.perf_counter()
        result = train(cfg, Path(tmp) / "run", device=args.device, progress=False)
        wall = time.perf_counter() - t0
        sps = result.log["sps"].to_list()
        median = sorted(sps)[len(sps) // 2]
        print(f"tiny training: {result.timesteps} timesteps, {result.updates} updates, SPS per update median "
              f"{median:.0f}, overall incl. warm-up and process start {result.timesteps / wall:.0f}")  # fmt: skip
    for path in args.log:
        import polars as pl

        log = pl.read_parquet(path)
        print(f"{path}: {log.height} updates, {log['timesteps'].max()} timesteps in {log['wall_s'].max():.0f} s, "
              f"SPS median {log['sps'].median():.1f} (min {log['sps'].min():.1f}, max {log['sps'].max():.1f})")  # fmt: skip


if __name__ == "__main__":
    main()
