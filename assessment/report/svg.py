"""Still pictures of time series as SVG text, drawn without a browser: the protocol's evidence
figures (a step response: setpoint, tested, suggested or measured y over time), which the
browser shows and WeasyPrint puts into the PDF as they are.

:func:`line_chart` takes the series as (label, times, values, style) and draws them on one pair
of axes with "nice" ticks (1, 2, 5 times a power of ten), axis titles and a legend. Values that
are not finite break the line.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from html import escape

import numpy as np

WIDTH, HEIGHT = 640, 260
LEFT, RIGHT, TOP, BOTTOM = 64, 16, 28, 44

#: Line styles by name: colour, width, dash pattern.
STYLES = {
    "setpoint": ("#555555", 1.2, "5 3"),
    "tested": ("#c0392b", 1.6, ""),
    "suggested": ("#1f77b4", 1.6, ""),
    "measured": ("#2ca02c", 1.6, ""),
    "band": ("#999999", 0.8, "2 3"),
}


@dataclass(frozen=True)
class Line:
    label: str
    t: Sequence[float]
    values: Sequence[float]
    style: str = "tested"


def nice_ticks(lo: float, hi: float, count: int = 5) -> list[float]:
    """About ``count`` round tick values covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return []
    if hi <= lo:
        hi = lo + 1.0
    raw = (hi - lo) / max(count, 1)
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks, k = [], 0
    while first + k * step <= hi + 1e-9 * step:
        ticks.append(round(first + k * step, 12))
        k += 1
    return ticks


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def line_chart(
    lines: Sequence[Line],
    *,
    title: str,
    x_label: str,
    y_label: str,
    x_scale: float = 1.0,
) -> str:
    """An SVG of ``lines`` over a shared x (times divided by ``x_scale``, e.g. 60 for min)."""
    xs = [np.asarray(ln.t, dtype=float) / x_scale for ln in lines]
    ys = [np.asarray(ln.values, dtype=float) for ln in lines]
    x_lo, x_hi = _range(xs)
    y_lo, y_hi = _range(ys)
    pad = 0.05 * (y_hi - y_lo or 1.0)
    y_lo, y_hi = y_lo - pad, y_hi + pad
    plot_w, plot_h = WIDTH - LEFT - RIGHT, HEIGHT - TOP - BOTTOM

    def px(x):
        return LEFT + (x - x_lo) / ((x_hi - x_lo) or 1.0) * plot_w

    def py(y):
        return TOP + (1.0 - (y - y_lo) / ((y_hi - y_lo) or 1.0)) * plot_h

    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {WIDTH} {HEIGHT}" '
        f'width="{WIDTH}" height="{HEIGHT}" role="img" aria-label="{escape(title)}" '
        'font-family="DejaVu Sans, Arial, sans-serif" font-size="11">',
        f'<text x="{LEFT}" y="16" font-size="12" font-weight="bold">{escape(title)}</text>',
        f'<rect x="{LEFT}" y="{TOP}" width="{plot_w}" height="{plot_h}" fill="none" '
        'stroke="#333" stroke-width="0.8"/>',
    ]
    for x in nice_ticks(x_lo, x_hi, 6):
        parts.append(_tick(px(x), TOP + plot_h, _fmt(x), vertical=True, extent=plot_h))
    for y in nice_ticks(y_lo, y_hi, 5):
        parts.append(_tick(py(y), LEFT, _fmt(y), vertical=False, extent=plot_w))
    for ln, x, y in zip(lines, xs, ys, strict=True):
        parts.extend(_polylines(ln.style, px(x), py(y)))
    parts.append(
        f'<text x="{LEFT + plot_w / 2}" y="{HEIGHT - 8}" text-anchor="middle">'
        f"{escape(x_label)}</text>"
    )
    parts.append(
        f'<text transform="translate(14 {TOP + plot_h / 2}) rotate(-90)" '
        f'text-anchor="middle">{escape(y_label)}</text>'
    )
    parts.extend(_legend(lines, LEFT + plot_w))
    parts.append("</svg>")
    return "".join(parts)


def _range(arrays: Sequence[np.ndarray]) -> tuple[float, float]:
    finite = [a[np.isfinite(a)] for a in arrays]
    finite = [a for a in finite if a.size]
    if not finite:
        return 0.0, 1.0
    return float(min(a.min() for a in finite)), float(max(a.max() for a in finite))


def _tick(pos: float, base: float, text: str, *, vertical: bool, extent: float) -> str:
    if vertical:
        return (
            f'<line x1="{pos:.1f}" y1="{base - extent:.1f}" x2="{pos:.1f}" y2="{base:.1f}" '
            f'stroke="#ddd" stroke-width="0.6"/><text x="{pos:.1f}" y="{base + 14:.1f}" '
            f'text-anchor="middle">{text}</text>'
        )
    return (
        f'<line x1="{base:.1f}" y1="{pos:.1f}" x2="{base + extent:.1f}" y2="{pos:.1f}" '
        f'stroke="#ddd" stroke-width="0.6"/><text x="{base - 4:.1f}" y="{pos + 4:.1f}" '
        f'text-anchor="end">{text}</text>'
    )


def _polylines(style: str, x: np.ndarray, y: np.ndarray) -> list[str]:
    """One polyline per run of finite samples."""
    colour, width, dash = STYLES.get(style, STYLES["tested"])
    dash_attr = f' stroke-dasharray="{dash}"' if dash else ""
    ok = np.isfinite(x) & np.isfinite(y)
    out, start = [], None
    for k in range(len(ok) + 1):
        if k < len(ok) and ok[k]:
            start = k if start is None else start
            continue
        if start is not None and k - start >= 2:
            points = " ".join(
                f"{a:.1f},{b:.1f}" for a, b in zip(x[start:k], y[start:k], strict=True)
            )
            out.append(
                f'<polyline points="{points}" fill="none" stroke="{colour}" '
                f'stroke-width="{width}"{dash_attr}/>'
            )
        start = None
    return out


def _legend(lines: Sequence[Line], right: float) -> list[str]:
    out, x = [], right
    for ln in reversed(lines):
        colour, width, dash = STYLES.get(ln.style, STYLES["tested"])
        label = escape(ln.label)
        x -= 14 + 6.2 * len(ln.label)
        dash_attr = f' stroke-dasharray="{dash}"' if dash else ""
        out.append(
            f'<line x1="{x:.1f}" y1="12" x2="{x + 10:.1f}" y2="12" stroke="{colour}" '
            f'stroke-width="{width}"{dash_attr}/><text x="{x + 13:.1f}" y="16">{label}</text>'
        )
        x -= 8
    return out
