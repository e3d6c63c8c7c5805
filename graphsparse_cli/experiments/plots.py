"""Charts for the report, on matplotlib (Agg, no pyplot state): grouped bars with error bars, a
heat map, panels of stacked bars and of lines, and the training curve.

Every chart function returns a :class:`matplotlib.figure.Figure`; :func:`render` turns it into
the bytes of a PNG (for the report) or a PDF (vector, for papers), with the same content. Colours
come in as the registry's BGR triples (OpenCV's order, which the episode renders use) and are
converted here. Missing values (NaN) are left out of bars and lines and shown as ``n/a`` in
heat-map cells, so a partial dataset still draws. Rendering is deterministic: no dates or
software versions go into the files, so the same data give the same bytes.
"""

from __future__ import annotations

import functools
import io
import math
import textwrap
from dataclasses import dataclass
from typing import Callable, Sequence, TypeVar

import matplotlib
import matplotlib.style
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from graphsparse_cli.experiments.pruners import Color  # BGR, as the registry and the episode renders give them

#: Matplotlib's tab10 colours, in BGR.
PALETTE: tuple[Color, ...] = ((180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148))
#: The figure formats ``gsparse report --format`` takes.
FORMATS = ("png", "pdf")
PNG_DPI = 110
MISSING = "#d7d7d7"
#: What each format's writer would otherwise stamp into the file (a date, a version).
_METADATA = {"png": {"Software": None}, "pdf": {"Creator": None, "Producer": None, "CreationDate": None}}


#: On top of matplotlib's defaults (never the user's matplotlibrc, so the same data give the same
#: bytes anywhere): TrueType fonts in the PDF (42), which paper venues accept; Type 3 they may not.
STYLE = {"pdf.fonttype": 42, "ps.fonttype": 42}
F = TypeVar("F", bound=Callable)


def styled(fn: F) -> F:
    """Run ``fn`` under matplotlib's default style plus :data:`STYLE` (the chart functions and
    :func:`render`: artists read the style when made, the writers when saving)."""

    @functools.wraps(fn)
    def run(*args, **kwargs):
        with matplotlib.style.context("default"), matplotlib.rc_context(STYLE):
            return fn(*args, **kwargs)

    return run  # type: ignore[return-value]


def rgb(color: Color) -> tuple[float, float, float]:
    """A BGR triple (0-255) as matplotlib's RGB (0-1)."""
    b, g, r = color
    return r / 255.0, g / 255.0, b / 255.0


def new_figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def titled(fig: Figure, title: str, subtitle: str = "", ax=None) -> None:
    """The title in bold over the figure; the subtitle (wrapped) in grey over ``ax`` in a one-plot
    chart, or as the title's second line over a grid of panels (whose own titles stay)."""
    subtitle = "\n".join(textwrap.wrap(subtitle, width=int(10 * fig.get_figwidth())))  # long ones over lines
    if subtitle and ax is not None:
        fig.suptitle(title, fontsize=12, fontweight="bold")
        ax.set_title(subtitle, fontsize=9, color="#555555")
    else:
        fig.suptitle(title + (f"\n{subtitle}" if subtitle else ""), fontsize=11, fontweight="bold" if not subtitle else None)


@styled
def render(fig: Figure, fmt: str) -> bytes:
    """The figure as the bytes of a ``png`` or ``pdf`` file."""
    if fmt not in FORMATS:
        raise ValueError(f"figure format takes one of {', '.join(FORMATS)}, got {fmt!r}")
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=PNG_DPI, metadata=_METADATA[fmt])
    return buf.getvalue()


