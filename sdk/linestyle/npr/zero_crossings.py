"""Zero sets of piecewise-linear fields on triangle meshes, one straight segment per crossed face.

Every line family here is the zero set of a scalar field sampled at the vertices (``ndotv`` for
contours, ``kr`` for suggestive contours, ``∂k1/∂d1`` for ridges and valleys, ``Dt1 q1`` for apparent
ridges), restricted by per-face tests. Linear interpolation inside a face makes the zero set one
straight segment in every face whose corners do not all have the same sign, with its ends on the two
edges whose ends differ in sign — the construction of DeCarlo et al. 2003 §4 and Ohtake et al. 2004 §3.

The field is given *per corner* ``(m, 3)`` rather than per vertex so that families built on unsigned
directions (ridges: d1, apparent ridges: t1) can orient the direction per face and negate the
derivative at the corners that disagree with the face's first corner before interpolating
(:func:`orient_corners`); without that, the arbitrary sign of d1 makes zero crossings everywhere.

A crossing point is identified by the mesh edge it lies on (``edge`` ids from
:func:`linestyle.mesh.edge_topology`), which is how :mod:`linestyle.npr.chain` joins the segments of
neighbouring faces: both faces interpolate the same two values (up to a common sign) along a shared
edge, so they find the same point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Segments",
    "any3",
    "corner_values",
    "face_gradients",
    "find_segments",
    "max3",
    "orient_corners",
    "rotate",
]


@dataclass(frozen=True, eq=False)
class Segments:
    """The zero-crossing segments of a field, one per crossed face.

    Attributes
    ----------
    face : (s,) int64
        The face each segment lies in.
    corner : (s,) int64
        The face corner (0..2) whose sign differs from the other two; both ends of the segment lie
        on the edges from this corner.
    other : (s, 2) int64
        The far corner of the edge of each end: end ``i`` lies on the edge from ``corner`` to
        ``other[:, i]``.
    t : (s, 2) float64
        Where on that edge, from ``corner`` (0) to ``other`` (1).
    edge : (s, 2) int64
        Global edge id of each end (the chaining nodes).
    """

    face: np.ndarray
    corner: np.ndarray
    other: np.ndarray
    t: np.ndarray
    edge: np.ndarray

    def __len__(self) -> int:
        return len(self.face)

    def interpolate(self, values: np.ndarray) -> np.ndarray:
        """Values of a per-corner field ``(m, 3[, k])`` at both ends: ``(s, 2[, k])``."""
        base = values[self.face, self.corner]
        far = values[self.face[:, None], self.other]
        t = self.t if values.ndim == 2 else self.t[..., None]
        return (1.0 - t) * base[:, None] + t * far

    def points(self, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """3D positions of both ends, ``(s, 2, 3)``."""
        tri = faces[self.face]
        base = vertices[tri[np.arange(len(tri)), self.corner]]
        far = vertices[np.take_along_axis(tri, self.other, axis=1)]
        return base[:, None] + self.t[..., None] * (far - base[:, None])

    def subset(self, keep: np.ndarray) -> Segments:
        return Segments(
            self.face[keep], self.corner[keep], self.other[keep], self.t[keep], self.edge[keep]
        )


def rotate(vectors: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``vectors (..., 3) @ matrix.T`` without BLAS (whose threads stall tiny products on a busy
    machine)."""
    v = np.asarray(vectors, np.float64)
    m = np.asarray(matrix, np.float64)[:3, :3]
    return v[..., 0:1] * m[:, 0] + v[..., 1:2] * m[:, 1] + v[..., 2:3] * m[:, 2]


def max3(a: np.ndarray) -> np.ndarray:
    """Row maximum of an ``(m, 3)`` array (several times faster than ``a.max(axis=1)``)."""
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def any3(b: np.ndarray) -> np.ndarray:
    """Row ``any`` of an ``(m, 3)`` boolean array."""
    return b[:, 0] | b[:, 1] | b[:, 2]


