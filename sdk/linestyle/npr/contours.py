"""Contours (occluding contours: n·v = 0) and mesh boundaries.

Contours are the zero set of ``n·v`` interpolated linearly inside the faces (DeCarlo et al. 2003 §2,
"interpolated contours"), which gives smooth, connected loops instead of the jagged edge-based
silhouette of a polygon mesh. Boundaries are the mesh edges with a single face.

Hard-surface models need one more thing: a vertex normal averaged across a sharp edge (a box corner)
makes n·v cross zero in the middle of flat faces and misses the real silhouette, the sharp edge
itself. So, like "auto smooth" in a DCC, faces are grouped into smooth fans around every vertex that
touches a *sharp* edge (dihedral angle above :data:`SHARP_DEGREES`), n·v is interpolated from the
fans' normals per face corner, and sharp edges between a front- and a back-facing face are contour
edges. Meshes without sharp edges are untouched.
"""

from __future__ import annotations

import numpy as np

from .context import FrameContext
from .curves import Curves, from_edges, from_segments
from .zero_crossings import corner_values, find_segments, rotate

__all__ = ["SHARP_DEGREES", "boundaries", "contours", "corner_normals"]

SHARP_DEGREES = 60.0
CACHE_NAME = "linestyle.npr.contours"


def _sharp_edges(ctx: FrameContext) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.abs(ctx.dihedral) > np.radians(SHARP_DEGREES)


