"""Inline-SVG charts with real axes: scatter views (one scale for both axes), a histogram, a line chart on
two y axes, and a colour bar. numpy only; every number is written with a fixed format, so the same inputs
give the same bytes."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from html import escape

import numpy as np

MAX_POINTS = 2500  # per layer in a view: enough to see the shape, small enough for the page
FONT = 'font-family="system-ui,-apple-system,Segoe UI,Roboto,sans-serif"'
AXIS, GRID, TEXT = "#666", "#e6e6ea", "#333"
# Viridis (matplotlib's default colour map, van der Walt & Smith 2015) at nine stops.
_VIRIDIS = (
    (68, 1, 84),
    (71, 44, 122),
    (59, 81, 139),
    (44, 113, 142),
    (33, 144, 141),
    (39, 173, 129),
    (92, 200, 99),
    (170, 220, 50),
    (253, 231, 37),
)


def sample(points: np.ndarray) -> np.ndarray:
    """Every k-th row, at most MAX_POINTS rows (a stride: the same rows every time)."""
    return points[:: max(1, math.ceil(points.shape[0] / MAX_POINTS))]


def sample_index(n: int) -> np.ndarray:
    return np.arange(0, n, max(1, math.ceil(n / MAX_POINTS)))


def nice_ticks(low: float, high: float, count: int = 5) -> list[float]:
    """Round tick values (1, 2 or 5 times a power of ten) covering [low, high]."""
    if not (math.isfinite(low) and math.isfinite(high)):
        return []
    if high <= low:
        return [low]
    raw = (high - low) / max(count, 1)
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= raw)
    first = math.ceil(low / step - 1e-9) * step
    ticks = []
    value = first
    while value <= high + step * 1e-9:
        ticks.append(0.0 if abs(value) < step * 1e-9 else value)
        value = first + len(ticks) * step
    return ticks


def tick_label(value: float, ticks: Sequence[float]) -> str:
    """A tick's text with as many decimals as the step needs (full numbers for UTM-sized values)."""
    step = abs(ticks[1] - ticks[0]) if len(ticks) > 1 else abs(value) or 1.0
    if step >= 1e-4 and max(abs(t) for t in ticks) < 1e9:
        decimals = max(0, -math.floor(math.log10(step) + 1e-9))
        return f"{value:.{decimals}f}"
    return f"{value:.3g}"


def viridis(fraction: np.ndarray) -> list[str]:
    """Hex colours for values in 0..1 along viridis."""
    f = np.clip(np.nan_to_num(np.asarray(fraction, dtype=float), nan=1.0), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    low = np.floor(f).astype(int)
    high = np.minimum(low + 1, len(_VIRIDIS) - 1)
    t = (f - low)[:, None]
    stops = np.array(_VIRIDIS, dtype=float)
    rgb = np.round(stops[low] * (1 - t) + stops[high] * t).astype(int)
    return [f"#{r:02x}{g:02x}{b:02x}" for r, g, b in rgb]


@dataclass(frozen=True)
class Layer:
    """Points of one cloud in a view: one colour, or one colour per point (``colours``)."""

    points: np.ndarray
    colour: str
    label: str
    colours: Sequence[str] | None = None
    opacity: float = 0.6


def _svg(width: int, height: int, body: str, title: str) -> str:
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {height}" width="{width}" height="{height}" '
        f'role="img" aria-label="{escape(title)}" {FONT}><rect width="{width}" height="{height}" fill="#fcfcfe"/>'
        f'<text x="10" y="18" font-size="13" font-weight="600" fill="{TEXT}">{escape(title)}</text>{body}</svg>'
    )


def _legend(items: Sequence[tuple[str, str]], x: float, y: float, right: float) -> tuple[str, float]:
    """Swatches and labels from (x, y), wrapping before ``right``; the SVG and the height it takes. A
    colour ``"line:#hex"`` or ``"dash:#hex"`` draws a line sample instead of a swatch."""
    parts = []
    left, rows = x, 1
    for colour, label in items:
        width = 22 + 6.1 * len(label)
        if x > left and x + width > right:
            x, y, rows = left, y + 16, rows + 1
        if colour.startswith(("line:", "dash:")):
            dash = ' stroke-dasharray="4 2"' if colour.startswith("dash:") else ""
            parts.append(
                f'<line x1="{x:.1f}" y1="{y - 4:.1f}" x2="{x + 12:.1f}" y2="{y - 4:.1f}" stroke="{colour[5:]}" '
                f'stroke-width="2"{dash}/>'
            )
        else:
            parts.append(f'<rect x="{x:.1f}" y="{y - 9:.1f}" width="10" height="10" rx="2" fill="{colour}"/>')
        parts.append(f'<text x="{x + 15:.1f}" y="{y:.1f}" font-size="11" fill="{TEXT}">{escape(label)}</text>')
        x += width
    return "".join(parts), 16.0 * rows


