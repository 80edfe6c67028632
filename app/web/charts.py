"""Charts drawn on the server as inline SVG: lines or bars over labelled steps, with axes, a
legend and a title, so the review pages show plots without running any script.

Colours are SVG presentation attributes, not inline styles, which the pages' policy refuses.
Every mark carries its series, label and value as ``data-`` attributes and a ``<title>`` the
browser shows on hover; the page puts the same numbers in a table under each chart.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from markupsafe import Markup, escape

PALETTE = ("#1f5fbf", "#b54708", "#067647", "#b42318", "#6941c6", "#0e7090", "#667085")
WIDTH, HEIGHT = 720, 320
LEFT, RIGHT, TOP, BOTTOM = 60, 16, 56, 88
LABEL_CHARS = 16
"""Longer step labels are cut (their marks' titles and the table have them whole)."""


@dataclass(frozen=True)
class Series:
    name: str
    values: Sequence[float | None]
    """One value per label; ``None`` where the series has none."""


@dataclass(frozen=True)
class Frame:
    """The plot area and its scale: label ``i``'s band and a value's height."""

    labels: Sequence[str]
    top: float

    @property
    def band(self) -> float:
        return (WIDTH - LEFT - RIGHT) / max(len(self.labels), 1)

    def x(self, index: int) -> float:
        return LEFT + (index + 0.5) * self.band

    def y(self, value: float) -> float:
        return TOP + (HEIGHT - TOP - BOTTOM) * (1 - value / self.top)


def line_chart(
    chart_id: str,
    title: str,
    labels: Sequence[str],
    series: Sequence[Series],
    *,
    y_label: str,
    y_max: float | None = None,
) -> Markup:
    """A line per series over the labels, a dot at each value."""
    frame = _frame(labels, series, y_max, stacked=False)
    marks: list[str] = []
    for number, line in enumerate(series):
        colour = PALETTE[number % len(PALETTE)]
        points = [
            (frame.x(index), frame.y(value), index, value)
            for index, value in enumerate(line.values)
            if value is not None
        ]
        if len(points) > 1:
            path = " ".join(f"{x:.1f},{y:.1f}" for x, y, _, _ in points)
            marks.append(
                f'<polyline class="line" points="{path}" fill="none" stroke="{colour}" '
                f'stroke-width="2" data-series="{escape(line.name)}"/>'
            )
        marks += [
            f'<circle class="point" cx="{x:.1f}" cy="{y:.1f}" r="3.5" fill="{colour}" '
            f"{_data(line.name, labels[index], value)}>"
            f"<title>{_hover(line.name, labels[index], value)}</title></circle>"
            for x, y, index, value in points
        ]
    return _svg(chart_id, title, frame, series, y_label, marks)


def bar_chart(
    chart_id: str,
    title: str,
    labels: Sequence[str],
    series: Sequence[Series],
    *,
    y_label: str,
    stacked: bool = False,
    y_max: float | None = None,
) -> Markup:
    """Bars per label: side by side, or stacked when the series add up to a whole."""
    frame = _frame(labels, series, y_max, stacked=stacked)
    slots = 1 if stacked else len(series)
    width = frame.band * 0.8 / max(slots, 1)
    base = [0.0] * len(labels)
    marks: list[str] = []
    for number, bars in enumerate(series):
        colour = PALETTE[number % len(PALETTE)]
        for index, value in enumerate(bars.values):
            if not value:  # a bar of nothing is not drawn; the table has the zero
                continue
            left = frame.x(index) - frame.band * 0.4 + (0 if stacked else number * width)
            bottom = base[index] if stacked else 0.0
            top, low = frame.y(bottom + value), frame.y(bottom)
            marks.append(
                f'<rect class="bar" x="{left:.1f}" y="{top:.1f}" width="{width:.1f}" '
                f'height="{low - top:.1f}" fill="{colour}" '
                f"{_data(bars.name, labels[index], value)}>"
                f"<title>{_hover(bars.name, labels[index], value)}</title></rect>"
            )
            if stacked:
                base[index] += value
    return _svg(chart_id, title, frame, series, y_label, marks)


def _frame(
    labels: Sequence[str], series: Sequence[Series], y_max: float | None, *, stacked: bool
) -> Frame:
    if stacked:
        highest = max(
            (sum(s.values[i] or 0.0 for s in series) for i in range(len(labels))), default=0.0
        )
    else:
        highest = max((v for s in series for v in s.values if v is not None), default=0.0)
    return Frame(labels, y_max if y_max is not None else _ticks(highest)[-1])


def _ticks(highest: float) -> list[float]:
    """Even steps from 0 to at least ``highest``: 1, 2 or 5 times a power of ten."""
    rough = max(highest, 1.0) / 5
    power = 10 ** math.floor(math.log10(rough))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= rough)
    return [step * i for i in range(math.ceil(max(highest, 1.0) / step - 1e-9) + 1)]


