"""Simulated artist edits of a drawing: strokes removed or added at random (issue 11's "NPR with
edits"), for tests, benchmarks and evaluation."""

from __future__ import annotations

import numpy as np


def edit_drawing(
    drawing: np.ndarray, remove: float = 0.2, add: float = 0.0, seed: int = 0, width: float = 1.0
) -> np.ndarray:
    """Remove a fraction ``remove`` of the drawing's strokes (8-connected ink components, chosen at
    random) and add ``add`` × as many new strokes (random smooth arcs near existing ink)."""
    from scipy import ndimage

    d = np.asarray(drawing, dtype=np.float32).copy()
    rng = np.random.default_rng(seed)
    labels, n = ndimage.label(d > 0.25, structure=np.ones((3, 3)))
    if n and remove > 0:
        drop = rng.choice(np.arange(1, n + 1), size=max(1, int(round(remove * n))), replace=False)
        grown = ndimage.grey_dilation(labels, size=(3, 3))
        d[np.isin(grown, drop) & ~np.isin(labels, np.setdiff1d(np.arange(1, n + 1), drop))] = 0.0
    if add > 0:
        h, w = d.shape
        ys, xs = np.nonzero(d > 0.25)
        count = max(1, int(round(add * max(n, 1))))
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        for _ in range(count):
            if len(xs):
                i = rng.integers(len(xs))
                cx, cy = xs[i] + rng.normal(0, 4), ys[i] + rng.normal(0, 4)
            else:
                cx, cy = rng.uniform(0, w), rng.uniform(0, h)
            r = rng.uniform(3, 0.15 * min(h, w))
            a0 = rng.uniform(0, 2 * np.pi)
            span = rng.uniform(0.5, 1.5)
            dist = np.abs(np.hypot(xx - cx, yy - cy) - r)
            ang = (np.arctan2(yy - cy, xx - cx) - a0) % (2 * np.pi)
            stroke = np.clip(width - dist + 0.5, 0.0, 1.0) * (ang < span)
            d = np.maximum(d, stroke)
    return d


def label_lines(lines, label: str):
    """The polylines of a training label (``sc{i}-rv{j}-ar{k}``) from a full :class:`LineSet`:
    contours and boundaries plus each family at its level — what the dataset draws for that label."""
    from ..dataset import parse_label

    style = parse_label(label)
    levels = {
        "contours": 0,
        "boundaries": 0,
        "suggestive": style.sc,
        "ridges": style.rv,
        "valleys": style.rv,
        "apparent": style.ar,
    }
    return lines.select(levels)


def edit_lines(lines, remove: float = 0.2, seed: int = 0):
    """Remove a random fraction ``remove`` of the polylines (the strokes an artist erased)."""
    rng = np.random.default_rng(seed)
    n = len(lines)
    keep = np.ones(n, bool)
    if n and remove > 0:
        keep[rng.choice(n, size=max(1, int(round(remove * n))), replace=False)] = False
    return lines._take(keep)
