"""The pruner registry: name -> what the tool knows of that pruner (how to build it, its colour
in figures, which paired differences are reported for it). It sits above the pruners (``base``
never imports the learned pruner), so the layers point one way: base <- learned <- registry <-
experiments. A new pruner is one entry here; the CLI, the sweeps, the eval summary and every
report table and figure read it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from graphsparse_cli.prune.base import NonePruner, Pruner, RandomPruner, StickyPruner
from graphsparse_cli.prune.frontier import FrontierPruner
from graphsparse_cli.prune.tips import TipsPruner

#: A colour in figures, (B, G, R) as OpenCV draws.
Color = tuple[int, int, int]


@dataclass(frozen=True)
class PrunerSpec:
    """One registered pruner.

    build : checkpoint (or None) -> a fresh pruner; only ``learned`` reads the checkpoint.
    color : its colour in every figure.
    compare_with : the pruners it is paired against, besides the table's baseline (``none``),
        in ``gsparse eval``'s summary and the report's paired-differences table.
    """

    build: Callable[[str | None], Pruner]
    color: Color
    compare_with: tuple[str, ...] = ()


def _learned(checkpoint: str | None) -> Pruner:
    # Imported on first use: torch is only loaded by runs that need the learned pruner.
    from graphsparse_cli.agent.pruner import load_pruner

    return load_pruner(checkpoint)


#: name -> spec, in the order of every table and legend.
PRUNERS: dict[str, PrunerSpec] = {
    "none": PrunerSpec(lambda checkpoint=None: NonePruner(), (70, 70, 70)),
    "random": PrunerSpec(lambda checkpoint=None: RandomPruner(), (14, 127, 255)),
    "sticky": PrunerSpec(lambda checkpoint=None: StickyPruner(), (189, 103, 148), ("none", "random")),
    "frontier": PrunerSpec(lambda checkpoint=None: FrontierPruner(), (44, 160, 44), ("none", "random")),
    "tips": PrunerSpec(lambda checkpoint=None: TipsPruner(), (40, 39, 214), ("none", "random", "sticky")),
    "tipsdest": PrunerSpec(lambda checkpoint=None: TipsPruner("tipsdest"), (207, 190, 23), ("none", "random", "sticky", "tips")),
    "learned": PrunerSpec(_learned, (180, 119, 31), ("none", "random", "sticky", "frontier", "tips", "tipsdest")),
}


def comparison_pairs(names: list[str] | None = None) -> list[tuple[str, str]]:
    """(pruner, baseline) pairs whose paired difference is reported, in registry order; with
    ``names``, only pairs of which both are among them."""
    pairs = [(p, b) for p, spec in PRUNERS.items() for b in spec.compare_with]
    return [(p, b) for p, b in pairs if names is None or (p in names and b in names)]


def make_pruner(name: str, checkpoint: str | None = None) -> Pruner:
    """The pruner called ``name``; ``checkpoint`` selects the learned pruner's weights
    (None or ``shipped:<file>`` = the checkpoint shipped in the package)."""
    if name not in PRUNERS:
        raise ValueError(f"unknown pruner {name!r}; accepted: {', '.join(PRUNERS)}")
    return PRUNERS[name].build(checkpoint)
