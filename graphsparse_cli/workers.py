"""Worker processes start with their math libraries on one thread.

A worker process (an environment of ``gsparse train``) runs one stream of work on one core.
Left to their defaults, numpy's OpenBLAS and OpenMP start one thread per core in every worker,
and those threads spin after each call, taking the cores the other workers need, which slows
training (``results/benchmarks/bench_train-series.txt``; an eval's episode workers gain nothing from it, so they keep the
defaults). The libraries read their thread count when they load, in the child, so the
variables are set around the start of a child (``spawn``: it inherits the environment) and
restored after.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Iterator

#: Thread counts for the BLAS and OpenMP runtimes a child loads (numpy's OpenBLAS, MKL, torch).
SINGLE_THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextmanager
def single_threaded_children() -> Iterator[None]:
    """Children started inside this block load their math libraries on one thread; the
    variables a user set themselves are kept."""
    saved = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}
    os.environ.update({k: v for k, v in SINGLE_THREAD_ENV.items() if saved[k] is None})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
