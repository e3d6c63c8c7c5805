"""Charts for the report, drawn with OpenCV: grouped bars, a heat map, line plots.

Every chart function returns a BGR ``uint8`` image of shape ``(height, width, 3)`` on a white
background, with a title, axes with tick labels and a legend or colour scale; write it with
:func:`graphsparse_cli.experiments.render.write_png`. Text is ``FONT_HERSHEY_SIMPLEX`` drawn with
``LINE_AA``. Missing values (NaN) are left out of bars and lines and shown as ``n/a`` in heat-map
cells, so a partial dataset still draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
Color = tuple[int, int, int]  # BGR

BLACK: Color = (0, 0, 0)
DARK: Color = (60, 60, 60)
GREY: Color = (150, 150, 150)
GRID: Color = (228, 228, 228)
MISSING: Color = (215, 215, 215)
WHITE: Color = (255, 255, 255)
#: Matplotlib's tab10 colours, in BGR.
PALETTE: tuple[Color, ...] = ((180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148))

TITLE_SCALE = 0.8
LABEL_SCALE = 0.6
TICK_SCALE = 0.5


# ---------------------------------------------------------------------------------------- text


def text_size(text: str, scale: float, thickness: int = 1) -> tuple[int, int]:
    """(width, height above the baseline) of ``text`` in pixels."""
    (w, h), _ = cv2.getTextSize(text, FONT, scale, thickness)
    return w, h


def put_text(
    img: np.ndarray,
    text: str,
    x: int,
    y: int,
    scale: float = TICK_SCALE,
    color: Color = BLACK,
    thickness: int = 1,
    align: str = "left",
    valign: str = "baseline",
) -> None:
    """Draw ``text`` on ``img`` (mutated) anchored at ``(x, y)``.

    Parameters
    ----------
    img : np.ndarray
        BGR uint8 image, drawn on in place.
    text : str
        One line of ASCII text.
    x, y : int
        Anchor in pixels.
    scale, color, thickness :
        Passed to ``cv2.putText``.
    align : {"left", "center", "right"}
        Which point of the text ``x`` is.
    valign : {"baseline", "center", "top"}
        Which point of the text ``y`` is.
    """
    w, h = text_size(text, scale, thickness)
    dx = {"left": 0, "center": -w // 2, "right": -w}[align]
    dy = {"baseline": 0, "center": h // 2, "top": h}[valign]
    cv2.putText(img, text, (int(x + dx), int(y + dy)), FONT, scale, color, thickness, cv2.LINE_AA)


def put_vertical_text(img: np.ndarray, text: str, cx: int, cy: int, scale: float = LABEL_SCALE) -> None:
    """Draw black ``text`` rotated 90 degrees counter-clockwise, centred on ``(cx, cy)`` (``img`` mutated)."""
    w, h = text_size(text, scale)
    strip = np.full((h + 10, w + 4, 3), 255, dtype=np.uint8)
    put_text(strip, text, 2, h + 4, scale)
    rotated = cv2.rotate(strip, cv2.ROTATE_90_COUNTERCLOCKWISE)
    rh, rw = rotated.shape[:2]
    y0, x0 = max(0, int(cy) - rh // 2), max(0, int(cx) - rw // 2)
    region = img[y0 : y0 + rh, x0 : x0 + rw]
    np.minimum(region, rotated[: region.shape[0], : region.shape[1]], out=region)


def fit_scale(texts: Sequence[str], max_width: int, scale: float, smallest: float = 0.35, thickness: int = 1) -> float:
    """The largest font scale <= ``scale`` (and >= ``smallest``) at which every text fits ``max_width``."""
    widest = max((text_size(t, scale, thickness)[0] for t in texts), default=0)
    if widest <= max_width or widest == 0:
        return scale
    return max(smallest, scale * max_width / widest)


# ---------------------------------------------------------------------------------------- axes


def nice_ticks(lo: float, hi: float, max_ticks: int = 6) -> np.ndarray:
    """Round tick values (steps of 1, 2, 2.5 or 5 times a power of ten) covering ``[lo, hi]``."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return np.array([lo])
    raw = (hi - lo) / max(1, max_ticks - 1)
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 2.5, 5, 10) if m * power >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    return np.arange(first, hi + step * 1e-6, step)


