"""Catmull–Clark subdivision of a USD polygon cage, as sparse matrices built once per topology.

What a USD renderer draws for a ``subdivisionScheme = "catmullClark"`` mesh (USD's default) is the
limit surface; :func:`catmull_clark` refines the cage ``levels`` times and projects the last level's
vertices onto the limit, honouring ``interpolateBoundary`` (``edgeAndCorner``, the default: boundary
edges sharp and corners of a single face pinned; ``edgeOnly``: boundary edges sharp), semi-sharp
creases (``creaseIndices`` / ``creaseLengths`` / ``creaseSharpnesses``, decremented by one per level)
and corners (``cornerIndices`` / ``cornerSharpnesses``). Rules: DeRose, Kass, Truong 1998 (face,
edge and vertex points; crease and corner rules; sharpness blended below 1) and the limit masks of
Halstead, Kass, DeRose 1993 (smooth: (n²v + 4Σe + Σd) / n(n+5); crease: (e₀ + 4v + e₁) / 6).

>>> from linestyle.subdiv import catmull_clark                                  # doctest: +SKIP
>>> sub = catmull_clark(counts, indices, n_points, levels=2)                     # doctest: +SKIP
>>> limit_points = sub.matrix @ points; triangles = sub.triangles                # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["INFINITE", "Subdivision", "Tags", "catmull_clark", "limit_error", "tags_of"]

INFINITE = 10.0  # USD: a sharpness of 10 or more is infinitely sharp


@dataclass(frozen=True)
class Tags:
    """Sharpness tags of a cage: per-edge creases and per-vertex corners (point ids)."""

    crease_edges: np.ndarray  # (k, 2) int64
    crease_sharpness: np.ndarray  # (k,) float64
    corner_vertices: np.ndarray  # (c,) int64
    corner_sharpness: np.ndarray  # (c,) float64
    boundary: str = "edgeAndCorner"  # interpolateBoundary

    @classmethod
    def none(cls) -> Tags:
        z = np.zeros(0)
        return cls(np.zeros((0, 2), np.int64), z, np.zeros(0, np.int64), z)


@dataclass(frozen=True, eq=False)
class Subdivision:
    """``matrix`` (n_out × n_points, sparse): limit points = matrix @ cage points; ``quads`` (q, 4)
    and ``triangles`` (2q, 3) of the refined mesh, counter-clockwise like the cage."""

    matrix: sp.csr_matrix
    quads: np.ndarray
    triangles: np.ndarray
    levels: int


def tags_of(mesh, t=None) -> Tags:
    """The subdivision tags of a ``UsdGeom.Mesh`` at time ``t``."""
    from pxr import Usd

    t = Usd.TimeCode.Default() if t is None else t
    idx = np.asarray(mesh.GetCreaseIndicesAttr().Get(t) or [], np.int64)
    lengths = np.asarray(mesh.GetCreaseLengthsAttr().Get(t) or [], np.int64)
    sharp = np.asarray(mesh.GetCreaseSharpnessesAttr().Get(t) or [], np.float64)
    edges, values = [], []
    k = 0
    n_edges_total = int(np.sum(np.maximum(lengths - 1, 0)))
    per_edge = len(sharp) == n_edges_total and len(sharp) != len(lengths)
    e = 0
    for i, n in enumerate(lengths):
        chain = idx[k : k + n]
        k += n
        for j in range(len(chain) - 1):
            edges.append((chain[j], chain[j + 1]))
            if per_edge:
                values.append(sharp[e] if e < len(sharp) else 0.0)
            else:
                values.append(sharp[i] if i < len(sharp) else 0.0)
            e += 1
    corners = np.asarray(mesh.GetCornerIndicesAttr().Get(t) or [], np.int64)
    corner_sharp = np.asarray(mesh.GetCornerSharpnessesAttr().Get(t) or [], np.float64)
    if len(corner_sharp) != len(corners):
        corner_sharp = np.full(len(corners), corner_sharp[0] if len(corner_sharp) else INFINITE)
    boundary = str(mesh.GetInterpolateBoundaryAttr().Get(t) or "edgeAndCorner")
    return Tags(
        np.asarray(edges, np.int64).reshape(-1, 2),
        np.asarray(values, np.float64),
        corners,
        corner_sharp,
        boundary,
    )


def _as_sharp(values: np.ndarray) -> np.ndarray:
    return np.where(values >= INFINITE, np.inf, values)


class _Cage:
    """Edges, incidence and sharpness of one level's polygons."""

    def __init__(self, counts, indices, n_vertices, edge_sharp_of, corner_sharp, boundary):
        self.counts = counts = np.asarray(counts, np.int64)
        self.indices = indices = np.asarray(indices, np.int64)
        self.n = n_vertices
        self.F = len(counts)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self.poly = poly = np.repeat(np.arange(self.F), counts)
        local = np.arange(len(indices)) - starts[poly]
        self.next = starts[poly] + (local + 1) % counts[poly]
        self.prev = starts[poly] + (local - 1) % counts[poly]
        a, b = indices, indices[self.next]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        codes, self.he_edge, edge_faces = np.unique(
            lo * np.int64(max(n_vertices, 1)) + hi, return_inverse=True, return_counts=True
        )
        self.edges = np.stack(np.divmod(codes, np.int64(max(n_vertices, 1))), 1)
        self.he_edge = self.he_edge.ravel()
        self.E = len(self.edges)
        sharp = np.asarray(edge_sharp_of(self.edges), np.float64)
        # boundary and non-manifold edges are infinitely sharp (interpolateBoundary != none)
        sharp = np.where(edge_faces != 2, np.inf, sharp)
        self.edge_faces = edge_faces
        self.sharp = sharp
        # vertex valence, incident sharp edges, faces
        ends = np.concatenate([self.edges[:, 0], self.edges[:, 1]])
        self.valence = np.bincount(ends, minlength=self.n)
        sharp2 = np.concatenate([sharp, sharp])
        is_sharp = sharp2 > 0
        self.n_sharp = np.bincount(ends[is_sharp], minlength=self.n)
        finite = np.where(np.isfinite(sharp2), sharp2, INFINITE)
        total = np.bincount(
            ends[is_sharp], weights=np.minimum(finite[is_sharp], INFINITE), minlength=self.n
        )
        self.vertex_sharp = np.where(self.n_sharp > 0, total / np.maximum(self.n_sharp, 1), 0.0)
        self.n_faces = np.bincount(indices, minlength=self.n)
        corner = np.asarray(corner_sharp, np.float64).copy()
        if boundary == "edgeAndCorner":
            # a boundary vertex on a single face is a corner
            on_boundary = (
                np.bincount(ends[np.concatenate([edge_faces, edge_faces]) == 1], minlength=self.n)
                > 0
            )
            corner = np.where(on_boundary & (self.n_faces == 1), np.inf, corner)
        self.corner = corner

    def face_matrix(self) -> sp.csr_matrix:
        w = 1.0 / self.counts[self.poly]
        return sp.csr_matrix((w, (self.poly, self.indices)), shape=(self.F, self.n))

    def vertex_rules(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per vertex: smooth (<2 sharp edges), crease (exactly 2), corner (>2 or a corner tag)."""
        corner = (self.n_sharp > 2) | (self.corner > 0)
        crease = (self.n_sharp == 2) & ~corner
        smooth = ~corner & ~crease
        return smooth, crease, corner


def _step(cage: _Cage):
    """One Catmull–Clark level: (S (n_new × n), new counts, new indices, new edge-sharpness lookup,
    new corner sharpness)."""
    n, E, F = cage.n, cage.E, cage.F
    Fm = cage.face_matrix()
    e0, e1 = cage.edges[:, 0], cage.edges[:, 1]
    # edge points
    half = sp.csr_matrix(
        (np.full(2 * E, 0.5), (np.r_[np.arange(E), np.arange(E)], np.r_[e0, e1])), shape=(E, n)
    )
    he = np.arange(len(cage.indices))
    edge_face = sp.csr_matrix((np.ones(len(he)), (cage.he_edge, cage.poly)), shape=(E, F))
    counts_e = np.asarray(edge_face.sum(axis=1)).ravel()
    avg_face = sp.diags(1.0 / np.maximum(counts_e, 1)) @ edge_face @ Fm
    smooth_edge = 0.5 * half + 0.5 * avg_face
    s = np.clip(np.where(np.isfinite(cage.sharp), cage.sharp, 1.0), 0.0, 1.0)
    edge_rows = sp.diags(1.0 - s) @ smooth_edge + sp.diags(s) @ half
    # vertex points
    smooth, crease, corner = cage.vertex_rules()
    valence = np.maximum(cage.valence, 1).astype(np.float64)
    nf = np.maximum(cage.n_faces, 1).astype(np.float64)
    vert_face = sp.csr_matrix((np.ones(len(cage.indices)), (cage.indices, cage.poly)), shape=(n, F))
    Q = sp.diags(1.0 / nf) @ vert_face @ Fm
    # R: mean of incident edge midpoints
    vert_edge = sp.csr_matrix(
        (np.ones(2 * E), (np.r_[e0, e1], np.r_[np.arange(E), np.arange(E)])), shape=(n, E)
    )
    R = sp.diags(1.0 / valence) @ vert_edge @ half
    eye = sp.identity(n, format="csr")
    smooth_v = sp.diags(1.0 / valence) @ (Q + 2.0 * R) + sp.diags((valence - 3.0) / valence) @ eye
    # crease rule: (e_a + 6 v + e_b) / 8 over the two sharp edges
    sharp_e = cage.sharp > 0
    rows = np.r_[e0[sharp_e], e1[sharp_e]]
    cols = np.r_[e1[sharp_e], e0[sharp_e]]
    crease_nb = sp.csr_matrix((np.full(len(rows), 1.0 / 8.0), (rows, cols)), shape=(n, n))
    crease_v = crease_nb + 0.75 * eye
    # blend: sharp rule weight = vertex sharpness clipped to [0, 1] (1 for infinitely sharp edges)
    vs = np.clip(cage.vertex_sharp, 0.0, 1.0)
    cs = np.clip(np.where(np.isfinite(cage.corner), cage.corner, 1.0), 0.0, 1.0)
    w_smooth = np.where(smooth, 1.0, np.where(crease, 1.0 - vs, 0.0))
    w_crease = np.where(crease, vs, 0.0)
    w_corner = np.where(corner, 1.0, 0.0)
    # a semi-sharp corner tag blends the corner rule over whatever the edges ask for
    tagged = corner & (cage.n_sharp <= 2) & (cage.corner > 0)
    edge_rule_smooth = np.where(cage.n_sharp == 2, 1.0 - vs, 1.0)
    edge_rule_crease = np.where(cage.n_sharp == 2, vs, 0.0)
    w_smooth = np.where(tagged, (1 - cs) * edge_rule_smooth, w_smooth)
    w_crease = np.where(tagged, (1 - cs) * edge_rule_crease, w_crease)
    w_corner = np.where(tagged, cs, w_corner)
    vert_rows = (
        sp.diags(w_smooth) @ smooth_v + sp.diags(w_crease) @ crease_v + sp.diags(w_corner) @ eye
    )
    S = sp.vstack([vert_rows, edge_rows, Fm]).tocsr()
    # new quads: (v_i, edge(i, i+1), face, edge(i-1, i))
    c = np.arange(len(cage.indices))
    quads = np.stack(
        [
            cage.indices[c],
            n + cage.he_edge[c],
            n + E + cage.poly[c],
            n + cage.he_edge[cage.prev[c]],
        ],
        1,
    )
    # child sharpness: each old edge's halves keep sharpness − 1; new edges are smooth
    child = np.maximum(cage.sharp - 1.0, 0.0)
    keys = np.concatenate(
        [np.stack([e0, n + np.arange(E)], 1), np.stack([e1, n + np.arange(E)], 1)]
    )
    vals = np.concatenate([child, child])
    keep = vals > 0
    table = {(int(a), int(b)): float(v) for (a, b), v in zip(keys[keep], vals[keep], strict=True)}

    def lookup(edges):
        return (
            np.array([table.get((int(a), int(b)), 0.0) for a, b in edges])
            if table
            else np.zeros(len(edges))
        )

    n_new = n + E + F
    corner_new = np.zeros(n_new)
    corner_new[:n] = np.maximum(cage.corner - 1.0, 0.0)
    return S, np.full(len(quads), 4, np.int64), quads.ravel(), lookup, corner_new


def _limit(cage: _Cage) -> sp.csr_matrix:
    """Limit-position masks of a quad mesh's vertices."""
    n = cage.n
    smooth, crease, corner = cage.vertex_rules()
    # tagged semi-sharp leftovers count as sharp at the limit
    q = cage.indices.reshape(-1, 4)
    valence = np.maximum(cage.valence, 1).astype(np.float64)
    e0, e1 = cage.edges[:, 0], cage.edges[:, 1]
    edge_nb = sp.csr_matrix((np.ones(2 * len(e0)), (np.r_[e0, e1], np.r_[e1, e0])), shape=(n, n))
    # diagonal (opposite) vertex in each incident quad
    rows = q.ravel()
    cols = q[:, [2, 3, 0, 1]].ravel()
    diag_nb = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    denom = valence * (valence + 5.0)
    smooth_m = (
        sp.diags(valence * valence / denom)
        + sp.diags(4.0 / denom) @ edge_nb
        + sp.diags(1.0 / denom) @ diag_nb
    )
    sharp_e = cage.sharp > 0
    crows = np.r_[e0[sharp_e], e1[sharp_e]]
    ccols = np.r_[e1[sharp_e], e0[sharp_e]]
    crease_m = sp.csr_matrix(
        (np.full(len(crows), 1.0 / 6.0), (crows, ccols)), shape=(n, n)
    ) + sp.diags(np.full(n, 4.0 / 6.0))
    eye = sp.identity(n, format="csr")
    w_s, w_c, w_k = smooth.astype(float), crease.astype(float), corner.astype(float)
    return (sp.diags(w_s) @ smooth_m + sp.diags(w_c) @ crease_m + sp.diags(w_k) @ eye).tocsr()


def _edge_lookup(tags: Tags, n_points: int):
    if not len(tags.crease_edges):
        return lambda edges: np.zeros(len(edges))
    key = np.sort(tags.crease_edges, axis=1)
    table = {}
    for (a, b), v in zip(key, _as_sharp(tags.crease_sharpness), strict=True):
        table[(int(a), int(b))] = max(float(v), table.get((int(a), int(b)), 0.0))

    def lookup(edges):
        return np.array([table.get((int(a), int(b)), 0.0) for a, b in edges])

    return lookup


def catmull_clark(
    counts, indices, n_points: int, levels: int, tags: Tags | None = None
) -> Subdivision:
    """``levels`` Catmull–Clark steps of the cage and the projection onto the limit surface."""
    tags = tags or Tags.none()
    counts = np.asarray(counts, np.int64)
    indices = np.asarray(indices, np.int64)
    valid = counts >= 3
    if not valid.all():  # degenerate faces: drop them
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        keep = np.repeat(valid, counts)
        counts, indices = counts[valid], indices[keep]
        _ = starts
    corner = np.zeros(n_points)
    if len(tags.corner_vertices):
        np.maximum.at(corner, tags.corner_vertices, _as_sharp(tags.corner_sharpness))
    boundary = tags.boundary
    lookup = _edge_lookup(tags, n_points)
    total = sp.identity(n_points, format="csr")
    n = n_points
    for _ in range(max(0, int(levels))):
        cage = _Cage(counts, indices, n, lookup, corner, boundary)
        S, counts, indices, lookup, corner = _step(cage)
        total = (S @ total).tocsr()
        n = S.shape[0]
    if levels > 0:
        cage = _Cage(counts, indices, n, lookup, corner, boundary)
        total = (_limit(cage) @ total).tocsr()
        quads = indices.reshape(-1, 4)
        tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
        # keep each quad's two triangles together (face order follows the quads)
        tris = tris.reshape(2, -1, 3).transpose(1, 0, 2).reshape(-1, 3)
    else:
        quads = np.zeros((0, 4), np.int64)
        from .stage import _triangulate

        tris = _triangulate(counts, indices)
    return Subdivision(total, quads, tris, int(levels))


def limit_error(counts, indices, points, levels: int, tags: Tags | None = None) -> float:
    """How far the refined mesh at ``levels`` lies from the limit surface, as a fraction of the
    cage's bounding radius: the largest distance between a refined edge's midpoint and the limit
    point of the next level's edge point on it (0 for a flat cage)."""
    points = np.asarray(points, np.float64)
    radius = 0.5 * float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) or 1.0
    here = catmull_clark(counts, indices, len(points), levels, tags)
    nxt = catmull_clark(counts, indices, len(points), levels + 1, tags)
    p_here = here.matrix @ points
    p_next = nxt.matrix @ points
    if levels == 0:
        c = np.asarray(counts, np.int64)
        idx = np.asarray(indices, np.int64)
    else:
        c = np.full(len(here.quads), 4, np.int64)
        idx = here.quads.ravel()
    cage = _Cage(
        c, idx, len(p_here), lambda e: np.zeros(len(e)), np.zeros(len(p_here)), "edgeAndCorner"
    )
    mid = 0.5 * (p_here[cage.edges[:, 0]] + p_here[cage.edges[:, 1]])
    edge_points = p_next[len(p_here) : len(p_here) + cage.E]
    return float(np.linalg.norm(mid - edge_points, axis=1).max()) / radius
