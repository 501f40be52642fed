"""USD stage → :class:`Sequence` of :class:`Frame` s: world-space triangle meshes and a camera per time code.

The reader handles what real shots contain: time-sampled ``points``, UsdSkel characters (blend shapes
with inbetweens applied with ``BlendShapeQuery``, then skinned with ``UsdSkel.Cache`` /
``SkinningQuery.ComputeSkinnedPoints``), animated xforms, several meshes merged into
one triangle mesh per frame (per-mesh face ranges kept), quads and n-gons (fan-triangulated),
``PointInstancer`` instances (nested, masked), ``orientation = leftHanded`` and mirroring transforms (winding flipped so normals point outward), Y-up
and Z-up stages, instance proxies, invisible prims and non-render purposes (skipped), and Catmull-Clark
cages (flagged; optional Loop subdivision after triangulation).

Gf matrices are row-vector; everything here is column-vector: the transpose happens once, in this
module, at the USD boundary.
"""

from __future__ import annotations

import logging
import math
import os
from collections import OrderedDict
from collections.abc import Sequence as _SequenceABC
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _usd
from .errors import StageError, usd_reason

log = logging.getLogger(__name__)

__all__ = ["Camera", "Frame", "MeshRange", "RigidMotion", "Sequence", "TimeCodes", "open_stage"]

#: the most frames a shot may have (11.5 hours at 24 fps); a larger range is a typo in the stage
MAX_TIME_CODES = 1_000_000


# --------------------------------------------------------------------------------------------------
# Plain data
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole (or orthographic) camera at one time code.

    ``camera_to_world`` is (4,4) column-vector; the camera looks down its −Z axis with +Y up (USD and
    OpenGL convention). Apertures and focal length are in the stage's lens units (mm by convention);
    only their ratios matter for projection.
    """

    camera_to_world: np.ndarray
    focal_length: float = 50.0
    horizontal_aperture: float = 36.0
    vertical_aperture: float = 24.0
    horizontal_aperture_offset: float = 0.0
    vertical_aperture_offset: float = 0.0
    clipping_range: tuple[float, float] = (0.1, 1000.0)
    orthographic: bool = False
    path: str | None = None  # prim path, None for the automatic camera

    @property
    def world_to_camera(self) -> np.ndarray:
        return _rigid_inverse(self.camera_to_world)

    @property
    def position(self) -> np.ndarray:
        return self.camera_to_world[:3, 3].copy()

    @property
    def forward(self) -> np.ndarray:
        """Unit viewing direction in world space."""
        f = -self.camera_to_world[:3, 2]
        return f / np.linalg.norm(f)

    def window(self, size: tuple[int, int]) -> tuple[float, float, float, float]:
        """The image window (left, right, bottom, top) on the plane at distance 1 (perspective) or in
        scene units (orthographic), conformed to ``size = (width, height)`` by fitting (never stretching):
        the aperture is enlarged along one axis so that the whole authored aperture stays visible."""
        width, height = size
        aspect = width / height
        hap, vap = self.horizontal_aperture, self.vertical_aperture
        # CameraUtil.ConformWindow(..., CameraUtil.Fit, aspect): grow the aperture that is too small.
        if hap / vap > aspect:
            vap = hap / aspect
        else:
            hap = vap * aspect
        if self.orthographic:
            # USD stores orthographic apertures in tenths of a scene unit.
            scale = 0.1
        else:
            scale = 1.0 / self.focal_length
        cx = self.horizontal_aperture_offset * scale
        cy = self.vertical_aperture_offset * scale
        half_w, half_h = 0.5 * hap * scale, 0.5 * vap * scale
        return (cx - half_w, cx + half_w, cy - half_h, cy + half_h)

    def projection(self, size: tuple[int, int]) -> np.ndarray:
        """(4,4) OpenGL clip-space projection for an image of ``size = (width, height)``."""
        left, right, bottom, top = self.window(size)
        near, far = self.clipping_range
        proj = np.zeros((4, 4))
        if self.orthographic:
            proj[0, 0] = 2.0 / (right - left)
            proj[1, 1] = 2.0 / (top - bottom)
            proj[0, 3] = -(right + left) / (right - left)
            proj[1, 3] = -(top + bottom) / (top - bottom)
            proj[2, 2] = -2.0 / (far - near)
            proj[2, 3] = -(far + near) / (far - near)
            proj[3, 3] = 1.0
        else:
            proj[0, 0] = 2.0 / (right - left)
            proj[1, 1] = 2.0 / (top - bottom)
            proj[0, 2] = (right + left) / (right - left)
            proj[1, 2] = (top + bottom) / (top - bottom)
            proj[2, 2] = -(far + near) / (far - near)
            proj[2, 3] = -2.0 * far * near / (far - near)
            proj[3, 2] = -1.0
        return proj

    def project(self, points: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Project world points to pixels.

        Returns ``xy (n,2)`` — x right, y down, the centre of pixel (row i, column j) at (j+0.5, i+0.5)
        — and ``depth (n,)``, the positive distance along the viewing axis.
        """
        width, height = size
        points = np.asarray(points, dtype=np.float64)
        view = self.world_to_camera
        cam = points @ view[:3, :3].T + view[:3, 3]
        depth = -cam[:, 2]
        left, right, bottom, top = self.window(size)
        if self.orthographic:
            sx, sy = cam[:, 0], cam[:, 1]
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                safe = np.where(np.abs(depth) > 1e-12, depth, 1e-12)
                sx, sy = cam[:, 0] / safe, cam[:, 1] / safe
        xy = np.empty((len(points), 2))
        xy[:, 0] = (sx - left) / (right - left) * width
        xy[:, 1] = (top - sy) / (top - bottom) * height
        return xy, depth

    def view_vectors(self, points: np.ndarray) -> np.ndarray:
        """Unit vectors from each point towards the eye (constant for an orthographic camera)."""
        points = np.asarray(points, dtype=np.float64)
        if self.orthographic:
            return np.broadcast_to(-self.forward, points.shape).copy()
        v = self.position - points
        norm = np.sqrt(np.einsum("ij,ij->i", v, v))
        return v / np.maximum(norm, 1e-300)[:, None]

    def rays(self, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Rays through pixel centres, row-major: ``origins (H*W,3)``, unit ``directions (H*W,3)``."""
        width, height = size
        left, right, bottom, top = self.window(size)
        xs = left + (np.arange(width) + 0.5) / width * (right - left)
        ys = top - (np.arange(height) + 0.5) / height * (top - bottom)
        gx, gy = np.meshgrid(xs, ys)
        rot = self.camera_to_world[:3, :3]
        if self.orthographic:
            local = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
            origins = local @ rot.T + self.position
            directions = np.broadcast_to(self.forward, origins.shape).copy()
            return origins, directions
        local = np.stack([gx.ravel(), gy.ravel(), -np.ones(gx.size)], axis=1)
        directions = local @ rot.T
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        origins = np.broadcast_to(self.position, directions.shape).copy()
        return origins, directions


@dataclass(frozen=True)
class MeshRange:
    """Where one source mesh lives inside a frame's merged triangle mesh."""

    path: str
    face_start: int
    face_stop: int
    vertex_start: int
    vertex_stop: int


@dataclass(frozen=True, eq=False)
class RigidMotion:
    """The frame is a rigid motion of a rest pose: ``vertices == rest_vertices @ R.T + t``.

    ``matrix`` is (4,4) column-vector [R t; 0 1]; ``key`` is identical for every frame that shares the
    same rest pose, so per-rest-pose results (curvature) can be computed once and transformed.
    """

    key: tuple
    rest_vertices: np.ndarray
    matrix: np.ndarray


@dataclass(frozen=True, eq=False)
class Frame:
    """One time code of a shot: a merged world-space triangle mesh and the camera."""

    time: float
    vertices: np.ndarray  # (n,3) float64, world space
    faces: np.ndarray  # (m,3) int64, counter-clockwise seen from outside
    camera: Camera
    meshes: tuple[MeshRange, ...]
    topology_key: tuple
    rigid: RigidMotion | None = None
    #: (n,3) world-space authored normals (``primvars:normals`` / ``normals``), NaN rows for meshes
    #: without them (and skinned ones); None when no mesh has any
    normals: np.ndarray | None = None
    #: (n,) the welded vertex each vertex was split from at an authored normal discontinuity (hard
    #: edge), in a numbering shared by the split copies; None when nothing was split
    weld: np.ndarray | None = None

    @property
    def vertex_count(self) -> int:
        return len(self.vertices)

    @property
    def face_count(self) -> int:
        return len(self.faces)


# --------------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------------


@dataclass
class _MeshSource:
    """Everything about one mesh prim that does not change between frames."""

    path: str
    prim: object
    skinning: object | None  # (UsdSkel.SkinningQuery, UsdSkel.SkeletonQuery, skeleton prim,
    #                           _BlendShapes or None) or None
    points_animated: bool
    topology_animated: bool
    left_handed: bool
    catmull_clark: bool
    scheme: str = "catmullClark"
    topology: tuple | None = None  # cached (tris, n_points, key, split, refine) when static
    levels: int = 0  # refinement levels applied (subdivision)


class _BlendShapes:
    """UsdSkel blend shapes (with inbetweens) of one skinned mesh, applied before skinning.

    The weights come from the skeleton's animation (``blendShapeWeights``), are remapped to the
    mesh's ``skel:blendShapes`` order, and split into sub-shape weights (inbetweens interpolated, as
    ``UsdSkel.BlendShapeQuery`` defines them); point indices and offsets are read once.
    """

    def __init__(self, query, anim_query, blend_query, mapper):
        self.anim_query = anim_query
        self.blend_query = blend_query
        self.mapper = mapper
        self.point_indices = blend_query.ComputeBlendShapePointIndices()
        self.offsets = blend_query.ComputeSubShapePointOffsets()
        self.names = [str(n) for n in (query.GetBlendShapeOrder() or [])]

    @classmethod
    def of(cls, query, skel_query, path) -> _BlendShapes | None:
        from pxr import UsdSkel

        if not query.HasBlendShapes():
            return None
        anim_query = skel_query.GetAnimQuery()
        if not anim_query or not anim_query.GetBlendShapeOrder():
            return None  # no animation drives the shapes: the rest points are what is shown
        blend_query = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(query.GetPrim()))
        if blend_query.GetNumBlendShapes() == 0:
            return None
        return cls(query, anim_query, blend_query, query.GetBlendShapeMapper())

    def apply(self, points, t: float, stage_path, mesh_path: str) -> None:
        """Deform ``points`` (a Vt.Vec3fArray, in place) by the shapes' weights at ``t``."""
        weights = self.anim_query.ComputeBlendShapeWeights(t)
        if weights is None or len(weights) == 0:
            return
        if self.mapper is not None and not self.mapper.IsNull() and not self.mapper.IsIdentity():
            weights = self.mapper.Remap(weights)
        sub_weights, shape_indices, sub_indices = self.blend_query.ComputeSubShapeWeights(weights)
        ok = self.blend_query.ComputeDeformedPoints(
            sub_weights, shape_indices, sub_indices, self.point_indices, self.offsets, points
        )
        if not ok:
            raise StageError(
                f"{stage_path}: UsdSkel could not apply the blend shapes of {mesh_path} at frame "
                f"{_fmt_time(t)}; check their pointIndices and offsets"
            )


