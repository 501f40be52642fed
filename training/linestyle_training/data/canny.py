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

__all__ = ["AMBIENT", "CANNY_LEVELS", "canny_drawings", "shaded_image"]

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
    """
    from scipy import ndimage
    from skimage import feature

    shaded = np.asarray(shaded, dtype=np.float32)
    height = shaded.shape[0]
    scale = height / 256.0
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
