"""Canny edge drawings of the shaded image — the 4 non-NPR styles of the training set (supp. §3.1).

The shaded image is headlight Lambertian shading with an ambient term, ``0.2 + 0.8 N·V`` (N·V is
the geometry maps' first channel), on a black background: shading rises monotonically from the
background across the silhouette, so the silhouette is one edge (on a white background the step
down to the dark rim and the ramp back up give a double line), and interior edges come from
creases, folds and occlusions. The four levels are fixed thresholds on that
image (stable across frames, so a level is one style) with one smoothing σ — as the paper, "Canny
edge maps generated with different thresholds" — so the levels are nested, from many edges
(``canny0``) to few (``canny3``), like the NPR levels. σ and the stroke width scale with the image
height so a level looks the same at 256² and 512².
"""

from __future__ import annotations

import numpy as np

__all__ = ["AMBIENT", "CANNY_LEVELS", "canny_drawings", "canny_reference", "shaded_image"]

AMBIENT = 0.2

# (sigma at 256 px, low, high) hysteresis thresholds on the [0, 1] shaded image's gradient magnitude
# (skimage's unnormalised Sobel: interior gradients of the shot models have medians 0.12-0.28 and
# 90th percentiles 0.4-0.6 at 256 px), from many edges to few; measured on the teapot, Cesium Man
# and the robot, each level removes 10-25 % of the previous one's edges.
CANNY_LEVELS: tuple[tuple[float, float, float], ...] = (
    (1.0, 0.10, 0.30),
    (1.0, 0.25, 0.60),
    (1.0, 0.40, 0.90),
    (1.0, 0.60, 1.30),
)


def shaded_image(maps: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H,W) float32 in [0,1]: ``AMBIENT + (1 - AMBIENT) N·V`` on covered pixels, 0 elsewhere."""
    ndotv = np.clip(np.asarray(maps[0], dtype=np.float32), 0.0, 1.0)
    shade = AMBIENT + (1.0 - AMBIENT) * ndotv
    return np.where(np.asarray(mask, dtype=bool), shade, np.float32(0.0)).astype(np.float32)


def canny_drawings(
    shaded: np.ndarray,
    levels: tuple[tuple[float, float, float], ...] = CANNY_LEVELS,
) -> np.ndarray:
    """Canny edges of ``shaded`` at each level as (len(levels), H, W) float32 drawings, ink = 1.

    Edges are one pixel wide at 256 px of image height; above that they are widened by a binary
    dilation so their width follows the NPR strokes' (≈ 1 px per 256 px). σ grows and the
    thresholds (per-pixel gradients) shrink with the height, so a level keeps its edges at any size.

    Levels sharing a σ share one Canny pass: with the same smoothing and non-maximum suppression,
    a level with higher thresholds keeps the components of (edges of the lowest level ∩ gradient ≥
    its low threshold) that reach its high threshold — exactly skimage's hysteresis, 3× faster.
    :func:`canny_reference` runs skimage once per level; a test holds the two equal.
    """
    from scipy import ndimage
    from skimage import feature

    shaded = np.asarray(shaded, dtype=np.float32)
    scale = shaded.shape[0] / 256.0
    out = np.zeros((len(levels),) + shaded.shape, np.float32)
    by_sigma: dict[float, list[int]] = {}
    for i, (sigma, _, _) in enumerate(levels):
        by_sigma.setdefault(float(sigma), []).append(i)
    eight = np.ones((3, 3), bool)
    for sigma, idx in by_sigma.items():
        idx = sorted(idx, key=lambda i: (levels[i][1], levels[i][2]))
        first = idx[0]
        _, low0, high0 = levels[first]
        base = feature.canny(
            shaded,
            sigma=sigma * scale,
            low_threshold=low0 / scale,
            high_threshold=high0 / scale,
            mode="nearest",
        )
        out[first] = base
        if len(idx) == 1 or not base.any():
            continue
        magnitude = _gradient_magnitude(shaded, sigma * scale)
        for i in idx[1:]:
            _, low, high = levels[i]
            weak = base & (magnitude >= low / scale)
            labels, n = ndimage.label(weak, structure=eight)
            if n == 0:
                continue
            keep = np.zeros(n + 1, bool)
            keep[labels[weak & (magnitude >= high / scale)]] = True
            keep[0] = False
            out[i] = keep[labels]
    width = max(1, int(round(scale)))
    if width > 1:
        square = np.ones((width, width), bool)
        for i in range(len(levels)):
            out[i] = ndimage.binary_dilation(out[i] > 0, structure=square)
    return out


def _gradient_magnitude(image: np.ndarray, sigma: float) -> np.ndarray:
    """skimage.feature.canny's gradient magnitude (Gaussian, nearest edges, then Sobel)."""
    from scipy import ndimage

    smoothed = ndimage.gaussian_filter(
        image.astype(np.float32), sigma, mode="nearest", truncate=4.0
    )
    return np.hypot(ndimage.sobel(smoothed, axis=0), ndimage.sobel(smoothed, axis=1))


def canny_reference(
    shaded: np.ndarray,
    levels: tuple[tuple[float, float, float], ...] = CANNY_LEVELS,
) -> np.ndarray:
    """:func:`canny_drawings` the slow way: one skimage Canny per level (for tests)."""
    from scipy import ndimage
    from skimage import feature

    shaded = np.asarray(shaded, dtype=np.float32)
    scale = shaded.shape[0] / 256.0
    width = max(1, int(round(scale)))
    out = np.zeros((len(levels),) + shaded.shape, np.float32)
    for i, (sigma, low, high) in enumerate(levels):
        edges = feature.canny(
            shaded,
            sigma=sigma * scale,
            low_threshold=low / scale,
            high_threshold=high / scale,
            mode="nearest",
        )
        if width > 1:
            edges = ndimage.binary_dilation(edges, structure=np.ones((width, width), bool))
        out[i] = edges
    return out
