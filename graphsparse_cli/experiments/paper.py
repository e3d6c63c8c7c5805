"""The paper's numbers the report compares against (its Table I and its setup)."""

from __future__ import annotations

#: The paper's Table I: final explored area (%), (mean, std), by pruner and (density, lambda_M).
PAPER_TABLE1: dict[str, dict[tuple[str, int], tuple[float, float]]] = {
    "none": {
        ("sparse", 100): (68.94, 14.38),
        ("moderate", 100): (50.84, 13.36),
        ("dense", 100): (13.49, 4.63),
        ("dense", 1000): (29.78, 9.22),
        ("dense", 2000): (31.99, 12.39),
    },
    "random": {
        ("sparse", 100): (60.52, 14.10),
        ("moderate", 100): (44.45, 11.36),
        ("dense", 100): (11.15, 3.61),
        ("dense", 1000): (22.99, 6.87),
        ("dense", 2000): (29.82, 9.95),
    },
    "learned": {
        ("sparse", 100): (64.64, 14.79),
        ("moderate", 100): (48.48, 12.76),
        ("dense", 100): (11.95, 3.87),
        ("dense", 1000): (31.13, 8.65),
        ("dense", 2000): (34.15, 11.32),
    },
}
#: The paper's setup: lambda_R = lambda_M and this lambda_f (Table I is compared only there).
PAPER_PRUNE_FRAC = 0.96
#: Episodes per cell in the paper, by lambda_M.
PAPER_N = {100: 500, 1000: 100, 2000: 100}
