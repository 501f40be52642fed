"""Apparent ridges (Judd, Durand, Adelson 2007).

View-dependent ridges: local maxima of the view-dependent curvature q1 along its direction t1,
``Dt1 q1 = 0`` and decreasing along t1, where |q1| is large (§4). q1 measures how fast the normal
turns per unit of *screen* distance, so it grows towards contours and apparent ridges include the
contours themselves (seen from the front they coincide with the silhouette). t1 has no sign: as for
ridges, it is oriented per face and the derivative negated at flipped corners. Both signs of q1 are
drawn (convex "ridges" and concave "valleys", as in the paper's figures): the field is the derivative
of |q1|, ``sign(q1) · Dt1 q1``.
"""

from __future__ import annotations

import numpy as np

from .context import FrameContext
from .curves import Curves, from_segments
from .zero_crossings import corner_values, face_gradients, find_segments, orient_corners

__all__ = ["apparent_ridges"]


def apparent_ridges(ctx: FrameContext) -> Curves:
    view = ctx.view
    faces = ctx.faces
    kappa = ctx.levels.kappa
    strength_c = corner_values(np.abs(view.q1) / kappa, faces)
    signs = orient_corners(view.t1, faces)
    q_sign = np.where(view.q1 < 0, -1.0, 1.0)
    e_c = corner_values(q_sign * view.dt1q1, faces) * signs
    candidate = strength_c.max(axis=1) >= ctx.levels.thresholds("apparent")[0]
    segs = find_segments(e_c, ctx.topology.face_edges, candidate)
    if len(segs) == 0:
        return Curves.empty("apparent")
    grad = face_gradients(ctx.vertices, faces, e_c, segs.face)
    t1 = view.t1[faces[segs.face]] * signs[segs.face][:, :, None]
    maximum = np.einsum("ij,ij->i", grad, t1.sum(axis=1)) < 0
    # the two sides of a crossing must agree on the sign of q1 (no ridge through q1 = 0)
    same_sign = np.abs(corner_values(q_sign, faces)[segs.face].sum(axis=1)) == 3
    strength = segs.interpolate(strength_c)
    keep = maximum & same_sign
    segs, strength = segs.subset(keep), strength[keep]
    ends = segs.points(ctx.vertices, faces)
    return from_segments("apparent", segs, ends, strength=strength, weight=strength * kappa)