AUTO_TOLERANCE = 0.005  # "auto" subdivision: refined mesh within 0.5 % of the radius of the limit
AUTO_MAX_LEVELS = 3
AUTO_MAX_TRIANGLES = 400_000  # per mesh
HARD_EDGE_DEGREES = 1.0  # corner normals of one vertex further apart than this: a hard edge


def _authored_normals(prim, t: float):
    """``(values (k,3) float64, interpolation)`` of ``primvars:normals`` (which wins) or ``normals``;
    None when neither is authored."""
    from pxr import UsdGeom

    primvar = UsdGeom.PrimvarsAPI(prim).GetPrimvar("normals")
    if primvar and primvar.HasAuthoredValue():
        value = primvar.ComputeFlattened(t)
        interpolation = str(primvar.GetInterpolation())
    else:
        mesh = UsdGeom.Mesh(prim)
        attr = mesh.GetNormalsAttr()
        if not attr or not attr.HasAuthoredValue():
            return None
        value = attr.Get(t)
        interpolation = str(mesh.GetNormalsInterpolation())
    if value is None or len(value) == 0:
        return None
    return np.asarray(value, np.float64).reshape(-1, 3), interpolation


class _NormalSplit:
    """How authored normals map onto a mesh's vertices, and where they split it.

    ``faceVarying`` and ``uniform`` normals that differ at one point (a hard edge, as DCCs write
    flat-shaded or auto-smoothed meshes) split the point into one vertex per smooth fan: corners
    around a point are joined across each manifold edge whose two faces agree there (within
    :data:`HARD_EDGE_DEGREES`). ``vertex``/``varying`` normals never split.
    """

    def __init__(self, point, corner_vertex, expected, gather_matrix, splits):
        self.point = point  # (n_split,) original point of each vertex
        self.corner_vertex = corner_vertex  # (n_corners,) vertex of each face corner
        self.expected = expected  # how many normal values the interpolation needs
        self._gather = gather_matrix  # (n_split, expected) sparse averaging, or an index array
        self.splits = splits  # whether any point was split

    def gather(self, data: np.ndarray) -> np.ndarray:
        if isinstance(self._gather, np.ndarray):
            return data[self._gather]
        return self._gather @ data

    @classmethod
    def of(cls, prim, t, counts, indices, n_points) -> _NormalSplit | None:
        import scipy.sparse as sp

        values = _authored_normals(prim, t)
        if values is None:
            return None
        data, interpolation = values
        n_corners = len(indices)
        if interpolation in ("vertex", "varying"):
            if len(data) != n_points:
                log.warning(
                    "%s: %d normals for %d points; ignored", prim.GetPath(), len(data), n_points
                )
                return None
            return cls(np.arange(n_points), indices, n_points, np.arange(n_points), False)
        if interpolation == "faceVarying":
            expected = n_corners
            corner_normal = data if len(data) == n_corners else None
            corner_source = np.arange(n_corners)
        elif interpolation == "uniform":
            expected = len(counts)
            corner_normal = (
                data[np.repeat(np.arange(len(counts)), counts)]
                if len(data) == len(counts)
                else None
            )
            corner_source = np.repeat(np.arange(len(counts)), counts)
        else:
            return None
        if corner_normal is None or len(indices) != int(np.sum(counts)):
            log.warning(
                "%s: %d %s normals do not fit the mesh; ignored",
                prim.GetPath(),
                len(data),
                interpolation,
            )
            return None
        unit = corner_normal / np.maximum(
            np.linalg.norm(corner_normal, axis=1, keepdims=True), 1e-300
        )
        # half-edges of every polygon: (corner, next corner)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        poly = np.repeat(np.arange(len(counts)), counts)
        local = np.arange(n_corners) - starts[poly]
        nxt = starts[poly] + (local + 1) % np.maximum(counts[poly], 1)
        va, vb = indices, indices[nxt]
        lo, hi = np.minimum(va, vb), np.maximum(va, vb)
        order = np.lexsort((hi, lo))
        lo_s, hi_s = lo[order], hi[order]
        change = np.r_[True, (lo_s[1:] != lo_s[:-1]) | (hi_s[1:] != hi_s[:-1])]
        group_start = np.flatnonzero(change)
        group_count = np.diff(np.r_[group_start, len(lo_s)])
        pairs = group_start[group_count == 2]  # manifold edges: exactly two half-edges
        h1, h2 = order[pairs], order[pairs + 1]
        src, dst = [], []
        cos_tol = np.cos(np.radians(HARD_EDGE_DEGREES))
        for vertex_of in ("lo", "hi"):
            v = lo[h1] if vertex_of == "lo" else hi[h1]
            c1 = np.where(va[h1] == v, h1, nxt[h1])
            c2 = np.where(va[h2] == v, h2, nxt[h2])
            agree = np.einsum("ij,ij->i", unit[c1], unit[c2]) >= cos_tol
            src.append(c1[agree])
            dst.append(c2[agree])
        src, dst = np.concatenate(src), np.concatenate(dst)
        from scipy.sparse.csgraph import connected_components

        graph = sp.coo_matrix(
            (np.ones(len(src), np.int8), (src, dst)), shape=(n_corners, n_corners)
        )
        # corners of one point that no edge joins stay apart; corners are first grouped by point
        _, labels = connected_components(graph, directed=False)
        # number the fans; a point whose corners all joined keeps one vertex
        uniq, corner_vertex = np.unique(labels, return_inverse=True)
        n_split = len(uniq)
        point = np.zeros(n_split, np.int64)
        point[corner_vertex] = indices
        splits = len(np.unique(point)) < n_split  # some point has more than one fan
        if not splits:  # keep the original numbering (and points no face uses)
            corner_vertex = indices
            n_split = n_points
            point = np.arange(n_points)
        rows = corner_vertex
        gather = sp.csr_matrix(
            (np.ones(n_corners), (rows, corner_source)), shape=(n_split, expected)
        )
        return cls(point, corner_vertex, expected, gather, bool(splits))