def _fan_labels(ctx: FrameContext, sharp: np.ndarray) -> np.ndarray:
    """Smooth-fan label of every face corner ``(m, 3)``: corners around a vertex joined across
    its non-sharp manifold edges share a label."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    faces, topo = ctx.faces, ctx.topology
    m = len(faces)
    join = np.flatnonzero(topo.manifold & ~sharp)
    f, g = topo.edge_faces[join, 0], topo.edge_faces[join, 1]
    src, dst = [], []
    for end in (0, 1):
        v = topo.edges[join, end]
        cf = np.argmax(faces[f] == v[:, None], axis=1)
        cg = np.argmax(faces[g] == v[:, None], axis=1)
        src.append(f * 3 + cf)
        dst.append(g * 3 + cg)
    src, dst = np.concatenate(src), np.concatenate(dst)
    graph = coo_matrix((np.ones(len(src), np.int8), (src, dst)), shape=(3 * m, 3 * m))
    _, labels = connected_components(graph, directed=False)
    return labels.reshape(m, 3)


def corner_normals(ctx: FrameContext) -> tuple[np.ndarray, np.ndarray] | None:
    """Fan normals of the corners at vertices touching a sharp edge: ``(use (m, 3) bool,
    normals (k, 3))`` for the k corners where ``use``; None when no edge is sharp."""
    sharp = _sharp_edges(ctx)
    if not sharp.any():
        return None
    rigid = getattr(ctx.frame, "rigid", None)
    if rigid is None:
        return _corner_normals(ctx, sharp, ctx.vertices)
    # rigid motion: the rest pose's corner normals, rotated
    key = (CACHE_NAME, "corner_normals", rigid.key, ctx.frame.topology_key)
    rest = ctx.cache.get(key)
    if rest is None:
        rest = _corner_normals(ctx, sharp, rigid.rest_vertices)
        ctx.cache[key] = rest
    use, normals = rest
    return use, rotate(normals, rigid.matrix)


def _corner_normals(ctx, sharp, vertices) -> tuple[np.ndarray, np.ndarray]:
    from .. import mesh

    faces = ctx.faces
    touching = np.zeros(len(vertices), bool)
    touching[ctx.topology.edges[sharp].ravel()] = True
    use = touching[faces]
    labels = _fan_labels(ctx, sharp)
    fn = mesh.face_normals(vertices, faces)
    angles = mesh.corner_angles(vertices, faces)
    n_labels = int(labels.max()) + 1
    flat = labels.ravel()
    summed = np.stack(
        [
            np.bincount(flat, weights=(angles * fn[:, c, None]).ravel(), minlength=n_labels)
            for c in range(3)
        ],
        axis=1,
    )
    summed /= np.maximum(np.linalg.norm(summed, axis=1, keepdims=True), 1e-300)
    return use, summed[labels[use]]


def contours(ctx: FrameContext) -> Curves:
    """Zero crossings of n·v inside faces, chained through shared edges; plus sharp silhouette
    edges on hard-surface meshes."""
    split = corner_normals(ctx)
    values = corner_values(ctx.ndotv, ctx.faces)
    if split is not None:
        use, normals = split
        view = ctx.view_vectors[ctx.faces[use]]  # (k, 3)
        values[use] = np.einsum("ij,ij->i", normals, view)
    segs = find_segments(values, ctx.topology.face_edges)
    ends = segs.points(ctx.vertices, ctx.faces)
    smooth = from_segments("contours", segs, ends)
    smooth = Curves.concat([smooth, _seam_silhouettes(ctx)])
    if split is None:
        return smooth
    sharp = np.flatnonzero(_sharp_edges(ctx))
    edges = ctx.topology.edges[sharp]
    f, g = ctx.topology.edge_faces[sharp, 0], ctx.topology.edge_faces[sharp, 1]
    from .. import mesh

    fn_f = mesh.face_normals(ctx.vertices, ctx.faces[f])
    fn_g = mesh.face_normals(ctx.vertices, ctx.faces[g])
    mid = 0.5 * (ctx.vertices[edges[:, 0]] + ctx.vertices[edges[:, 1]])
    view = ctx.frame.camera.view_vectors(mid)
    sf = np.einsum("ij,ij->i", fn_f, view)
    sg = np.einsum("ij,ij->i", fn_g, view)
    silhouette = sf * sg < 0
    front = np.where(sf > 0, f, g)[silhouette]
    hard = from_edges("contours", edges[silhouette], front, ctx.vertices)
    return Curves.concat([smooth, hard])


def _seam_silhouettes(ctx: FrameContext) -> Curves:
    """Authored hard edges between a front- and a back-facing face (the mesh is split there, so no
    zero crossing of n·v reaches them)."""
    seams = ctx.seams
    if seams is None:
        return Curves.empty("contours")
    from .. import mesh

    edges, f, g, _ = seams
    fn_f = mesh.face_normals(ctx.vertices, ctx.faces[f])
    fn_g = mesh.face_normals(ctx.vertices, ctx.faces[g])
    mid = 0.5 * (ctx.vertices[edges[:, 0]] + ctx.vertices[edges[:, 1]])
    view = ctx.frame.camera.view_vectors(mid)
    sf = np.einsum("ij,ij->i", fn_f, view)
    sg = np.einsum("ij,ij->i", fn_g, view)
    silhouette = sf * sg < 0
    front = np.where(sf > 0, f, g)[silhouette]
    return from_edges("contours", edges[silhouette], front, ctx.vertices)


def seam_mask(ctx: FrameContext) -> np.ndarray:
    """Which ``ctx.topology.edges`` are one side of an authored hard edge (not an open boundary)."""
    out = np.zeros(len(ctx.topology.edges), bool)
    seams = ctx.seams
    if seams is None:
        return out
    weld = ctx.frame.weld
    edges, f, g, _ = seams
    n = int(len(ctx.vertices))
    topo_key = np.sort(ctx.topology.edges, axis=1)
    topo_code = topo_key[:, 0] * n + topo_key[:, 1]
    # both sides: f's edge as given, g's edge is g's two vertices welded to the same points
    side_g = []
    for end in (0, 1):
        target = weld[edges[:, end]]
        corner = np.argmax(weld[ctx.faces[g]] == target[:, None], axis=1)
        side_g.append(ctx.faces[g][np.arange(len(g)), corner])
    other = np.stack(side_g, axis=1)
    codes = []
    for e in (edges, other):
        k = np.sort(e, axis=1)
        codes.append(k[:, 0] * n + k[:, 1])
    out[np.isin(topo_code, np.concatenate(codes))] = True
    return out


def boundaries(ctx: FrameContext) -> Curves:
    """Edges with exactly one face, chained through shared vertices (authored hard edges, where the
    mesh was split, are not boundaries: they are creases and, when turned away, contours)."""
    topo = ctx.topology
    boundary = topo.boundary
    if ctx.seams is not None:
        boundary = boundary & ~seam_mask(ctx)
    which = np.flatnonzero(boundary)
    return from_edges("boundaries", topo.edges[which], topo.edge_faces[which, 0], ctx.vertices)
