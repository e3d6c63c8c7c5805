"""TensorBoard scalars of a training run, beside ``train_log.parquet``, with the optional
``[tensorboard]`` extra; without it, nothing is written and nothing else changes.

Every numeric field of each update's log row goes out as ``train/<field>`` at step = timesteps
(the x-axis RL users read), the validation coverage, when an update ran one, also as
``validation/coverage_pct``. The event files live in ``<run dir>/tensorboard/``; view them with
``tensorboard --logdir <run dir>``. A resumed run purges what was written past its last
checkpoint (``purge_step``), so the curves hold each update once.
"""

from __future__ import annotations

import math
from pathlib import Path

#: The folder of the event files inside a run directory.
TENSORBOARD_DIR = "tensorboard"


def tensorboard_available() -> bool:
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except ImportError:
        return False
    return True


class ScalarLog:
    """Writes log rows as TensorBoard scalars when the extra is installed (else a no-op)."""

    def __init__(self, run_dir: Path, start_timesteps: int) -> None:
        self.writer = None
        if not tensorboard_available():
            return
        from torch.utils.tensorboard import SummaryWriter

        # a resumed run drops what was written after its checkpoint (steps past the checkpoint's)
        purge = start_timesteps + 1 if start_timesteps > 0 else None
        self.writer = SummaryWriter(log_dir=str(Path(run_dir) / TENSORBOARD_DIR), purge_step=purge)

    def add(self, row: dict) -> None:
        if self.writer is None:
            return
        step = int(row["timesteps"])
        for key, value in row.items():
            if key != "timesteps" and isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
                self.writer.add_scalar(f"train/{key}", value, step)
        if row.get("val_coverage_pct") is not None:
            self.writer.add_scalar("validation/coverage_pct", row["val_coverage_pct"], step)

    def flush(self) -> None:
        if self.writer is not None:
            self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