class TimeCodes(_SequenceABC):
    """The time codes ``start, start + 1, …, start + count - 1`` of a shot, made on demand.

    Behaves like a read-only list of floats (``len``, indexing, slicing, iteration, ``in``,
    equality with a list) without holding one: a stage's range costs nothing to open.
    """

    __slots__ = ("count", "start")

    def __init__(self, start: float, count: int):
        self.start = float(start)
        self.count = int(count)

    def __len__(self) -> int:
        return self.count

    def __getitem__(self, i):
        if isinstance(i, slice):
            r = range(self.count)[i]
            if r.step == 1:
                return TimeCodes(self.start + r.start, len(r))
            return [self.start + k for k in r]
        r = range(self.count)[i]  # IndexError past the end, negative indices from the end
        return self.start + r

    def __iter__(self):
        start = self.start
        for k in range(self.count):
            yield start + k

    def __reversed__(self):
        for k in range(self.count - 1, -1, -1):
            yield self.start + k

    def nearest(self, t: float, tol: float = 1e-6) -> float | None:
        """The time code within ``tol`` of ``t``, else None (arithmetic, not a search)."""
        k = round(float(t) - self.start)
        if 0 <= k < self.count and abs(self.start + k - float(t)) < tol:
            return self.start + k
        return None

    def __contains__(self, t) -> bool:
        try:
            return self.nearest(float(t), 1e-12) is not None
        except (TypeError, ValueError):
            return False

    def index(self, t, *args) -> int:
        code = self.nearest(t, 1e-12)
        if code is None:
            raise ValueError(f"{t} is not a time code")
        return int(round(code - self.start))

    def between(self, lo: float, hi: float) -> TimeCodes:
        """The time codes in ``[lo, hi]`` (1e-6 tolerance)."""
        first = max(0, math.ceil(lo - 1e-6 - self.start))
        last = min(self.count - 1, math.floor(hi + 1e-6 - self.start))
        return TimeCodes(self.start + first, max(0, last - first + 1))

    def __eq__(self, other) -> bool:
        if isinstance(other, TimeCodes):
            return (self.start, self.count) == (other.start, other.count) or (
                self.count == other.count == 0
            )
        if isinstance(other, list | tuple):
            return len(other) == self.count and all(a == b for a, b in zip(self, other))
        return NotImplemented

    __hash__ = None

    def __repr__(self) -> str:
        if not self.count:
            return "TimeCodes([])"
        return f"TimeCodes({_fmt_time(self.start)}..{_fmt_time(self.start + self.count - 1)})"


def _rigid_inverse(matrix: np.ndarray) -> np.ndarray:
    return np.linalg.inv(matrix)


def _gf_to_numpy(matrix) -> np.ndarray:
    """Gf.Matrix4d (row-vector) → (4,4) column-vector numpy."""
    return np.array(matrix, dtype=np.float64).T


