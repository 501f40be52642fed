"""Report figures with PIL and numpy only (no matplotlib): drawing grids, line plots, scatter plots.

Drawings are (H, W) float arrays, ink = 1, shown black on white. Every function writes a PNG and
returns its path.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

__all__ = ["PALETTE", "drawing_grid", "line_plot", "scatter_plot"]

PALETTE = [
    (214, 39, 40),
    (44, 160, 44),
    (31, 119, 180),
    (255, 127, 14),
    (148, 103, 189),
    (140, 86, 75),
]
_FONT = None


def _font():
    global _FONT
    if _FONT is None:
        try:
            _FONT = ImageFont.load_default(size=11)
        except TypeError:  # Pillow < 10.1
            _FONT = ImageFont.load_default()
    return _FONT


def _text_size(draw: ImageDraw.ImageDraw, text: str) -> tuple[int, int]:
    box = draw.textbbox((0, 0), text, font=_font())
    return box[2] - box[0], box[3] - box[1]


def _tile(ink: np.ndarray | None, side: int) -> Image.Image:
    if ink is None:
        return Image.new("RGB", (side, side), (235, 235, 235))
    a = np.asarray(ink, np.float32)
    if a.ndim == 3:
        a = a[0]
    img = Image.fromarray(np.round((1.0 - np.clip(a, 0, 1)) * 255).astype(np.uint8), "L")
    if img.size != (side, side):
        img = img.resize((side, side), Image.BILINEAR if side < img.size[0] else Image.NEAREST)
    return img.convert("RGB")


def drawing_grid(
    path: str | Path,
    rows: Sequence[Sequence[np.ndarray | None]],
    row_labels: Sequence[str] | None = None,
    col_labels: Sequence[str] | None = None,
    captions: Sequence[Sequence[str]] | None = None,  # one line under each tile
    tile: int = 160,
    title: str | None = None,
) -> Path:
    """A grid of drawings with row labels at the left, column labels on top, captions below."""
    n_cols = max(len(r) for r in rows)
    pad, cap_h = 4, (14 if captions else 0)
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    left = max([_text_size(probe, s)[0] for s in (row_labels or [])] + [0]) + (
        8 if row_labels else 0
    )
    top = (16 if col_labels else 0) + (18 if title else 0)
    width = left + n_cols * (tile + pad) + pad
    height = top + len(rows) * (tile + cap_h + pad) + pad
    img = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    if title:
        draw.text((pad, 2), title, fill=(0, 0, 0), font=_font())
    for j, label in enumerate(col_labels or []):
        x = left + pad + j * (tile + pad)
        draw.text((x + 2, top - 14), label, fill=(0, 0, 0), font=_font())
    for i, row in enumerate(rows):
        y = top + pad + i * (tile + cap_h + pad)
        if row_labels:
            tw, th = _text_size(draw, row_labels[i])
            draw.text((pad, y + tile // 2 - th // 2), row_labels[i], fill=(0, 0, 0), font=_font())
        for j, ink in enumerate(row):
            x = left + pad + j * (tile + pad)
            img.paste(_tile(ink, tile), (x, y))
            draw.rectangle([x - 1, y - 1, x + tile, y + tile], outline=(190, 190, 190))
            if captions and i < len(captions) and j < len(captions[i]) and captions[i][j]:
                draw.text((x + 2, y + tile + 1), captions[i][j], fill=(60, 60, 60), font=_font())
    return _save(img, path)


def _save(img, path) -> Path:
    """Save a figure atomically (linestyle.imaging.atomic_write), format from the extension."""
    from linestyle.imaging import atomic_write
    from PIL import Image

    path = Path(path)
    fmt = Image.registered_extensions().get(path.suffix.lower(), "PNG")
    with atomic_write(path) as handle:
        img.save(handle, format=fmt)
    return path


def _ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    if not math.isfinite(lo) or not math.isfinite(hi):
        return []
    if hi <= lo:
        return [lo]
    raw = (hi - lo) / n
    mag = 10 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw), default=raw)
    start = math.ceil(lo / step) * step
    return [start + k * step for k in range(int((hi - start) / step + 1e-9) + 1)]


def _fmt(v: float) -> str:
    return f"{v:.3g}"


class _Axes:
    def __init__(self, size, xlim, ylim, title, xlabel, ylabel, legend_width: int = 0):
        self.w, self.h = size[0] + legend_width, size[1]
        self.img = Image.new("RGB", (self.w, self.h), (255, 255, 255))
        self.draw = ImageDraw.Draw(self.img)
        self.l, self.r, self.t, self.b = 56, 14 + legend_width, 24, 36
        self.xlim, self.ylim = xlim, ylim
        d = self.draw
        d.rectangle([self.l, self.t, self.w - self.r, self.h - self.b], outline=(0, 0, 0))
        if title:
            d.text((self.l, 4), title, fill=(0, 0, 0), font=_font())
        for x in _ticks(*xlim):
            px = self.px(x, ylim[0])[0]
            d.line([px, self.h - self.b, px, self.h - self.b + 4], fill=(0, 0, 0))
            d.text((px - 10, self.h - self.b + 6), _fmt(x), fill=(0, 0, 0), font=_font())
        for y in _ticks(*ylim):
            py = self.px(xlim[0], y)[1]
            d.line([self.l - 4, py, self.l, py], fill=(0, 0, 0))
            d.line([self.l + 1, py, self.w - self.r - 1, py], fill=(235, 235, 235))
            d.text((4, py - 6), _fmt(y), fill=(0, 0, 0), font=_font())
        if xlabel:
            d.text((self.w // 2 - 30, self.h - 16), xlabel, fill=(0, 0, 0), font=_font())
        if ylabel:
            d.text((4, self.t - 14 if not title else 12), ylabel, fill=(90, 90, 90), font=_font())

    def px(self, x: float, y: float) -> tuple[float, float]:
        (x0, x1), (y0, y1) = self.xlim, self.ylim
        fx = (x - x0) / (x1 - x0) if x1 > x0 else 0.5
        fy = (y - y0) / (y1 - y0) if y1 > y0 else 0.5
        return (
            self.l + fx * (self.w - self.l - self.r),
            self.h - self.b - fy * (self.h - self.t - self.b),
        )

    def legend(self, names: Sequence[str], colors: Sequence[tuple]) -> None:
        """In the right margin, outside the data."""
        y = self.t + 4
        for name, c in zip(names, colors):
            x = self.w - self.r + 10
            self.draw.rectangle([x, y + 3, x + 10, y + 9], fill=c)
            self.draw.text((x + 14, y), name, fill=(0, 0, 0), font=_font())
            y += 14


def _legend_width(names) -> int:
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    return max([_text_size(probe, str(n))[0] for n in names] + [0]) + 34


def _limits(values: Sequence[float], margin: float = 0.05) -> tuple[float, float]:
    v = np.asarray([x for x in values if np.isfinite(x)], np.float64)
    if v.size == 0:
        return (0.0, 1.0)
    lo, hi = float(v.min()), float(v.max())
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5 * (abs(lo) + 1e-3), hi + 0.5 * (abs(hi) + 1e-3)
    pad = (hi - lo) * margin
    return lo - pad, hi + pad


def line_plot(
    path: str | Path,
    series: Mapping[str, tuple[Sequence[float], Sequence[float]]],
    title: str = "",
    xlabel: str = "",
    ylabel: str = "",
    size: tuple[int, int] = (520, 300),
    log_y: bool = False,
) -> Path:
    """Lines with point markers, one per series (name -> (x, y)); NaN points are skipped."""
    xs = [x for x, _ in series.values() for x in x]
    ys = [y for _, y in series.values() for y in y]
    tf = (lambda v: math.log10(v) if v > 0 else float("nan")) if log_y else (lambda v: v)
    ax = _Axes(
        size,
        _limits(xs, 0.02),
        _limits([tf(y) for y in ys]),
        title,
        xlabel,
        ylabel + (" (log10)" if log_y else ""),
        legend_width=_legend_width(series),
    )
    colors = [PALETTE[i % len(PALETTE)] for i in range(len(series))]
    for (_name, (x, y)), c in zip(series.items(), colors):
        pts = [ax.px(a, tf(b)) for a, b in zip(x, y) if np.isfinite(tf(b))]
        if len(pts) > 1:
            ax.draw.line(pts, fill=c, width=2)
        for px, py in pts:
            ax.draw.ellipse([px - 2.5, py - 2.5, px + 2.5, py + 2.5], fill=c)
    ax.legend(list(series), colors)
    return _save(ax.img, path)


def scatter_plot(
    path: str | Path,
    background: np.ndarray,  # (n, 2) points drawn small and grey
    trajectories: Mapping[str, np.ndarray],  # name -> (m, 2) points joined in order
    title: str = "",
    xlabel: str = "PC 1",
    ylabel: str = "PC 2",
    size: tuple[int, int] = (520, 420),
) -> Path:
    """The paper's Fig. 8 layout: the training cloud in grey and coloured trajectories (start = ring,
    end = square)."""
    pts = [np.asarray(background, np.float64).reshape(-1, 2)] + [
        np.asarray(t, np.float64).reshape(-1, 2) for t in trajectories.values()
    ]
    allp = np.concatenate(pts)
    ax = _Axes(
        size,
        _limits(allp[:, 0]),
        _limits(allp[:, 1]),
        title,
        xlabel,
        ylabel,
        legend_width=_legend_width(trajectories),
    )
    for x, y in np.asarray(background).reshape(-1, 2):
        px, py = ax.px(x, y)
        ax.draw.ellipse([px - 1.5, py - 1.5, px + 1.5, py + 1.5], fill=(170, 170, 170))
    colors = [PALETTE[i % len(PALETTE)] for i in range(len(trajectories))]
    for (_name, traj), c in zip(trajectories.items(), colors):
        p = [ax.px(x, y) for x, y in np.asarray(traj).reshape(-1, 2)]
        if len(p) > 1:
            ax.draw.line(p, fill=c, width=2)
        for px, py in p:
            ax.draw.ellipse([px - 2.5, py - 2.5, px + 2.5, py + 2.5], fill=c)
        if p:
            (sx, sy), (ex, ey) = p[0], p[-1]
            ax.draw.ellipse([sx - 5, sy - 5, sx + 5, sy + 5], outline=c, width=2)
            ax.draw.rectangle([ex - 4, ey - 4, ex + 4, ey + 4], outline=c, width=2)
    ax.legend(list(trajectories), colors)
    return _save(ax.img, path)
