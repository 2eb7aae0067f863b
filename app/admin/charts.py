"""Server-side SVG line charts for the session page: plain SVG text, no plotting library (a chart
costs well under a millisecond to draw, so the live page can redraw it on every learner update)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from html import escape

from app.evaluation.methods import NAMES

# Paper colours of the implication models (as app.evaluation.plots.COLOURS), then a cycle.
COLOURS = {"implied": "#FF7F0E", "fixed": "#449D7B", "no_prior": "#7570B3",
           "implied_knn": "#8C564B", "human": "#1F77B4"}
CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
         "#7f7f7f", "#bcbd22", "#17becf")
WIDTH, PLOT_HEIGHT = 500, 190  # the plot area's height; the legend rows add theirs below
LEFT, RIGHT, TOP, AXIS = 56, 12, 28, 44  # margins: the x axis's labels take AXIS px
LEGEND_COLUMNS, LEGEND_ROW = 4, 15


def _ticks(low: float, high: float, count: int = 5) -> list[float]:
    """Round tick values covering [low, high]."""
    if not math.isfinite(low) or not math.isfinite(high) or high <= low:
        return [low]
    raw = (high - low) / count
    step = 10 ** math.floor(math.log10(raw))
    step *= next(m for m in (1, 2, 2.5, 5, 10) if step * m >= raw)
    first = math.ceil(low / step - 1e-9) * step
    return [first + i * step for i in range(int((high - first) / step + 1e-9) + 1)]


def _range(values: list[float], fixed: tuple[float, float] | None) -> tuple[float, float]:
    if fixed:
        return fixed
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return 0.0, 1.0
    low, high = min(finite), max(finite)
    pad = (high - low) * 0.05 or max(abs(high), 1.0) * 0.1
    return low - pad, high + pad


def _fmt(v: float) -> str:
    return f"{v:.3g}"


class _Plot:
    """One chart's axes: maps data to pixels and collects SVG elements."""

    def __init__(self, title: str, xlabel: str, ylabel: str, xs: list[float], ys: list[float],
                 ylim: tuple[float, float] | None, names: list[str]) -> None:
        longest = max((len(n) for n in names), default=1)  # ~7 px a character at 12 px
        self.columns = max(1, min(LEGEND_COLUMNS, (WIDTH - LEFT - RIGHT) // (24 + 7 * longest)))
        self.bottom = AXIS + LEGEND_ROW * math.ceil(len(names) / self.columns)
        self.height = TOP + PLOT_HEIGHT + self.bottom
        self.x0, self.x1 = _range(xs, (min(xs), max(max(xs), min(xs) + 1)) if xs else None)
        self.y0, self.y1 = _range(ys, ylim)
        self.parts = [
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{self.height}" '
            f'viewBox="0 0 {WIDTH} {self.height}" font-family="sans-serif" font-size="12">',
            f'<rect width="{WIDTH}" height="{self.height}" fill="#fff"/>',
            f'<text x="{WIDTH / 2}" y="15" text-anchor="middle" font-size="13">'
            f'{escape(title)}</text>',
        ]
        self._axes(xlabel, ylabel)

    def px(self, x: float) -> float:
        return LEFT + (x - self.x0) / (self.x1 - self.x0) * (WIDTH - LEFT - RIGHT)

    def py(self, y: float) -> float:
        return TOP + PLOT_HEIGHT - (y - self.y0) / (self.y1 - self.y0) * PLOT_HEIGHT

    def _axes(self, xlabel: str, ylabel: str) -> None:
        bottom, right = TOP + PLOT_HEIGHT, WIDTH - RIGHT
        self.parts.append(f'<rect x="{LEFT}" y="{TOP}" width="{right - LEFT}" '
                          f'height="{bottom - TOP}" fill="none" stroke="#888"/>')
        for y in _ticks(self.y0, self.y1):
            self.parts.append(f'<text x="{LEFT - 4}" y="{self.py(y) + 3:.1f}" '
                              f'text-anchor="end">{_fmt(y)}</text>')
        xticks = [x for x in _ticks(self.x0, self.x1) if float(x).is_integer()]
        for x in xticks:
            self.parts.append(f'<text x="{self.px(x):.1f}" y="{bottom + 14}" '
                              f'text-anchor="middle">{_fmt(x)}</text>')
        self.parts.append(f'<text x="{(LEFT + right) / 2}" y="{bottom + 30}" '
                          f'text-anchor="middle">{escape(xlabel)}</text>')
        self.parts.append(f'<text transform="translate(14 {(TOP + bottom) / 2}) rotate(-90)" '
                          f'text-anchor="middle">{escape(ylabel)}</text>')

    def line(self, xs: Sequence[float], ys: Sequence[float], colour: str, dots: bool) -> None:
        points = " ".join(f"{self.px(x):.1f},{self.py(y):.1f}" for x, y in zip(xs, ys, strict=True)
                          if math.isfinite(y))
        self.parts.append(f'<polyline points="{points}" fill="none" stroke="{colour}" '
                          'stroke-width="1.5"/>')
        if dots and len(xs) <= 120:
            self.parts += [f'<circle cx="{self.px(x):.1f}" cy="{self.py(y):.1f}" r="2" '
                           f'fill="{colour}"/>' for x, y in zip(xs, ys, strict=True)
                           if math.isfinite(y)]

    def hline(self, y: float, colour: str) -> None:
        if self.y0 <= y <= self.y1:
            self.parts.append(f'<line x1="{LEFT}" x2="{WIDTH - RIGHT}" y1="{self.py(y):.1f}" '
                              f'y2="{self.py(y):.1f}" stroke="{colour}" stroke-width="0.8" '
                              'stroke-dasharray="2 3"/>')

    def legend(self, entries: list[tuple[str, str]]) -> None:
        width = (WIDTH - LEFT - RIGHT) / self.columns
        for i, (name, colour) in enumerate(entries):
            x = LEFT + (i % self.columns) * width
            y = TOP + PLOT_HEIGHT + AXIS + 6 + (i // self.columns) * LEGEND_ROW
            self.parts.append(f'<line x1="{x:.1f}" x2="{x + 14:.1f}" y1="{y - 3}" y2="{y - 3}" '
                              f'stroke="{colour}" stroke-width="2"/><text x="{x + 18:.1f}" '
                              f'y="{y}">{escape(name)}</text>')

    def empty(self, text: str) -> None:
        self.parts.append(f'<text x="{(LEFT + WIDTH - RIGHT) / 2}" y="{TOP + PLOT_HEIGHT / 2}" '
                          f'text-anchor="middle" fill="#666">{escape(text)}</text>')

    def svg(self) -> bytes:
        return ("".join(self.parts) + "</svg>").encode()


def line_chart(series: dict[str, tuple[list[float], list[float]]], title: str, ylabel: str,
               ylim: tuple[float, float] | None = None) -> bytes:
    """SVG bytes of one chart: `series[name] = (x, y)` (implication models in paper colours)."""
    xs = [float(x) for x, _ in series.values() for x in x]
    ys = [float(y) for _, y in series.values() for y in y]
    labels = [NAMES.get(name, name) for name in series]
    plot = _Plot(title, "block step", ylabel, xs, ys, ylim, labels)
    entries = []
    for i, (name, (x, y)) in enumerate(series.items()):
        colour = COLOURS.get(name, CYCLE[i % len(CYCLE)])
        plot.line(x, y, colour, dots=True)
        entries.append((labels[i], colour))
    if entries:
        plot.legend(entries)
    else:
        plot.empty("no data yet")
    return plot.svg()


def belief_chart(n: list[int], estimates: list[list[float]], names: tuple[str, ...],
                 w_true: list[float] | None, title: str) -> bytes:
    """Every component of ŵ over the block's updates; dotted lines at the true weights."""
    columns = list(zip(*estimates, strict=True)) if estimates else []
    ys = [float(v) for c in columns for v in c] + [float(w) for w in (w_true or [])[:len(columns)]]
    labels = [names[j] if j < len(names) else f"w{j}" for j in range(len(columns))]
    plot = _Plot(title, "block step", "ŵ component", [float(x) for x in n], ys, None, labels)
    entries = []
    for j, column in enumerate(columns):
        colour = CYCLE[j % len(CYCLE)]
        plot.line(n, [float(v) for v in column], colour, dots=False)
        if w_true is not None and j < len(w_true):
            plot.hline(float(w_true[j]), colour)
        entries.append((labels[j], colour))
    if entries:
        plot.legend(entries)
    else:
        plot.empty("no update yet")
    return plot.svg()


def row(svgs: list[bytes]) -> bytes:
    """Charts side by side in one SVG (one image request for a block's charts)."""
    parts, x, height = [], 0, 0
    for svg in svgs:
        text = svg.decode()
        width = int(text.split('width="', 1)[1].split('"', 1)[0])
        height = max(height, int(text.split('height="', 1)[1].split('"', 1)[0]))
        parts.append(text.replace("<svg ", f'<svg x="{x}" ', 1))
        x += width
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{x}" height="{height}" '
            f'viewBox="0 0 {x} {height}">{"".join(parts)}</svg>').encode()
