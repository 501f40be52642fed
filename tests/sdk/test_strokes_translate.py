"""K-nearest-neighbour style translation (Freeman 2003 §2): modes, exactness, soft weights, errors."""

from __future__ import annotations

import numpy as np
import pytest
from linestyle.errors import StrokeError
from linestyle.strokes import Stroke, evaluate_bspline, fit_bspline, load_style_set
from linestyle.strokes.translation import (
    StyleTranslator,
    get_translator,
    line_vectors,
    translate,
    translate_controls,
)


@pytest.fixture(scope="module")
def style_set():
    return load_style_set()


def _similar(stroke: Stroke, angle=37.0, scale=0.9, shift=(140.0, 90.0)) -> Stroke:
    a = np.radians(angle)
    m = scale * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return Stroke(stroke.points @ m.T + shift, stroke.thickness * scale, id="in", family="contour")


def test_nearest_returns_the_paired_training_line_plus_the_input_mean(style_set):
    """Acceptance: mode="nearest" gives exactly the paired target line + the input's mean."""
    tr = get_translator("generic", "brushy", style_set)
    inputs = [
        _similar(s, angle=10.0 * i, scale=0.6 + 0.01 * i)
        for i, s in enumerate(style_set.style("generic")[:12])
    ]
    control = fit_bspline(inputs)
    vec, mean = line_vectors(control)
    d2 = ((vec[:, None, :] - tr.source_vectors[None]) ** 2).sum(-1)
    nearest = d2.argmin(axis=1)
    expected = tr.target_vectors[nearest].reshape(control.shape).copy()
    expected[:, :, :2] += mean[:, None]
    got = translate_controls(control, "generic", "brushy", mode="nearest", style_set=style_set)
    np.testing.assert_array_equal(got, expected)
    strokes = translate(inputs, "generic", "brushy", mode="nearest", style_set=style_set)
    for s, c in zip(strokes, expected):
        np.testing.assert_allclose(s.points, evaluate_bspline(c, 96)[:, :2], atol=1e-12)
        np.testing.assert_allclose(
            s.thickness, np.maximum(evaluate_bspline(c, 96)[:, 2], 0), atol=1e-12
        )
    # The output is the *paired* line: its line id is that of the nearest generic line.
    assert tr.line_ids[nearest[0]] in style_set.ids


def test_tree_search_equals_brute_force(style_set):
    tr = get_translator("generic", "jaggy", style_set)
    rng = np.random.default_rng(3)
    q = tr.source_vectors[rng.integers(0, len(tr), 50)] + rng.normal(0, 3.0, (50, 60))
    idx, d2 = tr.neighbours(q, 6)
    ref_idx, ref_d2 = tr._brute_force(q, 6)
    np.testing.assert_allclose(d2, ref_d2, rtol=1e-9, atol=1e-6)
    assert (idx == ref_idx).mean() > 0.99  # exact ties may order differently


def test_training_line_into_its_own_style_returns_it(style_set):
    """Acceptance: translating a training line into its own style returns it."""
    lines = list(style_set.style("generic")[:20])
    out = translate(lines, "generic", "generic", k=6, style_set=style_set)
    for line, res in zip(lines, out):
        fitted = evaluate_bspline(fit_bspline([line])[0], 96)
        np.testing.assert_allclose(res.points, fitted[:, :2], atol=1e-6)
        np.testing.assert_allclose(res.thickness, fitted[:, 2], atol=1e-6)
        # ... and the spline follows the drawn polyline closely.
        d = np.linalg.norm(line.points[:, None] - res.points[None], axis=-1).min(axis=1)
        assert d.max() < 1.5
    # A training line translated to another style comes back as its paired line, at its place.
    jag = translate(lines[:5], "generic", "jaggy", style_set=style_set)
    for src, res, ref in zip(lines, jag, style_set.style("jaggy")[:5]):
        c_ref = fit_bspline([ref])[0]
        c_ref[:, :2] += fit_bspline([src])[0, :, :2].mean(0) - c_ref[:, :2].mean(0)
        np.testing.assert_allclose(res.points, evaluate_bspline(c_ref, 96)[:, :2], atol=1e-6)


def test_fit_improves_with_k_on_held_out_lines(style_set):
    ids = list(style_set.ids)
    held = ids[::6]
    train = style_set.subset([i for i in ids if i not in held])
    tr = StyleTranslator.from_style_set(train, "generic", "generic")
    inputs = [_similar(s, angle=23.0, scale=1.2) for s in style_set.subset(held).style("generic")]
    control = fit_bspline(inputs)
    err = {}
    for k in (1, 3, 12):
        out = tr.translate_controls(control, k)
        err[k] = np.sqrt(((out - control) ** 2).sum(-1).mean())
    err["all"] = np.sqrt(
        ((tr.translate_controls(control, mode="all") - control) ** 2).sum(-1).mean()
    )
    err["nearest"] = np.sqrt(
        ((tr.translate_controls(control, mode="nearest") - control) ** 2).sum(-1).mean()
    )
    assert err["nearest"] > err[1] > err[3] > err[12] > err["all"]


