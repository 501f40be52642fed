"""Canny edge drawings of the shaded image — the 4 non-NPR styles of the training set (supp. §3.1).

The shaded image is headlight Lambertian shading, ``N·V`` — the geometry maps' first channel — on a
white background, so the silhouette (where N·V falls to 0 against white) is the strongest edge and
interior edges come from creases, folds and occlusions. The four levels are fixed thresholds on that
image (stable across frames, so a level is one style) with one smoothing σ — as the paper, "Canny
edge maps generated with different thresholds" — so the levels are nested, from many edges
(``canny0``) to few (``canny3``), like the NPR levels. σ and the stroke width scale with the image
height so a level looks the same at 256² and 512².
"""

from __future__ import annotations

import numpy as np

__all__ = ["CANNY_LEVELS", "canny_drawings", "shaded_image"]

# (sigma at 256 px, low, high) hysteresis thresholds on the [0, 1] shaded image's gradient magnitude
# (skimage's Sobel scale), from many edges to few.
CANNY_LEVELS: tuple[tuple[float, float, float], ...] = (
    (1.5, 0.02, 0.05),
    (1.5, 0.04, 0.10),
    (1.5, 0.08, 0.20),
    (1.5, 0.15, 0.40),
)


def shaded_image(maps: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H,W) float32 in [0,1]: headlight shading N·V on covered pixels, 1 (white) elsewhere."""
    ndotv = np.clip(np.asarray(maps[0], dtype=np.float32), 0.0, 1.0)
    return np.where(np.asarray(mask, dtype=bool), ndotv, np.float32(1.0)).astype(np.float32)


def canny_drawings(
    shaded: np.ndarray,
    levels: tuple[tuple[float, float, float], ...] = CANNY_LEVELS,
) -> np.ndarray:
    """Canny edges of ``shaded`` at each level as (len(levels), H, W) float32 drawings, ink = 1.

    Edges are one pixel wide at 256 px of image height; above that they are widened by a grey
    dilation so their width follows the NPR strokes' (≈ 1 px per 256 px).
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
            shaded, sigma=sigma * scale, low_threshold=low, high_threshold=high, mode="nearest"
        )
        if width > 1:
            edges = ndimage.binary_dilation(edges, structure=np.ones((width, width), bool))
        out[i] = edges
    return out
