"""B-spline line representation (Freeman 2003 §3): resampling, adaptive parameter, fit, Béziers."""

from __future__ import annotations

import numpy as np
import pytest
from linestyle.errors import StrokeError
from linestyle.strokes import (
    Stroke,
    curvature_parameter,
    evaluate_bspline,
    fit_bspline,
    resample,
    to_beziers,
    turning_angles,
)
from linestyle.strokes.bspline import _cox_de_boor, bspline_basis, parameter_rate


def _sine(n=300, amp=20.0):
    s = np.linspace(0.0, 1.0, n)
    return Stroke(np.column_stack([120 * s, amp * np.sin(2 * np.pi * s)]), 2.0 + np.sin(3 * s))


def _corner():
    # An L: a 100 px run along x, a right angle, 100 px along y.
    a = np.column_stack([np.linspace(0, 100, 101), np.zeros(101)])
    b = np.column_stack([np.full(100, 100.0), np.linspace(1, 100, 100)])
    return Stroke(np.vstack([a, b]), 2.0)


def test_stroke_validates_and_is_frozen():
    s = Stroke([[0, 0], [3, 4]], 2.0, id="a")
    assert s.points.dtype == np.float64 and s.thickness.tolist() == [2.0, 2.0]
    assert s.length == pytest.approx(5.0)
    with pytest.raises(ValueError):
        s.points[0, 0] = 1.0  # read-only arrays
    with pytest.raises(StrokeError, match="stroke 'b'.*thickness has 3 values for 2 points"):
        Stroke([[0, 0], [1, 1]], [1, 2, 3], id="b")
    with pytest.raises(StrokeError, match=r"\(n, 2\)"):
        Stroke(np.zeros((0, 2)))


def test_resample_even_arclength_and_batched():
    strokes = [Stroke([[0, 0], [10, 0], [10, 10]], [1, 3, 5]), Stroke([[5, 5]], 2.0)]
    out = resample(strokes, 5)
    assert out.shape == (2, 5, 3)
    np.testing.assert_allclose(out[0, :, :2], [[0, 0], [5, 0], [10, 0], [10, 5], [10, 10]])
    np.testing.assert_allclose(out[0, :, 2], [1, 2, 3, 4, 5])
    np.testing.assert_allclose(out[1], np.tile([5, 5, 2], (5, 1)))  # a dot stays a dot


def test_basis_matches_cox_de_boor_and_partitions_unity():
    t = np.concatenate([[0.0, 1.0, 0.5], np.random.default_rng(0).random(500)])
    for n in (4, 7, 20):
        basis = bspline_basis(t, n)
        np.testing.assert_allclose(basis, _cox_de_boor(t, n), atol=1e-12)
        np.testing.assert_allclose(basis.sum(axis=1), 1.0, atol=1e-12)
    with pytest.raises(StrokeError, match="n_control must be at least 4"):
        bspline_basis(t, 3)


def test_fit_reproduces_sampled_curve():
    """Acceptance: the B-spline fit reproduces a sampled curve within tolerance."""
    stroke = _sine()
    control = fit_bspline([stroke], n_control=20)
    assert control.shape == (1, 20, 3)
    samples = resample([stroke])
    fitted = evaluate_bspline(control, t=curvature_parameter(samples))
    err = np.linalg.norm(fitted[0, :, :2] - samples[0, :, :2], axis=1)
    assert err.max() < 0.15  # px, on a 120 x 40 px sine
    assert np.abs(fitted[0, :, 2] - samples[0, :, 2]).max() < 0.01
    # A cubic polynomial is reproduced exactly (it lies in the spline space).
    s = np.linspace(0, 1, 200)
    cubic = Stroke(np.column_stack([50 * s, 30 * s**3 - 20 * s]), 1.0)
    c = fit_bspline([cubic], adaptive=False)
    samp = resample([cubic])
    t = np.linspace(0, 1, samp.shape[1])
    # Even arc length is not even in x, so compare against the resampled points themselves.
    assert np.abs(evaluate_bspline(c, t=t) - samp).max() < 0.05
    # End points are interpolated (clamped spline).
    np.testing.assert_allclose(control[0, 0, :2], stroke.points[0], atol=1e-9)
    np.testing.assert_allclose(control[0, -1, :2], stroke.points[-1], atol=1e-9)


