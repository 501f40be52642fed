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

__all__ = ["MotionAtPoints", "chamfer", "fill_motion", "flicker", "flicker_sequence", "warp"]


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


class MotionAtPoints:
    """A motion field (H, W, 2) sampled at points as if :func:`fill_motion` had filled it.

    ``MotionAtPoints(motion).at(points)`` equals bilinear sampling (edges clamped) of
    ``fill_motion(motion)`` at pixel positions ``points`` (n, 2) (x, y; pixel centres at j + ½),
    up to the choice among equally near valid pixels, without filling the whole frame: only the
    up-to-four pixels around each point that have no motion are filled, from the nearest valid
    pixel on the boundary of the valid region (a k-d tree of those, built once). Stroke tracking
    and dash phases warp a few thousand points per frame; a full fill is a distance transform of
    the frame (most of the per-frame cost at 256², more at delivery sizes).
    """

    def __init__(self, motion: np.ndarray):
        self.field = np.asarray(motion, dtype=np.float32)
        self.valid = np.all(np.isfinite(self.field), axis=-1)
        self._all = bool(self.valid.all())
        self._none = not self._all and not bool(self.valid.any())
        self._tree = None

    def _nearest_valid(self, flat: np.ndarray) -> np.ndarray:
        """Flat indices of the nearest valid pixel to each (invalid) flat pixel index."""
        h, w = self.valid.shape
        if self._tree is None:
            from scipy.spatial import cKDTree

            v = self.valid
            inner = v.copy()  # valid pixels whose 4 neighbours are all valid cannot be nearest
            inner[1:, :] &= v[:-1, :]
            inner[:-1, :] &= v[1:, :]
            inner[:, 1:] &= v[:, :-1]
            inner[:, :-1] &= v[:, 1:]
            edge = np.flatnonzero(v & ~inner)
            self._edge = edge
            self._tree = cKDTree(np.column_stack([edge // w, edge % w]).astype(np.float64))
        _, k = self._tree.query(np.column_stack([flat // w, flat % w]).astype(np.float64))
        return self._edge[k]

    def at(self, points: np.ndarray) -> np.ndarray:
        """(n, 2) motion (dx, dy) at pixel positions ``points`` (n, 2)."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if len(points) == 0 or self._none:
            return np.zeros((len(points), 2))
        h, w = self.valid.shape
        y = points[:, 1] - 0.5
        x = points[:, 0] - 0.5
        y0, x0 = np.floor(y), np.floor(x)
        fy, fx = y - y0, x - x0
        y0, x0 = y0.astype(np.int64), x0.astype(np.int64)
        out = np.zeros((len(points), 2))
        flat_field = self.field.reshape(-1, 2)
        corners = []
        for dy, dx, wt in (
            (0, 0, (1 - fy) * (1 - fx)),
            (0, 1, (1 - fy) * fx),
            (1, 0, fy * (1 - fx)),
            (1, 1, fy * fx),
        ):
            yy = np.clip(y0 + dy, 0, h - 1)
            xx = np.clip(x0 + dx, 0, w - 1)
            corners.append((yy * w + xx, wt))
        if not self._all:
            flat = np.concatenate([c for c, _ in corners])
            bad = ~self.valid.reshape(-1)[flat]
            if bad.any():
                uniq, inv = np.unique(flat[bad], return_inverse=True)
                flat[np.flatnonzero(bad)] = self._nearest_valid(uniq)[inv]
            n = len(points)
            corners = [(flat[i * n : (i + 1) * n], wt) for i, (_, wt) in enumerate(corners)]
        for c, wt in corners:
            out += wt[:, None] * flat_field[c]
        return out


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