def corner_values(values: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """A per-vertex field as a per-corner one, ``(m, 3)``."""
    return np.asarray(values)[faces]


def orient_corners(directions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per-corner signs ``(m, 3)`` (±1.0) that orient an unsigned direction field per face.

    Corner 0 keeps its sign; corners 1 and 2 are flipped where their direction points away from
    corner 0's (negative dot product). Multiply a directional derivative along the direction
    (``∂k1/∂d1``, ``Dt1 q1``) by these signs before finding its zero crossings, and the directions
    themselves when testing which side of the crossing is a maximum.
    """
    d = np.asarray(directions, dtype=np.float64)
    x, y, z = (np.ascontiguousarray(d[:, c]) for c in range(3))
    f0 = faces[:, 0]
    x0, y0, z0 = x[f0], y[f0], z[f0]
    signs = np.ones(faces.shape)
    for k in (1, 2):
        fk = faces[:, k]
        dot = x[fk] * x0 + y[fk] * y0 + z[fk] * z0
        signs[:, k] = np.where(dot < 0.0, -1.0, 1.0)
    return signs


def find_segments(
    values: np.ndarray,  # (m, 3) per-corner field
    face_edges: np.ndarray,  # (m, 3) edge id opposite each corner (mesh.EdgeTopology.face_edges)
    mask: np.ndarray | None = None,  # (m,) bool: faces allowed to hold a segment
) -> Segments:
    """The zero-crossing segment of every face where the linear interpolant changes sign.

    A corner is "positive" when its value is > 0 (zero counts as negative), so every face has either
    no crossed edge or exactly two, and the crossing parameter ``t = v_a / (v_a − v_b)`` is always
    well defined.
    """
    values = np.asarray(values, dtype=np.float64)
    positive = values > 0.0
    # the corner whose sign differs from both others (if any)
    odd0 = (positive[:, 0] != positive[:, 1]) & (positive[:, 0] != positive[:, 2])
    odd1 = (positive[:, 1] != positive[:, 0]) & (positive[:, 1] != positive[:, 2])
    odd2 = (positive[:, 2] != positive[:, 0]) & (positive[:, 2] != positive[:, 1])
    crossed = odd0 | odd1 | odd2
    if mask is not None:
        crossed &= mask
    face = np.flatnonzero(crossed)
    corner = np.where(odd0[face], 0, np.where(odd1[face], 1, 2)).astype(np.int64)
    other = np.stack([(corner + 1) % 3, (corner + 2) % 3], axis=1)
    v_odd = values[face, corner]
    v_other = values[face[:, None], other]
    t = v_odd[:, None] / (v_odd[:, None] - v_other)
    # the end towards corner c+1 lies on the edge opposite corner c+2, and vice versa
    edge = np.stack(
        [face_edges[face, (corner + 2) % 3], face_edges[face, (corner + 1) % 3]], axis=1
    )
    return Segments(face=face, corner=corner, other=other, t=t, edge=edge)


def face_gradients(
    vertices: np.ndarray, faces: np.ndarray, values: np.ndarray, which: np.ndarray | None = None
) -> np.ndarray:
    """Gradient of the linear interpolant of per-corner ``values (m, 3)`` in each face, ``(k, 3)``.

    ``∇f = n̂ × Σ_k f_k e_k / (2A)`` with ``e_k`` the edge opposite corner k (from corner k+1 to
    k+2); zero for degenerate faces. ``which`` restricts the computation to some faces.
    """
    if which is not None:
        faces = faces[which]
        values = values[which]
    p = vertices[faces]  # (k, 3, 3)
    e = p[:, [2, 0, 1]] - p[:, [1, 2, 0]]  # edge k opposite corner k
    n = np.cross(e[:, 1], e[:, 2])  # length 2A, outward
    n2 = np.einsum("ij,ij->i", n, n)
    s = np.einsum("ik,ikj->ij", values, e)
    inv = np.where(n2 > 0, 1.0 / np.where(n2 > 0, n2, 1.0), 0.0)
    return np.cross(n, s) * inv[:, None]