def _axes(
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    xticks: list[float],
    yticks: list[float],
    to_x,
    to_y,  # type: ignore[no-untyped-def]
) -> str:
    """Frame, grid lines and tick labels of a plot area from (x0, y0) (top left) to (x1, y1)."""
    parts = [
        f'<rect x="{x0:.1f}" y="{y0:.1f}" width="{x1 - x0:.1f}" height="{y1 - y0:.1f}" fill="#fff" stroke="{AXIS}"/>'
    ]
    for t in xticks:
        x = to_x(t)
        parts.append(f'<line x1="{x:.1f}" y1="{y0:.1f}" x2="{x:.1f}" y2="{y1:.1f}" stroke="{GRID}"/>')
        parts.append(
            f'<text x="{x:.1f}" y="{y1 + 13:.1f}" font-size="10" fill="{AXIS}" text-anchor="middle">'
            f"{tick_label(t, xticks)}</text>"
        )
    for t in yticks:
        y = to_y(t)
        parts.append(f'<line x1="{x0:.1f}" y1="{y:.1f}" x2="{x1:.1f}" y2="{y:.1f}" stroke="{GRID}"/>')
        parts.append(
            f'<text x="{x0 - 4:.1f}" y="{y + 3.5:.1f}" font-size="10" fill="{AXIS}" text-anchor="end">'
            f"{tick_label(t, yticks)}</text>"
        )
    parts.append(
        f'<rect x="{x0:.1f}" y="{y0:.1f}" width="{x1 - x0:.1f}" height="{y1 - y0:.1f}" fill="none" stroke="{AXIS}"/>'
    )
    return "".join(parts)


def _label_width(ticks: Sequence[float]) -> float:
    return 8 + 6.0 * max((len(tick_label(t, ticks)) for t in ticks), default=1)


