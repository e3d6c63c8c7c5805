"""The PPO update's cost per minibatch, with the GTrXL's lag bias as an attention mask (the
unfused path torch takes for a mask with a gradient) and as an extra key dimension
(``gtrxl.biased_attention``, what training runs), interleaved in one process.

One minibatch of ``--batch`` real-shaped samples (the preset's agent, random frames, a full
memory): forward with log-prob and value, a loss on both, backward, an Adam step. Rounds
alternate the two forms, so both see the same machine load; the ratio is of the medians.

Run:  python benchmarks/bench_ppo_update.py [--preset cpu] [--batch 128] [--rounds 6] [--threads 2]
Last line: ``ppo_minibatch_speedup: <mask / extended>x (mask <A> ms, extended <B> ms)``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # repo root

import torch  # noqa: E402
from torch import nn  # noqa: E402

from graphsparse_cli.agent import gtrxl  # noqa: E402
from graphsparse_cli.agent.gtrxl import empty_memory  # noqa: E402
from graphsparse_cli.agent.policy import Agent  # noqa: E402
from graphsparse_cli.train.config import PRESETS  # noqa: E402


def mask_form(q, k, v, key_bias, blocked):
    """The attention as a mask that carries the bias (and its gradient): the unfused path."""
    return nn.functional.scaled_dot_product_attention(q, k, v, attn_mask=key_bias[None, :, None, :] + blocked)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="cpu", choices=sorted(PRESETS))
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--steps", type=int, default=4, help="minibatches per round and form")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    cfg = PRESETS[args.preset].agent
    agent = Agent(cfg)
    opt = torch.optim.Adam(agent.parameters(), lr=1e-4)
    b = args.batch
    frames = torch.randint(0, 256, (b, cfg.image_size, cfg.image_size, cfg.channels), dtype=torch.uint8)
    memory, valid = empty_memory(b, cfg)
    memory.normal_()
    valid[:] = True
    actions = torch.randn(b, cfg.action_dim)
    extended = gtrxl.biased_attention

    def minibatch() -> None:
        step = agent.get_action_and_value(frames, memory, valid, actions)
        loss = -step.log_prob.mean() + step.value.pow(2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    times: dict[str, list[float]] = {"mask": [], "extended": []}
    forms = {"mask": mask_form, "extended": extended}
    try:
        for name in forms:  # warm-up, untimed
            gtrxl.biased_attention = forms[name]
            minibatch()
        for _ in range(args.rounds):
            for name, form in forms.items():
                gtrxl.biased_attention = form
                t0 = time.perf_counter()
                for _ in range(args.steps):
                    minibatch()
                times[name].append((time.perf_counter() - t0) / args.steps)
    finally:
        gtrxl.biased_attention = extended
    mask_ms, ext_ms = (1e3 * statistics.median(times[k]) for k in ("mask", "extended"))
    print(f"preset {args.preset}, minibatch {b}, torch threads {args.threads}, "
          f"{args.rounds} rounds x {args.steps} minibatches per form")  # fmt: skip
    print(f"ppo_minibatch_speedup: {mask_ms / ext_ms:.2f}x (mask {mask_ms:.0f} ms, extended {ext_ms:.0f} ms)")


if __name__ == "__main__":
    main()
