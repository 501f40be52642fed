"""Per-view quantities (linestyle.view) against closed forms on spheres and a torus."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from linestyle import curvature, mesh, view
from linestyle.testing import shapes

RHO = 2.0


@pytest.fixture(scope="module")
def sphere():
    s = shapes.icosphere(radius=RHO, subdivisions=4)
    return s, curvature.estimate(s.vertices, s.faces)


def test_sphere_from_a_known_eye(sphere):
    s, est = sphere
    eye = np.array([1.0, -2.0, 9.0])
    q = view.quantities_from(s.vertices, est, eye=eye)
    n = s.vertices / RHO
    to_eye = eye - s.vertices
    to_eye /= np.linalg.norm(to_eye, axis=1, keepdims=True)
    cos = np.sum(n * to_eye, axis=1)
    np.testing.assert_allclose(q.view, to_eye, atol=1e-12)
    np.testing.assert_allclose(q.ndotv, cos, atol=1e-6)
    front = cos > 0.2  # away from the contour (and the sec θ clamp at cos θ = 0.1)
    np.testing.assert_allclose(q.kr[front], 1 / RHO, rtol=1e-4)
    assert np.abs(q.dwkr[front]).max() < 1e-4 / RHO**2
    np.testing.assert_allclose(q.q1[front], 1 / (cos[front] * RHO), rtol=1e-4)
    np.testing.assert_allclose(q.sin_theta, np.sqrt(1 - cos**2), atol=1e-6)
    np.testing.assert_allclose(q.u**2 + q.v**2, 1.0, atol=1e-12)
    # t1 is the unit tangent along ŵ (up to sign): the foreshortened direction
    w_hat = q.w / np.linalg.norm(q.w, axis=1, keepdims=True)
    tilted = front & (cos < 0.98)
    np.testing.assert_allclose(np.abs(np.sum(q.t1 * w_hat, axis=1))[tilted], 1.0, atol=1e-6)
    np.testing.assert_allclose(np.sum(q.t1 * est.normals, axis=1), 0, atol=1e-9)
    # its screen image is the image of ŵ: orthogonal to the view, in the plane of n and v
    st = q.screen_t1
    np.testing.assert_allclose(np.sum(st * q.view, axis=1), 0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(st[tilted], axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(
        np.sum(st * np.cross(est.normals, q.view), axis=1)[tilted], 0, atol=1e-6
    )


def test_q1_is_clamped_finite_at_contours_and_behind(sphere):
    s, est = sphere
    q = view.quantities_from(s.vertices, est, eye=[0, 0, 6.0], max_secant=5.0)
    for field in (q.q1, q.t1, q.dt1q1, q.kr, q.dwkr, q.u, q.v):
        assert np.isfinite(field).all()
    assert np.abs(q.q1).max() <= 5.0 / RHO * (1 + 1e-3)
    back = q.ndotv < -0.5
    np.testing.assert_allclose(q.q1[back], 1 / (np.abs(q.ndotv[back]) * RHO), rtol=1e-4)
    assert q.max_secant == 5.0
    with pytest.raises(ValueError, match="max_secant"):
        view.quantities_from(s.vertices, est, eye=[0, 0, 6.0], max_secant=0.5)


def test_dt1q1_on_a_sphere_in_orthographic_view(sphere):
    s, est = sphere
    # constant view direction +z: θ is the polar angle and q1 = sec θ / ρ. Moving along ŵ turns
    # towards the eye (dθ/ds = -1/ρ) and one unit of screen is sec θ units along the surface:
    # D_t1 q1 = -sec²θ tan θ / ρ² for t1 = +ŵ.
    q = view.quantities_from(s.vertices, est, np.tile([0.0, 0.0, 1.0], (len(s.vertices), 1)))
    cos = s.vertices[:, 2] / RHO
    theta = np.arccos(np.clip(cos, -1, 1))
    expect = -np.tan(theta) / (np.cos(theta) ** 2 * RHO**2)
    sign = np.sign(np.sum(q.t1 * q.w, axis=1))
    band = (cos > 0.3) & (cos < 0.95)
    rel = np.abs(q.dt1q1 * sign - expect)[band] / np.abs(expect[band])
    assert np.median(rel) < 0.02 and np.percentile(rel, 95) < 0.1


def test_view_along_the_normal_is_defined(sphere):
    s, est = sphere
    top = np.argmax(s.vertices[:, 2])
    q = view.quantities_from(s.vertices, est, np.tile(est.normals[top], (len(s.vertices), 1)))
    assert q.u[top] == 1.0 and q.v[top] == 0.0
    assert q.q1[top] == pytest.approx(1 / RHO, rel=1e-6)


@pytest.fixture(scope="module")
def torus():
    s = shapes.torus(1.0, 0.3, 200, 100)
    return s, curvature.estimate(s.vertices, s.faces)


def test_dwkr_is_the_derivative_of_kr_along_w(torus):
    """Orthographic view: dwkr must equal the numerical derivative of the kr field along w."""
    s, est = torus
    direction = np.array([0.3, -0.5, 0.8])
    direction /= np.linalg.norm(direction)
    q = view.quantities_from(s.vertices, est, np.tile(direction, (len(s.vertices), 1)))
    grad = mesh.vertex_gradients(s.vertices, s.faces, q.kr, est.corner_areas)
    numeric = np.sum(grad * q.w, axis=1)
    strong = (np.abs(q.dwkr) > 0.2 * np.abs(q.dwkr).max()) & (np.abs(q.ndotv) > 0.3)
    assert strong.sum() > 500
    rel = np.abs(numeric - q.dwkr)[strong] / np.abs(q.dwkr[strong])
    assert np.median(rel) < 0.05


def test_torus_radial_curvature_and_torsion_identities(torus):
    s, est = torus
    q = view.quantities_from(s.vertices, est, eye=[2.0, 1.0, 3.0])
    np.testing.assert_allclose(q.kr, est.k1 * q.u**2 + est.k2 * q.v**2)
    # on the suggestive-contour set kr = 0 the torsion term is -K: τr² = -k1 k2 there
    tau = (est.k2 - est.k1) * q.u * q.v
    near = np.abs(q.kr) < 0.02 * np.abs(est.k1).max()
    assert near.sum() > 50
    np.testing.assert_allclose(
        tau[near] ** 2, -est.gaussian[near], atol=0.05 * np.abs(est.k1).max() ** 2
    )
    # q1 magnitude is at least the largest |normal curvature| (P⁻¹ only stretches)
    assert (np.abs(q.q1) >= np.abs(est.k1) * (1 - 1e-9)).all()


def test_q1_t1_match_a_reference_svd(torus):
    """The closed form against np.linalg.svd of Q = S (I + (sec θ - 1) ŵŵᵀ) built explicitly."""
    s, est = torus
    q = view.quantities_from(s.vertices, est, eye=[1.5, -2.0, 1.2], max_secant=8.0)
    sec = 1.0 / np.maximum(np.abs(q.ndotv), 1.0 / 8.0)
    w_hat = np.stack([q.u, q.v], axis=1)  # in the (d1, d2) basis
    p_inv = np.eye(2) + (sec - 1.0)[:, None, None] * w_hat[:, :, None] * w_hat[:, None, :]
    shape_op = np.zeros((len(q.q1), 2, 2))
    shape_op[:, 0, 0], shape_op[:, 1, 1] = est.k1, est.k2
    u_svd, sigma, vt = np.linalg.svd(shape_op @ p_inv)
    np.testing.assert_allclose(np.abs(q.q1), sigma[:, 0], rtol=1e-9, atol=1e-12)
    t = np.einsum("nij,nj->ni", p_inv, vt[:, 0])  # the surface direction imaged onto s1
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    t3 = t[:, :1] * est.d1 + t[:, 1:] * est.d2
    distinct = sigma[:, 0] > sigma[:, 1] * (1 + 1e-6)
    np.testing.assert_allclose(np.abs(np.sum(t3 * q.t1, axis=1))[distinct], 1.0, atol=1e-6)
    normal_curv = est.k1 * t[:, 0] ** 2 + est.k2 * t[:, 1] ** 2
    clear = distinct & (np.abs(normal_curv) > 1e-6)
    np.testing.assert_array_equal(np.sign(q.q1[clear]), np.sign(normal_curv[clear]))


def test_quantities_uses_the_frame_camera(torus):
    s, est = torus
    eye = np.array([0.5, 4.0, 2.0])
    camera = SimpleNamespace(view_vectors=lambda p: view.view_vectors_from_eye(p, eye))
    frame = SimpleNamespace(vertices=s.vertices, faces=s.faces, camera=camera)
    a = view.quantities(frame, est)
    b = view.quantities_from(s.vertices, est, eye=eye)
    for name in ("ndotv", "kr", "dwkr", "q1", "dt1q1"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name))


def test_on_a_real_stage_frame():
    import linestyle as ls

    seq = ls.open_stage("tests/data/bunny_turntable.usdc")
    frame = seq.frame(seq.time_codes[3])
    q = view.quantities(frame, curvature.of_frame(frame, seq.cache))
    expect = frame.camera.view_vectors(frame.vertices)
    np.testing.assert_allclose(q.view, expect, atol=1e-12)
    for field in (q.ndotv, q.kr, q.dwkr, q.q1, q.dt1q1):
        assert field.shape == (len(frame.vertices),) and np.isfinite(field).all()
    assert 0.2 < (q.ndotv > 0).mean() < 0.8


def test_inputs_are_checked(torus):
    s, est = torus
    with pytest.raises(ValueError, match="or an eye position"):
        view.quantities_from(s.vertices, est)
    with pytest.raises(ValueError, match=r"view_vectors must be"):
        view.quantities_from(s.vertices, est, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="vertices"):
        view.quantities_from(s.vertices[:10], est, eye=[0, 0, 5])
