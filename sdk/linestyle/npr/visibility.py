"""Hidden-line removal of object-space curves against a face-id / depth visibility buffer.

Curves are projected, resampled to at most one sample per pixel (depth interpolated perspective-
correctly, i.e. 1/z linear in the image), and a sample on face f is visible when either test passes:

1. **id test** — the id buffer at its pixel or one of the 8 neighbours holds f or a face of f's
   1-ring (a face sharing a vertex with f). Lines lie *on* the surface, often on faces too thin or
   too grazing to own a pixel (contours by definition sit where faces turn edge-on), so exact id
   equality would lose them; the 1-ring and 3×3 window absorb that.
2. **depth test** — its depth is at most the depth of the plane of the face seen at one of those
   pixels plus a *slope-scaled* bias ``z · pixel · (c0 + c1 · tan θ)``, θ the angle between that
   face's normal and the view ray (clamped). A constant bias fails at contours, where the depth of
   the surface changes by many pixels' worth per pixel.

Only face ids are needed from the rasteriser: the depth and slope of a pixel come from the plane of
its face. The cheap depth test runs first; the id test then only looks at the rejected samples that
are not far behind the seen surface everywhere in the window (farther than twice the longest edges
of f and of the seen faces: no 1-ring face can be seen there), which skips the work for lines on the
far side of a model.

A segment is kept when both its samples are visible; polylines are split where visibility changes
(:func:`linestyle.npr.lineset.split_runs`), and visible pieces shorter than the minimum length dropped.
"""

from __future__ import annotations

import numpy as np

from .curves import Curves, segment_starts
from .lineset import LineSet, family_code, split_runs
from .zero_crossings import rotate

__all__ = ["FacePlanes", "face_planes", "project_curves", "visible_lines", "visible_samples"]

BIAS_CONSTANT = 1.5  # pixels' worth of depth at any angle
BIAS_SLOPE = 1.5  # times tan θ
MAX_TAN = 20.0