def _svg(
    chart_id: str,
    title: str,
    frame: Frame,
    series: Sequence[Series],
    y_label: str,
    marks: list[str],
) -> Markup:
    floor = HEIGHT - BOTTOM
    parts = [
        f'<svg class="chart" id="{escape(chart_id)}" viewBox="0 0 {WIDTH} {HEIGHT}" '
        f'role="img" aria-labelledby="{escape(chart_id)}-title" '
        f'xmlns="http://www.w3.org/2000/svg" font-family="system-ui, sans-serif" font-size="12">',
        f'<title id="{escape(chart_id)}-title">{escape(title)}</title>',
    ]
    for value in _ticks(frame.top) if frame.top else [0.0]:
        if value > frame.top + 1e-9:
            break
        y = frame.y(value)
        parts.append(
            f'<line class="grid" x1="{LEFT}" x2="{WIDTH - RIGHT}" y1="{y:.1f}" y2="{y:.1f}" '
            f'stroke="#d9dee7"/><text class="tick" x="{LEFT - 6}" y="{y + 4:.1f}" '
            f'text-anchor="end" fill="#667085">{_number(value)}</text>'
        )
    middle = (TOP + floor) / 2
    parts.append(
        f'<text class="axis-title" transform="translate(14 {middle:.1f}) rotate(-90)" '
        f'text-anchor="middle" fill="#1d2330">{escape(y_label)}</text>'
    )
    every = math.ceil(len(frame.labels) / max(int((WIDTH - LEFT - RIGHT) / 28), 1))
    for index, label in enumerate(frame.labels):
        if index % every:
            continue
        x, y = frame.x(index), floor + 14
        parts.append(
            f'<text class="step" x="{x:.1f}" y="{y}" text-anchor="end" fill="#1d2330" '
            f'transform="rotate(-35 {x:.1f} {y})">{escape(_cut(label))}</text>'
        )
    parts.append(
        f'<line class="axis" x1="{LEFT}" x2="{WIDTH - RIGHT}" y1="{floor}" y2="{floor}" '
        f'stroke="#1d2330"/><line class="axis" x1="{LEFT}" x2="{LEFT}" y1="{TOP}" '
        f'y2="{floor}" stroke="#1d2330"/>'
    )
    parts += marks
    parts.append(_legend(series))
    parts.append("</svg>")
    return Markup("".join(parts))


def _legend(series: Sequence[Series]) -> str:
    entries, x, y = [], float(LEFT), 16.0
    for number, item in enumerate(series):
        width = 26 + 7 * len(item.name)
        if x + width > WIDTH - RIGHT and x > LEFT:
            x, y = float(LEFT), y + 18
        colour = PALETTE[number % len(PALETTE)]
        entries.append(
            f'<g class="legend-entry" data-series="{escape(item.name)}">'
            f'<rect x="{x:.0f}" y="{y - 9:.0f}" width="12" height="12" fill="{colour}"/>'
            f'<text x="{x + 17:.0f}" y="{y + 1:.0f}" fill="#1d2330">{escape(item.name)}</text></g>'
        )
        x += width
    return f'<g class="legend">{"".join(entries)}</g>'


def _data(series: str, label: str, value: float) -> str:
    return (
        f'data-series="{escape(series)}" data-label="{escape(label)}" data-value="{_number(value)}"'
    )


def _hover(series: str, label: str, value: float) -> Markup:
    return escape(f"{series}, {label}: {_number(value)}")


def _number(value: float) -> str:
    return f"{value:.0f}" if float(value).is_integer() else f"{value:.1f}"


def _cut(label: str) -> str:
    """A long label's start and end (where a version's distinct suffix is)."""
    if len(label) <= LABEL_CHARS:
        return label
    tail = LABEL_CHARS // 2
    return f"{label[: LABEL_CHARS - tail - 1]}…{label[-tail:]}"
