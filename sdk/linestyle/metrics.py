"""Torch-free measurements on drawings: motion-compensated flicker and warping.

Flicker (evaluation issue, DESIGN §2) is the mean absolute change of a line animation between frames
after compensating the motion of the mesh itself, per unit of ink:

    flicker_t = Σ |I_t − warp(I_{t−1})| / ½ (Σ I_t + Σ warp(I_{t−1}))

where ``warp`` samples frame t−1 at the position each pixel of frame t had at t−1 (backward motion
vectors from the visibility buffer). A static drawing under a known rigid motion scores ≈ 0; strokes that
boil or jump score high. Dividing by the ink makes a blank animation undefined (NaN) instead of perfect.
"""

from __future__ import annotations

import numpy as np

__all__ = ["chamfer", "fill_motion", "flicker", "flicker_sequence", "warp"]


def fill_motion(motion: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Extend a motion field (H,W,2) from its valid pixels to every pixel (nearest valid pixel).

    Lines at a silhouette are drawn partly on background pixels, which have no motion of their own:
    they move with the nearest surface pixel.
    """
    from scipy import ndimage

    motion = np.asarray(motion, dtype=np.float32)
    if valid is None:
        valid = np.all(np.isfinite(motion), axis=-1)
    if valid.all():
        return motion
    if not valid.any():
        return np.zeros_like(motion)
    _, (iy, ix) = ndimage.distance_transform_edt(~valid, return_indices=True)
    return motion[iy, ix]


def warp(image: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """Sample ``image`` (H,W) at ``p + motion(p)`` for every pixel p, bilinearly (edges clamped).

    ``motion`` (H,W,2) holds (dx, dy) in pixels, x right and y down.
    """
    from scipy import ndimage

    h, w = image.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    coords = np.stack([yy + motion[..., 1], xx + motion[..., 0]])
    return ndimage.map_coordinates(image.astype(np.float32), coords, order=1, mode="nearest")


def flicker(previous: np.ndarray, current: np.ndarray, motion: np.ndarray | None = None) -> float:
    """Flicker between two drawings (ink = 1); ``motion`` maps pixels of ``current`` to ``previous``.

    Returns NaN when neither drawing has ink.
    """
    previous = np.asarray(previous, dtype=np.float32)
    current = np.asarray(current, dtype=np.float32)
    warped = previous if motion is None else warp(previous, fill_motion(motion))
    ink = 0.5 * (float(current.sum()) + float(warped.sum()))
    if ink <= 1e-6:
        return float("nan")
    return float(np.abs(current - warped).sum() / ink)


def flicker_sequence(drawings, motions) -> float:
    """Mean flicker over consecutive pairs; ``motions[i]`` maps frame i+1 to frame i."""
    values = [
        flicker(drawings[i], drawings[i + 1], motions[i] if motions is not None else None)
        for i in range(len(drawings) - 1)
    ]
    values = [v for v in values if np.isfinite(v)]
    return float(np.mean(values)) if values else float("nan")


def chamfer(a: np.ndarray, b: np.ndarray, threshold: float = 0.5) -> float:
    """Symmetric chamfer distance in pixels between the ink (``>= threshold``) of two drawings:
    the mean over the ink pixels of each of the distance to the nearest ink pixel of the other,
    averaged both ways. 0 for two blank drawings, ``inf`` when only one is blank."""
    from scipy import ndimage

    ia = np.asarray(a) >= threshold
    ib = np.asarray(b) >= threshold
    if not ia.any() and not ib.any():
        return 0.0
    if not ia.any() or not ib.any():
        return float("inf")
    da = ndimage.distance_transform_edt(~ia)
    db = ndimage.distance_transform_edt(~ib)
    return float(0.5 * (db[ia].mean() + da[ib].mean()))