def test_k1_least_squares_rescales_the_nearest_line(style_set):
    tr = get_translator("generic", "generic", style_set)
    line = _similar(style_set.style("generic")[4], angle=0.0, scale=1.2)  # 1.2 is not a set scale
    c = fit_bspline([line])
    one = tr.translate_controls(c, k=1)
    near = tr.translate_controls(c, mode="nearest")
    # Same shape up to a scale factor; K = 1 matches the size, nearest keeps the training size.
    v1, _ = line_vectors(one)
    vn, _ = line_vectors(near)
    ratio = (v1 @ vn.T)[0, 0] / (vn @ vn.T)[0, 0]
    np.testing.assert_allclose(v1, ratio * vn, atol=1e-9)
    assert abs(ratio - 1.0) > 0.02


def test_soft_weights_are_continuous(style_set):
    """Along a path of inputs, hard K-NN jumps where neighbours swap; soft weighting does not:
    refining the path 4× shrinks soft's largest step about 4×, while hard's stays the same."""
    tr = get_translator("generic", "jaggy", style_set)
    a = fit_bspline([style_set.style("generic")[2]])
    b = fit_bspline([style_set.style("generic")[30]])
    jumps = {}
    for n in (41, 161):
        steps = np.linspace(0.0, 1.0, n)[:, None, None]
        path = (1 - steps) * a + steps * b
        for soft in (None, 0.01):
            out = tr.translate_controls(path, k=6, soft=soft)
            jumps[n, soft] = np.abs(np.diff(out, axis=0)).max()
    assert jumps[161, None] > 0.8 * jumps[41, None]  # a discontinuity: does not shrink
    assert jumps[161, 0.01] < 0.5 * jumps[41, 0.01]  # continuous: shrinks with the step
    assert jumps[161, 0.01] < 0.3 * jumps[161, None]


def test_long_lines_are_split_and_rejoined(style_set):
    s = np.linspace(0, 1, 600)
    long_wave = Stroke(np.column_stack([900 * s, 40 * np.sin(6 * np.pi * s)]) + 50, 2.0, id="w")
    tr = get_translator("generic", "brushy", style_set)
    assert long_wave.length > 2 * tr.split_length
    (out,) = translate([long_wave], "generic", "brushy", style_set=style_set, n_points=64)
    assert out.id == "w"
    assert len(out) % 64 == 0 and len(out) >= 3 * 64
    gaps = np.linalg.norm(np.diff(out.points, axis=0), axis=1)
    assert gaps.max() < 15.0  # no breaks where pieces meet
    # It still follows the input: every output point lies near the input polyline.
    d = np.linalg.norm(out.points[:, None] - long_wave.points[None], axis=-1).min(axis=1)
    assert np.median(d) < 5.0
    (whole,) = translate([long_wave], "generic", "brushy", style_set=style_set, split=False)
    dw = np.linalg.norm(whole.points[:, None] - long_wave.points[None], axis=-1).min(axis=1)
    assert np.median(d) < np.median(dw)


def test_metadata_and_degenerate_strokes_pass_through(style_set):
    dot = Stroke([[5.0, 5.0]], 3.0, id="dot")
    line = Stroke([[0, 0], [40, 10], [80, 0]], 2.0, id="l", family="crease")
    out = translate([dot, line], "generic", "jaggy", style_set=style_set)
    assert out[0] is dot
    assert (out[1].id, out[1].family) == ("l", "crease")
    assert np.isfinite(out[1].points).all()


def test_errors_are_one_line(style_set):
    line = Stroke([[0, 0], [10, 0]], 1.0)
    with pytest.raises(StrokeError, match="no strokes given"):
        translate([], style_set=style_set)
    with pytest.raises(
        StrokeError, match="unknown style 'inky'; choose one of: generic, jaggy, brushy"
    ):
        translate([line], "generic", "inky", style_set=style_set)
    with pytest.raises(StrokeError, match="unknown translation mode 'best'"):
        translate([line], mode="best", style_set=style_set)
    with pytest.raises(StrokeError, match="k must be at least 1"):
        translate([line], k=0, style_set=style_set)
    with pytest.raises(StrokeError, match="file not found"):
        translate([line], style_set="/nonexistent/set.json")


def test_gram_pinv_equals_svd_pinv():
    from linestyle.strokes.translation import _pinv_solve

    rng = np.random.default_rng(0)
    basis = rng.normal(size=(50, 6, 60))
    basis[:, 3] = 1.7 * basis[:, 1] + 1e-4 * rng.normal(size=(50, 60))  # nearly collinear
    basis[:, 5] = 0.5 * basis[:, 0]  # exactly collinear
    y = rng.normal(size=(50, 60))
    for rcond in (1e-2, 1e-4):
        ref = np.einsum("qkd,qd->qk", np.linalg.pinv(basis.transpose(0, 2, 1), rcond=rcond), y)
        np.testing.assert_allclose(_pinv_solve(basis, y, rcond), ref, atol=1e-8)
