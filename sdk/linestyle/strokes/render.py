"""Variable-width strokes to SVG (filled outlines) and to anti-aliased rasters, black on white.

A stroke's ``thickness`` is its full width in pixels at each point. In SVG each stroke becomes one
filled ``<path>``: the left offset of the centreline, a round end cap, the right offset back and a
round start cap (``fill-rule="nonzero"``, so loops and folds stay solid). The raster is the union of
round-capped segments whose radius varies linearly along each segment ("capsules"): every segment
is cut to at most 2 px, and the pixel coverage ``clip(r + ½ − d, 0, 1)`` (d = distance from the
pixel centre to the segment, r its local half width) is evaluated for all segments at once over a
small window around each, then combined by maximum. Widths under one pixel fade rather than vanish.

Arrays follow DESIGN §4: (H, W) float32 with ink = 1.0; ``size`` is (width, height) pixels.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .bspline import Stroke, as_strokes

__all__ = ["bezier_path_data", "grey", "outline", "rasterise", "render_png", "render_svg"]

_MAX_SEGMENT = 2.0


def outline(stroke: Stroke, cap_points: int = 8, miter_limit: float = 2.0) -> np.ndarray:
    """Closed outline polygon (m, 2) of a variable-width stroke with round caps."""
    pts = stroke.points
    r = 0.5 * stroke.thickness
    if len(pts) >= 2:
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
        pts, r = pts[keep], r[keep]
    if len(pts) < 2:
        ang = np.linspace(0, 2 * np.pi, 4 * cap_points, endpoint=False)
        return pts[0] + max(r[0], 1e-3) * np.column_stack([np.cos(ang), np.sin(ang)])
    seg = np.diff(pts, axis=0)
    seg /= np.linalg.norm(seg, axis=1, keepdims=True)
    seg_n = np.column_stack([-seg[:, 1], seg[:, 0]])
    normal = np.vstack([seg_n[:1], seg_n[:-1] + seg_n[1:], seg_n[-1:]])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.where(
        length > 1e-9,
        normal / np.maximum(length, 1e-12),
        np.vstack([seg_n[:1], seg_n[:-1], seg_n[-1:]]),
    )
    # Miter: keep the full width across a bend, up to a limit.
    cos_half = np.ones(len(pts))
    cos_half[1:-1] = np.abs((normal[1:-1] * seg_n[1:]).sum(axis=1))
    scale = np.minimum(1.0 / np.maximum(cos_half, 1e-6), miter_limit)
    left = pts + (r * scale)[:, None] * normal
    right = pts - (r * scale)[:, None] * normal
    # End caps: half circles from the left side round to the right side.
    a_end = np.arctan2(normal[-1, 1], normal[-1, 0])
    ang = a_end - np.linspace(0, np.pi, cap_points + 2)[1:-1]
    end_cap = pts[-1] + r[-1] * np.column_stack([np.cos(ang), np.sin(ang)])
    a_start = np.arctan2(-normal[0, 1], -normal[0, 0])
    ang = a_start - np.linspace(0, np.pi, cap_points + 2)[1:-1]
    start_cap = pts[0] + r[0] * np.column_stack([np.cos(ang), np.sin(ang)])
    return np.vstack([left, end_cap, right[::-1], start_cap])


def render_svg(
    strokes: Sequence[Stroke],
    size: tuple[int, int],
    background: str | None = "white",
    color: str = "black",
    precision: int = 2,
) -> str:
    """An SVG document of the strokes as filled variable-width outlines (black on white).

    ``size`` = (width, height) in pixels (the viewBox is the image pixel grid). Each path carries
    ``data-id`` / ``data-family`` when the stroke has them.
    """
    width, height = int(size[0]), int(size[1])
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'viewBox="0 0 {width} {height}">',
    ]
    if background:
        parts.append(f'<rect width="{width}" height="{height}" fill={quoteattr(background)}/>')
    parts.append(f'<g fill={quoteattr(color)} stroke="none" fill-rule="nonzero">')
    fmt = f"{{:.{precision}f}}"
    for s in strokes:
        poly = outline(s)
        xy = [f"{fmt.format(x)} {fmt.format(y)}" for x, y in poly]
        d = f"M{xy[0]}L{' '.join(xy[1:])}Z"
        attrs = f"d={quoteattr(d)}"
        if s.id is not None:
            attrs += f" data-id={quoteattr(str(s.id))}"
        if s.family is not None:
            attrs += f" data-family={quoteattr(str(s.family))}"
        parts.append(f"<path {attrs}/>")
    parts.append("</g>")
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def bezier_path_data(control: np.ndarray, precision: int = 2) -> list[str]:
    """SVG path data of spline centrelines as cubic Béziers (``M x y C ...``), one per line.

    ``control`` (k, N, 3) B-spline control points (e.g. from :func:`~.bspline.fit_bspline` or
    :func:`~.translation.translate_controls`); the exact Bézier form of each span comes from
    :func:`~.bspline.to_beziers` (the paper's PostScript export). Width is not encoded: use the
    mean of ``control[..., 2]`` as ``stroke-width`` or :func:`render_svg` for varying width.
    """
    from .bspline import to_beziers

    beziers = to_beziers(np.asarray(control, dtype=np.float64).reshape(-1, *np.shape(control)[-2:]))
    fmt = f"{{:.{precision}f}}"
    out = []
    for chain in beziers:
        parts = [f"M{fmt.format(chain[0, 0, 0])} {fmt.format(chain[0, 0, 1])}"]
        for seg in chain:
            xy = " ".join(f"{fmt.format(x)} {fmt.format(y)}" for x, y in seg[1:, :2])
            parts.append(f"C{xy}")
        out.append("".join(parts))
    return out


def _segments(strokes: Sequence[Stroke]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All segments of all strokes, cut to ≤ 2 px: start a (m,2), end b (m,2), radii ra, rb (m,)."""
    a_list, b_list, ra_list, rb_list = [], [], [], []
    for s in strokes:
        p = s.points
        r = 0.5 * s.thickness
        if len(p) == 1:
            p = np.vstack([p, p])
            r = np.concatenate([r, r])
        a_list.append(p[:-1])
        b_list.append(p[1:])
        ra_list.append(r[:-1])
        rb_list.append(r[1:])
    a, b = np.concatenate(a_list), np.concatenate(b_list)
    ra, rb = np.concatenate(ra_list), np.concatenate(rb_list)
    # A piece of length L and radius r is evaluated over a (L + 2r + 3)² window: cutting at about
    # the stroke width (not at 2 px) keeps windows mostly ink on wide strokes (large frames).
    cut = np.maximum(_MAX_SEGMENT, np.maximum(ra, rb) * 2.0 + 1.0)
    pieces = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1) / cut), 1).astype(np.int64)
    owner = np.repeat(np.arange(len(a)), pieces)
    first = np.concatenate([[0], np.cumsum(pieces)[:-1]])
    k = np.arange(owner.size) - first[owner]
    f0 = (k / pieces[owner])[:, None]
    f1 = ((k + 1) / pieces[owner])[:, None]
    d, dr = b - a, rb - ra
    a2 = a[owner] + f0 * d[owner]
    b2 = a[owner] + f1 * d[owner]
    ra2 = ra[owner] + f0[:, 0] * dr[owner]
    rb2 = ra[owner] + f1[:, 0] * dr[owner]
    return a2, b2, ra2, rb2