def scatter(
    layers: Sequence[Layer],
    axes: tuple[int, int],
    title: str,
    width: int = 440,
    height: int = 360,
    colour_bar: tuple[float, float, str] | None = None,
) -> str:
    """Points of several layers projected on two coordinate axes, one scale for both (shapes are not
    stretched; the frame takes the data's proportions), ticks in data units and a colour key;
    ``colour_bar`` (low, high, label) adds a viridis key."""
    names = "xyz"
    shown = [(layer, sample_index(layer.points.shape[0])) for layer in layers if layer.points.size]
    if not shown:
        return _svg(width, 80, f'<text x="10" y="40" font-size="12" fill="{TEXT}">no points</text>', title)
    stacked = np.vstack([layer.points[index][:, list(axes)] for layer, index in shown])
    low, high = stacked.min(axis=0), stacked.max(axis=0)
    tiny = float(np.abs(stacked).max()) * 1e-12 + 1e-300
    spans = np.maximum(high - low, tiny)
    spans = np.maximum(spans, spans.max() / 4.0)  # a flat view still gets a quarter of its width in height
    spans = spans * 1.04  # a 2 % margin inside the frame
    centre = (low + high) / 2
    top = 30
    probe = nice_ticks(float(centre[1] - spans[1] / 2), float(centre[1] + spans[1] / 2))
    left = max(44.0, _label_width(probe) + 16)
    probe_x = nice_ticks(float(centre[0] - spans[0] / 2), float(centre[0] + spans[0] / 2))
    right = max(14.0, _label_width(probe_x) / 2)  # the last x tick's label is centred on the frame's edge
    scale = min((width - left - right) / spans[0], (height - top - 50) / spans[1])
    w, h = spans[0] * scale, spans[1] * scale
    x0, y0, x1, y1 = left, top, left + w, top + h
    lo_x, lo_y = centre[0] - spans[0] / 2, centre[1] - spans[1] / 2

    def to_x(v: float) -> float:
        return x0 + (v - lo_x) * scale

    def to_y(v: float) -> float:
        return y1 - (v - lo_y) * scale

    xticks = nice_ticks(lo_x, lo_x + spans[0], max(2, int(w // 90)))
    yticks = nice_ticks(lo_y, lo_y + spans[1], max(2, int(h // 60)))
    body = [_axes(x0, y0, x1, y1, xticks, yticks, to_x, to_y)]
    total = sum(index.size for _, index in shown)
    radius = 3.0 if total < 200 else 2.0 if total < 1500 else 1.3
    for layer, index in shown:
        pts = layer.points[index][:, list(axes)]
        xs, ys = x0 + (pts[:, 0] - lo_x) * scale, y1 - (pts[:, 1] - lo_y) * scale
        if layer.colours is None:
            dots = "".join(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{radius}"/>' for x, y in zip(xs, ys, strict=True))
            body.append(f'<g fill="{layer.colour}" fill-opacity="{layer.opacity}">{dots}</g>')
        else:
            colours = [layer.colours[i] for i in index]
            dots = "".join(
                f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{radius}" fill="{c}"/>'
                for x, y, c in zip(xs, ys, colours, strict=True)
            )
            body.append(f'<g fill-opacity="{layer.opacity}">{dots}</g>')
    body.append(
        f'<text x="{(x0 + x1) / 2:.1f}" y="{y1 + 27:.1f}" font-size="11" fill="{TEXT}" text-anchor="middle">'
        f"{names[axes[0]]} →</text>"
        f'<text x="12" y="{(y0 + y1) / 2:.1f}" font-size="11" fill="{TEXT}" text-anchor="middle" '
        f'transform="rotate(-90 12 {(y0 + y1) / 2:.1f})">{names[axes[1]]} →</text>'
    )
    legend, used = _legend([(layer.colour, layer.label) for layer, _ in shown], 10, y1 + 46, width - 10)
    body.append(legend)
    bottom = y1 + 46 + used - 6
    if colour_bar is not None:
        body.append(_colour_bar(colour_bar, 10, bottom + 4, min(width - 20.0, 300.0)))
        bottom += 40
    return _svg(width, math.ceil(bottom + 6), "".join(body), title)


def _colour_bar(bar: tuple[float, float, str], x: float, y: float, length: float) -> str:
    """A viridis key from ``low`` to ``high`` (and beyond), its label under it."""
    low, high, label = bar
    steps = 24
    cells = viridis(np.linspace(0, 1, steps))
    w = length / steps
    parts = [
        f'<rect x="{x + i * w:.1f}" y="{y:.1f}" width="{w + 0.3:.1f}" height="9" fill="{c}"/>'
        for i, c in enumerate(cells)
    ]
    parts.append(f'<text x="{x:.1f}" y="{y + 21:.1f}" font-size="10" fill="{AXIS}">{low:.4g}</text>')
    parts.append(
        f'<text x="{x + length:.1f}" y="{y + 21:.1f}" font-size="10" fill="{AXIS}" text-anchor="end">'
        f"≥ {high:.4g}</text>"
    )
    parts.append(
        f'<text x="{x + length / 2:.1f}" y="{y + 21:.1f}" font-size="11" fill="{TEXT}" text-anchor="middle">'
        f"{escape(label)}</text>"
    )
    return "".join(parts)


def histogram(
    values: np.ndarray,
    title: str,
    unit: str,
    threshold: float | None = None,
    bins: int = 40,
    width: int = 560,
    height: int = 280,
) -> str:
    """Counts of ``values`` from 0 to the inlier threshold (else the maximum), with axes; values beyond
    the range are counted in a note, not piled into the last bar."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return _svg(width, height, f'<text x="10" y="40" font-size="12" fill="{TEXT}">no residuals</text>', title)
    high = float(threshold) if threshold is not None and threshold > 0 else float(values.max())
    high = high if high > 0 else 1.0
    beyond = int(np.count_nonzero(values > high))
    counts, _ = np.histogram(values[values <= high], bins=bins, range=(0.0, high))
    peak = max(int(counts.max()), 1)
    yticks = nice_ticks(0, peak, 4)
    if len(yticks) > 1 and yticks[-1] < peak:  # the axis ends on a tick above the tallest bar
        yticks.append(yticks[-1] + (yticks[1] - yticks[0]))
    top_count = max(peak, yticks[-1] if yticks else peak)
    left, top, right, bottom = _label_width(yticks) + 14, 30, 14, 46
    x0, y0, x1, y1 = left, top, width - right, height - bottom
    xticks = nice_ticks(0, high, 5)

    def to_x(v: float) -> float:
        return x0 + v / high * (x1 - x0)

    def to_y(v: float) -> float:
        return y1 - v / top_count * (y1 - y0)

    body = [_axes(x0, y0, x1, y1, xticks, yticks, to_x, to_y)]
    bar = (x1 - x0) / bins
    for i, c in enumerate(counts):
        if c:
            body.append(
                f'<rect x="{x0 + i * bar + 0.5:.1f}" y="{to_y(c):.1f}" width="{max(bar - 1, 0.5):.1f}" '
                f'height="{y1 - to_y(c):.1f}" fill="#4c78a8"/>'
            )
    body.append(
        f'<text x="{(x0 + x1) / 2:.1f}" y="{y1 + 28:.1f}" font-size="11" fill="{TEXT}" text-anchor="middle">'
        f"{escape(unit)}</text>"
        f'<text x="12" y="{(y0 + y1) / 2:.1f}" font-size="11" fill="{TEXT}" text-anchor="middle" '
        f'transform="rotate(-90 12 {(y0 + y1) / 2:.1f})">count</text>'
    )
    notes = []
    if threshold is not None:
        notes.append(("#c62828", f"inlier threshold {threshold:.4g} (right edge)"))
    if beyond:
        notes.append(("#999", f"{beyond} beyond {high:.4g}, not drawn"))
    used = 0.0
    if notes:
        legend, used = _legend(notes, x0, y1 + 44, width - 10)
        body.append(legend)
    if threshold is not None:
        body.append(
            f'<line x1="{x1:.1f}" y1="{y0:.1f}" x2="{x1:.1f}" y2="{y1:.1f}" stroke="#c62828" stroke-width="2"/>'
        )
    return _svg(width, math.ceil(height + used), "".join(body), title)


@dataclass(frozen=True)
class Series:
    """One line: (x, y) values, a colour, a label, and the axis it is read on (``left`` or ``right``)."""

    x: Sequence[float]
    y: Sequence[float]
    colour: str
    label: str
    axis: str = "left"
    dashed: bool = False


def _finite_runs(x: Sequence[float], y: Sequence[float]) -> list[list[tuple[float, float]]]:
    """The stretches of (x, y) between non-finite values: each is drawn as one line."""
    runs: list[list[tuple[float, float]]] = [[]]
    for a, b in zip(x, y, strict=True):
        if math.isfinite(float(b)):
            runs[-1].append((float(a), float(b)))
        elif runs[-1]:
            runs.append([])
    return [run for run in runs if run]


def line_chart(
    series: Sequence[Series],
    title: str,
    x_label: str,
    left_label: str,
    right_label: str | None = None,
    right_range: tuple[float, float] | None = None,
    markers: Sequence[tuple[float, str]] = (),
    legend_extra: Sequence[tuple[str, str]] = (),
    width: int = 560,
    height: int = 300,
    levels: Sequence[tuple[float, str, str]] = (),
    band: tuple[float, float, str, str] | None = None,
) -> str:
    """Lines on a shared x axis and one or two y axes; ``markers`` are labelled vertical lines (x, text),
    ``levels`` labelled horizontal lines on the left axis (y, colour, label), ``band`` a shaded stripe (low,
    high, colour, label). A NaN in a series' y breaks its line: a gap is drawn as a gap."""
    xs = [float(v) for s in series for v in s.x]
    if not xs:
        return _svg(width, height, f'<text x="10" y="40" font-size="12" fill="{TEXT}">no steps</text>', title)
    left_values = [float(v) for s in series if s.axis == "left" for v in s.y if math.isfinite(float(v))]
    left_values += [y for y, _, _ in levels] + ([band[1]] if band is not None else [])
    right_values = [float(v) for s in series if s.axis == "right" for v in s.y if math.isfinite(float(v))]
    lo_l, hi_l = (0.0, max(left_values)) if left_values else (0.0, 1.0)
    hi_l = hi_l if hi_l > lo_l else lo_l + 1.0
    yticks = nice_ticks(lo_l, hi_l, 4)
    if len(yticks) > 1 and yticks[-1] < hi_l:  # the axis ends on a tick above the highest value
        yticks.append(yticks[-1] + (yticks[1] - yticks[0]))
    hi_l = max(hi_l, yticks[-1])
    lo_r, hi_r = right_range or ((min(right_values), max(right_values)) if right_values else (0.0, 1.0))
    hi_r = hi_r if hi_r > lo_r else lo_r + 1.0
    rticks = nice_ticks(lo_r, hi_r, 4)
    left = _label_width(yticks) + 16
    right = (_label_width(rticks) + 18) if right_label else 14
    top, bottom = 30, 62
    x0, y0, x1, y1 = left, top, width - right, height - bottom
    lo_x, hi_x = min(xs), max(xs)
    hi_x = hi_x if hi_x > lo_x else lo_x + 1.0
    xticks = [t for t in nice_ticks(lo_x, hi_x, 6) if lo_x <= t <= hi_x]

    def to_x(v: float) -> float:
        return x0 + (v - lo_x) / (hi_x - lo_x) * (x1 - x0)

    def to_y(v: float) -> float:
        return y1 - (v - lo_l) / (hi_l - lo_l) * (y1 - y0)

    def to_r(v: float) -> float:
        return y1 - (v - lo_r) / (hi_r - lo_r) * (y1 - y0)

    body = [_axes(x0, y0, x1, y1, xticks, yticks, to_x, to_y)]
    if right_label:
        for t in rticks:
            body.append(
                f'<text x="{x1 + 4:.1f}" y="{to_r(t) + 3.5:.1f}" font-size="10" fill="{AXIS}">'
                f"{tick_label(t, rticks)}</text>"
            )
        body.append(
            f'<text x="{width - 10:.1f}" y="{(y0 + y1) / 2:.1f}" font-size="11" fill="{TEXT}" text-anchor="middle" '
            f'transform="rotate(90 {width - 10:.1f} {(y0 + y1) / 2:.1f})">{escape(right_label)}</text>'
        )
    for x, text in markers:
        px = to_x(x)
        body.append(
            f'<line x1="{px:.1f}" y1="{y0:.1f}" x2="{px:.1f}" y2="{y1:.1f}" stroke="#555" stroke-dasharray="4 3"/>'
            f'<text x="{px:.1f}" y="{y0 - 4:.1f}" font-size="10" fill="#555" text-anchor="middle">{escape(text)}</text>'
        )
    if band is not None:
        low, high = max(band[0], lo_l), min(band[1], hi_l)
        if high > low:
            body.append(
                f'<rect x="{x0:.1f}" y="{to_y(high):.1f}" width="{x1 - x0:.1f}" height="{to_y(low) - to_y(high):.1f}" '
                f'fill="{band[2]}" fill-opacity="0.18"/>'
            )
    for y, colour, _ in levels:
        body.append(
            f'<line x1="{x0:.1f}" y1="{to_y(y):.1f}" x2="{x1:.1f}" y2="{to_y(y):.1f}" stroke="{colour}" '
            'stroke-width="1.2" stroke-dasharray="6 3"/>'
        )
    for s in series:
        project = to_r if s.axis == "right" else to_y
        dash = ' stroke-dasharray="5 3"' if s.dashed else ""
        for run in _finite_runs(s.x, s.y):
            path = " ".join(f"{to_x(a):.1f},{project(b):.1f}" for a, b in run)
            body.append(f'<polyline fill="none" stroke="{s.colour}" stroke-width="1.8"{dash} points="{path}"/>')
        if len(s.x) == 1:
            body.append(
                f'<circle cx="{to_x(float(s.x[0])):.1f}" cy="{project(float(s.y[0])):.1f}" r="2.5" fill="{s.colour}"/>'
            )
    body.append(
        f'<text x="{(x0 + x1) / 2:.1f}" y="{y1 + 28:.1f}" font-size="11" fill="{TEXT}" text-anchor="middle">'
        f"{escape(x_label)}</text>"
        f'<text x="12" y="{(y0 + y1) / 2:.1f}" font-size="11" fill="{TEXT}" text-anchor="middle" '
        f'transform="rotate(-90 12 {(y0 + y1) / 2:.1f})">{escape(left_label)}</text>'
    )
    seen: dict[str, str] = {}
    for s in series:
        seen.setdefault(s.label, s.colour)
    items = [(f"line:{c}", label) for label, c in seen.items()]
    items += [(f"line:{colour}", label) for _, colour, label in levels]
    items += [(band[2], band[3])] if band is not None else []
    items += list(legend_extra)
    legend, used = _legend(items, x0, y1 + 48, width - 10)
    body.append(legend)
    return _svg(width, int(height + used - 16), "".join(body), title)
