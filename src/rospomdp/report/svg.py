"""Charts as inline SVG text, generated here so a report needs no script, font or network.

Every chart is an ``<svg class="chart" data-chart=KIND>`` whose marks (lines, dots, bars)
carry ``class="mark"`` and a ``<title>`` (the browser's tooltip shows the exact value), so a
test can check that each chart drew something. Colours come from one qualitative palette
(Okabe-Ito, readable by colour-blind viewers) indexed by series, so a configuration keeps its
colour on every chart of a report.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from html import escape

PALETTE = (
    "#0072B2",
    "#E69F00",
    "#009E73",
    "#CC79A7",
    "#D55E00",
    "#56B4E9",
    "#F0E442",
    "#000000",
)

_FONT = 'font-family="sans-serif" font-size="11"'


def colour(i: int) -> str:
    return PALETTE[i % len(PALETTE)]


def nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """About ``n`` round tick values covering [lo, hi] (steps of 1, 2 or 5 times a power of 10)."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return [0.0]
    if hi <= lo:
        hi = lo + (abs(lo) or 1.0)
    raw = (hi - lo) / max(n, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    start = math.floor(lo / step) * step
    ticks = []
    v = start
    while v <= hi + step * 1e-9:
        ticks.append(round(v, 12))
        v += step
    if ticks[-1] < hi:
        ticks.append(round(v, 12))
    return ticks


def fmt(v: float) -> str:
    """A short label for a number: integers without decimals, else 3 significant digits."""
    if not math.isfinite(v):
        return "n/a"
    if abs(v) >= 1000 or float(v).is_integer():
        return f"{v:,.0f}"
    return f"{v:.3g}"


@dataclass(frozen=True)
class _Frame:
    """Plot area inside margins, and the linear maps from data to pixels."""

    width: int
    height: int
    left: int
    right: int
    top: int
    bottom: int
    x0: float
    x1: float
    y0: float
    y1: float

    def x(self, v: float) -> float:
        span = (self.x1 - self.x0) or 1.0
        return self.left + (v - self.x0) / span * (self.width - self.left - self.right)

    def y(self, v: float) -> float:
        span = (self.y1 - self.y0) or 1.0
        return (
            self.height
            - self.bottom
            - (v - self.y0) / span * (self.height - self.top - self.bottom)
        )


def _svg_open(kind: str, width: int, height: int, label: str) -> str:
    return (
        f'<svg class="chart" data-chart="{kind}" xmlns="http://www.w3.org/2000/svg" '
        f'width="{width}" height="{height}" viewBox="0 0 {width} {height}" role="img" '
        f'aria-label="{escape(label)}">'
    )


def _axes(
    f: _Frame, xticks: Sequence[float] | None, yticks: Sequence[float], xlabel: str, ylabel: str
) -> list[str]:
    out = [
        f'<line x1="{f.left}" y1="{f.height - f.bottom}" x2="{f.width - f.right}" '
        f'y2="{f.height - f.bottom}" stroke="#444"/>',
        f'<line x1="{f.left}" y1="{f.top}" x2="{f.left}" y2="{f.height - f.bottom}" stroke="#444"/>',
    ]
    for t in yticks:
        y = f.y(t)
        out.append(
            f'<line x1="{f.left}" y1="{y:.1f}" x2="{f.width - f.right}" y2="{y:.1f}" '
            'stroke="#ddd" stroke-width="0.5"/>'
        )
        out.append(
            f'<text x="{f.left - 4}" y="{y + 4:.1f}" text-anchor="end" {_FONT}>{fmt(t)}</text>'
        )
    for t in xticks or ():
        x = f.x(t)
        out.append(
            f'<text x="{x:.1f}" y="{f.height - f.bottom + 14}" text-anchor="middle" '
            f"{_FONT}>{fmt(t)}</text>"
        )
    if xlabel:
        out.append(
            f'<text x="{(f.left + f.width - f.right) / 2:.0f}" y="{f.height - 4}" '
            f'text-anchor="middle" {_FONT}>{escape(xlabel)}</text>'
        )
    if ylabel:
        cy = (f.top + f.height - f.bottom) / 2
        out.append(
            f'<text x="12" y="{cy:.0f}" text-anchor="middle" transform="rotate(-90 12 {cy:.0f})" '
            f"{_FONT}>{escape(ylabel)}</text>"
        )
    return out


def _legend(names: Sequence[str], x: float, y: float, colours: Sequence[str]) -> list[str]:
    out = []
    for i, (name, c) in enumerate(zip(names, colours, strict=True)):
        yy = y + 14 * i
        out.append(f'<rect x="{x:.0f}" y="{yy - 8:.0f}" width="10" height="10" fill="{c}"/>')
        out.append(f'<text x="{x + 14:.0f}" y="{yy + 1:.0f}" {_FONT}>{escape(name)}</text>')
    return out


def line_chart(
    series: Sequence[tuple[str, Sequence[float], Sequence[float]]],
    xlabel: str,
    ylabel: str,
    y_range: tuple[float, float] | None = None,
    width: int = 520,
    height: int = 220,
    step: bool = False,
    colours: Sequence[str] | None = None,
) -> str:
    """Lines (``step``: a staircase) of (name, xs, ys) series on shared axes, legend at right."""
    colours = list(colours or [colour(i) for i in range(len(series))])
    xs_all = [x for _, xs, _ in series for x in xs]
    ys_all = [y for _, _, ys in series for y in ys if math.isfinite(y)]
    legend_w = 0 if len(series) < 2 else min(260, 20 + 7 * max(len(n) for n, _, _ in series))
    if y_range is None:
        lo, hi = (min(ys_all), max(ys_all)) if ys_all else (0.0, 1.0)
        yticks = nice_ticks(lo, hi)
    else:
        yticks = nice_ticks(*y_range)
    xlo, xhi = (min(xs_all), max(xs_all)) if xs_all else (0.0, 1.0)
    xticks = nice_ticks(xlo, xhi, 6)
    f = _Frame(width + legend_w, height, 56, 12 + legend_w, 10, 34, xticks[0], xticks[-1],
               yticks[0], yticks[-1])  # fmt: skip
    out = [_svg_open("line", f.width, height, ylabel), *_axes(f, xticks, yticks, xlabel, ylabel)]
    for (name, xs, ys), c in zip(series, colours, strict=True):
        pts: list[tuple[float, float]] = []
        for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
            if not math.isfinite(y):
                continue
            if step and i > 0 and pts:
                pts.append((f.x(x), pts[-1][1]))
            pts.append((f.x(x), f.y(y)))
        if not pts:
            continue
        path = " ".join(f"{px:.1f},{py:.1f}" for px, py in pts)
        out.append(
            f'<polyline class="mark" points="{path}" fill="none" stroke="{c}" stroke-width="2">'
            f"<title>{escape(name)}</title></polyline>"
        )
        for x, y in zip(xs, ys, strict=True):
            if math.isfinite(y):
                out.append(
                    f'<circle cx="{f.x(x):.1f}" cy="{f.y(y):.1f}" r="2.5" fill="{c}">'
                    f"<title>{escape(name)} at {fmt(x)}: {fmt(y)}</title></circle>"
                )
    if legend_w:
        out += _legend([n for n, _, _ in series], width + 4, 20, colours)
    out.append("</svg>")
    return "".join(out)


def bar_chart(
    labels: Sequence[str],
    values: Sequence[float],
    xlabel: str,
    ylabel: str,
    width: int = 520,
    height: int = 200,
    colours: Sequence[str] | None = None,
) -> str:
    """Vertical bars at positions 1..n (e.g. planning time per decision)."""
    colours = list(colours or [colour(0)] * len(values))
    finite = [v for v in values if math.isfinite(v)]
    yticks = nice_ticks(min(0.0, *finite) if finite else 0.0, max(finite, default=1.0) or 1.0)
    n = max(len(values), 1)
    f = _Frame(width, height, 56, 12, 10, 34, 0.5, n + 0.5, yticks[0], yticks[-1])
    xt = [float(t) for t in nice_ticks(1, n, 8) if 1 <= t <= n and float(t).is_integer()]
    out = [_svg_open("bar", width, height, ylabel), *_axes(f, xt, yticks, xlabel, ylabel)]
    bw = max(1.0, (f.x(1.5) - f.x(0.5)) * 0.8)
    for i, (lab, v, c) in enumerate(zip(labels, values, colours, strict=True), 1):
        if not math.isfinite(v):
            continue
        y, y0 = f.y(v), f.y(0.0)
        out.append(
            f'<rect class="mark" x="{f.x(i) - bw / 2:.1f}" y="{min(y, y0):.1f}" width="{bw:.1f}" '
            f'height="{max(abs(y0 - y), 1.0):.1f}" fill="{c}"><title>{escape(lab)}: {fmt(v)}'
            "</title></rect>"
        )
    out.append("</svg>")
    return "".join(out)


def hbar_chart(
    rows: Sequence[tuple[str, float, str]],
    xlabel: str,
    width: int = 360,
    label_width: int = 380,
    highlight: int | None = None,
) -> str:
    """Horizontal bars, one per row (label, value, text shown after the bar)."""
    rh = 18
    height = 30 + rh * max(len(rows), 1)
    vmax = max((v for _, v, _ in rows if math.isfinite(v)), default=1.0) or 1.0
    xticks = nice_ticks(0.0, vmax, 4)
    f = _Frame(label_width + width + 90, height, label_width, 90, 4, 24, 0.0, xticks[-1], 0, 1)
    out = [_svg_open("hbar", f.width, height, xlabel)]
    for i, (lab, v, text) in enumerate(rows):
        y = f.top + i * rh
        c = colour(1) if i == highlight else colour(0)
        short = lab if len(lab) <= 62 else lab[:60] + "…"
        out.append(
            f'<text x="{label_width - 6}" y="{y + 13}" text-anchor="end" {_FONT}>'
            f"{escape(short)}</text>"
        )
        w = max(1.0, f.x(v) - f.x(0.0)) if math.isfinite(v) else 1.0
        out.append(
            f'<rect class="mark" x="{label_width}" y="{y + 3}" width="{w:.1f}" height="{rh - 6}" '
            f'fill="{c}"><title>{escape(lab)}: {escape(text)}</title></rect>'
        )
        out.append(
            f'<text x="{label_width + w + 4:.1f}" y="{y + 13}" {_FONT}>{escape(text)}</text>'
        )
    for t in xticks:
        out.append(
            f'<text x="{f.x(t):.1f}" y="{height - 6}" text-anchor="middle" {_FONT}>{fmt(t)}</text>'
        )
    out.append(
        f'<text x="{f.x(xticks[-1]) + 24:.1f}" y="{height - 6}" {_FONT}>{escape(xlabel)}</text>'
    )
    out.append("</svg>")
    return "".join(out)


def _quantile(sorted_vals: Sequence[float], q: float) -> float:
    if not sorted_vals:
        return math.nan
    pos = q * (len(sorted_vals) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(sorted_vals) - 1)
    return sorted_vals[lo] + (sorted_vals[hi] - sorted_vals[lo]) * (pos - lo)


def distribution_chart(
    groups: Sequence[tuple[str, Sequence[float], tuple[float, float, float] | None]],
    xlabel: str,
    colours: Sequence[str] | None = None,
    width: int = 560,
    label_width: int = 200,
) -> str:
    """One row per group on one shared axis: every value as a dot (spread vertically by rank so
    equal values stay visible), the quartile box with the median, and the mean with its 95%
    interval as a black bar (``(mean, lo, hi)``, or None)."""
    colours = list(colours or [colour(i) for i in range(len(groups))])
    rh = 46
    height = 44 + rh * max(len(groups), 1)
    vals = [v for _, vs, _ in groups for v in vs if math.isfinite(v)]
    ends = [e for _, _, m in groups if m for e in m[1:] if math.isfinite(e)]
    lo, hi = (min(vals + ends), max(vals + ends)) if vals else (0.0, 1.0)
    xticks = nice_ticks(lo, hi, 6)
    f = _Frame(label_width + width + 20, height, label_width, 20, 6, 38, xticks[0], xticks[-1],
               0, 1)  # fmt: skip
    out = [_svg_open("distribution", f.width, height, xlabel)]
    for t in xticks:
        x = f.x(t)
        out.append(
            f'<line x1="{x:.1f}" y1="{f.top}" x2="{x:.1f}" y2="{height - f.bottom}" '
            'stroke="#ddd" stroke-width="0.5"/>'
        )
        out.append(
            f'<text x="{x:.1f}" y="{height - 22}" text-anchor="middle" {_FONT}>{fmt(t)}</text>'
        )
    for gi, ((name, vs, mean_ci), c) in enumerate(zip(groups, colours, strict=True)):
        y = f.top + gi * rh
        mid = y + rh / 2
        short = name if len(name) <= 32 else name[:30] + "…"
        out.append(
            f'<text x="{label_width - 8}" y="{mid + 4:.0f}" text-anchor="end" {_FONT}>'
            f"{escape(short)}<title>{escape(name)}</title></text>"
        )
        s = sorted(v for v in vs if math.isfinite(v))
        if s:
            q1, med, q3 = (_quantile(s, q) for q in (0.25, 0.5, 0.75))
            out.append(
                f'<rect x="{f.x(q1):.1f}" y="{mid - 12:.1f}" width="{max(f.x(q3) - f.x(q1), 1):.1f}" '
                f'height="24" fill="{c}" fill-opacity="0.15" stroke="{c}"><title>{escape(name)}: '
                f"quartiles {fmt(q1)} .. {fmt(q3)}, median {fmt(med)}</title></rect>"
            )
            out.append(
                f'<line x1="{f.x(med):.1f}" y1="{mid - 12:.1f}" x2="{f.x(med):.1f}" '
                f'y2="{mid + 12:.1f}" stroke="{c}" stroke-width="2"/>'
            )
        for k, v in enumerate(s):
            dy = ((k * 7) % 17 - 8) * 1.2  # a fixed spread, so the chart is reproducible
            out.append(
                f'<circle class="mark" cx="{f.x(v):.1f}" cy="{mid + dy:.1f}" r="2.6" fill="{c}" '
                f'fill-opacity="0.75"><title>{escape(name)}: {fmt(v)}</title></circle>'
            )
        if mean_ci is not None and all(math.isfinite(e) for e in mean_ci):
            m, a, b = mean_ci
            out.append(
                f'<line class="mark" x1="{f.x(a):.1f}" y1="{mid + 17:.1f}" x2="{f.x(b):.1f}" '
                f'y2="{mid + 17:.1f}" stroke="#000" stroke-width="2"><title>{escape(name)}: '
                f"mean {fmt(m)}, 95% CI {fmt(a)} .. {fmt(b)}</title></line>"
            )
            out.append(f'<circle cx="{f.x(m):.1f}" cy="{mid + 17:.1f}" r="3.5" fill="#000"/>')
    out.append(
        f'<text x="{(f.x(xticks[0]) + f.x(xticks[-1])) / 2:.1f}" y="{height - 4}" '
        f'text-anchor="middle" {_FONT}>{escape(xlabel)}</text>'
    )
    out.append("</svg>")
    return "".join(out)


def interval_chart(
    rows: Sequence[tuple[str, float, float, float]],
    xlabel: str,
    x_range: tuple[float, float] = (0.0, 1.0),
    colours: Sequence[str] | None = None,
    width: int = 560,
    label_width: int = 200,
) -> str:
    """One row per group: a point estimate with its interval, e.g. a success rate with its
    Wilson 95% interval on [0, 1]."""
    colours = list(colours or [colour(i) for i in range(len(rows))])
    rh = 26
    height = 44 + rh * max(len(rows), 1)
    xticks = nice_ticks(*x_range, 5)
    f = _Frame(label_width + width + 20, height, label_width, 20, 6, 38, xticks[0], xticks[-1],
               0, 1)  # fmt: skip
    out = [_svg_open("interval", f.width, height, xlabel)]
    for t in xticks:
        x = f.x(t)
        out.append(
            f'<line x1="{x:.1f}" y1="{f.top}" x2="{x:.1f}" y2="{height - f.bottom}" '
            'stroke="#ddd" stroke-width="0.5"/>'
        )
        out.append(
            f'<text x="{x:.1f}" y="{height - 22}" text-anchor="middle" {_FONT}>{fmt(t)}</text>'
        )
    for gi, ((name, p, lo, hi), c) in enumerate(zip(rows, colours, strict=True)):
        mid = f.top + gi * rh + rh / 2
        short = name if len(name) <= 32 else name[:30] + "…"
        out.append(
            f'<text x="{label_width - 8}" y="{mid + 4:.0f}" text-anchor="end" {_FONT}>'
            f"{escape(short)}<title>{escape(name)}</title></text>"
        )
        if not math.isfinite(p):
            continue
        out.append(
            f'<line x1="{f.x(lo):.1f}" y1="{mid:.1f}" x2="{f.x(hi):.1f}" y2="{mid:.1f}" '
            f'stroke="{c}" stroke-width="3"/>'
        )
        out.append(
            f'<circle class="mark" cx="{f.x(p):.1f}" cy="{mid:.1f}" r="5" fill="{c}"><title>'
            f"{escape(name)}: {fmt(p)} (95% CI {fmt(lo)} .. {fmt(hi)})</title></circle>"
        )
    out.append(
        f'<text x="{(f.x(xticks[0]) + f.x(xticks[-1])) / 2:.1f}" y="{height - 4}" '
        f'text-anchor="middle" {_FONT}>{escape(xlabel)}</text>'
    )
    out.append("</svg>")
    return "".join(out)
