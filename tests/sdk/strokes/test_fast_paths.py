"""The per-frame fast paths of vectorise + restyle (issue 24, cost) equal the whole-frame versions.

Each test keeps a plain, whole-frame reference implementation (what the code did before it was
restricted to the ink's box / the points asked for) and checks the fast one against it on
drawings that reach the frame's edges, so the edge handling (reflection, paper beyond the edge)
is exercised as well.
"""

from __future__ import annotations

import numpy as np
from linestyle.metrics import MotionAtPoints, fill_motion
from linestyle.npr.draw import stamp
from linestyle.strokes import Stroke
from linestyle.strokes.coherence import _samples, warp_points
from linestyle.strokes.vectorise import (
    _half_widths,
    _odd_reflect_smooth,
    _pixel_edges,
    _smooth_all,
    thin,
    vectorise,
)
from scipy import ndimage


def drawing(size=(96, 80), seed=0):
    """Lines of 1–7 px, crossing, some running off the frame's edges."""
    rng = np.random.default_rng(seed)
    out = np.zeros((size[1], size[0]), np.float32)
    for w in (1.0, 2.5, 4.0, 7.0):
        a = rng.uniform([-10, -10], [size[0] + 10, size[1] + 10], (3, 2))
        b = rng.uniform([-10, -10], [size[0] + 10, size[1] + 10], (3, 2))
        out = np.maximum(out, stamp(a, b, size, w).render())
    return out


