"""The pruner registry: name -> factory. It sits above the pruners (``base`` never imports the
learned pruner), so the layers point one way: base <- learned <- registry <- experiments."""

from __future__ import annotations

from typing import Callable

from graphsparse_cli.prune.base import NonePruner, Pruner, RandomPruner
from graphsparse_cli.prune.frontier import FrontierPruner


def _learned(checkpoint: str | None) -> Pruner:
    # Imported on first use: torch is only loaded by runs that need the learned pruner.
    from graphsparse_cli.prune.learned import LearnedPruner

    return LearnedPruner(checkpoint)


#: name -> factory taking the checkpoint (only ``learned`` reads it).
PRUNERS: dict[str, Callable[[str | None], Pruner]] = {
    "none": lambda checkpoint=None: NonePruner(),
    "random": lambda checkpoint=None: RandomPruner(),
    "frontier": lambda checkpoint=None: FrontierPruner(),
    "learned": _learned,
}


def make_pruner(name: str, checkpoint: str | None = None) -> Pruner:
    """The pruner called ``name``; ``checkpoint`` selects the learned pruner's weights
    (None or ``shipped:<file>`` = the checkpoint shipped in the package)."""
    if name not in PRUNERS:
        raise ValueError(f"unknown pruner {name!r}; accepted: {', '.join(PRUNERS)}")
    return PRUNERS[name](checkpoint)