def format_tick(value: float, ticks: np.ndarray) -> str:
    """``value`` with as many decimals as the tick step needs; thousands as ``12k``."""
    step = float(np.min(np.diff(ticks))) if len(ticks) > 1 else 1.0
    if abs(value) >= 10_000 and step >= 1000:
        return f"{value / 1000:g}k"
    decimals = max(0, -math.floor(math.log10(step) + 1e-9)) if step > 0 else 0
    while decimals < 6 and abs(step * 10**decimals - round(step * 10**decimals)) > 1e-6:
        decimals += 1  # a step of 2.5 needs one decimal: -2.5, not -2
    text = f"{value:.{decimals}f}"
    return "0" if text.strip("-0.") == "" else text


def padded_range(values: np.ndarray, include: Sequence[float] = (), pad: float = 0.08) -> tuple[float, float]:
    """(lo, hi) covering the finite ``values`` and ``include``, widened by ``pad`` of the span."""
    finite = np.asarray(values, dtype=float)
    finite = np.concatenate([finite[np.isfinite(finite)], np.asarray(include, dtype=float)])
    if finite.size == 0:
        return 0.0, 1.0
    lo, hi = float(finite.min()), float(finite.max())
    span = hi - lo if hi > lo else max(1.0, abs(hi))
    return lo - pad * span, hi + pad * span


@dataclass(frozen=True)
class Frame:
    """A plot area: its pixel rectangle and the data range it shows."""

    left: int
    top: int
    right: int
    bottom: int
    x_lo: float
    x_hi: float
    y_lo: float
    y_hi: float

    def x_px(self, x: float) -> int:
        """Pixel column of data value ``x``."""
        return int(round(self.left + (x - self.x_lo) / (self.x_hi - self.x_lo) * (self.right - self.left)))

    def y_px(self, y: float) -> int:
        """Pixel row of data value ``y`` (up is larger)."""
        return int(round(self.bottom - (y - self.y_lo) / (self.y_hi - self.y_lo) * (self.bottom - self.top)))


