"""Exact per-pixel barycentrics and depth from face ids: the ray through each pixel centre meets the
plane of the face the backend found.

A backend only has to say *which* face a pixel sees; *where* on that face is solved here, in float64,
the same way for every backend, so the GL and embree buffers differ only in the ids they disagree on.

Perspective camera (camera space, looking down −Z): the ray through the pixel centre is ``P = s q`` with
``q = (X, Y, −1)`` on the image plane at distance 1. Writing ``P = Σ λ_i v_i`` with ``Σ λ_i = 1`` gives
``λ ∝ M⁻¹ q`` where ``M = [v0 v1 v2]``; the rows of ``M⁻¹`` are ``(v1×v2, v2×v0, v0×v1) / det M``, so per
pixel ``λ_i ∝ c_i · q`` with per-face ``c_i``, and the depth along the view axis is
``s = det M / Σ_i c_i · q``. Orthographic: the same with ``v_i → (x_i, y_i, 1)`` and ``q = (X, Y, 1)``,
depth ``−Σ λ_i z_i``. This is the ray–triangle intersection written as one small matrix product per
pixel; :func:`barycentrics_reference` is the textbook Möller–Trumbore form that a test holds equal.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "barycentrics",
    "barycentrics_reference",
    "face_neighbours",
    "pixel_plane_coordinates",
]


def pixel_plane_coordinates(camera, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Camera-plane coordinates of the pixel centres: ``X (W,)`` (columns) and ``Y (H,)`` (rows).

    Perspective: on the plane at distance 1; orthographic: in scene units. Matches
    :meth:`linestyle.stage.Camera.rays` and :meth:`~linestyle.stage.Camera.project`.
    """
    width, height = size
    left, right, bottom, top = camera.window(size)
    xs = left + (np.arange(width) + 0.5) / width * (right - left)
    ys = top - (np.arange(height) + 0.5) / height * (top - bottom)
    return xs, ys


def face_neighbours(faces: np.ndarray) -> np.ndarray:
    """(m, 3) int64: the face across the edge opposite each corner, −1 on a boundary edge."""
    from ..mesh import edge_topology

    topo = edge_topology(faces)
    m = len(faces)
    ef = topo.edge_faces[topo.face_edges]  # (m, 3, 2)
    own = np.arange(m)[:, None]
    return np.where(ef[:, :, 0] == own, ef[:, :, 1], ef[:, :, 0])


def _camera_space(vertices: np.ndarray, camera) -> np.ndarray:
    view = camera.world_to_camera
    v = np.asarray(vertices, dtype=np.float64)
    out = np.empty_like(v)
    for i in range(3):  # explicit: BLAS on (n, 3) × (3, 3) is slower and spins threads
        out[:, i] = view[i, 0] * v[:, 0] + view[i, 1] * v[:, 1] + view[i, 2] * v[:, 2] + view[i, 3]
    return out


def _face_rows(v: np.ndarray, orthographic: bool) -> np.ndarray:
    """``(10, u)``: the rows ``c0, c1, c2`` of the unnormalised inverse and ``det`` for camera-space
    corners ``v (u, 3, 3)`` (structure of arrays: one contiguous row per component)."""
    x0, y0, z0 = v[:, 0, 0], v[:, 0, 1], v[:, 0, 2]
    x1, y1, z1 = v[:, 1, 0], v[:, 1, 1], v[:, 1, 2]
    x2, y2, z2 = v[:, 2, 0], v[:, 2, 1], v[:, 2, 2]
    if orthographic:
        z0 = z1 = z2 = np.ones_like(x0)
    out = np.empty((10, len(v)))
    out[0], out[1], out[2] = y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2  # v1 × v2
    out[3], out[4], out[5] = y2 * z0 - z2 * y0, z2 * x0 - x2 * z0, x2 * y0 - y2 * x0  # v2 × v0
    out[6], out[7], out[8] = y0 * z1 - z0 * y1, z0 * x1 - x0 * z1, x0 * y1 - y0 * x1  # v0 × v1
    out[9] = x0 * out[0] + y0 * out[1] + z0 * out[2]
    return out


def _solve(rows: np.ndarray, qx: np.ndarray, qy: np.ndarray, qz: float):
    """Unnormalised barycentrics ``(3, k)`` from per-pixel ``rows (10, k)`` and ray ``(qx, qy, qz)``."""
    lam = np.empty((3, len(qx)))
    for i in range(3):
        lam[i] = rows[3 * i] * qx + rows[3 * i + 1] * qy + qz * rows[3 * i + 2]
    return lam