def _triangulate(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Fan-triangulate polygons given USD faceVertexCounts / faceVertexIndices (vectorised)."""
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    valid = counts >= 3
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    counts, starts = counts[valid], starts[valid]
    tris_per_face = counts - 2
    total = int(tris_per_face.sum())
    if total == 0:
        return np.zeros((0, 3), np.int64)
    face_of_tri = np.repeat(np.arange(len(counts)), tris_per_face)
    first_tri = np.concatenate([[0], np.cumsum(tris_per_face)[:-1]])
    k = np.arange(total) - first_tri[face_of_tri]  # fan index inside each polygon
    base = starts[face_of_tri]
    tris = np.stack([indices[base], indices[base + k + 1], indices[base + k + 2]], axis=1)
    return tris


def loop_subdivision_matrix(faces: np.ndarray, n_vertices: int):
    """One step of Loop subdivision as a sparse matrix and the new faces.

    Returns ``(S, new_faces)`` where ``new_vertices = S @ vertices``; the matrix depends only on the
    topology, so an animated mesh pays for it once. Boundary edges use the cubic B-spline rules.
    """
    import scipy.sparse as sp

    faces = np.asarray(faces, dtype=np.int64)
    m = len(faces)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    sorted_edges = np.sort(edges, axis=1)
    unique, inverse, counts = np.unique(
        sorted_edges, axis=0, return_inverse=True, return_counts=True
    )
    inverse = inverse.ravel()
    n_edges = len(unique)
    boundary_edge = counts == 1
    # Opposite vertex of each half-edge (for interior edge points 3/8, 3/8, 1/8, 1/8).
    opposite = np.concatenate([faces[:, 2], faces[:, 0], faces[:, 1]])
    rows, cols, vals = [], [], []
    ep = n_vertices + np.arange(n_edges)
    # Edge endpoints.
    w_end = np.where(boundary_edge, 0.5, 3.0 / 8.0)
    rows += [ep, ep]
    cols += [unique[:, 0], unique[:, 1]]
    vals += [w_end, w_end]
    interior_half = ~boundary_edge[inverse]
    rows.append(ep[inverse[interior_half]])
    cols.append(opposite[interior_half])
    vals.append(np.full(interior_half.sum(), 1.0 / 8.0))
    # Vertex points.
    neighbours_i = np.concatenate([unique[:, 0], unique[:, 1]])
    neighbours_j = np.concatenate([unique[:, 1], unique[:, 0]])
    edge_is_boundary = np.concatenate([boundary_edge, boundary_edge])
    valence = np.bincount(neighbours_i, minlength=n_vertices)
    boundary_valence = np.bincount(neighbours_i[edge_is_boundary], minlength=n_vertices)
    on_boundary = boundary_valence > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        beta = np.where(valence > 3, 3.0 / (8.0 * np.maximum(valence, 1)), 3.0 / 16.0)
    self_w = np.where(on_boundary, 0.75, 1.0 - valence * beta)
    self_w = np.where(valence == 0, 1.0, self_w)
    rows.append(np.arange(n_vertices))
    cols.append(np.arange(n_vertices))
    vals.append(self_w)
    interior_pair = ~on_boundary[neighbours_i]
    rows.append(neighbours_i[interior_pair])
    cols.append(neighbours_j[interior_pair])
    vals.append(beta[neighbours_i[interior_pair]])
    boundary_pair = on_boundary[neighbours_i] & edge_is_boundary
    rows.append(neighbours_i[boundary_pair])
    cols.append(neighbours_j[boundary_pair])
    vals.append(np.full(boundary_pair.sum(), 0.125))
    S = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(n_vertices + n_edges, n_vertices),
    )
    e01 = ep[inverse[:m]]
    e12 = ep[inverse[m : 2 * m]]
    e20 = ep[inverse[2 * m :]]
    a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
    new_faces = np.concatenate(
        [
            np.stack([a, e01, e20], 1),
            np.stack([b, e12, e01], 1),
            np.stack([c, e20, e12], 1),
            np.stack([e01, e12, e20], 1),
        ]
    )
    return S, new_faces


class Sequence:
    """The frames of a shot, read lazily from a USD stage and cached.

    Use :func:`open_stage` to make one. ``seq.frame(t)`` (or ``seq[t]``) returns the :class:`Frame`
    at time code ``t``; iteration yields every frame in order; ``seq.cache`` is a dictionary that later
    stages may use for per-sequence data (keys are tuples starting with the module name).
    """

    def __init__(
        self,
        path: Path,
        stage,
        sources: list[_MeshSource],
        time_codes: list[float],
        fps: float,
        up_axis: str,
        camera_path: str | None,
        subdivide: int,
        warnings: list[str],
        frame_cache_size: int = 128,
    ):
        self.path = path
        self.stage = stage
        self._sources = sources
        self._instancers: list[_Instancer] = []  # PointInstancers (set by open_stage)
        self.time_codes = time_codes
        self.fps = fps
        self.up_axis = up_axis
        self.camera_path = camera_path
        #: why ``camera_path`` was taken: "argument", "sidecar", "render settings", "only camera"
        #: or "automatic" (no camera prim: an automatic camera frames the shot)
        self.camera_source = "argument" if camera_path else "automatic"
        #: the stage's metersPerUnit (coordinates stay in stage units; everything downstream is
        #: scale-free, so a centimetre export draws what the metre one draws)
        self.meters_per_unit = 1.0
        self.subdivide = subdivide
        self.warnings = warnings
        self.cache: dict = {}
        self._frames: OrderedDict[float, Frame] = OrderedDict()
        self._frame_cache_size = frame_cache_size
        self._auto_camera: Camera | None = None
        self._rest: dict | None = None

    # -- container protocol -------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.time_codes)

    def __iter__(self):
        for t in self.time_codes:
            yield self.frame(t)

    def __getitem__(self, t: float) -> Frame:
        return self.frame(t)

    def __repr__(self) -> str:
        first, last = (self.time_codes[0], self.time_codes[-1]) if self.time_codes else (None, None)
        return (
            f"Sequence({str(self.path)!r}, frames={len(self)} [{first}..{last}], fps={self.fps}, "
            f"meshes={len(self._sources)}, up={self.up_axis})"
        )

    @property
    def mesh_paths(self) -> list[str]:
        return [s.path for s in self._sources]

    def check_time(self, t: float) -> float:
        """Return ``t`` as a float if it is one of the shot's time codes, else raise StageError."""
        t = float(t)
        if not math.isfinite(t):
            raise StageError(f"{self.path}: frame {t} is not a number; give a frame of the shot")
        code = None
        if isinstance(self.time_codes, TimeCodes):
            code = self.time_codes.nearest(t)
            if code is not None:
                return code
        if (code is None and isinstance(self.time_codes, TimeCodes)) or not any(
            abs(t - tc) < 1e-6 for tc in self.time_codes
        ):
            first, last = self.time_codes[0], self.time_codes[-1]
            raise StageError(
                f"{self.path}: frame {_fmt_time(t)} is outside the shot "
                f"({_fmt_time(first)}..{_fmt_time(last)}); pick a frame in that range"
            )
        return min(self.time_codes, key=lambda tc: abs(tc - t))

    def select(self, frames: str | None = None, step: int = 1) -> list[float]:
        """Time codes matching ``"A:B"`` (inclusive), ``"A"``, or all, every ``step``-th."""
        codes = self.time_codes
        if frames:
            text = str(frames).strip()
            try:
                if ":" in text:
                    a, b = text.split(":", 1)
                    lo = float(a) if a.strip() else codes[0]
                    hi = float(b) if b.strip() else codes[-1]
                else:
                    lo = hi = float(text)
            except ValueError:
                raise StageError(
                    f"{self.path}: frame range {frames!r} is not A:B or A (e.g. 1:48)"
                ) from None
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise StageError(f"{self.path}: frame range {frames!r} must be finite numbers")
            if isinstance(codes, TimeCodes):
                codes = codes.between(lo, hi)
            else:
                codes = [t for t in codes if lo - 1e-6 <= t <= hi + 1e-6]
            if not codes:
                raise StageError(
                    f"{self.path}: frame range {frames!r} holds no frame of the shot "
                    f"({_fmt_time(self.time_codes[0])}..{_fmt_time(self.time_codes[-1])})"
                )
        return list(codes[:: max(1, int(step))])

    # -- frames -------------------------------------------------------------------------------
    def frame(self, t: float) -> Frame:
        t = self.check_time(t)
        cached = self._frames.get(t)
        if cached is not None:
            self._frames.move_to_end(t)
            return cached
        frame = self._read_frame(t)
        self._frames[t] = frame
        if len(self._frames) > self._frame_cache_size:
            self._frames.popitem(last=False)
        return frame

    def camera(self, t: float) -> Camera:
        return self.frame(t).camera

    def _read_frame(self, t: float, strict: bool = True) -> Frame:
        from pxr import UsdGeom

        camera = self._camera(t, strict)
        xform_cache = UsdGeom.XformCache(t)
        verts_list, faces_list, ranges, key_parts = [], [], [], []
        welds, normals_list = [], []
        v_off = f_off = w_off = 0
        for src, matrix, name in self._drawn(t, xform_cache):
            points = self._world_points(src, t, xform_cache, matrix)
            if not np.all(np.isfinite(points)):
                bad = int(np.count_nonzero(~np.all(np.isfinite(points), axis=1)))
                raise StageError(
                    f"{self.path}: {bad} NaN/inf points in {src.path} at frame {_fmt_time(t)}; "
                    "fix the mesh or exclude the frame with --frames"
                )
            tris, n_points, topo_key, flip, split, refine = self._topology(
                src, t, xform_cache, matrix
            )
            if n_points != len(points):
                raise StageError(
                    f"{self.path}: {src.path} has {len(points)} points but its faces index "
                    f"{n_points} at frame {_fmt_time(t)}; the mesh is inconsistent"
                )
            if refine is not None:
                points = refine @ points
            if flip:
                tris = tris[:, [0, 2, 1]]
            if split is not None:
                welds.append(split.point + w_off if split.splits else None)
                if split.splits:
                    points = points[split.point]
                normals_list.append(self._normals(src, t, xform_cache, split, len(points), matrix))
            else:
                welds.append(None)
                normals_list.append(None)
            w_off += n_points
            verts_list.append(points)
            faces_list.append(tris + v_off)
            ranges.append(MeshRange(name, f_off, f_off + len(tris), v_off, v_off + len(points)))
            key_parts.append((name, topo_key, flip))
            v_off += len(points)
            f_off += len(tris)
        if verts_list:
            vertices = np.concatenate(verts_list)
            faces = np.concatenate(faces_list)
        else:
            vertices = np.zeros((0, 3))
            faces = np.zeros((0, 3), np.int64)
        topology_key = tuple(key_parts)
        weld = normals = None
        if any(w is not None for w in welds):
            weld = np.concatenate(
                [
                    w if w is not None else np.arange(len(v)) + r.vertex_start + w_off
                    for w, v, r in zip(welds, verts_list, ranges, strict=True)
                ]
            )
        if any(n is not None for n in normals_list):
            normals = np.concatenate(
                [
                    n if n is not None else np.full((len(v), 3), np.nan)
                    for n, v in zip(normals_list, verts_list, strict=True)
                ]
            )
        rigid = self._rigid_motion(t, xform_cache, vertices, topology_key)
        return Frame(
            time=t,
            vertices=vertices,
            faces=faces,
            camera=camera,
            meshes=tuple(ranges),
            topology_key=topology_key,
            rigid=rigid,
            normals=normals,
            weld=weld,
        )

    def _drawn(self, t: float, xform_cache):
        """``(source, instance local-to-world or None, range name)`` of every mesh drawn at ``t``."""
        from pxr import UsdGeom

        for src in self._sources:
            if UsdGeom.Imageable(src.prim).ComputeVisibility(t) == UsdGeom.Tokens.invisible:
                continue
            yield src, None, src.path
        for instancer in self._instancers:
            yield from instancer.entries(t, xform_cache)

    def _normals(
        self, src, t: float, xform_cache, split, n_vertices: int, matrix=None
    ) -> np.ndarray | None:
        """World-space authored normals per (split) vertex; None for skinned meshes (their normals
        would need skinning: the estimated ones are used)."""
        if src.skinning is not None:
            return None
        values = _authored_normals(src.prim, t)
        if values is None:
            return None
        data, interpolation = values
        if len(data) != split.expected:
            return None
        per_vertex = split.gather(data)
        if matrix is not None:
            mat = np.asarray(matrix).T[:3, :3]
        else:
            mat = _gf_to_numpy(xform_cache.GetLocalToWorldTransform(src.prim))[:3, :3]
        try:
            normal_matrix = np.linalg.inv(mat).T
        except np.linalg.LinAlgError:
            return None
        world = per_vertex @ normal_matrix.T
        norm = np.linalg.norm(world, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            world = np.where(norm > 1e-20, world / norm, np.nan)
        return world if len(world) == n_vertices else None

    def _world_points(self, src: _MeshSource, t: float, xform_cache, matrix=None) -> np.ndarray:
        from pxr import UsdGeom

        mesh = UsdGeom.Mesh(src.prim)
        raw = mesh.GetPointsAttr().Get(t)
        if raw is None:
            return np.zeros((0, 3))
        if matrix is not None:  # an instance of a PointInstancer prototype (row-vector matrix)
            to_world = np.asarray(matrix).T
        elif src.skinning is not None:
            query, skel_query, skel_prim, blend = src.skinning
            if blend is not None:
                blend.apply(raw, t, self.path, src.path)
            xforms = skel_query.ComputeSkinningTransforms(t)
            if not query.ComputeSkinnedPoints(xforms, raw, t):
                raise StageError(
                    f"{self.path}: UsdSkel could not skin {src.path} at frame {_fmt_time(t)}; "
                    "check its joint indices and weights"
                )
            to_world = _gf_to_numpy(xform_cache.GetLocalToWorldTransform(skel_prim))
        else:
            to_world = _gf_to_numpy(xform_cache.GetLocalToWorldTransform(src.prim))
        points = np.asarray(raw, dtype=np.float64).reshape(-1, 3)
        return points @ to_world[:3, :3].T + to_world[:3, 3]

    def _topology(self, src: _MeshSource, t: float, xform_cache, matrix=None):
        """Triangles, point count, a hashable key and whether winding must flip, at time t."""
        from pxr import UsdGeom

        if src.topology is None or src.topology_animated:
            mesh = UsdGeom.Mesh(src.prim)
            counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(t) or [], np.int64)
            indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(t) or [], np.int64)
            raw = mesh.GetPointsAttr().Get(t)
            n_points = 0 if raw is None else len(raw)
            if counts.size and (counts.min() < 0 or int(counts.sum()) != len(indices)):
                raise StageError(
                    f"{self.path}: {src.path} faceVertexCounts add up to {int(counts.sum())} but it "
                    f"has {len(indices)} faceVertexIndices at frame {_fmt_time(t)}; the mesh is "
                    "corrupt — re-export it"
                )
            tris = _triangulate(counts, indices)
            if len(tris) and (tris.min() < 0 or tris.max() >= n_points):
                raise StageError(
                    f"{self.path}: {src.path} has face indices outside its {n_points} points at "
                    f"frame {_fmt_time(t)}; the mesh is corrupt"
                )
            levels = self._levels(src, counts, indices, t)
            refine = split = None
            if levels and src.scheme == "catmullClark":
                from .subdiv import catmull_clark, tags_of

                # a subdivision surface ignores authored normals (USD): no split
                sub = catmull_clark(counts, indices, n_points, levels, tags_of(mesh, t))
                tris, refine = sub.triangles, sub.matrix
            elif levels:  # loop scheme: Loop steps on the triangles
                import scipy.sparse as sp

                refine = sp.identity(n_points, format="csr")
                for _ in range(levels):
                    step, tris = loop_subdivision_matrix(tris, refine.shape[0])
                    refine = (step @ refine).tocsr()
            else:
                split = _NormalSplit.of(src.prim, t, counts, indices, n_points)
                if split is not None and split.splits:
                    tris = _triangulate(counts, split.corner_vertex)
            key = (len(tris), n_points, hash(tris.tobytes()), levels)
            topo = (tris, n_points, key, split, refine)
            src.levels = levels
            if not src.topology_animated:
                src.topology = topo
        else:
            topo = src.topology
        tris, n_points, key, split, refine = topo
        # Winding: leftHanded meshes list their vertices clockwise; a mirroring transform flips again.
        if matrix is not None:
            mat = np.asarray(matrix).T
        elif src.skinning is not None:
            mat = _gf_to_numpy(xform_cache.GetLocalToWorldTransform(src.skinning[2]))
        else:
            mat = _gf_to_numpy(xform_cache.GetLocalToWorldTransform(src.prim))
        mirrored = np.linalg.det(mat[:3, :3]) < 0
        flip = bool(src.left_handed) != bool(mirrored)
        return tris, n_points, key, flip, split, refine

    def _levels(self, src: _MeshSource, counts, indices, t: float) -> int:
        """Refinement levels of one mesh: ``subdivide`` for catmullClark and loop meshes, none for
        bilinear/none ones; "auto" refines catmullClark cages until the refined mesh lies within
        :data:`AUTO_TOLERANCE` of the limit surface (at most :data:`AUTO_MAX_LEVELS`, and within
        :data:`AUTO_MAX_TRIANGLES` per mesh)."""
        if src.scheme not in ("catmullClark", "loop"):
            return 0
        if self.subdivide != "auto":
            return int(self.subdivide)
        if src.scheme != "catmullClark" or not len(counts):
            return 0
        from pxr import UsdGeom

        from .subdiv import limit_error, tags_of

        raw = UsdGeom.Mesh(src.prim).GetPointsAttr().Get(t)
        if raw is None or not len(raw):
            return 0
        points = np.asarray(raw, np.float64).reshape(-1, 3)
        tags = tags_of(UsdGeom.Mesh(src.prim), t)
        quads = int(np.sum(counts))  # faces after one level
        for level in range(AUTO_MAX_LEVELS + 1):
            if level and 2 * quads * 4 ** (level - 1) > AUTO_MAX_TRIANGLES:
                return level - 1
            if limit_error(counts, indices, points, level, tags) <= AUTO_TOLERANCE:
                return level
        return AUTO_MAX_LEVELS

    def _rest_info(self):
        """Which meshes can move only rigidly (no skinning, no animated points or topology)."""
        if self._rest is None:
            static = not self._instancers and all(
                s.skinning is None and not s.points_animated and not s.topology_animated
                for s in self._sources
            )
            self._rest = {"static_points": static, "reference": None}
        return self._rest

    def _rigid_motion(self, t, xform_cache, vertices, topology_key) -> RigidMotion | None:
        info = self._rest_info()
        if not info["static_points"] or len(vertices) == 0:
            return None
        from pxr import UsdGeom

        mats = [_gf_to_numpy(xform_cache.GetLocalToWorldTransform(s.prim)) for s in self._sources]
        if info["reference"] is None:
            t0 = self.time_codes[0]
            if t == t0:
                ref_vertices = vertices
            else:
                ref_vertices = self.frame(t0).vertices
            ref_cache = UsdGeom.XformCache(t0)
            ref_mats = [
                _gf_to_numpy(ref_cache.GetLocalToWorldTransform(s.prim)) for s in self._sources
            ]
            info["reference"] = (t0, ref_vertices, ref_mats, topology_key)
        t0, ref_vertices, ref_mats, ref_key = info["reference"]
        if topology_key != ref_key:
            return None
        relative = [m @ np.linalg.inv(r) for m, r in zip(mats, ref_mats, strict=True)]
        motion = relative[0]
        scale = max(1.0, float(np.abs(motion[:3, 3]).max()))
        for other in relative[1:]:
            if not np.allclose(other, motion, atol=1e-9 * scale, rtol=1e-9):
                return None
        rot = motion[:3, :3]
        if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0:
            return None
        return RigidMotion(
            key=(str(self.path), t0, ref_key), rest_vertices=ref_vertices, matrix=motion
        )

    # -- camera -------------------------------------------------------------------------------
    def _camera(self, t: float, strict: bool = True) -> Camera:
        if self.camera_source == "ambiguous" and strict:
            # Several cameras and nothing chose one: raised when a frame is drawn, so that reading
            # the time range, `linestyle info` and storing a camera setting still work.
            raise StageError(_ambiguous_camera_message(self.stage, self.path))
        if self.camera_path is None:
            if self._auto_camera is None:
                self._auto_camera = self._make_auto_camera()
            return self._auto_camera
        from pxr import UsdGeom

        usd_cam = UsdGeom.Camera(self.stage.GetPrimAtPath(self.camera_path))
        gf = usd_cam.GetCamera(t)
        projection = str(usd_cam.GetProjectionAttr().Get(t) or "perspective")
        _check_camera(self.path, self.camera_path, t, gf, projection)
        # As Gf.Frustum: scale and shear in the camera's world transform are dropped (position and an
        # orthonormal rotation are kept); apertures and clipping range stay as authored, in world
        # units — what DCCs that export a scaled root (centimetre shots) write.
        return Camera(
            camera_to_world=_gf_to_numpy(gf.frustum.ComputeViewInverse()),
            focal_length=float(gf.focalLength),
            horizontal_aperture=float(gf.horizontalAperture),
            vertical_aperture=float(gf.verticalAperture),
            horizontal_aperture_offset=float(gf.horizontalApertureOffset),
            vertical_aperture_offset=float(gf.verticalApertureOffset),
            clipping_range=(float(gf.clippingRange.min), float(gf.clippingRange.max)),
            orthographic=projection == "orthographic",
            path=self.camera_path,
        )

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World-space bounding box (lo, hi) of every frame's vertices."""
        key = ("stage", "bounds")
        if key not in self.cache:
            los, his = [], []
            for t in self.time_codes:
                v = self._read_vertices_only(t)
                if len(v):
                    los.append(v.min(0))
                    his.append(v.max(0))
            if not los:
                raise StageError(f"{self.path}: no visible mesh at any frame; nothing to draw")
            self.cache[key] = (np.min(los, axis=0), np.max(his, axis=0))
        return self.cache[key]

    def _read_vertices_only(self, t: float) -> np.ndarray:
        from pxr import UsdGeom

        xform_cache = UsdGeom.XformCache(t)
        parts = []
        for src, matrix, _ in self._drawn(t, xform_cache):
            parts.append(self._world_points(src, t, xform_cache, matrix))
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    def _make_auto_camera(self) -> Camera:
        """A 3/4 view that frames the bounding box of all frames (the paper centres the character)."""
        lo, hi = self.bounds()
        centre = 0.5 * (lo + hi)
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6)
        up = np.array([0.0, 0.0, 1.0]) if self.up_axis == "Z" else np.array([0.0, 1.0, 0.0])
        front = np.array([0.0, -1.0, 0.0]) if self.up_axis == "Z" else np.array([0.0, 0.0, 1.0])
        side = np.cross(up, front)
        azimuth, elevation = math.radians(30.0), math.radians(15.0)
        direction = (
            math.cos(elevation) * (math.cos(azimuth) * front + math.sin(azimuth) * side)
            + math.sin(elevation) * up
        )
        focal, hap, vap = 50.0, 36.0, 24.0
        half_fov = math.atan(0.5 * min(hap, vap) / focal)
        distance = radius / math.sin(half_fov) * 1.08
        eye = centre + direction * distance
        z_axis = direction / np.linalg.norm(direction)  # camera looks down −Z
        x_axis = np.cross(up, z_axis)
        x_axis /= np.linalg.norm(x_axis)
        y_axis = np.cross(z_axis, x_axis)
        cam_to_world = np.eye(4)
        cam_to_world[:3, 0], cam_to_world[:3, 1], cam_to_world[:3, 2] = x_axis, y_axis, z_axis
        cam_to_world[:3, 3] = eye
        near = max(distance - 1.5 * radius, distance * 1e-3)
        far = distance + 1.5 * radius
        log.info("%s: no camera prim; using an automatic camera framing the shot", self.path)
        return Camera(cam_to_world, focal, hap, vap, 0.0, 0.0, (near, far), False, None)

    def summary(self) -> dict:
        """What ``linestyle info`` prints: meshes, counts, frames, fps, cameras, warnings."""
        if self.camera_source == "ambiguous":
            frame = self._read_frame(self.time_codes[0], strict=False)
        else:
            frame = self.frame(self.time_codes[0])
        meshes = []
        for r in frame.meshes:
            meshes.append(
                {
                    "path": r.path,
                    "vertices": r.vertex_stop - r.vertex_start,
                    "triangles": r.face_stop - r.face_start,
                }
            )
        return {
            "path": str(self.path),
            "up_axis": self.up_axis,
            "fps": self.fps,
            "frames": len(self),
            "first": self.time_codes[0],
            "last": self.time_codes[-1],
            "meshes": meshes,
            "vertices": frame.vertex_count,
            "triangles": frame.face_count,
            "cameras": _list_cameras(self.stage),
            "camera": self.camera_path
            or ("none chosen" if self.camera_source == "ambiguous" else "automatic"),
            "camera_source": self.camera_source,
            "meters_per_unit": self.meters_per_unit,
            "rigid": frame.rigid is not None,
            "warnings": list(self.warnings),
        }


