"""Motion-compensated flicker: zero for a drawing that moves with the mesh, high for boiling lines."""

from __future__ import annotations

import numpy as np
from linestyle.metrics import fill_motion, flicker, flicker_sequence, warp


def _disc_outline(shift: float, size: int = 64) -> np.ndarray:
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    r = np.hypot(xx - 32.0 - shift, yy - 32.0)
    return np.clip(1.5 - np.abs(r - 15.0), 0.0, 1.0)


def test_static_drawing_under_known_motion_has_no_flicker():
    a, b = _disc_outline(0.0), _disc_outline(3.0)
    motion = np.zeros(a.shape + (2,), np.float32)
    motion[..., 0] = -3.0  # each pixel of b was 3 px to the left in a
    assert flicker(a, b, motion) < 0.02
    assert flicker(a, b) > 0.5  # without compensation the same pair looks like flicker


def test_blank_is_undefined_and_noise_is_high():
    blank = np.zeros((32, 32), np.float32)
    assert np.isnan(flicker(blank, blank))
    rng = np.random.default_rng(0)
    noisy = [(rng.random((32, 32)) > 0.9).astype(np.float32) for _ in range(4)]
    assert flicker_sequence(noisy, None) > 1.5


def test_warp_and_fill():
    img = np.zeros((8, 8), np.float32)
    img[2, 3] = 1.0
    motion = np.zeros((8, 8, 2), np.float32)
    motion[..., 1] = 1.0  # sample one row below
    assert warp(img, motion)[1, 3] == 1.0
    holes = np.full((4, 4, 2), np.nan, np.float32)
    holes[0, 0] = (2.0, 1.0)
    filled = fill_motion(holes)
    assert np.all(filled[..., 0] == 2.0) and np.all(filled[..., 1] == 1.0)