def draw_y_axis(img: np.ndarray, frame: Frame, ticks: np.ndarray, label: str, font: float = 1.0) -> None:
    """Grid lines, tick labels and the rotated axis ``label`` left of ``frame`` (``img`` mutated)."""
    scale = TICK_SCALE * font
    for t in ticks:
        if frame.y_lo <= t <= frame.y_hi:
            y = frame.y_px(t)
            cv2.line(img, (frame.left, y), (frame.right, y), GRID, 1, cv2.LINE_AA)
            put_text(img, format_tick(float(t), ticks), frame.left - 8, y, scale, DARK, align="right", valign="center")
    cv2.line(img, (frame.left, frame.top), (frame.left, frame.bottom), DARK, 1, cv2.LINE_AA)
    widest = max((text_size(format_tick(float(t), ticks), scale)[0] for t in ticks), default=0)
    put_vertical_text(img, label, frame.left - widest - 26 * font, (frame.top + frame.bottom) // 2, LABEL_SCALE * font)


def draw_x_axis(img: np.ndarray, frame: Frame, ticks: np.ndarray, label: str, font: float = 1.0) -> None:
    """Numeric x ticks with labels and the axis ``label`` under ``frame`` (``img`` mutated)."""
    scale = TICK_SCALE * font
    cv2.line(img, (frame.left, frame.bottom), (frame.right, frame.bottom), DARK, 1, cv2.LINE_AA)
    for t in ticks:
        if frame.x_lo <= t <= frame.x_hi:
            x = frame.x_px(t)
            cv2.line(img, (x, frame.bottom), (x, frame.bottom + 5), DARK, 1, cv2.LINE_AA)
            put_text(img, format_tick(float(t), ticks), x, frame.bottom + 10, scale, DARK, align="center", valign="top")
    label_y = frame.bottom + 10 + text_size("0", scale)[1] + int(14 * font)
    put_text(img, label, (frame.left + frame.right) // 2, label_y, LABEL_SCALE * font, align="center", valign="top")


def draw_title(img: np.ndarray, title: str, y: int = 14, font: float = 1.0, subtitle: str = "") -> int:
    """Centre ``title`` (and a smaller ``subtitle`` under it) at the top of ``img`` (mutated),
    shrunk to fit; returns the row below them."""
    width = img.shape[1]
    scale = fit_scale([title], width - 20, TITLE_SCALE * font, thickness=2)
    thickness = 2 if scale >= 0.6 else 1
    h = text_size(title, scale, thickness)[1]
    put_text(img, title, width // 2, y, scale, BLACK, thickness, align="center", valign="top")
    top = y + h + 8
    if subtitle:
        sub_scale = fit_scale([subtitle], width - 20, LABEL_SCALE)
        put_text(img, subtitle, width // 2, top, sub_scale, DARK, align="center", valign="top")
        top += text_size(subtitle, sub_scale)[1] + 12
    return top


def legend_width(labels: Sequence[str], font: float = 1.0) -> int:
    """Width in pixels of :func:`draw_legend`'s row for ``labels``."""
    scale = LABEL_SCALE * font
    return sum(int(34 * font) + text_size(s, scale)[0] + int(24 * font) for s in labels) - int(24 * font)


def draw_legend(
    img: np.ndarray, items: Sequence[tuple[str, Color]], cx: int, y: int, kind: str = "box", font: float = 1.0
) -> int:
    """Centred rows of legend entries from row ``y`` (``img`` mutated; a new row wherever the
    next entry would not fit the image's width); returns the row below them.

    Parameters
    ----------
    items : sequence of (label, BGR colour)
    kind : {"box", "line"}
        A filled square (bars, heat maps) or a short thick line (line plots) before each label.
    """
    rows: list[list[tuple[str, Color]]] = [[]]
    for item in items:
        if rows[-1] and legend_width([s for s, _ in rows[-1]] + [item[0]], font) > img.shape[1] - 40:
            rows.append([])
        rows[-1].append(item)
    for row in rows:
        y = _legend_row(img, row, cx, y, kind, font)
    return y


def _legend_row(img: np.ndarray, items: Sequence[tuple[str, Color]], cx: int, y: int, kind: str, font: float) -> int:
    scale = LABEL_SCALE * font
    x = cx - legend_width([s for s, _ in items], font) // 2
    h = text_size("Ag", scale)[1]
    mid = y + h // 2
    for label, color in items:
        if kind == "line":
            cv2.line(img, (x, mid), (x + int(26 * font), mid), color, 3, cv2.LINE_AA)
        else:
            half = max(5, int(8 * font))
            cv2.rectangle(img, (x + 5, mid - half), (x + 5 + 2 * half, mid + half), color, -1)
        x += int(34 * font)
        put_text(img, label, x, mid, scale, BLACK, align="left", valign="center")
        x += text_size(label, scale)[0] + int(24 * font)
    return y + h + 12


def canvas(width: int, height: int) -> np.ndarray:
    """A white BGR uint8 image of ``height`` x ``width``."""
    return np.full((height, width, 3), 255, dtype=np.uint8)


# ---------------------------------------------------------------------------------------- charts


def bar_chart(
    groups: Sequence[str],
    series: Sequence[str],
    values: np.ndarray,
    errors: np.ndarray,
    *,
    title: str,
    y_label: str,
    colors: Sequence[Color] = PALETTE,
    size: tuple[int, int] = (1100, 620),
    value_fmt: str = "{:+.1f}",
    subtitle: str = "",
) -> np.ndarray:
    """Grouped bar chart with +-error bars, a zero line and the value on each bar.

    Parameters
    ----------
    groups : sequence of str, length G
        Group labels under the x axis; a ``"\\n"`` splits a label over two lines.
    series : sequence of str, length S
        Series names for the legend (one bar per series in every group).
    values : np.ndarray, shape (G, S), float
        Bar heights; NaN bars are not drawn.
    errors : np.ndarray, shape (G, S), float
        Half-length of each error bar (e.g. 1 SE); NaN draws no error bar.
    title, y_label : str
    colors : sequence of BGR colours, one per series (cycled).
    size : (width, height) in pixels.
    value_fmt : str
        Format of the value written beyond the end of each bar.
    subtitle : str
        A smaller line under the title (none when empty).

    Returns
    -------
    np.ndarray, shape (height, width, 3), uint8, BGR.
    """
    values = np.asarray(values, dtype=float).reshape(len(groups), len(series))
    errors = np.asarray(errors, dtype=float).reshape(len(groups), len(series))
    width, height = size
    img = canvas(width, height)
    top = draw_title(img, title, subtitle=subtitle)
    top = draw_legend(img, [(s, colors[i % len(colors)]) for i, s in enumerate(series)], width // 2, top + 4)
    err = np.where(np.isfinite(errors), errors, 0.0)
    y_lo, y_hi = padded_range(np.concatenate([(values - err).ravel(), (values + err).ravel()]), include=[0.0], pad=0.12)
    ticks = nice_ticks(y_lo, y_hi, 7)
    frame = Frame(105, top + 16, width - 25, height - 80, -0.5, len(groups) - 0.5, y_lo, y_hi)
    draw_y_axis(img, frame, ticks, y_label)
    cv2.line(img, (frame.left, frame.bottom), (frame.right, frame.bottom), DARK, 1, cv2.LINE_AA)
    group_px = (frame.right - frame.left) / max(1, len(groups))
    bar_px = min(group_px * 0.8 / max(1, len(series)), 120.0)
    value_scale = fit_scale([value_fmt.format(-88.8)], int(bar_px) + 6, TICK_SCALE)
    label_lines = [g.split("\n") for g in groups]
    label_scale = fit_scale([line for lines in label_lines for line in lines], int(group_px) - 16, LABEL_SCALE)
    zero = frame.y_px(0.0)
    for gi, lines in enumerate(label_lines):
        cx = frame.x_px(gi)
        for li, line in enumerate(lines):
            y = frame.bottom + 12 + li * (text_size("Ag", label_scale)[1] + 8)
            put_text(img, line, cx, y, label_scale, BLACK, align="center", valign="top")
        for si in range(len(series)):
            v = values[gi, si]
            if not np.isfinite(v):
                continue
            x0 = int(round(cx - bar_px * len(series) / 2 + si * bar_px))
            x1 = int(round(x0 + bar_px)) - 2
            y = frame.y_px(v)
            cv2.rectangle(img, (x0, min(y, zero)), (x1, max(y, zero)), colors[si % len(colors)], -1)
            xm = (x0 + x1) // 2
            end = y
            if np.isfinite(errors[gi, si]):
                ya, yb = frame.y_px(v - errors[gi, si]), frame.y_px(v + errors[gi, si])
                cap = max(3, int(bar_px * 0.2))
                cv2.line(img, (xm, ya), (xm, yb), BLACK, 1, cv2.LINE_AA)
                for yy in (ya, yb):
                    cv2.line(img, (xm - cap, yy), (xm + cap, yy), BLACK, 1, cv2.LINE_AA)
                end = yb if v >= 0 else ya
            if v >= 0:
                put_text(img, value_fmt.format(v), xm, end - 6, value_scale, DARK, align="center")
            else:
                put_text(img, value_fmt.format(v), xm, end + 6, value_scale, DARK, align="center", valign="top")
    cv2.line(img, (frame.left, zero), (frame.right, zero), BLACK, 2, cv2.LINE_AA)
    return img


def stacked_bars(
    bars: Sequence[str],
    values: np.ndarray,
    colors: Sequence[Color],
    *,
    title: str,
    y_label: str,
    size: tuple[int, int] = (420, 380),
    total_fmt: str = "{:.2f}",
) -> np.ndarray:
    """One panel of stacked bars: bar ``b`` stacks ``values[b, 0], values[b, 1], ...`` bottom up
    in ``colors``, its total written above it.

    Parameters
    ----------
    bars : sequence of str, length B
        Labels under the bars.
    values : np.ndarray, shape (B, P), float >= 0
        Segment heights; a bar with a NaN is not drawn.
    colors : sequence of BGR colours, length P
    title, y_label : str
    size : (width, height) in pixels
    total_fmt : str
        Format of the total above each bar.

    Returns
    -------
    np.ndarray, shape (height, width, 3), uint8, BGR.
    """
    values = np.asarray(values, dtype=float).reshape(len(bars), len(colors))
    width, height = size
    img = canvas(width, height)
    top = draw_title(img, title, font=0.8)
    totals = values.sum(axis=1)
    finite = totals[np.isfinite(totals)]
    y_hi = float(finite.max()) * 1.18 if finite.size and finite.max() > 0 else 1.0
    ticks = nice_ticks(0.0, y_hi, 5)
    frame = Frame(80, top + 20, width - 15, height - 50, -0.5, len(bars) - 0.5, 0.0, y_hi)
    draw_y_axis(img, frame, ticks, y_label, font=0.9)
    cv2.line(img, (frame.left, frame.bottom), (frame.right, frame.bottom), DARK, 1, cv2.LINE_AA)
    bar_px = min((frame.right - frame.left) / max(1, len(bars)) * 0.7, 80.0)
    label_scale = fit_scale(list(bars), int(bar_px / 0.7) - 4, LABEL_SCALE * 0.9)
    for b, label in enumerate(bars):
        cx = frame.x_px(b)
        put_text(img, label, cx, frame.bottom + 10, label_scale, BLACK, align="center", valign="top")
        if not np.isfinite(totals[b]):
            continue
        x0, x1 = int(round(cx - bar_px / 2)), int(round(cx + bar_px / 2))
        base = 0.0
        for k, color in enumerate(colors):
            v = max(0.0, values[b, k])
            if v > 0:
                cv2.rectangle(img, (x0, frame.y_px(base + v)), (x1, frame.y_px(base)), color, -1)
            base += v
        put_text(img, total_fmt.format(totals[b]), cx, frame.y_px(base) - 6, TICK_SCALE, DARK, align="center")
    return img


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
    size: tuple[int, int] = (1000, 600),
    subtitle: str = "",
    include: Sequence[float] = (),
) -> np.ndarray:
    """Heat map (viridis) with the value written in every cell and a colour scale bar.

    Parameters
    ----------
    values : np.ndarray, shape (R, C), float
        Cell values; NaN cells are grey and say ``n/a``.
    row_labels : sequence of str, length R
        Labels left of the rows (top row first).
    col_labels : sequence of str, length C
        Labels under the columns.
    title, x_label, y_label, scale_label : str
        Figure title, axis titles and the colour bar's title.
    cell_fmt : str
        Format of the value written in each cell.
    notes : np.ndarray of str, shape (R, C), optional
        A second, smaller line in each cell (e.g. the episode counts); empty strings are skipped.
    size : (width, height) in pixels.
    subtitle : str
        A smaller line under the title (none when empty).
    include : sequence of float
        Values the colour scale must cover besides the data (e.g. 1.0 for a speedup).

    Returns
    -------
    np.ndarray, shape (height, width, 3), uint8, BGR.
    """
    values = np.asarray(values, dtype=float).reshape(len(row_labels), len(col_labels))
    width, height = size
    img = canvas(width, height)
    top = draw_title(img, title, subtitle=subtitle)
    top += 28  # room for the colour scale's title
    rows, cols = values.shape
    label_w = max((text_size(s, LABEL_SCALE)[0] for s in row_labels), default=0)
    frame = Frame(label_w + 60, top, width - 150, height - 75, 0.0, float(cols), 0.0, float(rows))
    finite = values[np.isfinite(values)]
    bounds = np.concatenate([finite, np.asarray(include, dtype=float)])
    v_lo, v_hi = (float(bounds.min()), float(bounds.max())) if bounds.size else (0.0, 1.0)
    if v_hi - v_lo < 1e-9:
        v_lo, v_hi = v_lo - 0.5, v_hi + 0.5
    cell_w = (frame.right - frame.left) / max(1, cols)
    cell_h = (frame.bottom - frame.top) / max(1, rows)
    value_scale = fit_scale([cell_fmt.format(v) for v in finite] or ["n/a"], int(cell_w) - 10, 0.75)
    for r in range(rows):
        y0, y1 = int(round(frame.top + r * cell_h)), int(round(frame.top + (r + 1) * cell_h))
        put_text(img, row_labels[r], frame.left - 10, (y0 + y1) // 2, LABEL_SCALE, BLACK, align="right", valign="center")
        for c in range(cols):
            x0, x1 = int(round(frame.left + c * cell_w)), int(round(frame.left + (c + 1) * cell_w))
            v = values[r, c]
            if np.isfinite(v):
                t = (v - v_lo) / (v_hi - v_lo)
                fill = viridis(t)
                ink = WHITE if t < 0.55 else BLACK
                text = cell_fmt.format(v)
            else:
                fill, ink, text = MISSING, DARK, "n/a"
            cv2.rectangle(img, (x0, y0), (x1, y1), fill, -1)
            cv2.rectangle(img, (x0, y0), (x1, y1), WHITE, 2)
            note = str(notes[r, c]) if notes is not None else ""
            cy = (y0 + y1) // 2 - (10 if note else 0)
            put_text(img, text, (x0 + x1) // 2, cy, value_scale, ink, 2 if value_scale >= 0.6 else 1, "center", "center")
            if note:
                note_scale = fit_scale([note], int(cell_w) - 8, 0.45)
                put_text(img, note, (x0 + x1) // 2, cy + 24, note_scale, ink, 1, "center", "center")
    for c in range(cols):
        put_text(img, col_labels[c], frame.x_px(c + 0.5), frame.bottom + 12, LABEL_SCALE, BLACK, align="center", valign="top")
    put_text(img, x_label, (frame.left + frame.right) // 2, frame.bottom + 44, LABEL_SCALE, BLACK, align="center", valign="top")
    put_vertical_text(img, y_label, frame.left - label_w - 36, (frame.top + frame.bottom) // 2)
    draw_colour_scale(img, Frame(frame.right + 30, frame.top, frame.right + 52, frame.bottom, 0, 1, v_lo, v_hi), scale_label)
    return img


def viridis(t: float) -> Color:
    """BGR colour of ``t`` in [0, 1] on OpenCV's viridis map."""
    index = np.uint8(round(255 * min(1.0, max(0.0, t))))
    bgr = cv2.applyColorMap(np.array([[index]], dtype=np.uint8), cv2.COLORMAP_VIRIDIS)[0, 0]
    return int(bgr[0]), int(bgr[1]), int(bgr[2])


def draw_colour_scale(img: np.ndarray, bar: Frame, label: str) -> None:
    """A vertical viridis bar in ``bar``'s rectangle, ticked in its y range, titled ``label`` (``img`` mutated)."""
    ramp = np.linspace(255, 0, bar.bottom - bar.top).astype(np.uint8)[:, None]
    colours = cv2.applyColorMap(np.repeat(ramp, bar.right - bar.left, axis=1), cv2.COLORMAP_VIRIDIS)
    img[bar.top : bar.bottom, bar.left : bar.right] = colours
    cv2.rectangle(img, (bar.left, bar.top), (bar.right, bar.bottom), DARK, 1)
    ticks = nice_ticks(bar.y_lo, bar.y_hi, 6)
    for t in ticks:
        y = bar.y_px(t)
        cv2.line(img, (bar.right, y), (bar.right + 5, y), DARK, 1)
        put_text(img, format_tick(float(t), ticks), bar.right + 8, y, TICK_SCALE, DARK, valign="center")
    put_text(img, label, (bar.left + bar.right) // 2, bar.top - 10, TICK_SCALE, BLACK, align="center")


@dataclass(frozen=True)
class Series:
    """One line of a :func:`line_plot`: x and y arrays of equal length, in data units."""

    label: str
    x: np.ndarray
    y: np.ndarray
    color: Color


def line_plot(
    series: Sequence[Series],
    *,
    title: str,
    x_label: str,
    y_label: str,
    size: tuple[int, int] = (1100, 650),
    legend: bool = True,
    font: float = 1.0,
    x_range: tuple[float, float] | None = None,
) -> np.ndarray:
    """Line plot of several series sharing axes, with a legend row under the title.

    Parameters
    ----------
    series : sequence of Series
        Lines to draw, in order (later ones on top); NaN points break nothing, they are skipped.
    title, x_label, y_label : str
    size : (width, height) in pixels.
    legend : bool
        Draw the legend row (off for small panels that share a legend).
    font : float
        Multiplier on every font size and margin (below 1 for small panels).
    x_range : (lo, hi), optional
        Data range of the x axis [default: the data's range].

    Returns
    -------
    np.ndarray, shape (height, width, 3), uint8, BGR.
    """
    width, height = size
    img = canvas(width, height)
    top = draw_title(img, title, y=int(10 * font), font=font)
    if legend and series:
        top = draw_legend(img, [(s.label, s.color) for s in series], width // 2, top + 4, kind="line", font=font)
    xs = np.concatenate([np.asarray(s.x, dtype=float) for s in series]) if series else np.array([0.0, 1.0])
    ys = np.concatenate([np.asarray(s.y, dtype=float) for s in series]) if series else np.array([0.0, 1.0])
    x_lo, x_hi = x_range if x_range is not None else padded_range(xs, pad=0.0)
    y_lo, y_hi = padded_range(ys, include=[0.0], pad=0.06)
    y_lo = max(y_lo, 0.0) if np.nanmin(ys, initial=0.0) >= 0 else y_lo
    y_ticks = nice_ticks(y_lo, y_hi, 6)
    x_ticks = nice_ticks(x_lo, x_hi, 6)
    widest = max(text_size(format_tick(float(t), y_ticks), TICK_SCALE * font)[0] for t in y_ticks)
    left = widest + int(50 * font)
    frame = Frame(left, top + int(12 * font), width - int(34 * font), height - int(62 * font), x_lo, x_hi, y_lo, y_hi)
    draw_y_axis(img, frame, y_ticks, y_label, font)
    draw_x_axis(img, frame, x_ticks, x_label, font)
    for s in series:
        x, y = np.asarray(s.x, dtype=float), np.asarray(s.y, dtype=float)
        keep = np.isfinite(x) & np.isfinite(y)
        pts = np.array([[frame.x_px(a), frame.y_px(b)] for a, b in zip(x[keep], y[keep])], dtype=np.int32)
        if len(pts) > 1:
            cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, s.color, 2, cv2.LINE_AA)
        elif len(pts) == 1:
            cv2.circle(img, tuple(int(v) for v in pts[0]), 3, s.color, -1, cv2.LINE_AA)
    return img


def panel_grid(
    panels: Sequence[np.ndarray],
    cols: int,
    title: str,
    legend: Sequence[tuple[str, Color]] = (),
    gap: int = 10,
    legend_kind: str = "line",
    subtitle: str = "",
) -> np.ndarray:
    """Tile equally sized ``panels`` row by row under a title and a shared legend
    (``legend_kind`` as :func:`draw_legend`'s ``kind``).

    Parameters
    ----------
    panels : sequence of np.ndarray, each (h, w, 3) uint8 BGR, all the same shape
    cols : int
        Panels per row.
    title : str
    legend : sequence of (label, BGR colour)
        Entries of the shared legend row (none drawn when empty).
    gap : int
        Pixels between panels.

    Returns
    -------
    np.ndarray, shape (height, width, 3), uint8, BGR.
    """
    if not panels:
        raise ValueError("panel_grid needs at least one panel")
    h, w = panels[0].shape[:2]
    cols = max(1, min(cols, len(panels)))
    rows = math.ceil(len(panels) / cols)
    width = cols * w + (cols + 1) * gap
    header = canvas(width, 200)
    below = draw_title(header, title, subtitle=subtitle)
    if legend:
        below = draw_legend(header, legend, width // 2, below + 4, kind=legend_kind)
    img = canvas(width, below + rows * (h + gap) + gap)
    img[:below] = header[:below]
    for i, p in enumerate(panels):
        r, c = divmod(i, cols)
        y, x = below + gap + r * (h + gap), gap + c * (w + gap)
        img[y : y + h, x : x + w] = p
        cv2.rectangle(img, (x, y), (x + w - 1, y + h - 1), GRID, 1)
    return img
