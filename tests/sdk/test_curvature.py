"""Curvature and curvature-derivative estimation (linestyle.curvature) against closed forms."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from linestyle import curvature, mesh
from linestyle.testing import shapes

R, r = 1.0, 0.3


def rotation(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def motion(rot, t) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = t
    return m


@pytest.fixture(scope="module", params=["regular", "jittered", "regular-alt", "jittered-alt"])
def torus_case(request):
    jitter = 0.1 if request.param.startswith("jittered") else 0.0
    diagonal = "alternate" if request.param.endswith("alt") else "same"
    s = shapes.torus(R, r, 200, 100, jitter=jitter, seed=3, diagonal=diagonal)
    est = curvature.estimate(s.vertices, s.faces)
    ref = shapes.torus_curvature(s.params["theta"], s.params["phi"], R, r)
    return request.param, s, est, ref


def _rotation_between(a, b):
    """The minimal rotation matrix taking unit vector a to unit vector b (Rodrigues)."""
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis), float(np.dot(a, b))
    if sin < 1e-15:
        return np.eye(3)
    k = axis / sin
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + sin * kx + (1 - cos) * kx @ kx


def _cubic_tensor(a, b, c, d):
    t = np.empty((2, 2, 2))
    t[0, 0, 0], t[1, 1, 1] = a, d
    t[0, 0, 1] = t[0, 1, 0] = t[1, 0, 0] = b
    t[0, 1, 1] = t[1, 0, 1] = t[1, 1, 0] = c
    return t


def reference_estimate(vertices, faces):
    """Rusinkiewicz 2004 written plainly: loops, lstsq, explicit rotation matrices, eigh."""
    n = len(vertices)
    normals = mesh.vertex_normals(vertices, faces, weighting="max")
    weights = mesh.mixed_corner_areas(vertices, faces)
    u_v, w_v = mesh.tangent_basis(normals)
    frames, rotations = [], {}
    tensor = np.zeros((n, 2, 2))
    wsum = np.zeros(n)
    for f, tri in enumerate(faces):
        p = vertices[tri]
        edges = [p[2] - p[1], p[0] - p[2], p[1] - p[0]]
        nf = np.cross(edges[1], edges[2])
        nf /= np.linalg.norm(nf)
        uf = edges[0] / np.linalg.norm(edges[0])
        vf = np.cross(nf, uf)
        frames.append((uf, vf, nf))
        rows, rhs = [], []
        for k, e in enumerate(edges):
            dn = normals[tri[(k + 2) % 3]] - normals[tri[(k + 1) % 3]]
            eu, ev = e @ uf, e @ vf
            rows += [[eu, ev, 0], [0, eu, ev]]
            rhs += [dn @ uf, dn @ vf]
        e2, f2, g2 = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
        face_tensor = np.array([[e2, f2], [f2, g2]])
        for k, i in enumerate(tri):
            rot = _rotation_between(normals[i], nf)
            rotations[f, k] = rot
            m = np.array([[rot @ x @ uf, rot @ x @ vf] for x in (u_v[i], w_v[i])])
            tensor[i] += weights[f, k] * m @ face_tensor @ m.T
            wsum[i] += weights[f, k]
    tensor /= wsum[:, None, None]
    k1, k2 = np.zeros(n), np.zeros(n)
    d1, d2 = np.zeros((n, 3)), np.zeros((n, 3))
    for i in range(n):
        values, vectors = np.linalg.eigh(tensor[i])
        j = int(np.argmax(np.abs(values)))
        k1[i], k2[i] = values[j], values[1 - j]
        d1[i] = vectors[0, j] * u_v[i] + vectors[1, j] * w_v[i]
        d2[i] = np.cross(normals[i], d1[i])
    dcurv = np.zeros((n, 4))
    for f, tri in enumerate(faces):
        uf, vf, _ = frames[f]
        p = vertices[tri]
        edges = [p[2] - p[1], p[0] - p[2], p[1] - p[0]]
        in_face, coords = [], []
        for k, i in enumerate(tri):
            rot = rotations[f, k]
            m = np.array([[rot @ x @ uf, rot @ x @ vf] for x in (d1[i], d2[i])])
            coords.append(m)
            in_face.append(k1[i] * np.outer(m[0], m[0]) + k2[i] * np.outer(m[1], m[1]))
        rows, rhs = [], []
        for k, e in enumerate(edges):
            diff = in_face[(k + 2) % 3] - in_face[(k + 1) % 3]
            eu, ev = e @ uf, e @ vf
            rows += [[eu, ev, 0, 0], [0, eu, ev, 0], [0, 0, eu, ev]]
            rhs += [diff[0, 0], diff[0, 1], diff[1, 1]]
        cubic = _cubic_tensor(*np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0])
        for k, i in enumerate(tri):
            x, y = coords[k]
            dcurv[i] += weights[f, k] * np.array(
                [
                    np.einsum("ijk,i,j,k->", cubic, *abc)
                    for abc in ((x, x, x), (x, x, y), (x, y, y), (y, y, y))
                ]
            )
    dcurv /= wsum[:, None]
    return SimpleNamespace(
        normals=normals, k1=k1, k2=k2, d1=d1, d2=d2, dcurv=dcurv, point_areas=wsum
    )


@pytest.mark.parametrize("case", ["jittered torus", "ellipsoid with a hole"])
def test_fast_estimate_equals_the_plain_reference(case):
    if case == "jittered torus":
        s = shapes.torus(R, r, 24, 12, jitter=0.3, seed=2)
        v, f = s.vertices, s.faces
    else:
        s = shapes.icosphere(subdivisions=2)
        v = s.vertices * np.array([1.0, 0.7, 0.5])
        f = s.faces[3:]  # open: boundary vertices
    fast = curvature.estimate(v, f)
    slow = reference_estimate(v, f)
    np.testing.assert_allclose(fast.normals, slow.normals, atol=1e-12)
    np.testing.assert_allclose(fast.k1, slow.k1, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fast.k2, slow.k2, rtol=1e-9, atol=1e-12)
    sign = np.sign(np.sum(fast.d1 * slow.d1, axis=1))
    np.testing.assert_allclose(fast.d1, slow.d1 * sign[:, None], atol=1e-8)
    np.testing.assert_allclose(fast.d2, slow.d2 * sign[:, None], atol=1e-8)
    scale = np.abs(slow.dcurv).max()
    np.testing.assert_allclose(fast.dcurv, slow.dcurv * sign[:, None], rtol=1e-6, atol=1e-7 * scale)
    np.testing.assert_allclose(fast.point_areas, slow.point_areas, rtol=1e-12)


def test_torus_principal_curvatures(torus_case):
    _, _, est, ref = torus_case
    assert np.median(np.abs(est.k1 - ref["k1"]) / np.abs(ref["k1"])) <= 0.02
    assert np.median(np.abs(est.k2 - ref["k2"])) / np.abs(ref["k2"]).max() <= 0.02
    assert (np.abs(est.k1) >= np.abs(est.k2)).all()


def test_torus_normals_and_directions(torus_case):
    _, _, est, ref = torus_case
    assert np.sum(est.normals * ref["normal"], axis=1).min() > np.cos(np.radians(1))
    # d1 along the meridian (up to sign), d2 = n × d1, unit and tangent
    assert np.median(np.abs(np.sum(est.d1 * ref["d1"], axis=1))) > 0.999
    np.testing.assert_allclose(np.cross(est.normals, est.d1), est.d2, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(est.d1, axis=1), 1, atol=1e-9)
    np.testing.assert_allclose(np.sum(est.d1 * est.normals, axis=1), 0, atol=1e-9)


def test_torus_curvature_derivatives(torus_case):
    name, _, est, ref = torus_case
    c_ref = ref["c"]
    big = np.abs(c_ref) >= 0.25 * np.abs(c_ref).max()
    # c = ∂k2/∂d1 changes sign with d1: compare in the estimate's own orientation of d1
    sign = np.sign(np.sum(est.d1 * ref["d1"], axis=1))
    c_est = est.dcurv[:, 2] * sign
    assert np.median(np.abs(c_est[big] - c_ref[big]) / np.abs(c_ref[big])) <= 0.10
    max_c = np.abs(c_ref).max()
    for i, label in ((0, "a"), (1, "b"), (3, "d")):
        assert np.median(np.abs(est.dcurv[:, i])) <= 0.3 * max_c, label
    if name.startswith("regular"):
        assert np.median(np.abs(est.dcurv[:, [0, 1, 3]])) <= 0.01 * max_c


def test_dcurv_is_the_gradient_of_k1_k2_on_an_ellipsoid():
    """All four derivatives, in their own (d1, d2) frame, against numerical gradients of k."""
    s = shapes.icosphere(subdivisions=5)
    v = s.vertices * np.array([1.0, 0.8, 0.6])
    est = curvature.estimate(v, s.faces)
    g1 = mesh.vertex_gradients(v, s.faces, est.k1, est.corner_areas)
    g2 = mesh.vertex_gradients(v, s.faces, est.k2, est.corner_areas)
    numeric = np.stack(
        [
            np.sum(g1 * est.d1, axis=1),
            np.sum(g1 * est.d2, axis=1),
            np.sum(g2 * est.d1, axis=1),
            np.sum(g2 * est.d2, axis=1),
        ],
        axis=1,
    )
    distinct = np.abs(est.k1 - est.k2) > 0.2 * np.abs(est.k1).max()  # away from the umbilics
    for i, label in enumerate("abcd"):
        big = distinct & (np.abs(numeric[:, i]) > 0.3 * np.abs(numeric[distinct, i]).max())
        assert big.sum() > 1000, label
        rel = np.abs(est.dcurv[big, i] - numeric[big, i]) / np.abs(numeric[big, i])
        assert np.median(rel) < 0.05, label


@pytest.mark.parametrize("make", [shapes.icosphere, shapes.uv_sphere])
def test_sphere_is_umbilic_with_zero_derivatives(make):
    rho = 2.5
    s = make(radius=rho)
    est = curvature.estimate(s.vertices, s.faces)
    np.testing.assert_allclose(est.k1, 1 / rho, rtol=2e-3)
    np.testing.assert_allclose(est.k2, 1 / rho, rtol=2e-3)
    assert np.abs(est.dcurv).max() <= 1e-2 / rho**2
    np.testing.assert_allclose(est.normals, s.vertices / rho, atol=1e-3)
    np.testing.assert_allclose(est.point_areas.sum(), 4 * np.pi * rho**2, rtol=5e-3)
    assert est.feature_size == pytest.approx(rho, rel=5e-3)


def test_feature_size_and_edge_length_of_the_torus(torus_case):
    _, s, est, _ = torus_case
    assert est.feature_size == pytest.approx(r, rel=0.02)  # the tube radius
    lengths = np.linalg.norm(s.vertices[s.faces] - s.vertices[np.roll(s.faces, 1, axis=1)], axis=2)
    assert est.edge_length == pytest.approx(lengths.mean())


def test_inward_normals_flip_signs():
    s = shapes.icosphere(radius=1.0, subdivisions=3)
    est = curvature.estimate(s.vertices, s.faces[:, ::-1])
    np.testing.assert_allclose(est.k1, -1.0, rtol=1e-3)
    np.testing.assert_allclose(est.normals, -s.vertices, atol=1e-3)


def test_saddle_signs_on_the_inner_torus():
    s = shapes.torus(R, r, 100, 50)
    est = curvature.estimate(s.vertices, s.faces)
    inner = np.cos(s.params["theta"]) < -0.5
    assert (est.k1[inner] > 0).all() and (est.k2[inner] < 0).all()
    assert (est.gaussian[inner] < 0).all()
    np.testing.assert_allclose(est.mean, 0.5 * (est.k1 + est.k2))


def test_open_patch_boundary_is_finite_and_interior_correct():
    s = shapes.torus(R, r, 200, 100)
    keep = (np.cos(s.params["phi"]) > 0)[s.faces].all(axis=1)  # half a torus: open mesh
    est = curvature.estimate(s.vertices, s.faces[keep])
    for field in (est.k1, est.k2, est.d1, est.d2, est.dcurv, est.normals):
        assert np.isfinite(field).all()
    interior = np.cos(s.params["phi"]) > 0.2
    ref = shapes.torus_curvature(s.params["theta"], s.params["phi"], R, r)
    assert np.median(np.abs(est.k1[interior] - ref["k1"][interior])) < 0.01 / r


def test_degenerate_input_gives_finite_output():
    s = shapes.icosphere(subdivisions=2)
    v = np.concatenate([s.vertices, [[9.0, 9.0, 9.0]], s.vertices[:1] + 1e-9])  # isolated, near-dup
    n = len(s.vertices)
    bad = np.array(
        [
            [0, 0, 1],  # repeated index
            [0, 1, n + 1],  # needle sliver through a near-duplicate
            [2, 3, 2],
            [4, 5, 6],  # valid but folded: duplicates an existing region with inverted winding
        ]
    )
    faces = np.concatenate([s.faces, bad, bad[3:, ::-1]])
    est = curvature.estimate(v, faces)
    for field in (est.k1, est.k2, est.d1, est.d2, est.dcurv, est.normals, est.point_areas):
        assert np.isfinite(field).all()
    np.testing.assert_allclose(est.normals[n], [0, 0, 1])
    assert est.k1[n] == 0 and est.k2[n] == 0 and not est.dcurv[n].any()
    touched = np.unique(faces[len(s.faces) :])
    ring = np.unique(s.faces[np.isin(s.faces, touched).any(axis=1)])  # their normals changed
    far = np.setdiff1d(np.arange(n), ring)
    assert len(far) > n // 2
    np.testing.assert_allclose(est.k1[far], 1.0, rtol=0.05)


def test_collinear_and_empty_meshes():
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], dtype=float)
    est = curvature.estimate(v, np.array([[0, 1, 2]]))
    assert np.isfinite(est.dcurv).all() and not est.k1.any()
    est = curvature.estimate(v, np.zeros((0, 3), dtype=np.int64))
    assert est.k1.shape == (3,) and np.isfinite(est.normals).all()
    with pytest.raises(ValueError, match="weighting"):
        curvature.estimate(v, np.array([[0, 1, 2]]), normal_weighting="cotan")


def test_normal_weightings_all_work():
    s = shapes.torus(R, r, 100, 50, jitter=0.1)
    ref = shapes.torus_curvature(s.params["theta"], s.params["phi"], R, r)
    for weighting in ("max", "angle", "area"):
        est = curvature.estimate(s.vertices, s.faces, normal_weighting=weighting)
        assert np.median(np.abs(est.k1 - ref["k1"])) * r < 0.05, weighting


def test_smoothing_trades_resolution_for_noise():
    s = shapes.torus(R, r, 200, 100, jitter=0.3, seed=1)
    ref = shapes.torus_curvature(s.params["theta"], s.params["phi"], R, r)
    max_c = np.abs(ref["c"]).max()
    plain = curvature.estimate(s.vertices, s.faces)
    smoothed = curvature.estimate(s.vertices, s.faces, smooth=2)
    noise = [
        np.median(np.abs(e.dcurv[:, [0, 1, 3]]), axis=0).max() / max_c for e in (plain, smoothed)
    ]
    assert noise[1] < 0.5 * noise[0]
    err = [np.median(np.abs(e.k1 - ref["k1"])) * r for e in (plain, smoothed)]
    assert err[1] < err[0]
    # on a sphere the smoothed tensor is still umbilic with the right radius
    ico = shapes.icosphere(radius=2.0, subdivisions=3)
    est = curvature.estimate(ico.vertices, ico.faces, smooth=3)
    np.testing.assert_allclose(est.k1, 0.5, rtol=1e-2)
    np.testing.assert_allclose(est.k2, 0.5, rtol=1e-2)


def assert_same_curvature(a, b, rtol=1e-7):
    """Equal up to the arbitrary sign of d1 (which flips d2 and every entry of dcurv)."""
    atol = 1e-9 * np.abs(a.k1).max()
    np.testing.assert_allclose(a.normals, b.normals, atol=1e-9)
    np.testing.assert_allclose(a.k1, b.k1, rtol=rtol, atol=atol)
    np.testing.assert_allclose(a.k2, b.k2, rtol=rtol, atol=atol)
    sign = np.sign(np.sum(a.d1 * b.d1, axis=1))
    umbilic = np.abs(a.k1 - a.k2) < 1e-6 * np.abs(a.k1).max()
    ok = ~umbilic
    np.testing.assert_allclose(a.d1[ok], b.d1[ok] * sign[ok, None], atol=1e-6)
    np.testing.assert_allclose(a.d2[ok], b.d2[ok] * sign[ok, None], atol=1e-6)
    dscale = np.abs(a.dcurv).max()
    np.testing.assert_allclose(
        a.dcurv[ok], b.dcurv[ok] * sign[ok, None], atol=1e-6 * dscale + 1e-12
    )
    np.testing.assert_allclose(a.point_areas, b.point_areas, rtol=1e-9)
    assert a.feature_size == pytest.approx(b.feature_size, rel=1e-6)
    assert a.edge_length == pytest.approx(b.edge_length, rel=1e-9)


@pytest.fixture(scope="module")
def jittered_small():
    return shapes.torus(R, r, 80, 40, jitter=0.1, seed=5)


def test_transformed_equals_recomputation_for_a_rigid_motion(jittered_small):
    s = jittered_small
    m = motion(rotation([1, 2, 3], 0.7), [0.3, -2.0, 5.0])
    moved = s.vertices @ m[:3, :3].T + m[:3, 3]
    rest = curvature.estimate(s.vertices, s.faces)
    assert_same_curvature(rest.transformed(m), curvature.estimate(moved, s.faces))


def test_transformed_handles_uniform_scale_and_reflection(jittered_small):
    s = jittered_small
    rest = curvature.estimate(s.vertices, s.faces)
    a = 2.5 * rotation([0, 1, 1], -1.1)
    assert_same_curvature(rest.transformed(a), curvature.estimate(s.vertices @ a.T, s.faces))
    mirror = np.diag([1.0, -1.0, 1.0])
    assert_same_curvature(
        rest.transformed(mirror), curvature.estimate(s.vertices @ mirror.T, s.faces)
    )
    with pytest.raises(ValueError, match="uniform scale"):
        rest.transformed(np.diag([1.0, 2.0, 1.0]))


def test_of_frame_reuses_the_rest_pose(jittered_small):
    s = jittered_small
    cache: dict = {}
    calls = []
    original = curvature.estimate

    def counting(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    frames = []
    for k, angle in enumerate((0.0, 0.5, 2.0)):
        m = motion(rotation([0, 1, 0], angle), [k, 0, 0])
        frames.append(
            SimpleNamespace(
                vertices=s.vertices @ m[:3, :3].T + m[:3, 3],
                faces=s.faces,
                rigid=SimpleNamespace(key=("torus", 0.0), rest_vertices=s.vertices, matrix=m),
            )
        )
    curvature.estimate = counting
    try:
        results = [curvature.of_frame(f, cache) for f in frames]
        smoothed = [curvature.of_frame(f, cache, smooth=1) for f in frames]
    finally:
        curvature.estimate = original
    assert len(calls) == 2 and len(cache) == 2  # one rest pose per set of options
    assert next(iter(cache))[0] == "linestyle.curvature"
    for f, got, got_smooth in zip(frames, results, smoothed):
        assert_same_curvature(got, curvature.estimate(f.vertices, f.faces))
        assert_same_curvature(got_smooth, curvature.estimate(f.vertices, f.faces, smooth=1))
    deforming = SimpleNamespace(vertices=s.vertices * 1.1, faces=s.faces, rigid=None)
    assert_same_curvature(
        curvature.of_frame(deforming, cache), curvature.estimate(deforming.vertices, s.faces)
    )


def test_of_frame_on_a_turntable_stage():
    import linestyle as ls

    seq = ls.open_stage("tests/data/bunny_turntable.usdc")
    frame = seq.frame(seq.time_codes[7])
    assert frame.rigid is not None
    reused = curvature.of_frame(frame, seq.cache)
    direct = curvature.estimate(frame.vertices, frame.faces)
    assert_same_curvature(reused, direct, rtol=1e-6)
