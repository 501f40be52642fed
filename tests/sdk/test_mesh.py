"""Topology and first-order geometry helpers (linestyle.mesh)."""

from __future__ import annotations

import numpy as np
import pytest
from linestyle import mesh
from linestyle.testing import shapes


def cube() -> tuple[np.ndarray, np.ndarray]:
    """Unit cube centred at the origin, 12 outward triangles."""
    v = np.array(
        [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=float
    )
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    f = []
    for a, b, c, d in quads:
        f += [(a, b, c), (a, c, d)]
    return v, np.array(f, dtype=np.int64)


@pytest.fixture(scope="module")
def torus():
    return shapes.torus(n_major=40, n_minor=20)


def signed_volume(v, f):
    return np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6


def test_cube_is_outward_and_closed():
    v, f = cube()
    assert signed_volume(v, f) == pytest.approx(1.0)
    assert len(mesh.boundary_edges(f)) == 0


@pytest.mark.parametrize(
    "make, volume",
    [
        (lambda: shapes.torus(1.0, 0.3, 60, 30), 2 * np.pi**2 * 0.3**2),
        (
            lambda: shapes.torus(1.0, 0.3, 60, 30, jitter=0.1, diagonal="alternate"),
            2 * np.pi**2 * 0.09,
        ),
        (lambda: shapes.uv_sphere(2.0), 4 / 3 * np.pi * 8),
        (lambda: shapes.icosphere(2.0, 3), 4 / 3 * np.pi * 8),
        (lambda: shapes.superellipsoid((1.0, 0.8, 0.6), 1.0, 1.0), 4 / 3 * np.pi * 0.48),
        (lambda: shapes.superellipsoid((1.0, 1.0, 1.0), 0.1, 0.1, 64, 128), 8.0),
    ],
)
def test_analytic_shapes_are_closed_and_outward(make, volume):
    s = make()
    assert s.vertices.dtype == np.float64 and s.faces.dtype == np.int64
    assert len(mesh.boundary_edges(s.faces)) == 0
    assert (mesh.edge_topology(s.faces).edge_face_count == 2).all()
    assert signed_volume(s.vertices, s.faces) == pytest.approx(volume, rel=0.03)
    for values in s.params.values():
        assert values.shape == (len(s.vertices),)


def test_face_normals_and_areas_of_a_right_triangle():
    v = np.array([[0, 0, 0], [2, 0, 0], [0, 1, 0]], dtype=float)
    f = np.array([[0, 1, 2], [0, 2, 1]])
    np.testing.assert_allclose(mesh.face_normals(v, f), [[0, 0, 1], [0, 0, -1]])
    np.testing.assert_allclose(mesh.face_normals(v, f, unit=False), [[0, 0, 2], [0, 0, -2]])
    np.testing.assert_allclose(mesh.face_areas(v, f), [1.0, 1.0])
    np.testing.assert_allclose(mesh.edge_lengths(v, f)[0], [np.sqrt(5), 1.0, 2.0])
    np.testing.assert_allclose(
        mesh.corner_angles(v, f)[0], [np.pi / 2, np.arctan(0.5), np.arctan(2)]
    )


def test_degenerate_faces_give_zeros_not_nans():
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], dtype=float)
    f = np.array([[0, 1, 2], [0, 0, 3], [0, 1, 3]])  # collinear, repeated index, fine
    for out in (
        mesh.face_normals(v, f),
        mesh.face_areas(v, f),
        mesh.corner_angles(v, f),
        mesh.mixed_corner_areas(v, f),
    ):
        assert np.isfinite(out).all()
    np.testing.assert_allclose(mesh.face_areas(v, f), [0, 0, 0.5])
    np.testing.assert_allclose(mesh.face_normals(v, f)[:2], 0)
    np.testing.assert_allclose(mesh.mixed_corner_areas(v, f)[:2], 0)


def test_mixed_areas_equilateral_right_and_obtuse():
    s3 = np.sqrt(3)
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, s3 / 2, 0]], dtype=float)
    area = s3 / 4
    np.testing.assert_allclose(mesh.mixed_corner_areas(v, [[0, 1, 2]]), [[area / 3] * 3])
    # right triangle (not obtuse): Voronoi split with the hypotenuse midpoint as circumcentre
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    np.testing.assert_allclose(mesh.mixed_corner_areas(v, [[0, 1, 2]]), [[0.25, 0.125, 0.125]])
    # obtuse at corner 0: half the area there, a quarter at the others (Meyer et al.)
    v = np.array([[0, 0.1, 0], [-1, 0, 0], [1, 0, 0]], dtype=float)
    np.testing.assert_allclose(mesh.mixed_corner_areas(v, [[0, 1, 2]]), [[0.05, 0.025, 0.025]])