def test_corner_fit_adaptive_beats_even_spacing():
    stroke = _corner()
    samples = resample([stroke])
    adaptive = evaluate_bspline(fit_bspline(samples), t=curvature_parameter(samples))
    even = evaluate_bspline(fit_bspline(samples, adaptive=False), t=np.linspace(0, 1, 128))
    err_a = np.linalg.norm(adaptive - samples, axis=-1).max()
    err_e = np.linalg.norm(even - samples, axis=-1).max()
    assert err_a < 0.5 and err_e > 2 * err_a


def test_parameter_rate_is_a_sigmoid_centred_at_3_5_degrees():
    rate = parameter_rate(np.array([0.0, 3.5, 90.0, -90.0]))
    assert rate[1] == pytest.approx(1 + np.pi / 2)
    assert rate[0] == pytest.approx(1 + np.pi / 2 + np.arctan(-7.7))
    assert rate[2] == rate[3] > 4.1
    assert rate[2] / rate[0] > 3.5


def test_control_points_cluster_at_a_corner():
    """Acceptance: more control points near a corner than along a straight run of equal length."""
    control = fit_bspline([_corner()])[0]
    near_corner = np.linalg.norm(control[:, :2] - [100.0, 0.0], axis=1) < 15
    near_run = np.linalg.norm(control[:, :2] - [50.0, 0.0], axis=1) < 15
    assert near_corner.sum() >= near_run.sum() + 2
    even = fit_bspline([_corner()], adaptive=False)[0]
    assert near_corner.sum() > (np.linalg.norm(even[:, :2] - [100.0, 0.0], axis=1) < 15).sum()
    # The parameter advances fastest at the corner sample.
    samples = resample([_corner()])
    dt = np.diff(curvature_parameter(samples)[0])
    tau = turning_angles(samples)[0]
    assert np.argmax(tau) in (np.argmax(dt), np.argmax(dt) + 1)
    assert dt.max() > 3 * np.median(dt)


def test_fit_commutes_with_reversal_and_similarity():
    stroke = _sine()
    c = fit_bspline([stroke])[0]
    rev = fit_bspline([Stroke(stroke.points[::-1], stroke.thickness[::-1])])[0]
    np.testing.assert_allclose(rev, c[::-1], atol=1e-6)
    a = np.radians(30)
    m = 1.4 * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ np.diag([-1.0, 1.0])
    moved = fit_bspline([Stroke(stroke.points @ m.T, stroke.thickness * 1.4)])[0]
    np.testing.assert_allclose(moved[:, :2], c[:, :2] @ m.T, atol=1e-6)
    np.testing.assert_allclose(moved[:, 2], c[:, 2] * 1.4, atol=1e-9)


def test_beziers_are_exact_and_continuous():
    control = fit_bspline([_sine(), _corner()])
    bez = to_beziers(control)
    assert bez.shape == (2, 17, 4, 3)
    np.testing.assert_allclose(bez[:, 1:, 0], bez[:, :-1, 3], atol=1e-9)
    u = np.linspace(0, 1, 7)
    bern = np.stack([(1 - u) ** 3, 3 * u * (1 - u) ** 2, 3 * u**2 * (1 - u), u**3], axis=1)
    for span in (0, 8, 16):
        direct = evaluate_bspline(control, t=(span + u) / 17)
        np.testing.assert_allclose(np.einsum("uv,kvc->kuc", bern, bez[:, span]), direct, atol=1e-9)


def test_empty_input_is_an_error():
    with pytest.raises(StrokeError, match="no strokes given"):
        fit_bspline([])
    with pytest.raises(StrokeError, match="item 1 is list"):
        resample([Stroke([[0, 0], [1, 1]]), [[0, 0]]])
