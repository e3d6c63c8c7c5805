"""Where the learned pruner's checkpoint comes from, without importing torch.

Result rows record the checkpoint as a *label*: ``shipped:<file>`` for the checkpoint shipped in
the package (``graphsparse_cli/checkpoints/``), otherwise the path the user gave.
"""

from __future__ import annotations

from pathlib import Path

CHECKPOINT_DIR = Path(__file__).resolve().parent.parent / "checkpoints"
#: The default: the authors' actor trained under ``paper`` (README, "The shipped checkpoint").
SHIPPED_CHECKPOINT = CHECKPOINT_DIR / "learned-dense-paper-authors-cpu.pt"
#: The previous default (v1 actor, trained under ``paper`` before the patch count and tie
#: order existed), kept so its rows stay rerunnable.
PAPER_V1_ACTOR_CHECKPOINT = CHECKPOINT_DIR / "learned-dense-paper-cpu.pt"
#: The v1 checkpoint (``clean`` rules, RGB state), kept so rows of old runs stay rerunnable.
V1_CHECKPOINT = CHECKPOINT_DIR / "learned-dense-cpu.pt"
SHIPPED_PREFIX = "shipped:"
SHIPPED_LABEL = SHIPPED_PREFIX + SHIPPED_CHECKPOINT.name


def checkpoint_label(path: Path | str | None) -> str:
    """The label rows record for a ``--checkpoint`` value (None = the shipped checkpoint)."""
    return SHIPPED_LABEL if path is None else str(path)


def checkpoint_path(label: Path | str | None) -> Path:
    """The file behind a label: None or ``shipped:<file>`` -> the packaged file."""
    if label is None:
        return SHIPPED_CHECKPOINT
    text = str(label)
    if text.startswith(SHIPPED_PREFIX):
        return CHECKPOINT_DIR / text[len(SHIPPED_PREFIX) :]
    return Path(text)