def project_curves(
    curves: list[Curves],
    levels: list[np.ndarray],
    camera,
    size: tuple[int, int],
    step: float = 1.0,
):
    """Project and resample curves: returns flat arrays of the resampled polylines.

    ``(xy (p, 2), depth (p,), offsets (c + 1,), closed (c,), family (c,) int8, face (p − c,),
    level (p − c,) int8)``. Segments never drawn (level −1) are kept here and dropped later.
    """
    pairs = [(c, lev) for c, lev in zip(curves, levels) if c.segment_count]
    if not pairs:
        z = np.zeros(0)
        return (
            np.zeros((0, 2)),
            z,
            np.zeros(1, np.int64),
            np.zeros(0, bool),
            np.zeros(0, np.int8),
            np.zeros(0, np.int64),
            np.zeros(0, np.int8),
        )
    curves = [c for c, _ in pairs]
    points = np.concatenate([c.points for c in curves])
    offsets = [np.zeros(1, np.int64)]
    base = 0
    for c in curves:
        offsets.append(c.offsets[1:] + base)
        base += len(c.points)
    offsets = np.concatenate(offsets)
    closed = np.concatenate([c.closed for c in curves])
    family = np.concatenate([np.full(len(c), family_code(c.family), np.int8) for c in curves])
    face = np.concatenate([c.face for c in curves])
    level = np.concatenate([np.asarray(lev, np.int8) for _, lev in pairs])
    xy, depth = camera.project(points, size)
    start = segment_starts(offsets, len(points))
    d = xy[start + 1] - xy[start]
    length = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
    pieces = np.maximum(1, np.ceil(length / step).astype(np.int64))
    pieces = np.minimum(pieces, 4096)
    # new points: for every segment its start and (pieces - 1) interior points; then the last point
    n_poly = len(closed)
    poly_of_seg = np.repeat(np.arange(n_poly), np.diff(offsets) - 1)
    seg_rep = np.repeat(np.arange(len(start)), pieces)
    local = np.arange(len(seg_rep)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    frac = local / pieces[seg_rep]
    a, b = start[seg_rep], start[seg_rep] + 1
    new_xy = xy[a] + (xy[b] - xy[a]) * frac[:, None]
    if camera.orthographic:
        new_depth = depth[a] + (depth[b] - depth[a]) * frac
    else:
        # 1/z is linear in the image; a segment reaching behind the eye gets depth -1 (hidden)
        behind = (depth[a] <= 0) | (depth[b] <= 0)
        inv_a = 1.0 / np.where(behind, 1.0, depth[a])
        inv_b = 1.0 / np.where(behind, 1.0, depth[b])
        new_depth = np.where(behind, -1.0, 1.0 / (inv_a + (inv_b - inv_a) * frac))
    # interleave the last point of every polyline
    seg_counts = np.bincount(poly_of_seg, weights=pieces, minlength=n_poly).astype(np.int64)
    new_offsets = np.concatenate([[0], np.cumsum(seg_counts + 1)]).astype(np.int64)
    total = int(new_offsets[-1])
    is_last = np.zeros(total, bool)
    is_last[new_offsets[1:] - 1] = True
    out_xy = np.empty((total, 2))
    out_depth = np.empty(total)
    out_xy[~is_last] = new_xy
    out_depth[~is_last] = new_depth
    last_src = offsets[1:] - 1
    out_xy[is_last] = xy[last_src]
    out_depth[is_last] = depth[last_src]
    out_face = face[seg_rep]
    out_level = level[seg_rep]
    return out_xy, out_depth, new_offsets, closed, family, out_face, out_level


def face_planes(vertices: np.ndarray, faces: np.ndarray):
    """Unit normals ``(m, 3)``, plane offsets ``d = n · p0`` ``(m,)`` and longest edges ``(m,)``."""
    v = np.asarray(vertices, np.float64)
    cx, cy, cz = (np.ascontiguousarray(v[:, c]) for c in range(3))
    f0, f1, f2 = (faces[:, k] for k in range(3))
    ax, ay, az = cx[f1] - cx[f0], cy[f1] - cy[f0], cz[f1] - cz[f0]
    bx, by, bz = cx[f2] - cx[f0], cy[f2] - cy[f0], cz[f2] - cz[f0]
    nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    inv = 1.0 / np.maximum(np.sqrt(nx * nx + ny * ny + nz * nz), 1e-300)
    nx, ny, nz = nx * inv, ny * inv, nz * inv
    d = nx * cx[f0] + ny * cy[f0] + nz * cz[f0]
    ex, ey, ez = bx - ax, by - ay, bz - az
    size = np.sqrt(
        np.maximum(
            np.maximum(ax * ax + ay * ay + az * az, bx * bx + by * by + bz * bz),
            ex * ex + ey * ey + ez * ez,
        )
    )
    return np.stack([nx, ny, nz], axis=1), d, size


class FacePlanes:
    """Camera-space planes of all faces (unit normal ``n``, offset ``d = n · p0``), structure of
    arrays, to evaluate the depth and slope of the surface seen through any pixel of the id buffer
    without a full-image depth buffer. Rigid frames reuse the rest pose's planes (``cache``)."""

    def __init__(self, frame, size: tuple[int, int], cache: dict | None = None):
        camera = frame.camera
        faces = np.asarray(frame.faces)
        rigid = getattr(frame, "rigid", None)
        motion = np.eye(4)
        if rigid is not None and cache is not None:
            key = ("linestyle.npr.visibility", "planes", rigid.key, frame.topology_key)
            base = cache.get(key)
            if base is None:
                base = face_planes(rigid.rest_vertices, faces)
                cache[key] = base
            motion = rigid.matrix
        else:
            base = face_planes(frame.vertices, faces)
        normals, offsets, self.size = base
        # camera space: p' = A p + b, so n' = A n and d' = d + n' · b
        to_camera = camera.world_to_camera @ motion
        rot, shift = to_camera[:3, :3], to_camera[:3, 3]
        n = rotate(normals, rot)
        self.nx, self.ny, self.nz = (np.ascontiguousarray(n[:, c]) for c in range(3))
        self.d = offsets + self.nx * shift[0] + self.ny * shift[1] + self.nz * shift[2]
        self.orthographic = bool(camera.orthographic)
        left, right, bottom, top = camera.window(size)
        width, height = size
        self.xs = left + (np.arange(width) + 0.5) / width * (right - left)
        self.ys = top - (np.arange(height) + 0.5) / height * (top - bottom)
        self.pixel_size = (right - left) / width
        self.near = (
            max(float(camera.clipping_range[0]), 0.0) if not camera.orthographic else -np.inf
        )
        self._limit = None

    def depth_limit(self, face_id: np.ndarray) -> np.ndarray:
        """Per pixel (flat, row-major) the largest depth a sample may have and still be in front:
        the seen plane's depth plus the slope-scaled bias; ``inf`` on background."""
        key = id(face_id)
        if self._limit is not None and self._limit[0] == key:
            return self._limit[1]
        height, width = face_id.shape
        flat_ids = face_id.reshape(-1)
        pixels = np.flatnonzero(flat_ids >= 0)
        limit = np.full(height * width, np.inf)
        depth, bias = self.depth_and_bias(flat_ids[pixels], pixels // width, pixels % width)
        limit[pixels] = depth + bias
        self._limit = (key, limit)
        return limit

    def depth_and_bias(self, ids: np.ndarray, rows: np.ndarray, cols: np.ndarray):
        """View depth of the plane of face ``ids`` through pixel centres, and the slope-scaled
        depth bias there (same shapes as the inputs)."""
        X, Y = self.xs[cols], self.ys[rows]
        nx, ny, nz, d = self.nx[ids], self.ny[ids], self.nz[ids], self.d[ids]
        if self.orthographic:
            dot = -nz  # n · (0, 0, -1)
            safe = np.where(np.abs(dot) > 1e-12, dot, 1e-12)
            depth = (nx * X + ny * Y - d) / -safe
            cos = np.abs(dot)
            scale = self.pixel_size
        else:
            dot = nx * X + ny * Y - nz  # n · q with q = (X, Y, -1)
            safe = np.where(np.abs(dot) > 1e-12, dot, 1e-12)
            depth = d / safe
            cos = np.abs(dot) / np.sqrt(X * X + Y * Y + 1.0)
            scale = self.pixel_size * np.abs(depth)
        tan = np.minimum(np.sqrt(np.maximum(1.0 - cos * cos, 0.0)) / np.maximum(cos, 1e-6), MAX_TAN)
        return depth, scale * (BIAS_CONSTANT + BIAS_SLOPE * tan)


def visible_samples(
    xy: np.ndarray,  # (p, 2) pixel coordinates
    depth: np.ndarray,  # (p,)
    face: np.ndarray,  # (p,) face of every sample
    face_id: np.ndarray,  # (H, W) id buffer, -1 on background
    faces: np.ndarray,  # (m, 3)
    planes: FacePlanes,
) -> np.ndarray:
    """Visibility ``(p,) bool`` of samples on faces (depth test with a slope-scaled bias, then the
    id test with the 1-ring and the 3×3 window)."""

    height, width = face_id.shape
    col = np.floor(xy[:, 0]).astype(np.int64)
    row = np.floor(xy[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height) & (depth >= planes.near)
    visible = np.zeros(len(xy), bool)
    idx = np.flatnonzero(inside)
    if len(idx) == 0:
        return visible
    col, row, f = col[idx], row[idx], face[idx]
    cc = np.clip(col[:, None] + _DC, 0, width - 1)
    rr = np.clip(row[:, None] + _DR, 0, height - 1)
    flat = rr * width + cc  # (k, 9)
    # depth test first (a gather from the per-pixel threshold); background never occludes
    limit = planes.depth_limit(face_id)
    ok = (depth[idx][:, None] <= limit[flat]).any(axis=1)
    # the id test (1-ring in the 3×3 window) for the samples the depth test rejects
    rest = np.flatnonzero(~ok)
    if len(rest):
        # far behind the seen surface everywhere in the window: no neighbour of f can be seen there
        # (the seen point of a 1-ring face lies within a few edge lengths of the sample)
        seen_ids = face_id.reshape(-1)[flat[rest]]
        seen_size = np.where(seen_ids >= 0, planes.size[np.maximum(seen_ids, 0)], 0.0).max(axis=1)
        reach = 2.0 * (planes.size[f[rest]] + seen_size)
        nearest = limit[flat[rest]].max(axis=1)
        rest = rest[depth[idx[rest]] - nearest <= reach]
    if len(rest):
        ids = face_id.reshape(-1)[flat[rest]]  # (r, 9)
        covered = ids >= 0
        safe_ids = np.where(covered, ids, 0)
        own = faces[f[rest]]  # (r, 3)
        ring = np.zeros(len(rest), bool)
        for c in range(3):
            seen = faces[safe_ids, c]  # (r, 9)
            hit = (seen[:, :, None] == own[:, None, :]).any(axis=2) & covered
            ring |= hit.any(axis=1)
        ok[rest] = ring
    visible[idx] = ok
    return visible


_DC = np.array([-1, 0, 1, -1, 0, 1, -1, 0, 1])
_DR = np.array([-1, -1, -1, 0, 0, 0, 1, 1, 1])


def visible_lines(
    curves: list[Curves],
    levels: list[np.ndarray],
    frame,
    size: tuple[int, int],
    buffer,
    min_length: float,
    cache: dict | None = None,
) -> LineSet:
    """Project, resample and hide ``curves``; the visible pieces as a :class:`LineSet`.

    ``buffer`` is a :class:`linestyle.raster.VisibilityBuffer` or just its ``(H, W)`` face-id image:
    depths are evaluated on the seen faces' planes where needed.
    """
    # segments never drawn at any level are dropped before projection
    kept = [c.split(lev >= 0, lev) for c, lev in zip(curves, levels)]
    xy, depth, offsets, closed, family, face, level = project_curves(
        [k[0] for k in kept], [k[1] for k in kept], frame.camera, size
    )
    n_poly = len(closed)
    lines = LineSet(
        size=tuple(size),
        points=xy,
        offsets=offsets,
        family=family,
        closed=closed,
        level=level,
        depth=depth.astype(np.float32),
        min_length=min_length,
    )
    if n_poly == 0:
        return lines
    # every sample takes the face of the segment it starts (the last one: of the segment it ends)
    starts = segment_starts(offsets, len(xy))
    point_face = np.empty(len(xy), np.int64)
    point_face[starts] = face
    point_face[offsets[1:] - 1] = face[offsets[1:] - 1 - np.arange(1, n_poly + 1)]
    faces = np.asarray(frame.faces)
    face_id = buffer if isinstance(buffer, np.ndarray) else buffer.face_id
    planes = FacePlanes(frame, size, cache)
    vis = visible_samples(xy, depth, point_face, face_id, faces, planes)
    seg_keep = vis[starts] & vis[starts + 1] & (level >= 0)
    return split_runs(lines, seg_keep, min_length)