def reference_half_widths(ink, mask, skel):
    """The whole-frame estimate (distance transform, dilation and box filters of the frame)."""
    edt = ndimage.distance_transform_edt(mask)
    coarse = np.maximum(edt - 0.5, 0.5)
    h, w = skel.shape
    pix, a, b = _pixel_edges(skel)
    length = np.zeros(h * w)
    seg = np.where((a // w != b // w) & (a % w != b % w), np.sqrt(2.0), 1.0)
    np.add.at(length, a, 0.5 * seg)
    np.add.at(length, b, 0.5 * seg)
    lonely = np.bincount(np.concatenate([a, b]), minlength=h * w)[pix] == 0
    length[pix[lonely]] = 1.0
    on = coarse[skel]
    win = int(2 * np.ceil(np.median(on) if on.size else 1.0) + 5)
    mass = ndimage.uniform_filter(np.where(mask | ndimage.binary_dilation(mask), ink, 0.0), win)
    run = ndimage.uniform_filter(length.reshape(h, w), win)
    fine = 0.5 * mass / np.maximum(run, 1e-6)
    return np.clip(fine, np.maximum(coarse - 0.5, 0.5), coarse + 0.5)


def test_half_widths_on_the_skeleton_equal_the_whole_frame_estimate():
    for seed in range(3):
        ink = drawing(seed=seed)
        mask = ink >= 0.5
        skel = thin(mask)
        extra = np.array([[0, 0], [5, 7], [79, 95]])  # paper and ink pixels off the skeleton
        got = _half_widths(ink, mask, skel, extra)
        ref = reference_half_widths(ink, mask, skel)
        # (the whole-frame box filter runs in float32, the integral images in float64)
        np.testing.assert_allclose(got[skel], ref[skel], atol=1e-5)
        np.testing.assert_allclose(got[extra[:, 0], extra[:, 1]], ref[extra[:, 0], extra[:, 1]])
        asked = skel.copy()
        asked[extra[:, 0], extra[:, 1]] = True
        assert np.all(got[~asked] == 0.5)


def test_thin_of_ink_pixels_equals_whole_box_passes():
    codes = np.array([[8, 4, 2], [16, 0, 1], [32, 64, 128]], np.uint8)
    from linestyle.strokes.vectorise import _thinning_luts

    for seed in range(3):
        mask = drawing(seed=seed) >= 0.5
        skel = np.pad(mask, 1).astype(np.uint8)  # the reference: correlate the whole frame
        while True:
            before = int(skel.sum())
            for lut in _thinning_luts():
                code = ndimage.correlate(skel, codes, mode="constant")
                skel[lut[code] & (skel > 0)] = 0
            if int(skel.sum()) == before:
                break
        assert np.array_equal(thin(mask), skel[1:-1, 1:-1] > 0)


def test_batched_smoothing_equals_one_by_one():
    rng = np.random.default_rng(1)
    values = [rng.normal(size=(n, 3)).cumsum(axis=0) for n in (1, 2, 3, 4, 7, 13, 40)]
    closed = [False, False, True, False, True, False, True]
    for sigma in (1.5, 1.3, 0.7):
        got = _smooth_all(values, sigma, closed)
        for v, z, g in zip(values, closed, got):
            np.testing.assert_allclose(g, _odd_reflect_smooth(v, sigma, z), atol=1e-12)


def test_motion_at_points_equals_sampling_the_filled_field():
    # Two surfaces with their own motion, far apart, on NaN background: away from the line
    # between them every background pixel's nearest surface pixels (ties included) have one
    # motion, so filling the whole frame and filling only at the points agree.
    motion = np.full((60, 80, 2), np.nan, np.float32)
    yy, xx = np.mgrid[0:60, 0:80]
    motion[(yy - 20) ** 2 + (xx - 20) ** 2 < 100] = (2.0, -1.0)
    right = (yy - 35) ** 2 + (xx - 62) ** 2 < 64
    motion[right] = (-1.5, 0.5)
    rng = np.random.default_rng(2)
    pts = np.vstack([rng.uniform(-2, 82, (400, 2)) * [1, 0.75], [[0.0, 0.0], [80.0, 60.0]]])
    pts = pts[np.abs(pts[:, 0] - 41) > 8]  # not where the two surfaces are equally near
    filled = fill_motion(motion)
    coords = np.stack([pts[:, 1] - 0.5, pts[:, 0] - 0.5])
    ref = np.column_stack(
        [ndimage.map_coordinates(filled[..., c], coords, order=1, mode="nearest") for c in (0, 1)]
    )
    np.testing.assert_allclose(MotionAtPoints(motion).at(pts), ref, atol=1e-5)
    np.testing.assert_allclose(warp_points(pts, motion), pts + ref, atol=1e-5)
    assert np.all(MotionAtPoints(np.full((4, 4, 2), np.nan)).at(pts) == 0)
    # A field defined everywhere and varying: plain bilinear sampling, edges clamped.
    smooth = np.stack([0.1 * xx + 0.02 * yy**1.5, np.sin(0.2 * xx) * yy / 30], -1).astype(
        np.float32
    )
    ref = np.column_stack(
        [ndimage.map_coordinates(smooth[..., c], coords, order=1, mode="nearest") for c in (0, 1)]
    )
    np.testing.assert_allclose(MotionAtPoints(smooth).at(pts), ref, atol=1e-4)


def test_samples_of_all_strokes_at_once_equal_one_by_one():
    strokes = vectorise(drawing(seed=3)) + [
        Stroke(np.array([[3.0, 4.0]])),
        Stroke(np.array([[3.0, 4.0], [3.0, 4.0]])),
    ]
    for spacing in (1.0, 2.5):
        xy, lab, arc = _samples(strokes, spacing)
        for i, s in enumerate(strokes):
            p = s.points
            a = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
            n = max(int(np.ceil(a[-1] / spacing)) + 1, 2)
            g = np.linspace(0.0, a[-1], n)
            want = (
                np.column_stack([np.interp(g, a, p[:, 0]), np.interp(g, a, p[:, 1])])
                if a[-1] > 0
                else np.repeat(p[:1], n, axis=0)
            )
            np.testing.assert_allclose(xy[lab == i], want, atol=1e-9)
            np.testing.assert_allclose(arc[lab == i], g / a[-1] if a[-1] > 0 else 0.0, atol=1e-12)
