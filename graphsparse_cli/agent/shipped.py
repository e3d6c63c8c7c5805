"""Where the learned pruner's checkpoint comes from, without importing torch.

The default checkpoint follows the run's rules: ``paper`` and ``fair`` have the checkpoint
trained under them (:data:`SHIPPED_BY_PROFILE`), and rules that are no profile take the one of the
profile they are nearest to (:meth:`graphsparse_cli.config.Rules.profile`: fewest fields
changed, ``paper`` on ties). Every checkpoint records its rules (``config.sim``), so a row of a
checkpoint run under other rules is still flagged (``rules_mismatch``).

Result rows record the checkpoint as a *label*: ``shipped:<file>`` for a checkpoint shipped in
the package (``graphsparse_cli/checkpoints/``), otherwise the path the user gave.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from graphsparse_cli.config import Rules

CHECKPOINT_DIR = Path(__file__).resolve().parent.parent / "checkpoints"
#: ``paper``'s default: the GMM head trained under ``paper`` (docs: "The shipped checkpoints").
SHIPPED_CHECKPOINT = CHECKPOINT_DIR / "learned-dense-paper-authors-cpu.pt"
#: ``fair``'s default: the linear rule ``gsparse evolve`` found under ``fair``, picked on
#: validation worlds, where it beat the node-head network below (docs: "The shipped checkpoints").
FAIR_CHECKPOINT = CHECKPOINT_DIR / "learned-fair-es.pt"
#: The node-head network trained under ``fair`` (its default before the linear rule): the
#: network a run under ``fair`` takes where it needs one (:func:`network_checkpoint`).
FAIR_NETWORK = CHECKPOINT_DIR / "learned-fair-cpu.pt"
#: The default checkpoint of each rule profile. ``clean`` has none of its own (the one trained
#: under it read the retired v1 actor): it takes ``paper``'s, and its rows are flagged
#: ``rules_mismatch`` with a warning, as for any checkpoint run under other rules.
SHIPPED_BY_PROFILE: dict[str, Path] = {"paper": SHIPPED_CHECKPOINT, "clean": SHIPPED_CHECKPOINT, "fair": FAIR_CHECKPOINT}
#: The shipped network of each profile: what :class:`~graphsparse_cli.agent.pruner.LearnedPruner`
#: and Gym's ``LearnedPolicy`` load without a checkpoint (they run networks only).
NETWORK_BY_PROFILE: dict[str, Path] = {"paper": SHIPPED_CHECKPOINT, "clean": SHIPPED_CHECKPOINT, "fair": FAIR_NETWORK}
SHIPPED_PREFIX = "shipped:"
SHIPPED_LABEL = SHIPPED_PREFIX + SHIPPED_CHECKPOINT.name


def shipped_checkpoint(rules: Rules | None = None) -> Path:
    """The default checkpoint of a run under ``rules`` (None: the ``paper`` profile's)."""
    return SHIPPED_CHECKPOINT if rules is None else SHIPPED_BY_PROFILE[rules.profile()]


def network_checkpoint(rules: Rules | None = None) -> Path:
    """The shipped network of a run under ``rules`` (None: ``paper``'s)."""
    return SHIPPED_CHECKPOINT if rules is None else NETWORK_BY_PROFILE[rules.profile()]


def network_path(checkpoint: Path | str | None, rules: Rules | None = None) -> Path:
    """The network file a ``--checkpoint`` value names (None: :func:`network_checkpoint` of ``rules``)."""
    return network_checkpoint(rules) if checkpoint is None else checkpoint_path(checkpoint)


def checkpoint_label(path: Path | str | None, rules: Rules | None = None) -> str:
    """The label rows record for a ``--checkpoint`` value (None = the default of ``rules``)."""
    return SHIPPED_PREFIX + shipped_checkpoint(rules).name if path is None else str(path)


def checkpoint_path(label: Path | str | None, rules: Rules | None = None) -> Path:
    """The file behind a label: ``shipped:<file>`` -> the packaged file, None -> the default
    of ``rules``."""
    if label is None:
        return shipped_checkpoint(rules)
    text = str(label)
    if text.startswith(SHIPPED_PREFIX):
        return CHECKPOINT_DIR / text[len(SHIPPED_PREFIX) :]
    return Path(text)


def default_label(rules_label: str) -> str:
    """The checkpoint label a run under the rules ``rules_label`` (a row's ``rules``:
    ``<profile>`` or ``<profile>+<changes>``) takes by default."""
    return SHIPPED_PREFIX + SHIPPED_BY_PROFILE[rules_label.split("+")[0]].name