def _check_camera(path: Path, prim: str, t: float, gf, projection: str) -> None:
    """Refuse a camera that would render a wrong frame silently (a negative focal length turns
    the image 180°, an inverted clipping range changes the depth channel)."""
    where = f"{path}: camera {prim} at frame {_fmt_time(t)}"
    values = {
        "focalLength": float(gf.focalLength),
        "horizontalAperture": float(gf.horizontalAperture),
        "verticalAperture": float(gf.verticalAperture),
    }
    for name, value in values.items():
        if name == "focalLength" and projection == "orthographic":
            continue  # an orthographic camera has no focal length in its projection
        if not (math.isfinite(value) and value > 0):
            raise StageError(f"{where}: {name} is {value:g}; it must be > 0 — fix the camera")
    offsets = (float(gf.horizontalApertureOffset), float(gf.verticalApertureOffset))
    if not all(math.isfinite(v) for v in offsets):
        raise StageError(f"{where}: an aperture offset is not finite; fix the camera")
    near, far = float(gf.clippingRange.min), float(gf.clippingRange.max)
    if not (math.isfinite(near) and math.isfinite(far) and 0 < near < far):
        raise StageError(
            f"{where}: clippingRange ({near:g}, {far:g}) must satisfy 0 < near < far; "
            "fix the camera"
        )
    matrix = np.array(gf.transform, dtype=np.float64)
    if not np.all(np.isfinite(matrix)) or abs(np.linalg.det(matrix[:3, :3])) < 1e-300:
        raise StageError(f"{where}: its transform is singular or not finite; fix the camera")


