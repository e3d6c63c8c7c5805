"""An executor for the tests of interrupted runs: the local pool (one process), 'killed'
(Ctrl-C) once ``n`` episodes have finished, counted over every run it is handed (a kill
mid-generation of a search, or mid-sweep). It says what it is as the local pool does, so the
run sidecars it leads to read as one local worker's."""

from __future__ import annotations

from graphsparse_cli.experiments.evaluate import LocalPool


class InterruptAfter:
    kind = "local"
    worker_count = 1

    def __init__(self, n: int) -> None:
        self.left = n

    def run(self, units):
        for result in LocalPool(1).run(units):
            if self.left == 0:
                raise KeyboardInterrupt
            self.left -= 1
            yield result
