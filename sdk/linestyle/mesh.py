"""Triangle-mesh topology and first-order geometry: normals, areas, adjacency, dihedral angles.

Everything here is a plain function of ``vertices (n, 3) float64`` and ``faces (m, 3) int64`` (corners
counter-clockwise seen from outside, so face normals point outwards). Functions are vectorised and
robust to degenerate input: zero-area faces get zero normals / areas / weights, isolated vertices get a
zero area and a fallback normal, and nothing returns NaN unless documented (dihedral angles of
boundary edges).

Adjacency is returned as CSR pairs ``(indptr (n + 1,), indices)``: the neighbours of vertex ``i`` are
``indices[indptr[i]:indptr[i + 1]]``, the layout of ``scipy.sparse.csr_matrix``.

Corner conventions: corner ``k`` of face ``f`` is vertex ``faces[f, k]``; edge ``k`` of face ``f`` is the
edge *opposite* corner ``k``, from ``faces[f, k + 1]`` to ``faces[f, k + 2]`` (indices mod 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "EdgeTopology",
    "boundary_edges",
    "corner_angles",
    "dihedral_angles",
    "edge_lengths",
    "edge_topology",
    "edges",
    "face_areas",
    "face_gradients",
    "face_neighbors",
    "face_normals",
    "mixed_corner_areas",
    "point_areas",
    "tangent_basis",
    "vertex_faces",
    "vertex_gradients",
    "vertex_neighbors",
    "vertex_normals",
]

FALLBACK_NORMAL = np.array([0.0, 0.0, 1.0])


def _check(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must be (n, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must be (m, 3) triangles, got {faces.shape}")
    if faces.dtype.kind not in "iu":
        raise ValueError(f"faces must be integer indices, got dtype {faces.dtype}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"faces index vertices outside [0, {len(vertices)})")
    return vertices, faces.astype(np.int64, copy=False)


def _corners(vertices: np.ndarray, faces: np.ndarray):
    """Per-corner positions as structure-of-arrays: ``p[k][c]`` is coordinate c of corner k."""
    x, y, z = (np.ascontiguousarray(vertices[:, c]) for c in range(3))
    return [(x[faces[:, k]], y[faces[:, k]], z[faces[:, k]]) for k in range(3)]


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _edges_soa(vertices: np.ndarray, faces: np.ndarray):
    """The three edge vectors of every face, edge k opposite corner k (from corner k+1 to k+2)."""
    p0, p1, p2 = _corners(vertices, faces)
    return _sub(p2, p1), _sub(p0, p2), _sub(p1, p0)


def face_normals(vertices: np.ndarray, faces: np.ndarray, unit: bool = True) -> np.ndarray:
    """Face normals.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int
    unit : bool
        True: unit normals (zero for degenerate faces). False: the cross product of two edges, whose
        length is twice the face area.

    Returns
    -------
    (m, 3) float64
    """
    vertices, faces = _check(vertices, faces)
    e0, e1, e2 = _edges_soa(vertices, faces)
    n = np.stack(_cross(e1, e2), axis=1)
    if unit:
        length = np.sqrt(_dot(n.T, n.T))
        n /= np.where(length > 0, length, 1.0)[:, None]
    return n


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangle areas, ``(m,) float64``."""
    n = face_normals(vertices, faces, unit=False)
    return 0.5 * np.sqrt(_dot(n.T, n.T))


