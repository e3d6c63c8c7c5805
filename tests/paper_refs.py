"""Independent references shared by the paper-rule tests (docs/rules.md §1-5): the
``test_paper_*.py`` files of tests/sim, tests/explore, tests/episode and tests/prune."""

from __future__ import annotations

import numpy as np

from graphsparse_cli.config import Rules, make_sim_config
from graphsparse_cli.explore.explorer import Explorer
from graphsparse_cli.sim.geometry import authors_line
from graphsparse_cli.sim.knownmap import new_known_map

SIZE = 250
PAPER = Rules()
CLEAN = make_sim_config("dense", rules="clean").rules


# --- references ----------------------------------------------------------------------------------


def walls_grid(walls: np.ndarray, size: int = SIZE) -> np.ndarray:
    """The raw wall grid, rebuilt from the walls (x, y, w, h)."""
    grid = np.zeros((size, size), dtype=np.uint8)
    for x, y, w, h in walls:
        grid[y : y + h, x : x + w] = 1
    return grid


def reference_closing(grid: np.ndarray, k: int = 5) -> np.ndarray:
    """Closing with a k x k square in plain numpy: dilate with the outside free, then erode with
    the outside obstacle."""
    r = k // 2
    h, w = grid.shape
    pad = np.pad(grid, r, constant_values=0)
    dilated = np.zeros_like(grid)
    for dy in range(k):
        for dx in range(k):
            dilated |= pad[dy : dy + h, dx : dx + w]
    pad = np.pad(dilated, r, constant_values=1)
    eroded = np.ones_like(grid)
    for dy in range(k):
        for dx in range(k):
            eroded &= pad[dy : dy + h, dx : dx + w]
    return eroded


def reference_line(ax: int, ay: int, bx: int, by: int) -> list[tuple[int, int]]:
    """The authors' ``gen_line`` (width 1) in plain Python with numpy float32 arithmetic."""
    p, q = ((bx, by), (ax, ay)) if ax > bx else ((ax, ay), (bx, by))
    if q[0] == p[0] and q[1] < p[1]:
        p, q = q, p
    dx, dy = q[0] - p[0], q[1] - p[1]
    f32 = np.float32
    cells = []
    if abs(dy) > abs(dx):
        step = f32(f32(dx) / f32(dy))
        hz, lo, hi = (f32(p[0]), p[1], q[1]) if q[1] > p[1] else (f32(q[0]), q[1], p[1])
        for i in range(lo, hi + 1):
            cells.append((max(int(hz), 0), i))
            hz = f32(hz + step)
    else:
        step = f32(f32(dy) / f32(dx)) if dx else f32(0.0)
        vt = f32(p[1])
        for i in range(p[0], q[0] + 1):
            cells.append((i, max(int(vt), 0)))
            vt = f32(vt + step)
    return cells


def line(ax: int, ay: int, bx: int, by: int) -> list[tuple[int, int]]:
    out = np.empty((max(abs(bx - ax), abs(by - ay)) + 1, 2), dtype=np.int32)
    n = authors_line(ax, ay, bx, by, out)
    return [(int(x), int(y)) for x, y in out[:n]]


def descendants(parent: np.ndarray, n: int, node: int) -> set[int]:
    """``node`` and every node below it, from the parent array alone."""
    out = {node}
    changed = True
    while changed:
        changed = False
        for i in range(n):
            if i not in out and parent[i] in out:
                out.add(i)
                changed = True
    return out


def free_map(rules: Rules = PAPER, obstacles: np.ndarray | None = None):
    grid = np.zeros((SIZE, SIZE), dtype=np.uint8) if obstacles is None else obstacles
    return new_known_map(grid, rules=rules)


def robot_at(x: float, y: float, heading: float = 0.0) -> np.ndarray:
    return np.array([x, y, heading, 0.0, 0.0])


def _record_dests(monkeypatch) -> list:
    log = []
    original = Explorer._travel

    def _travel(self, dest, fx, fy):
        log.append((self, int(dest), bool(self.tree.visited[dest]), int(self.node)))
        return original(self, dest, fx, fy)

    monkeypatch.setattr(Explorer, "_travel", _travel)
    return log