def test_point_areas_sum_to_surface_area(torus):
    total = mesh.face_areas(torus.vertices, torus.faces).sum()
    pa = mesh.point_areas(torus.vertices, torus.faces)
    assert pa.sum() == pytest.approx(total)
    assert (pa > 0).all()
    ico = shapes.icosphere(radius=2.0, subdivisions=3)
    assert mesh.point_areas(ico.vertices, ico.faces).sum() == pytest.approx(16 * np.pi, rel=0.01)


@pytest.mark.parametrize("weighting", ["angle", "area", "max"])
def test_vertex_normals_on_a_sphere_are_radial(weighting):
    s = shapes.uv_sphere(radius=3.0, n_lat=24, n_lon=48)
    n = mesh.vertex_normals(s.vertices, s.faces, weighting=weighting)
    cos = np.sum(n * s.vertices / 3.0, axis=1)
    assert cos.min() > 0.999
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)


def test_max_weighted_normals_are_exact_on_a_sphere():
    s = shapes.icosphere(subdivisions=2)
    n = mesh.vertex_normals(s.vertices, s.faces, weighting="max")
    np.testing.assert_allclose(n, s.vertices, atol=1e-12)


def test_isolated_vertex_gets_fallback_normal():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]], dtype=float)
    n = mesh.vertex_normals(v, [[0, 1, 2]])
    np.testing.assert_allclose(n, [[0, 0, 1]] * 4)
    assert mesh.point_areas(v, np.array([[0, 1, 2]]))[3] == 0.0
    with pytest.raises(ValueError, match="weighting"):
        mesh.vertex_normals(v, [[0, 1, 2]], weighting="nope")


def test_tangent_basis_is_orthonormal_and_right_handed():
    rng = np.random.default_rng(1)
    n = rng.normal(size=(500, 3))
    n[:3] = [[1, 0, 0], [0, 1, 0], [0, 0, -1]]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    u, v = mesh.tangent_basis(n)
    np.testing.assert_allclose(np.cross(u, v), n, atol=1e-12)
    np.testing.assert_allclose(np.sum(u * n, axis=1), 0, atol=1e-12)


def test_edge_topology_of_a_closed_torus(torus):
    topo = mesh.edge_topology(torus.faces)
    nv, nf = len(torus.vertices), len(torus.faces)
    assert len(topo.edges) == nv + nf  # Euler characteristic 0
    assert (topo.edge_face_count == 2).all()
    assert (topo.edges[:, 0] < topo.edges[:, 1]).all()
    # face_edges[f, k] is the edge opposite corner k
    f = torus.faces
    for k in range(3):
        expect = np.sort(np.stack([f[:, (k + 1) % 3], f[:, (k + 2) % 3]], 1), axis=1)
        np.testing.assert_array_equal(topo.edges[topo.face_edges[:, k]], expect)
    # edge_faces really contain the edge
    for side in range(2):
        tri = f[topo.edge_faces[:, side]]
        for c in range(2):
            assert (tri == topo.edges[:, c : c + 1]).any(axis=1).all()


def test_boundary_edges_of_an_open_grid():
    faces = shapes.grid_faces(5, 4, wrap_u=False, wrap_v=False)
    b = mesh.boundary_edges(faces)
    assert len(b) == 2 * (4 + 3)
    topo = mesh.edge_topology(faces)
    assert topo.boundary.sum() == len(b)
    assert (topo.edge_faces[topo.boundary, 1] == -1).all()


def test_vertex_faces_and_neighbors_csr(torus):
    nv = len(torus.vertices)
    indptr, faces_of = mesh.vertex_faces(torus.faces, nv)
    assert indptr[-1] == 3 * len(torus.faces)
    for i in (0, 17, nv - 1):
        ring = faces_of[indptr[i] : indptr[i + 1]]
        expect = np.flatnonzero((torus.faces == i).any(axis=1))
        np.testing.assert_array_equal(np.sort(ring), expect)
    indptr, nbrs = mesh.vertex_neighbors(torus.faces, nv)
    valence = np.diff(indptr)
    assert (valence == 6).all()
    for i in (0, 33):
        ring = nbrs[indptr[i] : indptr[i + 1]]
        expect = np.setdiff1d(np.unique(torus.faces[(torus.faces == i).any(axis=1)]), [i])
        np.testing.assert_array_equal(ring, expect)


