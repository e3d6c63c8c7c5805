"""The learned pruner's decision time, quiet and beside busy cores, at one torch thread and at
the process's default.

One decision is :meth:`LearnedPruner.gmm_action` on a rendered dense-world state (tokenizer,
GTrXL with its memory, actor; the shipped checkpoint unless ``--checkpoint``), timed as the
median of ``--decisions`` calls after a warm-up. The competing load is ``--load`` busy
processes (a Python loop each), started before and stopped after each block; the thread counts
are interleaved within a block, ``--rounds`` times. The learned pruner runs on one thread
(``LearnedPruner(threads=1)``, the default); ``default`` is torch's own choice here.

Run:  python benchmarks/bench_decision_load.py [--load 0,1,2] [--decisions 60] [--rounds 3]
Last line: ``decision_under_load_over_quiet: <ms beside the heaviest load / ms quiet, one thread>``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # repo root

import torch  # noqa: E402

from graphsparse_cli.config import make_sim_config  # noqa: E402
from graphsparse_cli.experiments.episode import Episode  # noqa: E402
from graphsparse_cli.prune.learned import LearnedPruner  # noqa: E402


def _burn(stop) -> None:
    while not stop.is_set():
        pass


def decision_ms(pruner: LearnedPruner, frame, decisions: int) -> float:
    pruner.reset(0)
    for _ in range(5):
        pruner.gmm_action(frame)
    times = []
    for _ in range(decisions):
        t0 = time.perf_counter()
        pruner.gmm_action(frame)
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--load", default="0,1,2", help="comma list of busy-process counts")
    ap.add_argument("--decisions", type=int, default=60)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--checkpoint", default=None)
    args = ap.parse_args()
    default = torch.get_num_threads()
    pruner = LearnedPruner(args.checkpoint, threads=None)
    frame = Episode(make_sim_config("dense", 100), 0).frame(state=pruner.cfg.state)
    loads = [int(x) for x in args.load.split(",")]
    print(f"{os.cpu_count()} cores, torch default threads {default}; checkpoint {pruner.checkpoint}; "
          f"ms per decision, median of {args.decisions}, median over {args.rounds} rounds")
    quiet = heavy = float("nan")
    for load in loads:
        stop = mp.Event()
        procs = [mp.Process(target=_burn, args=(stop,), daemon=True) for _ in range(load)]
        for p in procs:
            p.start()
        time.sleep(0.5)
        ms: dict[int, list[float]] = {default: [], 1: []}
        try:
            for _ in range(args.rounds):
                for threads in ms:
                    torch.set_num_threads(threads)
                    ms[threads].append(decision_ms(pruner, frame, args.decisions))
        finally:
            stop.set()
            for p in procs:
                p.join()
        one, dflt = statistics.median(ms[1]), statistics.median(ms[default])
        print(f"busy processes {load}: 1 thread {one:.2f} ms, {default} threads (default) {dflt:.2f} ms")
        if load == 0:
            quiet = one
        heavy = one
    print(f"decision_under_load_over_quiet: {heavy / quiet:.2f}")


if __name__ == "__main__":
    main()