def edge_lengths(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Length of edge k (opposite corner k) of every face, ``(m, 3) float64``."""
    vertices, faces = _check(vertices, faces)
    return np.sqrt(np.stack([_dot(e, e) for e in _edges_soa(vertices, faces)], axis=1))


def corner_angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Interior angle at each corner in radians, ``(m, 3) float64`` (0 for degenerate faces)."""
    vertices, faces = _check(vertices, faces)
    e = _edges_soa(vertices, faces)
    out = np.empty((len(faces), 3))
    for k in range(3):
        # corner k lies between edges k+2 (towards corner k+1) and k+1 reversed (towards corner k+2)
        a, b = e[(k + 2) % 3], e[(k + 1) % 3]
        cos = -_dot(a, b)
        axb = _cross(a, b)
        sin = np.sqrt(_dot(axb, axb))
        out[:, k] = np.arctan2(sin, cos)
    degenerate = face_areas(vertices, faces) <= 0
    out[degenerate] = 0.0
    return out


def _mixed_corner_areas_soa(l2, twice_area):
    """Meyer et al. 2003 mixed (Voronoi) area of each corner.

    ``l2`` holds the squared lengths of edges 0, 1, 2 (edge k opposite corner k), ``twice_area``
    twice the face areas; returns three arrays, one per corner. Non-obtuse triangles split their
    area by the Voronoi (circumcentre) rule; an obtuse triangle gives half its area to the obtuse
    corner and a quarter to each other corner, so the weights stay positive and sum to the area.
    """
    # dot product of the two edges leaving corner k, by the law of cosines
    dots = [0.5 * (l2[(k + 1) % 3] + l2[(k + 2) % 3] - l2[k]) for k in range(3)]
    area = 0.5 * twice_area
    with np.errstate(divide="ignore", invalid="ignore"):
        # cot(angle at corner k) = dot_k / (2 A); Voronoi part of corner k:
        # (|e_{k+1}|^2 cot(angle k+1) + |e_{k+2}|^2 cot(angle k+2)) / 8
        inv = np.where(twice_area > 0, 1.0 / (8.0 * twice_area), 0.0)
    out = []
    obtuse_any = (dots[0] < 0) | (dots[1] < 0) | (dots[2] < 0)
    for k in range(3):
        k1, k2 = (k + 1) % 3, (k + 2) % 3
        # edge k+2 (corner k -> k+1) is opposite corner k+2, so cot(angle k+2) weights its length²
        voronoi = (l2[k2] * dots[k2] + l2[k1] * dots[k1]) * inv
        mixed = np.where(obtuse_any, np.where(dots[k] < 0, 0.5 * area, 0.25 * area), voronoi)
        out.append(mixed)
    return out


def mixed_corner_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mixed Voronoi area of every face corner (Meyer, Desbrun, Schröder, Barr 2003).

    The weights Rusinkiewicz (2004) uses to average per-face tensors into vertices. Each row sums to
    the face's area; degenerate faces give zeros.

    Returns
    -------
    (m, 3) float64
    """
    vertices, faces = _check(vertices, faces)
    e = _edges_soa(vertices, faces)
    n = _cross(e[1], e[2])
    l2 = [_dot(ek, ek) for ek in e]
    return np.stack(_mixed_corner_areas_soa(l2, np.sqrt(_dot(n, n))), axis=1)


def point_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mixed Voronoi area around every vertex (sum of its corner areas), ``(n,) float64``."""
    vertices, faces = _check(vertices, faces)
    return np.bincount(
        faces.T.ravel(),
        weights=mixed_corner_areas(vertices, faces).T.ravel(),
        minlength=len(vertices),
    )


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, weighting: str = "angle") -> np.ndarray:
    """Unit vertex normals as weighted sums of incident face normals.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int
    weighting : {"angle", "area", "max"}
        ``angle``: weighted by the corner angle (Thürmer & Wüthrich 1998; insensitive to how a
        region is triangulated). ``area``: by face area. ``max``: Max (1999), face normal times area over
        the squared lengths of the two edges at the corner — exact for vertices on a sphere.

    Returns
    -------
    (n, 3) float64
        Unit normals; vertices without (non-degenerate) faces get ``(0, 0, 1)``.
    """
    vertices, faces = _check(vertices, faces)
    e = _edges_soa(vertices, faces)
    fn = _cross(e[1], e[2])  # length 2A
    return _vertex_normals_soa(e, fn, faces, len(vertices), weighting)


def _vertex_normals_soa(e, fn, faces, n_vertices, weighting):
    twice_area = np.sqrt(_dot(fn, fn))
    if weighting == "area":
        w = [np.ones_like(twice_area)] * 3
    elif weighting == "angle":
        inv = np.where(twice_area > 0, 1.0 / np.where(twice_area > 0, twice_area, 1.0), 0.0)
        w = []
        for k in range(3):
            a, b = e[(k + 2) % 3], e[(k + 1) % 3]
            w.append(np.arctan2(twice_area, -_dot(a, b)) * inv)
    elif weighting == "max":
        l2 = [_dot(ek, ek) for ek in e]
        w = []
        for k in range(3):
            den = l2[(k + 1) % 3] * l2[(k + 2) % 3]
            w.append(np.where(den > 0, 1.0 / np.where(den > 0, den, 1.0), 0.0))
    else:
        raise ValueError(f"unknown normal weighting {weighting!r}; use 'angle', 'area' or 'max'")
    index = faces.T.ravel()
    weights = np.concatenate(w)
    out = np.empty((n_vertices, 3))
    for c in range(3):
        out[:, c] = np.bincount(index, weights=weights * np.tile(fn[c], 3), minlength=n_vertices)
    return _normalize_rows(out)