def _fmt_time(t: float) -> str:
    return str(int(t)) if float(t).is_integer() else f"{t:g}"


def _list_cameras(stage) -> list[str]:
    from pxr import Usd, UsdGeom

    return [
        str(p.GetPath())
        for p in stage.Traverse(Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate))
        if p.IsA(UsdGeom.Camera)
    ]


def _open_usd(path: Path):
    from pxr import Tf, Usd

    if not path.exists():
        raise StageError(f"{path}: file not found; check the path of the shot")
    if path.is_dir():
        raise StageError(f"{path}: is a folder, not a USD file; give a .usd/.usda/.usdc/.usdz file")
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as exc:
        raise StageError(f"{path}: not a readable USD file ({usd_reason(exc)})") from None
    if stage is None:
        raise StageError(f"{path}: not a readable USD file")
    return stage


def _time_codes(stage, path: Path, sources: list[_MeshSource], camera: str | None) -> TimeCodes:
    """The shot's frames: the authored start..end range, else the range spanned by the time samples
    of everything that animates (points, topology, visibility, transforms up the hierarchy,
    skeletal animation, the camera), else one frame at 0."""
    if stage.HasAuthoredTimeCodeRange():
        start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
        if not (math.isfinite(start) and math.isfinite(end)):
            raise StageError(f"{path}: the time range is not finite; fix startTimeCode/endTimeCode")
        if end < start:
            raise StageError(
                f"{path}: empty time range (startTimeCode {start:g} > endTimeCode {end:g}); "
                "fix the stage's time range"
            )
    else:
        samples = _sample_range(stage, sources, camera)
        if samples is None:
            return TimeCodes(0.0, 1)
        start, end = samples
        log.info(
            "%s: no authored time range; using frames %s..%s from the time samples",
            path,
            _fmt_time(start),
            _fmt_time(end),
        )
    n = int(math.floor(end - start + 1e-9)) + 1
    if n > MAX_TIME_CODES:
        raise StageError(
            f"{path}: time range {_fmt_time(start)}..{_fmt_time(end)} holds {n} frames, over the "
            f"{MAX_TIME_CODES} a shot may have; fix startTimeCode/endTimeCode"
        )
    return TimeCodes(start, n)