@styled
def bar_chart(
    groups: Sequence[str],
    series: Sequence[str],
    values: np.ndarray,
    errors: np.ndarray,
    *,
    title: str,
    y_label: str,
    colors: Sequence[Color] = PALETTE,
    value_fmt: str = "{:+.1f}",
    subtitle: str = "",
    width_in: float | None = None,
) -> Figure:
    """Grouped bars with +-error bars, a zero line and the value at each bar's end.

    ``values``, ``errors``: shape (G, S), one bar per series in every group; a NaN value draws
    no bar, a NaN error no error bar. Each series is one ``BarContainer`` labelled with its
    name (``ax.containers``), so what is drawn can be read back.
    """
    values = np.asarray(values, dtype=float).reshape(len(groups), len(series))
    errors = np.asarray(errors, dtype=float).reshape(len(groups), len(series))
    fig = new_figure(width_in or max(8.0, min(16.0, 1.6 + 0.95 * len(groups) * max(1.0, len(series) / 3))), 6.0)
    ax = fig.add_subplot()
    x = np.arange(len(groups), dtype=float)
    width = 0.8 / max(1, len(series))
    small = len(groups) * len(series) > 36
    for si, name in enumerate(series):
        pos = x - 0.4 + (si + 0.5) * width
        heights, errs = values[:, si], errors[:, si]
        bars = ax.bar(pos, np.nan_to_num(heights), width * 0.92, color=rgb(colors[si % len(colors)]), label=name,
                      yerr=np.where(np.isfinite(errs) & np.isfinite(heights), errs, np.nan), capsize=2.5,
                      error_kw={"elinewidth": 0.9, "ecolor": "black"})  # fmt: skip
        for rect, h in zip(bars.patches, heights):
            rect.set_visible(bool(np.isfinite(h)))
        labels = [value_fmt.format(h) if np.isfinite(h) else "" for h in heights]
        ax.bar_label(bars, labels, padding=2, fontsize=6 if small else 7, color="#3c3c3c", rotation=90 if small else 0)
    ax.axhline(0.0, color="black", linewidth=1.2)
    if len(groups) > 14:  # many groups: labels on one slanted line each
        ax.set_xticks(x, [g.replace("\n", "") for g in groups], fontsize=8, rotation=35, ha="right", rotation_mode="anchor")
    else:
        ax.set_xticks(x, list(groups), fontsize=8)
    ax.set_ylabel(y_label)
    ax.grid(axis="y", color="#e4e4e4")
    ax.set_axisbelow(True)
    ax.margins(y=0.12)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    fig.legend(loc="outside lower center", ncols=min(len(series), 4), frameon=False, fontsize=8)
    titled(fig, title, subtitle, ax)
    return fig


@styled
def heat_map(
    values: np.ndarray,
    row_labels: Sequence[str],
    col_labels: Sequence[str],
    *,
    title: str,
    x_label: str,
    y_label: str,
    scale_label: str,
    cell_fmt: str = "{:.2f}",
    notes: np.ndarray | None = None,
    subtitle: str = "",
    include: Sequence[float] = (),
) -> Figure:
    """Heat map (viridis) with the value, and a note line (e.g. the episode counts), in every
    cell and a colour bar; NaN cells are grey and say ``n/a``. The scale covers ``include``
    (e.g. 1.0 for a speedup) besides the data."""
    values = np.asarray(values, dtype=float).reshape(len(row_labels), len(col_labels))
    fig = new_figure(max(7.0, min(12.0, 3.5 + 1.5 * len(col_labels))), 1.8 + 1.1 * len(row_labels))
    ax = fig.add_subplot()
    finite = values[np.isfinite(values)]
    bounds = np.concatenate([finite, np.asarray(include, dtype=float)])
    lo, hi = (float(bounds.min()), float(bounds.max())) if bounds.size else (0.0, 1.0)
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    ax.set_facecolor(MISSING)
    image = ax.imshow(np.ma.masked_invalid(values), cmap="viridis", vmin=lo, vmax=hi, aspect="auto")
    for r in range(values.shape[0]):
        for c in range(values.shape[1]):
            v = values[r, c]
            dark = np.isfinite(v) and (v - lo) / (hi - lo) < 0.55
            ink = "white" if dark else "black"
            note = "" if notes is None else str(notes[r, c])
            text = cell_fmt.format(v) if np.isfinite(v) else "n/a"
            ax.text(c, r - (0.1 if note else 0.0), text, ha="center", va="center", color=ink, fontsize=12, fontweight="bold")
            if note:
                ax.text(c, r + 0.22, note, ha="center", va="center", color=ink, fontsize=8)
    ax.set_xticks(range(len(col_labels)), list(col_labels))
    ax.set_yticks(range(len(row_labels)), list(row_labels))
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.tick_params(length=0)
    fig.colorbar(image, ax=ax, label=scale_label)
    titled(fig, title, subtitle, ax)
    return fig


@dataclass
class Series:
    """One line of a line panel: x and y arrays of equal length, in data units."""

    label: str
    x: np.ndarray
    y: np.ndarray
    color: Color


@dataclass
class LinePanel:
    title: str
    series: list[Series]
    x_range: tuple[float, float] | None = None


@dataclass
class StackPanel:
    """Stacked bars: bar ``b`` stacks ``values[b, 0], values[b, 1], ...`` bottom up."""

    title: str
    bars: list[str]
    values: np.ndarray  # (B, P)


def _grid(fig: Figure, count: int, cols: int):
    rows = max(1, math.ceil(count / cols))
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax in axes[count:]:
        ax.set_visible(False)
    return axes[:count]