def _face_gradient_soa(vertices, faces, field):
    """Per-face gradient of the piecewise-linear interpolant of a vertex field, as SoA (m,) x3.

    ``∇f = n_f × Σ_k f_k e_k / (2A)`` with edge e_k opposite corner k, i.e.
    ``(fn × Σ_k f_k e_k) / |fn|²`` for the unnormalised face normal fn (length 2A); 0 on
    degenerate faces.
    """
    ft = np.ascontiguousarray(faces.T)
    px, py, pz = (np.ascontiguousarray(vertices[:, c])[ft] for c in range(3))
    ex, ey, ez = (p[[2, 0, 1]] - p[[1, 2, 0]] for p in (px, py, pz))
    fx = ey[1] * ez[2] - ez[1] * ey[2]
    fy = ez[1] * ex[2] - ex[1] * ez[2]
    fz = ex[1] * ey[2] - ey[1] * ex[2]
    f2 = fx * fx + fy * fy + fz * fz
    fc = np.asarray(field, dtype=np.float64)[ft]
    sx, sy, sz = (fc * ex).sum(0), (fc * ey).sum(0), (fc * ez).sum(0)
    inv = np.where(f2 > 0, 1.0 / np.where(f2 > 0, f2, 1.0), 0.0)
    return (fy * sz - fz * sy) * inv, (fz * sx - fx * sz) * inv, (fx * sy - fy * sx) * inv


def _vertex_gradient_soa(vertices, faces, field, corner_areas_t, point_areas):
    n = len(vertices)
    if len(faces) == 0:
        zero = np.zeros(n)
        return zero, zero, zero
    g = _face_gradient_soa(vertices, faces, field)
    index = np.ascontiguousarray(faces.T).ravel()
    inv = np.where(point_areas > 0, 1.0 / np.where(point_areas > 0, point_areas, 1.0), 0.0)
    return tuple(
        np.bincount(index, weights=(corner_areas_t * gc).ravel(), minlength=n) * inv for gc in g
    )


def face_gradients(vertices: np.ndarray, faces: np.ndarray, field: np.ndarray) -> np.ndarray:
    """Gradient of the piecewise-linear interpolant of a per-vertex field on every face.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int
    field : (n,) float64

    Returns
    -------
    (m, 3) float64
        In the face planes; zero on degenerate faces.
    """
    vertices, faces = _check(vertices, faces)
    return np.stack(_face_gradient_soa(vertices, faces, field), axis=1)


def vertex_gradients(
    vertices: np.ndarray,
    faces: np.ndarray,
    field: np.ndarray,
    corner_areas: np.ndarray | None = None,
) -> np.ndarray:
    """Per-vertex gradient of a per-vertex field: face gradients averaged with corner areas.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int
    field : (n,) float64
    corner_areas : (m, 3) float64, optional
        Averaging weights; the mixed Voronoi areas (:func:`mixed_corner_areas`, also
        ``Curvature.corner_areas``) by default.

    Returns
    -------
    (n, 3) float64
        Not projected onto the tangent plane (dot it with a tangent direction); zero for
        isolated vertices.
    """
    vertices, faces = _check(vertices, faces)
    if corner_areas is None:
        corner_areas = mixed_corner_areas(vertices, faces)
    wt = np.ascontiguousarray(np.asarray(corner_areas, dtype=np.float64).T)
    total = np.bincount(faces.T.ravel(), weights=wt.ravel(), minlength=len(vertices))
    return np.stack(_vertex_gradient_soa(vertices, faces, field, wt, total), axis=1)


def _normalize_rows(n: np.ndarray) -> np.ndarray:
    length = np.sqrt(n[:, 0] ** 2 + n[:, 1] ** 2 + n[:, 2] ** 2)
    bad = ~(length > 1e-300)
    n /= np.where(bad, 1.0, length)[:, None]
    n[bad] = FALLBACK_NORMAL
    return n


def tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An orthonormal tangent frame ``(u, v)`` per unit normal with ``u × v = n``.

    Deterministic and smooth away from the switch between helper axes (|n_x| = 0.9).

    Returns
    -------
    u, v : (n, 3) float64
    """
    normals = np.asarray(normals, dtype=np.float64)
    helper = np.zeros_like(normals)
    use_y = np.abs(normals[:, 0]) > 0.9
    helper[~use_y, 0] = 1.0
    helper[use_y, 1] = 1.0
    v = np.cross(normals, helper)
    v = _normalize_rows(v)
    u = np.cross(v, normals)
    return u, v


# --------------------------------------------------------------------------------------------------
# Topology
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class EdgeTopology:
    """Unique undirected edges of a triangle mesh and their incidence.

    Attributes
    ----------
    edges : (e, 2) int64
        Vertex pairs, ``edges[:, 0] < edges[:, 1]``, sorted lexicographically.
    face_edges : (m, 3) int64
        ``face_edges[f, k]`` is the edge opposite corner k of face f.
    edge_faces : (e, 2) int64
        The first two faces on each edge, ``-1`` where missing (boundary).
    edge_face_count : (e,) int64
        Number of faces on each edge: 1 boundary, 2 manifold interior, > 2 non-manifold.
    """

    edges: np.ndarray
    face_edges: np.ndarray
    edge_faces: np.ndarray
    edge_face_count: np.ndarray

    @property
    def boundary(self) -> np.ndarray:
        """Boolean mask ``(e,)`` of edges with exactly one face."""
        return self.edge_face_count == 1

    @property
    def manifold(self) -> np.ndarray:
        """Boolean mask ``(e,)`` of edges with exactly two faces."""
        return self.edge_face_count == 2


def edge_topology(faces: np.ndarray) -> EdgeTopology:
    """Build :class:`EdgeTopology` for ``faces (m, 3)`` (vectorised, O(m log m))."""
    faces = np.asarray(faces, dtype=np.int64)
    m = len(faces)
    a = faces[:, [1, 2, 0]].T.ravel()  # edge k of face f: corner k+1 -> k+2; ravel corner-major
    b = faces[:, [2, 0, 1]].T.ravel()
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    n_max = int(faces.max()) + 1 if m else 1
    key = lo * n_max + hi
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = sorted_key[1:] != sorted_key[:-1]
    edge_id_sorted = np.cumsum(first) - 1
    edge_of_half = np.empty(len(order), dtype=np.int64)
    edge_of_half[order] = edge_id_sorted
    starts = np.flatnonzero(first)
    n_edges = len(starts)
    edges = np.stack([lo[order[starts]], hi[order[starts]]], axis=1)
    counts = np.diff(np.append(starts, len(order)))
    face_of_half = np.tile(np.arange(m), 3)
    edge_faces = np.full((n_edges, 2), -1, dtype=np.int64)
    edge_faces[:, 0] = face_of_half[order[starts]]
    has_second = counts >= 2
    edge_faces[has_second, 1] = face_of_half[order[starts[has_second] + 1]]
    return EdgeTopology(
        edges=edges,
        face_edges=edge_of_half.reshape(3, m).T.copy(),
        edge_faces=edge_faces,
        edge_face_count=counts.astype(np.int64),
    )


def edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges ``(e, 2) int64`` with ``edges[:, 0] < edges[:, 1]``."""
    return edge_topology(faces).edges


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """Edges with exactly one incident face, ``(b, 2) int64`` (unordered, sorted vertex pairs)."""
    topo = edge_topology(faces)
    return topo.edges[topo.boundary]