def _normalise(lam: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return lam / (lam[0] + lam[1] + lam[2])


def barycentrics(
    face_id: np.ndarray,  # (H, W) int, −1 on background
    vertices: np.ndarray,  # (n, 3) world space
    faces: np.ndarray,  # (m, 3)
    camera,
    size: tuple[int, int],
    neighbours: np.ndarray | None = None,  # (m, 3) from face_neighbours, to correct edge pixels
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Barycentrics and view depth of the pixel-centre rays on their faces.

    With ``neighbours``, a pixel centre that lies outside the face the backend reported (a
    rasteriser snaps vertices to 1/256 pixel, so on thin faces its choice can be off by a sliver) is
    handed to the neighbour across the violated edge when it lies inside that one — the exact answer
    for the pixel centre, up to two edges away.

    Returns
    -------
    pixels : (k,) int64 flat indices (row-major) of the covered pixels.
    face : (k,) int64 face of each covered pixel (corrected).
    weights : (k, 3) float64 barycentrics, clipped to [0, 1] and summing to 1 (a pixel centre that
        falls a rounding error outside its face is pulled onto it).
    depth : (k,) float64 positive distance along the viewing axis.
    front : (k,) bool, the face's counter-clockwise side faces the camera (its outside, for
        outward-wound meshes).
    """
    width, height = size
    flat = np.asarray(face_id).reshape(-1)
    pixels = np.flatnonzero(flat >= 0)
    if pixels.size == 0:
        return pixels, pixels.copy(), np.zeros((0, 3)), np.zeros(0), np.zeros(0, bool)
    faces = np.asarray(faces)
    fid = flat[pixels]
    ortho = bool(camera.orthographic)
    xs, ys = pixel_plane_coordinates(camera, size)
    row, col = np.divmod(pixels, width)
    qx, qy, qz = xs[col], ys[row], (1.0 if ortho else -1.0)

    cam = _camera_space(vertices, camera)
    if len(faces) <= pixels.size:  # rows for every face: cheaper than finding the seen ones
        rows = _face_rows(cam[faces], ortho).take(fid, axis=1)
    else:
        used, inverse = np.unique(fid, return_inverse=True)
        rows = _face_rows(cam[faces[used]], ortho).take(inverse, axis=1)
    lam = _solve(rows, qx, qy, qz)
    det = rows[9]
    weights = _normalise(lam)

    if neighbours is not None:
        for _ in range(2):
            low = np.minimum(np.minimum(weights[0], weights[1]), weights[2])
            outside = np.flatnonzero(~(low >= -1e-9))
            if outside.size == 0:
                break
            w_out = np.nan_to_num(weights[:, outside], nan=-np.inf)
            corner = np.argmin(w_out, axis=0)
            other = neighbours[fid[outside], corner]
            has = other >= 0
            outside, other = outside[has], other[has]
            rows_o = _face_rows(cam[faces[other]], ortho)
            lam_o = _solve(rows_o, qx[outside], qy[outside], qz)
            w_o = _normalise(lam_o)
            better = w_o.min(axis=0) > low[outside]
            take = outside[better]
            fid[take] = other[better]
            lam[:, take], weights[:, take] = lam_o[:, better], w_o[:, better]
            det = det.copy() if det.base is rows else det
            det[take] = rows_o[9, better]

    with np.errstate(divide="ignore", invalid="ignore"):
        if ortho:
            z = cam[:, 2][faces[fid]]  # (k, 3)
            depth = -(weights[0] * z[:, 0] + weights[1] * z[:, 1] + weights[2] * z[:, 2])
        else:
            depth = det / (lam[0] + lam[1] + lam[2])
    bad = ~(np.isfinite(weights).all(axis=0) & np.isfinite(depth))
    if bad.any():  # an edge-on face through the eye: any point of it will do
        weights[:, bad] = 1.0 / 3.0
        depth[bad] = -cam[:, 2][faces[fid[bad]]].mean(axis=1)
    low = np.minimum(np.minimum(weights[0], weights[1]), weights[2])
    off = np.flatnonzero((low < 0.0) | (weights.max(axis=0) > 1.0))
    if off.size:
        w = np.clip(weights[:, off], 0.0, 1.0)
        weights[:, off] = w / w.sum(axis=0)
    # det = v0·(v1×v2) in camera space (eye at the origin) is the signed volume of the tetrahedron
    # (eye, v0, v1, v2): negative when the corners run counter-clockwise seen from the eye.
    # Orthographic: det is the signed screen area, positive when counter-clockwise.
    front = det > 0 if ortho else det < 0
    return pixels, fid, np.ascontiguousarray(weights.T), depth, front


def barycentrics_reference(
    face_id: np.ndarray, vertices: np.ndarray, faces: np.ndarray, camera, size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Möller–Trumbore ray–triangle intersection per covered pixel (the slow, obvious reference).

    Returns ``pixels (k,)``, unclipped ``weights (k, 3)`` and the hit distance along each unit ray
    ``t (k,)`` (world units; the view depth is ``t`` times the cosine to the view axis).
    """
    flat = np.asarray(face_id).reshape(-1)
    pixels = np.flatnonzero(flat >= 0)
    origins, directions = camera.rays(size)
    o, d = origins[pixels], directions[pixels]
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)[flat[pixels]]]
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    inv = 1.0 / det
    s = o - tri[:, 0]
    u = np.einsum("ij,ij->i", s, p) * inv
    qv = np.cross(s, e1)
    w = np.einsum("ij,ij->i", d, qv) * inv
    t = np.einsum("ij,ij->i", e2, qv) * inv
    weights = np.stack([1.0 - u - w, u, w], axis=1)
    return pixels, weights, t
