"""Creases (edges with a large dihedral angle) and material boundaries (edges between face groups).

What Blender's Freestyle / Line Art call "crease" and "material boundary" edges, for hard-surface
models. The crease strength is the unsigned dihedral angle in degrees (convex and concave alike);
material boundaries are manifold edges whose two faces belong to different meshes of the frame's
``meshes`` ranges or, when the frame carries them, different ``face_groups`` (GeomSubsets). Authored
hard edges (normal discontinuities, where the reader split the mesh) are creases with their angle.
"""

from __future__ import annotations

import numpy as np

from .context import FrameContext
from .curves import Curves, from_edges

__all__ = ["creases", "material_boundaries"]


def creases(ctx: FrameContext, minimum_degrees: float | None = None) -> Curves:
    angle = np.degrees(np.abs(ctx.dihedral))
    lowest = ctx.levels.thresholds("creases")[0] if minimum_degrees is None else minimum_degrees
    with np.errstate(invalid="ignore"):
        which = np.flatnonzero(angle >= lowest)
    topo = ctx.topology
    edges, faces, strength = topo.edges[which], topo.edge_faces[which, 0], angle[which]
    seams = ctx.seams
    if seams is not None:  # authored hard edges: the mesh is split there, their angle is kept
        s_edges, f, _, s_angle = seams
        s_deg = np.degrees(np.abs(s_angle))
        keep = s_deg >= lowest
        edges = np.concatenate([edges, s_edges[keep]])
        faces = np.concatenate([faces, f[keep]])
        strength = np.concatenate([strength, s_deg[keep]])
    return from_edges("creases", edges, faces, ctx.vertices, strength)


def _face_groups(frame) -> np.ndarray | None:
    groups = getattr(frame, "face_groups", None)
    if groups is not None:
        return np.asarray(groups)
    if len(frame.meshes) <= 1:
        return None
    out = np.zeros(len(frame.faces), np.int64)
    for i, r in enumerate(frame.meshes):
        out[r.face_start : r.face_stop] = i
    return out


def material_boundaries(ctx: FrameContext) -> Curves:
    groups = _face_groups(ctx.frame)
    if groups is None:
        return Curves.empty("materials")
    topo = ctx.topology
    manifold = np.flatnonzero(topo.manifold)
    f = topo.edge_faces[manifold]
    which = manifold[groups[f[:, 0]] != groups[f[:, 1]]]
    return from_edges("materials", topo.edges[which], topo.edge_faces[which, 0], ctx.vertices)