@styled
def line_panels(panels: Sequence[LinePanel], *, cols: int, title: str, x_label: str, y_label: str, subtitle: str = "") -> Figure:
    """Small line plots sharing one legend (every series label once); the y axes start at 0."""
    cols = max(1, min(cols, len(panels)))
    rows = max(1, math.ceil(len(panels) / cols))
    fig = new_figure(4.2 * cols, 0.9 + 3.0 * rows)
    seen: dict[str, object] = {}
    for ax, panel in zip(_grid(fig, len(panels), cols), panels):
        for s in panel.series:
            (line,) = ax.plot(s.x, s.y, color=rgb(s.color), linewidth=1.4, label=s.label, marker="o" if len(s.x) == 1 else None)
            seen.setdefault(s.label, line)
        ax.set_ylim(bottom=0.0)
        ax.set_title(panel.title if panel.series else f"{panel.title} (no rows)", fontsize=9)
        if panel.x_range is not None:
            ax.set_xlim(*panel.x_range)
        ax.set_xlabel(x_label, fontsize=8)
        ax.set_ylabel(y_label, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(color="#e4e4e4")
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncols=min(len(seen), 4), frameon=False,
                   fontsize=8)  # fmt: skip
    titled(fig, title, subtitle)
    return fig


@styled
def stacked_panels(
    panels: Sequence[StackPanel],
    parts: Sequence[tuple[str, Color]],
    *,
    cols: int,
    title: str,
    y_label: str,
    subtitle: str = "",
    total_fmt: str = "{:.2f}",
) -> Figure:
    """Panels of stacked bars, the parts' legend shared, each bar's total above it; a bar with a
    NaN part is left out, negative parts count as 0."""
    cols = max(1, min(cols, len(panels)))
    rows = max(1, math.ceil(len(panels) / cols))
    fig = new_figure(4.2 * cols, 1.0 + 3.2 * rows)
    for ax, panel in zip(_grid(fig, len(panels), cols), panels):
        values = np.asarray(panel.values, dtype=float).reshape(len(panel.bars), len(parts))
        drawn = np.isfinite(values).all(axis=1)
        values = np.where(drawn[:, None], np.clip(np.nan_to_num(values), 0.0, None), 0.0)
        base = np.zeros(len(panel.bars))
        for k, (name, color) in enumerate(parts):
            ax.bar(range(len(panel.bars)), values[:, k], 0.7, bottom=base, color=rgb(color), label=name)
            base = base + values[:, k]
        for b, total in enumerate(base):
            if drawn[b]:
                ax.text(b, total, total_fmt.format(total), ha="center", va="bottom", fontsize=7, color="#3c3c3c")
        ax.set_xticks(range(len(panel.bars)), panel.bars, fontsize=7, rotation=30 if len(panel.bars) > 4 else 0)
        ax.set_title(panel.title, fontsize=9)
        ax.set_ylabel(y_label, fontsize=8)
        ax.margins(y=0.15)
        ax.tick_params(axis="y", labelsize=7)
    handles = [fig.axes[0].containers[k] for k in range(len(parts))] if panels else []
    fig.legend(handles, [n for n, _ in parts], loc="outside lower center", ncols=len(parts), frameon=False, fontsize=8)
    titled(fig, title, subtitle)
    return fig


@styled
def line_plot(series: Sequence[Series], *, title: str, x_label: str, y_label: str,
              x_range: tuple[float, float] | None = None, marks: Sequence[tuple[float, str]] = (),
              from_zero: bool = True) -> Figure:  # fmt: skip
    """One line plot with a legend (the training curve); ``marks``: (x, label) of dashed
    vertical lines (e.g. where imitation hands over to PPO), those inside ``x_range`` only.
    ``from_zero``: the y axis starts at 0 (coverage); otherwise it fits the data, with a line
    at 0 (a difference)."""
    fig = new_figure(9.0, 5.5)
    ax = fig.add_subplot()
    for x, label in marks:
        if x_range is not None and not x_range[0] <= x <= x_range[1]:
            continue  # a mark beyond the data (a run not there yet) is not drawn
        ax.axvline(x, color="#888888", linestyle="--", linewidth=1.0)
        ax.annotate(label, (x, 0.02), xycoords=("data", "axes fraction"), xytext=(4, 0), textcoords="offset points",
                    color="#555555", fontsize=8)  # fmt: skip
    for s in series:
        ax.plot(s.x, s.y, color=rgb(s.color), linewidth=1.6, label=s.label, marker="o" if len(s.x) < 40 else None,
                markersize=3)  # fmt: skip
    if x_range is not None:
        ax.set_xlim(*x_range)
    if from_zero:
        ax.set_ylim(bottom=0.0)
    else:
        ax.axhline(0.0, color="#444444", linewidth=0.8)
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.grid(color="#e4e4e4")
    if series:
        ax.legend(frameon=False)
    titled(fig, title)
    return fig