def vertex_faces(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Faces around every vertex as CSR ``(indptr (n + 1,), face indices)``."""
    faces = np.asarray(faces, dtype=np.int64)
    flat = faces.ravel()
    order = np.argsort(flat, kind="stable")
    indptr = np.zeros(n_vertices + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat, minlength=n_vertices), out=indptr[1:])
    return indptr, order // 3


def vertex_neighbors(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """The 1-ring of every vertex as CSR ``(indptr (n + 1,), vertex indices)``, each ring sorted."""
    e = edges(faces)
    src = np.concatenate([e[:, 0], e[:, 1]])
    dst = np.concatenate([e[:, 1], e[:, 0]])
    order = np.lexsort((dst, src))
    indptr = np.zeros(n_vertices + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n_vertices), out=indptr[1:])
    return indptr, dst[order]


def face_neighbors(
    faces: np.ndarray, topology: EdgeTopology | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Faces sharing an edge with every face, as CSR ``(indptr (m + 1,), face indices)``.

    Each list is sorted; on a closed manifold every face has 3 neighbours, fewer on boundaries,
    more around non-manifold edges (every pair of faces on such an edge counts as neighbours).
    """
    faces = np.asarray(faces, dtype=np.int64)
    topo = edge_topology(faces) if topology is None else topology
    m = len(faces)
    # all faces of every edge, grouped by edge (the half-edges of edge_topology, regrouped)
    edge_of_corner = topo.face_edges.T.ravel()
    face_of_corner = np.tile(np.arange(m), 3)
    order = np.argsort(edge_of_corner, kind="stable")
    e_sorted, f_sorted = edge_of_corner[order], face_of_corner[order]
    starts = np.flatnonzero(np.r_[True, e_sorted[1:] != e_sorted[:-1]])
    counts = np.diff(np.r_[starts, len(e_sorted)])
    # pairs (f, g) of distinct faces on the same edge
    group = np.repeat(np.arange(len(starts)), counts)
    pair_count = counts[group]
    src = np.repeat(f_sorted, pair_count)
    offset = np.arange(len(src)) - np.repeat(np.cumsum(pair_count) - pair_count, pair_count)
    dst = f_sorted[np.repeat(starts[group], pair_count) + offset]
    keep = src != dst
    src, dst = src[keep], dst[keep]
    pairs = np.unique(np.stack([src, dst], axis=1), axis=0) if len(src) else np.zeros((0, 2), int)
    indptr = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(np.bincount(pairs[:, 0], minlength=m), out=indptr[1:])
    return indptr, pairs[:, 1].astype(np.int64)


def dihedral_angles(
    vertices: np.ndarray, faces: np.ndarray, topology: EdgeTopology | None = None
) -> np.ndarray:
    """Signed angle between the normals of the two faces on every edge, in radians.

    0 on a flat edge, positive on a convex edge (the neighbour face bends away from the outward
    normal, like the edges of a cube), negative on a concave one, in [-pi, pi]. NaN on boundary and
    non-manifold edges, so comparisons such as ``angle > threshold`` are False there.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int
    topology : EdgeTopology, optional
        Reuse a precomputed :func:`edge_topology` of ``faces``.

    Returns
    -------
    (e,) float64, aligned with ``topology.edges``.
    """
    vertices, faces = _check(vertices, faces)
    topo = edge_topology(faces) if topology is None else topology
    fn = face_normals(vertices, faces)
    out = np.full(len(topo.edges), np.nan)
    ok = topo.manifold
    f1, f2 = topo.edge_faces[ok, 0], topo.edge_faces[ok, 1]
    n1, n2 = fn[f1], fn[f2]
    cos = np.sum(n1 * n2, axis=1)
    sin = np.linalg.norm(np.cross(n1, n2), axis=1)
    angle = np.arctan2(sin, cos)
    # The corner of f2 not on the edge: below f1's plane means convex.
    e = topo.edges[ok]
    tri2 = faces[f2]
    opposite = tri2.sum(axis=1) - e[:, 0] - e[:, 1]
    height = np.sum((vertices[opposite] - vertices[e[:, 0]]) * n1, axis=1)
    out[ok] = np.where(height > 0, -angle, angle)
    return out


def seams(faces: np.ndarray, weld: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hard edges of a mesh split at normal discontinuities: edges that two faces share once the
    split copies of each vertex are welded (``weld``), but not before.

    Returns ``(edges (k, 2)`` vertex ids on face ``f``'s side, ``f (k,)``, ``g (k,))``.
    """
    faces = np.asarray(faces, np.int64)
    weld = np.asarray(weld, np.int64)
    m = len(faces)
    fe = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    face = np.tile(np.arange(m), 3)
    w = np.sort(weld[fe], axis=1)
    order = np.lexsort((w[:, 1], w[:, 0]))
    ws = w[order]
    change = np.r_[True, (ws[1:] != ws[:-1]).any(axis=1)] if len(ws) else np.zeros(0, bool)
    start = np.flatnonzero(change)
    count = np.diff(np.r_[start, len(ws)])
    pairs = start[count == 2]
    a, b = order[pairs], order[pairs + 1]
    differ = (np.sort(fe[a], axis=1) != np.sort(fe[b], axis=1)).any(axis=1)
    a, b = a[differ], b[differ]
    return fe[a], face[a], face[b]


def signed_angles(vertices: np.ndarray, faces: np.ndarray, edges, f, g) -> np.ndarray:
    """Signed dihedral angle (radians, convex > 0, as :func:`dihedral_angles`) between faces ``f``
    and ``g`` along ``edges`` (ids on ``f``'s side; ``g``'s opposite corner is found by position)."""
    vertices = np.asarray(vertices, np.float64)
    fn = face_normals(vertices, faces)
    n1, n2 = fn[f], fn[g]
    cos = np.sum(n1 * n2, axis=1)
    sin = np.linalg.norm(np.cross(n1, n2), axis=1)
    angle = np.arctan2(sin, cos)
    # g's centroid below f's plane means convex
    centroid = vertices[faces[g]].mean(axis=1)
    height = np.sum((centroid - vertices[edges[:, 0]]) * n1, axis=1)
    return np.where(height > 0, -angle, angle)
