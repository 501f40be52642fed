"""Rasterise a :class:`LineSet` as anti-aliased fixed-width strokes, or write it as SVG.

Raster: every segment (split into pieces of at most 2 px) covers the pixels of its bounding window
grown by the stroke radius; a pixel's coverage is the box-filtered distance to the segment,
``clip(width / 2 + 1/2 − d, 0, 1)``, so a stroke of width w deposits w units of ink per pixel of
length, joints and caps are round, and the ink of a pixel is the *maximum* over segments. Taking the
maximum makes the drawing of a union equal to the pixelwise maximum of the drawings of its parts, so a
family drawn alone and inside a union looks identical. All of it is numpy over candidate (segment,
pixel) pairs — no per-pixel Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from .lineset import FAMILIES, LineSet

__all__ = ["Stamp", "default_width", "draw", "stamp", "to_svg"]

MAX_PIECE = 2.0  # px; longer segments are split so their windows stay small


def default_width(size: tuple[int, int]) -> float:
    """About 1 px per 256 px of image height."""
    return max(1.0, size[1] / 256.0)


@dataclass(frozen=True, eq=False)
class Stamp:
    """Candidate pixels of a set of segments: flat pixel index, coverage, and source segment."""

    size: tuple[int, int]
    pixel: np.ndarray  # (c,) int64 row-major
    coverage: np.ndarray  # (c,) float32
    segment: np.ndarray  # (c,) int64 index of the source segment

    def render(self, keep: np.ndarray | None = None) -> np.ndarray:
        """The ``(H, W)`` float32 drawing of all segments, or of those with ``keep[segment]``."""
        width, height = self.size
        ink = np.zeros(width * height, np.float32)
        if keep is None:
            np.maximum.at(ink, self.pixel, self.coverage)
        else:
            sel = np.asarray(keep, bool)[self.segment]
            np.maximum.at(ink, self.pixel[sel], self.coverage[sel])
        return ink.reshape(height, width)


def stamp(
    start: np.ndarray, end: np.ndarray, size: tuple[int, int], width: float | None = None
) -> Stamp:
    """Candidate pixels and coverages of segments ``start (k, 2) → end (k, 2)`` (pixel coords)."""
    w_img, h_img = size
    width = default_width(size) if width is None else float(width)
    start = np.asarray(start, np.float64).reshape(-1, 2)
    end = np.asarray(end, np.float64).reshape(-1, 2)
    finite = np.isfinite(start).all(axis=1) & np.isfinite(end).all(axis=1)
    index = np.flatnonzero(finite)
    start, end = start[index], end[index]
    k = len(start)
    empty = Stamp(
        tuple(size), np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.int64)
    )
    if k == 0:
        return empty
    # split long segments into pieces of at most MAX_PIECE px
    d = end - start
    length = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
    pieces = np.maximum(1, np.ceil(length / MAX_PIECE).astype(np.int64))
    seg = np.repeat(np.arange(k), pieces)
    first = np.cumsum(pieces) - pieces
    j = np.arange(len(seg)) - np.repeat(first, pieces)
    frac0 = j / pieces[seg]
    frac1 = (j + 1) / pieces[seg]
    a = start[seg] + d[seg] * frac0[:, None]
    b = start[seg] + d[seg] * frac1[:, None]
    radius = 0.5 * width + 0.5
    lo = np.minimum(a, b) - radius
    hi = np.maximum(a, b) + radius
    # pixel centres j + 0.5 inside [lo, hi]
    x0 = np.maximum(np.ceil(lo[:, 0] - 0.5), 0).astype(np.int64)
    x1 = np.minimum(np.floor(hi[:, 0] - 0.5), w_img - 1).astype(np.int64)
    y0 = np.maximum(np.ceil(lo[:, 1] - 0.5), 0).astype(np.int64)
    y1 = np.minimum(np.floor(hi[:, 1] - 0.5), h_img - 1).astype(np.int64)
    bw = np.maximum(x1 - x0 + 1, 0)
    bh = np.maximum(y1 - y0 + 1, 0)
    count = bw * bh
    total = int(count.sum())
    if total == 0:
        return empty
    owner = np.repeat(np.arange(len(seg)), count)
    local = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
    bw_o = bw[owner]
    px = x0[owner] + local % bw_o
    py = y0[owner] + local // bw_o
    # distance from the pixel centre to the piece
    ax, ay = a[owner, 0], a[owner, 1]
    ex, ey = b[owner, 0] - ax, b[owner, 1] - ay
    cx, cy = px + 0.5 - ax, py + 0.5 - ay
    l2 = ex * ex + ey * ey
    t = np.clip((cx * ex + cy * ey) / np.where(l2 > 0, l2, 1.0), 0.0, 1.0)
    dx, dy = cx - t * ex, cy - t * ey
    dist = np.sqrt(dx * dx + dy * dy)
    cov = np.clip(radius - dist, 0.0, 1.0).astype(np.float32)
    inside = cov > 0
    return Stamp(tuple(size), (py * w_img + px)[inside], cov[inside], index[seg[owner][inside]])


def draw(
    lines: LineSet, size: tuple[int, int] | None = None, width: float | None = None
) -> np.ndarray:
    """Anti-aliased drawing of ``lines``: ``(H, W)`` float32, ink = 1, paper = 0.

    Parameters
    ----------
    lines : LineSet
    size : (width, height), default ``lines.size``. Points are in ``lines.size`` pixels; another
        size rescales them.
    width : stroke width in pixels, default about 1 px per 256 px of image height.
    """
    size = tuple(lines.size if size is None else size)
    start, end, _ = lines.segments()
    if size != tuple(lines.size):
        scale = np.array([size[0] / lines.size[0], size[1] / lines.size[1]])
        start, end = start * scale, end * scale
    return stamp(start, end, size, width).render()


def _fmt(values: np.ndarray) -> list[str]:
    return [f"{v:.2f}".rstrip("0").rstrip(".") for v in values]


def to_svg(lines: LineSet, size: tuple[int, int] | None = None, width: float | None = None) -> str:
    """SVG text: one ``<path>`` per polyline, grouped by family (``<g id="ridges">``), pixel units."""
    size = tuple(lines.size if size is None else size)
    width = default_width(size) if width is None else float(width)
    w_img, h_img = size
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{w_img}" height="{h_img}" '
        f'viewBox="0 0 {w_img} {h_img}">',
        f'<rect width="{w_img}" height="{h_img}" fill="white"/>',
        f'<g fill="none" stroke="black" stroke-width="{width:g}" stroke-linecap="round" '
        'stroke-linejoin="round">',
    ]
    pts = lines.points
    if size != tuple(lines.size):
        pts = pts * np.array([size[0] / lines.size[0], size[1] / lines.size[1]])
    for code, name in enumerate(FAMILIES):
        idx = np.flatnonzero(lines.family == code)
        if len(idx) == 0:
            continue
        out.append(f"<g id={quoteattr(name)}>")
        for i in idx:
            a, b = lines.offsets[i], lines.offsets[i + 1]
            p = pts[a : b - 1] if lines.closed[i] else pts[a:b]
            xs, ys = _fmt(p[:, 0]), _fmt(p[:, 1])
            coords = " L".join(f"{x} {y}" for x, y in zip(xs, ys))
            close = " Z" if lines.closed[i] else ""
            out.append(f'<path d="M{coords}{close}"/>')
        out.append("</g>")
    out.append("</g>")
    out.append("</svg>")
    return "\n".join(out) + "\n"