def _sample_range(stage, sources: list[_MeshSource], camera: str | None):
    """(first, last) time sample of the attributes that move the shot, or None if none is sampled."""
    prims: dict[str, object] = {}
    for src in sources:
        p = src.prim
        while p and p.GetPath() != p.GetPath().absoluteRootPath:  # the mesh and its ancestors
            prims.setdefault(str(p.GetPath()), p)
            p = p.GetParent()
        if src.skinning is not None:
            skel_query = src.skinning[1]
            anim = skel_query.GetAnimQuery()
            if anim:
                prims.setdefault(str(anim.GetPrim().GetPath()), anim.GetPrim())
    if camera:
        p = stage.GetPrimAtPath(camera)
        while p and p.GetPath() != p.GetPath().absoluteRootPath:
            prims.setdefault(str(p.GetPath()), p)
            p = p.GetParent()
    lo, hi = math.inf, -math.inf
    for prim in prims.values():
        for attr in prim.GetAttributes():
            if attr.GetNumTimeSamples() == 0:
                continue
            samples = attr.GetTimeSamples()  # sorted
            if samples:
                lo, hi = min(lo, samples[0]), max(hi, samples[-1])
    if not math.isfinite(lo):
        return None
    return float(lo), float(hi)


def open_stage(
    path: str | os.PathLike,
    camera: str | None = None,
    prim: str | None = None,
    subdivide: int | str | None = "auto",
) -> Sequence:
    """Open a USD shot as a :class:`Sequence`.

    Parameters
    ----------
    path : the ``.usd``/``.usda``/``.usdc``/``.usdz`` file.
    camera : prim path of a ``UsdGeom.Camera``; default the shot's line-style camera setting, else
        the stage's render-settings camera, else its only camera, else (no camera) an automatic
        camera that frames the bounding box of every frame; several cameras and none chosen is a
        :class:`StageError` listing them. ``seq.camera_path`` / ``seq.camera_source`` say which and why.
    prim : read only meshes under this prim path (default: the whole stage).
    subdivide : refinement of subdivision surfaces, as a USD renderer draws them: ``N`` levels of
        Catmull–Clark on the polygon cage of every ``catmullClark`` mesh (USD's default scheme;
        boundary rule, creases and corners honoured; the last level projected onto the limit
        surface) and of Loop on ``loop`` meshes; ``bilinear``/``none`` meshes are drawn as they
        are. ``"auto"`` (default, also ``None``) refines each catmullClark cage until it lies within
        0.5 % of its radius of the limit (≤ 3 levels); ``0`` draws the coarse cage (with a warning).
    """
    _usd.require_usd("reading a USD shot")
    from pxr import Usd, UsdGeom, UsdSkel

    path = Path(path)
    subdivide = _check_subdivide(subdivide, path)
    stage = _open_usd(path)
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    if prim is not None:
        root = stage.GetPrimAtPath(prim)
        if not root or not root.IsValid():
            raise StageError(f"{path}: no prim at {prim}; pass an existing prim path with --prim")
    else:
        root = stage.GetPseudoRoot()

    # Skinning queries for every skinned mesh under a SkelRoot.
    skel_cache = UsdSkel.Cache()
    skinned: dict[str, tuple] = {}
    for p in Usd.PrimRange(root, predicate):
        if p.IsA(UsdSkel.Root):
            skel_root = UsdSkel.Root(p)
            skel_cache.Populate(skel_root, predicate)
            for binding in skel_cache.ComputeSkelBindings(skel_root, predicate):
                skeleton = binding.GetSkeleton()
                skel_query = skel_cache.GetSkelQuery(skeleton)
                for query in binding.GetSkinningTargets():
                    skinned[str(query.GetPrim().GetPath())] = (
                        query,
                        skel_query,
                        skeleton.GetPrim(),
                        _BlendShapes.of(query, skel_query, path),
                    )

    warnings: list[str] = []
    cage_paths: list[str] = []
    sources, instancers = _collect_meshes(root, predicate, skinned, cage_paths, path)
    if not sources and not instancers:
        where = prim or "the stage"
        raise StageError(
            f"{path}: no visible render mesh under {where}; pass --prim to pick the geometry"
        )
    if cage_paths and subdivide == 0:
        names = ", ".join(cage_paths[:3]) + (" …" if len(cage_paths) > 3 else "")
        msg = (
            f"{len(cage_paths)} mesh(es) use subdivisionScheme catmullClark ({names}): drawn as "
            "the coarse cage (subdivide=0); leave --subdivide at auto or pass --subdivide 2 to draw "
            "the smooth surface a renderer shows"
        )
        warnings.append(msg)
        log.warning("%s: %s", path, msg)

    camera_path, camera_source = _resolve_camera(stage, path, camera)
    time_codes = _time_codes(stage, path, sources, camera_path)
    fps = _fps(stage, path)
    up_axis = str(UsdGeom.GetStageUpAxis(stage))
    seq = Sequence(path, stage, sources, time_codes, fps, up_axis, camera_path, subdivide, warnings)
    seq._instancers = instancers
    seq.camera_source = camera_source
    seq.meters_per_unit = float(UsdGeom.GetStageMetersPerUnit(stage))
    if camera_path is not None:
        log.debug("%s: drawing through %s (%s)", path, camera_path, camera_source)
    return seq


def _fps(stage, path: Path) -> float:
    """Frames per second (the stage's framesPerSecond, 24 when unauthored); it and
    timeCodesPerSecond must be > 0."""
    root = stage.GetRootLayer()
    for key, authored, value in (
        ("framesPerSecond", root.HasFramesPerSecond(), stage.GetFramesPerSecond()),
        ("timeCodesPerSecond", root.HasTimeCodesPerSecond(), stage.GetTimeCodesPerSecond()),
    ):
        value = float(value)
        if authored and not (math.isfinite(value) and value > 0):
            raise StageError(f"{path}: {key} is {value:g}; it must be > 0 — fix the stage metadata")
    return float(stage.GetFramesPerSecond() or 24.0)


def _camera_prim_error(stage, path: Path, camera: str, where: str) -> str | None:
    from pxr import UsdGeom

    p = stage.GetPrimAtPath(camera)
    if not p or not p.IsValid():
        return f"{path}: {where} names {camera}, which is not in the stage; " + _camera_hint(stage)
    if not p.IsA(UsdGeom.Camera):
        kind = p.GetTypeName() or "typeless prim"
        return f"{path}: {where} names {camera}, a {kind}, not a Camera; " + _camera_hint(stage)
    return None


def _camera_hint(stage) -> str:
    cameras = _list_cameras(stage)
    if not cameras:
        return "the stage has no camera (leave --camera out for an automatic one)"
    return f"cameras: {', '.join(sorted(cameras))}; pass one with --camera"


def _sidecar_camera(stage, path: Path) -> tuple[str | None, str]:
    """The camera the shot's line-style settings name (sidecar, else the shot's own layers)."""
    from .errors import LineStyleError
    from .usd import schema, sidecar

    try:
        if sidecar.find_sidecar(path) is not None and not sidecar.is_sidecar(path):
            style = sidecar.load_style(path)
            settings = style.settings if style is not None else None
            where = str(style.sidecar) if style is not None else ""
        else:
            prim = schema.find_style_prim(stage)
            settings = schema.read_settings(prim, str(path)) if prim is not None else None
            where = str(path)
    except LineStyleError as exc:
        log.warning("%s: line-style settings not read for the camera (%s)", path, exc)
        return None, ""
    return (settings.camera if settings is not None else None), where


def _render_settings_camera(stage) -> tuple[str | None, str]:
    """The camera of the stage's render settings: ``renderSettingsPrimPath``, else the only
    ``UsdRender.Settings`` prim that names a camera."""
    from pxr import Usd, UsdRender

    settings_path = stage.GetMetadata("renderSettingsPrimPath") or ""
    candidates = []
    if settings_path:
        prim = stage.GetPrimAtPath(settings_path)
        if prim and prim.IsA(UsdRender.Settings):
            candidates = [prim]
    else:
        candidates = [
            p
            for p in stage.Traverse(Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate))
            if p.IsA(UsdRender.Settings)
            and UsdRender.Settings(p).GetCameraRel().GetForwardedTargets()
        ]
        if len(candidates) > 1:
            return None, ""
    for prim in candidates:
        targets = UsdRender.Settings(prim).GetCameraRel().GetForwardedTargets()
        if targets:
            return str(targets[0]), f"render settings {prim.GetPath()}"
    return None, ""


def _renderable(prim) -> bool:
    from pxr import UsdGeom

    purpose = UsdGeom.Imageable(prim).ComputePurpose()
    return purpose in (UsdGeom.Tokens.default_, UsdGeom.Tokens.render)


