"""Contours (occluding contours: n·v = 0) and mesh boundaries.

Contours are the zero set of the per-vertex ``n·v`` interpolated linearly inside the faces (DeCarlo
et al. 2003 §2, "interpolated contours"), which gives smooth, connected loops instead of the jagged
edge-based silhouette of a polygon mesh. Boundaries are the mesh edges with a single face.
"""

from __future__ import annotations

import numpy as np

from .context import FrameContext
from .curves import Curves, from_edges, from_segments
from .zero_crossings import corner_values, find_segments

__all__ = ["boundaries", "contours"]


def contours(ctx: FrameContext) -> Curves:
    """Zero crossings of n·v inside faces, chained through shared edges."""
    values = corner_values(ctx.ndotv, ctx.faces)
    segs = find_segments(values, ctx.topology.face_edges)
    ends = segs.points(ctx.vertices, ctx.faces)
    return from_segments("contours", segs, ends)


def boundaries(ctx: FrameContext) -> Curves:
    """Edges with exactly one face, chained through shared vertices."""
    topo = ctx.topology
    which = np.flatnonzero(topo.boundary)
    return from_edges("boundaries", topo.edges[which], topo.edge_faces[which, 0], ctx.vertices)