def rasterise(strokes: Sequence[Stroke], size: tuple[int, int], ink: float = 1.0) -> np.ndarray:
    """Anti-aliased raster of the strokes: (H, W) float32, ink = ``ink`` (1.0: black), paper = 0.0.

    ``size`` = (width, height). Pixel (i, j) has its centre at (x, y) = (j + 0.5, i + 0.5).
    Any size: strokes are drawn from their vectors (delivery frames at 1920×1080 and up), with
    segments cut to about the stroke width so the evaluated windows stay mostly ink.
    """
    width, height = int(size[0]), int(size[1])
    image = np.zeros(height * width, np.float32)
    strokes = list(strokes)
    if not strokes:
        return image.reshape(height, width)
    a, b, ra, rb = _segments(strokes)
    mid = 0.5 * (a + b)
    half = np.ceil(0.5 * np.linalg.norm(b - a, axis=1) + np.maximum(ra, rb) + 1.0).astype(np.int64)
    # Cull segments whose window misses the image.
    visible = (
        (mid[:, 0] + half >= 0)
        & (mid[:, 0] - half <= width)
        & (mid[:, 1] + half >= 0)
        & (mid[:, 1] - half <= height)
    )
    a, b, ra, rb, mid, half = (
        a[visible],
        b[visible],
        ra[visible],
        rb[visible],
        mid[visible],
        half[visible],
    )
    for h in np.unique(half):
        sel = np.flatnonzero(half == h)
        # Chunk so a group never allocates more than ~4 M window pixels at once.
        window = (2 * int(h) + 1) ** 2
        chunk = max(1, 4_000_000 // window)
        off = np.arange(-int(h), int(h) + 1)
        oy, ox = np.meshgrid(off, off, indexing="ij")
        ox, oy = ox.reshape(-1), oy.reshape(-1)
        oxf, oyf = ox.astype(np.float32), oy.astype(np.float32)
        for start in range(0, sel.size, chunk):
            idx = sel[start : start + chunk]
            cx = np.floor(mid[idx, 0]).astype(np.int64)
            cy = np.floor(mid[idx, 1]).astype(np.int64)
            # Window geometry in float32 relative to the window centre (half the memory traffic).
            ax = (a[idx, 0] - cx - 0.5).astype(np.float32)[:, None]
            ay = (a[idx, 1] - cy - 0.5).astype(np.float32)[:, None]
            dx = (b[idx, 0] - a[idx, 0]).astype(np.float32)[:, None]
            dy = (b[idx, 1] - a[idx, 1]).astype(np.float32)[:, None]
            qx = oxf[None, :] - ax
            qy = oyf[None, :] - ay
            den = np.maximum(dx * dx + dy * dy, np.float32(1e-12))
            u = qx * dx
            u += qy * dy
            u /= den
            np.clip(u, 0.0, 1.0, out=u)
            qx -= u * dx
            qy -= u * dy
            dist = np.hypot(qx, qy)
            r0 = ra[idx].astype(np.float32)[:, None]
            r = r0 + u * (rb[idx].astype(np.float32)[:, None] - r0)
            cover = r + np.float32(0.5) - dist
            np.minimum(cover, np.minimum(2.0 * r, np.float32(1.0)), out=cover)
            px = cx[:, None] + ox[None, :]
            py = cy[:, None] + oy[None, :]
            inside = (cover > 0) & (px >= 0) & (px < width) & (py >= 0) & (py < height)
            np.maximum.at(image, (py * width + px)[inside], cover[inside])
    image = image.reshape(height, width)
    if ink != 1.0:
        image *= np.float32(np.clip(ink, 0.0, 1.0))
    return image


def grey(ink: float) -> str:
    """The SVG colour of an ink level (1.0 → ``#000000``, 0.5 → mid grey)."""
    v = int(round(255 * (1.0 - float(np.clip(ink, 0.0, 1.0)))))
    return f"#{v:02x}{v:02x}{v:02x}"


def render_png(strokes: Sequence[Stroke], path: str | os.PathLike, size: tuple[int, int]) -> Path:
    """Rasterise and write black ink on white to ``path`` (atomically)."""
    from ..imaging import write_drawing

    return write_drawing(path, rasterise(as_strokes(strokes), size))