def _mesh_source(p, skinning, cage_paths: list[str]) -> _MeshSource:
    from pxr import UsdGeom

    mesh = UsdGeom.Mesh(p)
    path_str = str(p.GetPath())
    scheme = mesh.GetSubdivisionSchemeAttr().Get()
    catmull = scheme in (None, "catmullClark")
    if catmull:
        cage_paths.append(path_str)
    return _MeshSource(
        path=path_str,
        prim=p,
        skinning=skinning,
        points_animated=mesh.GetPointsAttr().ValueMightBeTimeVarying(),
        topology_animated=(
            mesh.GetFaceVertexIndicesAttr().ValueMightBeTimeVarying()
            or mesh.GetFaceVertexCountsAttr().ValueMightBeTimeVarying()
        ),
        left_handed=mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded,
        catmull_clark=catmull,
        scheme=str(scheme or "catmullClark"),
    )


def _collect_meshes(root, predicate, skinned, cage_paths, path):
    """Render meshes under ``root`` and the PointInstancers whose prototypes are drawn per instance
    (an instancer's own subtree — where its prototypes live — is not drawn directly, as in Hydra)."""
    from pxr import Usd, UsdGeom

    sources: list[_MeshSource] = []
    instancers: list[_Instancer] = []
    it = iter(Usd.PrimRange(root, predicate))
    for p in it:
        if p.IsA(UsdGeom.PointInstancer):
            it.PruneChildren()
            if _renderable(p):
                instancers.append(_Instancer.of(p, predicate, cage_paths, path))
            continue
        if p.IsA(UsdGeom.Mesh) and _renderable(p):
            sources.append(_mesh_source(p, skinned.get(str(p.GetPath())), cage_paths))
    return sources, instancers


class _Instancer:
    """A ``UsdGeom.PointInstancer``: its prototypes' meshes (and nested instancers), placed per
    instance at each time code with ``ComputeInstanceTransformsAtTime``; ``invisibleIds`` and
    inactive ids are masked with ``ComputeMaskAtTime``."""

    def __init__(self, prim, prototypes, path):
        self.prim = prim
        self.prototypes = prototypes  # [(root prim, [_MeshSource], [_Instancer])]
        self.stage_path = path

    @classmethod
    def of(cls, prim, predicate, cage_paths, path) -> _Instancer:
        from pxr import Usd, UsdGeom

        prototypes = []
        for target in UsdGeom.PointInstancer(prim).GetPrototypesRel().GetForwardedTargets():
            proto = prim.GetStage().GetPrimAtPath(target)
            meshes, nested = [], []
            if proto and proto.IsValid():
                it = iter(Usd.PrimRange(proto, predicate))
                for p in it:
                    if p.IsA(UsdGeom.PointInstancer):
                        it.PruneChildren()
                        if _renderable(p):
                            nested.append(cls.of(p, predicate, cage_paths, path))
                        continue
                    if p.IsA(UsdGeom.Mesh) and _renderable(p):
                        meshes.append(_mesh_source(p, None, cage_paths))
            else:
                log.warning("%s: %s names a missing prototype %s", path, prim.GetPath(), target)
            prototypes.append((proto, meshes, nested))
        return cls(prim, prototypes, path)

    def entries(self, t: float, xform_cache, parent=None, label: str = ""):
        """``(mesh source, local-to-world (4,4) row-vector, range name)`` of every drawn instance."""
        from pxr import UsdGeom

        if UsdGeom.Imageable(self.prim).ComputeVisibility(t) == UsdGeom.Tokens.invisible:
            return
        pi = UsdGeom.PointInstancer(self.prim)
        if parent is None:
            parent = np.array(xform_cache.GetLocalToWorldTransform(self.prim), np.float64)
        proto_indices = np.asarray(pi.GetProtoIndicesAttr().Get(t) or [], np.int64)
        if not len(proto_indices):
            return
        xforms = pi.ComputeInstanceTransformsAtTime(
            t, t, UsdGeom.PointInstancer.IncludeProtoXform, UsdGeom.PointInstancer.IgnoreMask
        )
        if xforms is None or len(xforms) != len(proto_indices):
            raise StageError(
                f"{self.stage_path}: PointInstancer {self.prim.GetPath()} at frame {_fmt_time(t)} "
                "has positions/orientations/scales that do not match its protoIndices; fix the "
                "instancer"
            )
        bad = (proto_indices < 0) | (proto_indices >= len(self.prototypes))
        if bad.any():
            raise StageError(
                f"{self.stage_path}: PointInstancer {self.prim.GetPath()} at frame {_fmt_time(t)} "
                f"indexes prototype {int(proto_indices[bad][0])} of {len(self.prototypes)}; fix "
                "its protoIndices"
            )
        mask = pi.ComputeMaskAtTime(t)
        ids = pi.GetIdsAttr().Get(t)
        ids = list(ids) if ids is not None and len(ids) == len(proto_indices) else None
        matrices = np.asarray(xforms, np.float64).reshape(-1, 4, 4)
        name = f"{label}{self.prim.GetPath()}"
        for i, k in enumerate(proto_indices):
            if mask is not None and len(mask) and not mask[i]:
                continue
            proto, meshes, nested = self.prototypes[k]
            if not proto or not proto.IsValid():
                continue
            instance = matrices[i] @ parent
            tag = f"{name}[{ids[i] if ids is not None else i}]"
            for src in meshes:
                if UsdGeom.Imageable(src.prim).ComputeVisibility(t) == UsdGeom.Tokens.invisible:
                    continue
                rel, _ = xform_cache.ComputeRelativeTransform(src.prim, proto)
                yield src, np.array(rel, np.float64) @ instance, f"{tag}{src.path}"
            for inner in nested:
                rel, _ = xform_cache.ComputeRelativeTransform(inner.prim, proto)
                yield from inner.entries(t, xform_cache, np.array(rel, np.float64) @ instance, tag)


def _check_subdivide(value, path) -> int | str:
    if value is None or (isinstance(value, str) and value.strip().lower() == "auto"):
        return "auto"
    try:
        levels = int(value)
    except (TypeError, ValueError):
        raise StageError(f"{path}: subdivide {value!r} is not auto or a level 0..4") from None
    if not 0 <= levels <= 4:
        raise StageError(
            f"{path}: subdivide {levels} is outside 0..4 (each level has 4x the faces)"
        )
    return levels


def _resolve_camera(stage, path: Path, camera: str | None) -> tuple[str | None, str]:
    """Which camera a shot is drawn through, and why (``Sequence.camera_source``).

    Precedence: the ``camera`` argument (CLI ``--camera``) > the shot's line-style settings
    (sidecar ``lineStyle:camera``) > the stage's render settings (``renderSettingsPrimPath`` /
    ``UsdRender.Settings.camera``) > the stage's only camera > none (an automatic camera). Several
    cameras and nothing choosing one is an error that lists them: prim order is not a choice (DCC
    exporters do not keep it from one export to the next).
    """
    if camera is not None:
        p = stage.GetPrimAtPath(camera)
        if not p or not p.IsValid():
            raise StageError(f"{path}: no prim at {camera}; " + _camera_hint(stage))
        error = _camera_prim_error(stage, path, camera, "--camera")
        if error:
            raise StageError(error)
        return camera, "argument"
    chosen, where = _sidecar_camera(stage, path)
    if chosen:
        error = _camera_prim_error(stage, path, chosen, f"the line-style camera setting of {where}")
        if error:
            raise StageError(error + " (or fix the setting)")
        return chosen, "sidecar"
    chosen, where = _render_settings_camera(stage)
    if chosen:
        error = _camera_prim_error(stage, path, chosen, where)
        if error:
            raise StageError(error)
        return chosen, "render settings"
    cameras = _list_cameras(stage)
    if len(cameras) == 1:
        return cameras[0], "only camera"
    if len(cameras) > 1:
        return None, "ambiguous"
    return None, "automatic"


def _ambiguous_camera_message(stage, path: Path) -> str:
    cameras = sorted(_list_cameras(stage))
    return (
        f"{path}: {len(cameras)} cameras ({', '.join(cameras)}) and none chosen; pass one with "
        "--camera (or store it in the shot's line-style settings or render settings)"
    )