def test_alternating_grid_has_valence_4_and_8():
    faces = shapes.grid_faces(6, 4, diagonal="alternate")
    valence = np.diff(mesh.vertex_neighbors(faces, 24)[0])
    assert sorted(set(valence.tolist())) == [4, 8]


def test_face_neighbors_closed_open_and_non_manifold(torus):
    indptr, nbrs = mesh.face_neighbors(torus.faces)
    assert (np.diff(indptr) == 3).all()
    f = torus.faces
    for i in (0, 5, len(f) - 1):
        ring = nbrs[indptr[i] : indptr[i + 1]]
        shared = [len(set(f[i]) & set(f[j])) for j in ring]
        assert shared == [2, 2, 2]
    open_faces = shapes.grid_faces(3, 3, wrap_u=False, wrap_v=False)
    assert sorted(set(np.diff(mesh.face_neighbors(open_faces)[0]).tolist())) == [1, 2, 3]
    fan = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])  # three faces on edge (0, 1)
    indptr, nbrs = mesh.face_neighbors(fan)
    assert [nbrs[indptr[i] : indptr[i + 1]].tolist() for i in range(3)] == [[1, 2], [0, 2], [0, 1]]
    assert mesh.edge_topology(fan).edge_face_count.max() == 3


def test_vertex_faces_counts_isolated_vertices():
    indptr, _ = mesh.vertex_faces(np.array([[0, 1, 2]]), 5)
    np.testing.assert_array_equal(indptr, [0, 1, 2, 3, 3, 3])


def test_dihedral_angles_of_a_cube():
    v, f = cube()
    topo = mesh.edge_topology(f)
    angle = mesh.dihedral_angles(v, f, topo)
    flat = np.isclose(angle, 0, atol=1e-12)
    sharp = np.isclose(angle, np.pi / 2)
    assert flat.sum() == 6 and sharp.sum() == 12
    inverted = mesh.dihedral_angles(v, f[:, ::-1])
    assert np.isclose(inverted, -np.pi / 2).sum() == 12


def test_dihedral_angles_boundary_is_nan():
    faces = shapes.grid_faces(3, 3, wrap_u=False, wrap_v=False)
    i, j = np.meshgrid(np.arange(3.0), np.arange(3.0), indexing="ij")
    v = np.stack([i.ravel(), j.ravel(), np.zeros(9)], 1)
    angle = mesh.dihedral_angles(v, faces)
    topo = mesh.edge_topology(faces)
    assert np.isnan(angle[topo.boundary]).all()
    np.testing.assert_allclose(angle[topo.manifold], 0, atol=1e-12)


def test_gradients_of_a_linear_field_are_exact(torus):
    rng = np.random.default_rng(0)
    v = rng.normal(size=(30, 3))
    f = np.array([[0, 1, 2], [2, 1, 3], [4, 5, 6], [7, 7, 8]])  # the last one degenerate
    g = np.array([0.3, -1.0, 2.0])
    field = v @ g
    fg = mesh.face_gradients(v, f, field)
    for i in range(3):  # the in-plane part of g
        n = mesh.face_normals(v, f[i : i + 1])[0]
        np.testing.assert_allclose(fg[i], g - np.dot(g, n) * n, atol=1e-12)
    np.testing.assert_allclose(fg[3], 0)
    # on a surface, the vertex gradient of the height z is the tangent part of e_z
    s = shapes.icosphere(subdivisions=3)
    vg = mesh.vertex_gradients(s.vertices, s.faces, s.vertices[:, 2])
    expect = np.array([0, 0, 1.0]) - s.vertices[:, 2:3] * s.vertices
    assert np.median(np.linalg.norm(vg - expect, axis=1)) < 0.01


def test_inputs_are_checked():
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        mesh.face_normals(np.zeros((3, 2)), [[0, 1, 2]])
    with pytest.raises(ValueError, match="outside"):
        mesh.face_normals(np.zeros((3, 3)), [[0, 1, 3]])
