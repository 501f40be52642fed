"""Hidden-line removal of object-space curves against a face-id / depth visibility buffer.

Curves are projected, resampled to at most one sample per pixel (depth interpolated perspective-
correctly, i.e. 1/z linear in the image), and every sample on face f is tested:

1. **id test** — visible if the id buffer at its pixel or one of the 8 neighbours holds f or a face
   of f's 1-ring (a face sharing a vertex with f). Lines lie *on* the surface, often on faces too
   thin or too grazing to own a pixel (contours by definition sit where faces turn edge-on), so
   exact id equality would lose them; the 1-ring and 3×3 window absorb that.
2. otherwise **depth test** — visible if its depth is at most the buffer depth of one of those pixels
   plus a *slope-scaled* bias: ``z · pixel · (c0 + c1 · tan θ)`` with θ the angle between the seen
   face's normal and the view direction (clamped). A constant bias fails at contours, where the
   depth of the surface changes by many pixels' worth per pixel.

A segment is kept when both its samples are visible; polylines are split where visibility changes
(:func:`linestyle.npr.lineset.split_runs`), and visible pieces shorter than the minimum length dropped.
"""

from __future__ import annotations

import numpy as np

from .curves import Curves, segment_starts
from .lineset import LineSet, family_code, split_runs

__all__ = ["project_curves", "visible_lines", "visible_samples"]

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
        inv_a = 1.0 / np.maximum(depth[a], 1e-12)
        inv_b = 1.0 / np.maximum(depth[b], 1e-12)
        new_depth = 1.0 / (inv_a + (inv_b - inv_a) * frac)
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


def _face_tangents(vertices: np.ndarray, faces: np.ndarray, camera) -> np.ndarray:
    """tan θ per face (θ between the face normal and the view direction), clamped, ``(m,)``."""
    p = vertices[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    view = camera.view_vectors(p.mean(axis=1))
    cos = np.abs(np.einsum("ij,ij->i", n, view))
    sin = np.sqrt(np.maximum(1.0 - cos * cos, 0.0))
    return np.minimum(sin / np.maximum(cos, 1e-6), MAX_TAN)


def visible_samples(
    xy: np.ndarray,  # (p, 2) pixel coordinates
    depth: np.ndarray,  # (p,)
    face: np.ndarray,  # (p,) face of every sample
    buffer,  # linestyle.raster.VisibilityBuffer
    faces: np.ndarray,  # (m, 3)
    face_tan: np.ndarray,  # (m,) tan θ
    pixel_size: float,  # pixel width at unit depth (perspective) or in scene units (ortho)
    orthographic: bool = False,
) -> np.ndarray:
    """Visibility ``(p,) bool`` of samples on faces (id test with 1-ring and 3×3, then depth)."""
    height, width = buffer.face_id.shape
    col = np.floor(xy[:, 0]).astype(np.int64)
    row = np.floor(xy[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height) & (depth > 0)
    visible = np.zeros(len(xy), bool)
    idx = np.flatnonzero(inside)
    if len(idx) == 0:
        return visible
    col, row, f = col[idx], row[idx], face[idx]
    dc = np.array([-1, 0, 1, -1, 0, 1, -1, 0, 1])
    dr = np.array([-1, -1, -1, 0, 0, 0, 1, 1, 1])
    cc = np.clip(col[:, None] + dc, 0, width - 1)
    rr = np.clip(row[:, None] + dr, 0, height - 1)
    ids = buffer.face_id[rr, cc]  # (k, 9)
    covered = ids >= 0
    seen = faces[np.where(covered, ids, 0)]  # (k, 9, 3)
    own = faces[f]  # (k, 3)
    shares = (seen[:, :, :, None] == own[:, None, None, :]).any(axis=(2, 3)) & covered
    ring_ok = shares.any(axis=1)
    # depth test with a slope-scaled bias; background never occludes
    zbuf = buffer.depth[rr, cc].astype(np.float64)
    tan = face_tan[np.where(covered, ids, 0)]
    scale = pixel_size if orthographic else pixel_size * zbuf
    bias = scale * (BIAS_CONSTANT + BIAS_SLOPE * tan)
    depth_ok = (~covered | (depth[idx][:, None] <= zbuf + bias)).any(axis=1)
    visible[idx] = ring_ok | depth_ok
    return visible


def visible_lines(
    curves: list[Curves],
    levels: list[np.ndarray],
    frame,
    size: tuple[int, int],
    buffer,
    min_length: float,
) -> LineSet:
    """Project, resample and hide ``curves``; the visible pieces as a :class:`LineSet`."""
    xy, depth, offsets, closed, family, face, level = project_curves(
        curves, levels, frame.camera, size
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
    left, right, _, _ = frame.camera.window(size)
    pixel_size = (right - left) / size[0]
    face_tan = _face_tangents(np.asarray(frame.vertices), faces, frame.camera)
    vis = visible_samples(
        xy, depth, point_face, buffer, faces, face_tan, pixel_size, frame.camera.orthographic
    )
    seg_keep = vis[starts] & vis[starts + 1] & (level >= 0)
    return split_runs(lines, seg_keep, min_length)
