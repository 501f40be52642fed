"""Apparent ridges (Judd, Durand, Adelson 2007).

View-dependent ridges: local maxima of the view-dependent curvature q1 along its direction t1,
``Dt1 q1 = 0`` and decreasing along t1, where |q1| is large (§4). q1 measures how fast the normal
turns per unit of *screen* distance, so it grows without bound towards contours, and the contours
themselves are apparent ridges (§4: "contours are a subset of apparent ridges"). t1 has no sign: as
for ridges, it is oriented per face and the derivative negated at flipped corners. Both signs of q1
are drawn (convex and concave, as in the paper's figures): the field is the derivative of |q1|,
``sign(q1) · Dt1 q1``.

Near a contour q1 is only finite because sec θ is clamped (:mod:`linestyle.view`); inside that band
(|n·v| below 1 / max_secant) Dt1 q1 is numerical noise, so the band is not searched, and the contour
(the zero set of n·v) is taken as the apparent ridge there, with the clamped |q1| as its strength —
which is where the search would converge without the clamp.
"""

from __future__ import annotations

import numpy as np

from .context import FrameContext
from .curves import Curves, from_segments
from .zero_crossings import corner_values, face_gradients, find_segments, max3, orient_corners

__all__ = ["apparent_ridges"]


def apparent_ridges(ctx: FrameContext) -> Curves:
    view = ctx.view
    faces = ctx.faces
    kappa = ctx.levels.kappa
    lowest = ctx.levels.thresholds("apparent")[0]
    strength_c = corner_values(np.abs(view.q1) / kappa, faces)
    ndotv_c = ctx.ndotv_corners
    band = 1.0 / view.max_secant
    strong = max3(strength_c) >= lowest
    # 1. the search, on front-facing surface outside the clamped band around the contour
    signs = orient_corners(view.t1, faces)
    q_sign = np.where(view.q1 < 0, -1.0, 1.0)
    e_c = corner_values(q_sign * view.dt1q1, faces) * signs
    candidate = strong & (max3(ndotv_c) >= band)
    segs = find_segments(e_c, ctx.topology.face_edges, candidate)
    parts = []
    if len(segs):
        grad = face_gradients(ctx.vertices, faces, e_c, segs.face)
        t1 = view.t1[faces[segs.face]] * signs[segs.face][:, :, None]
        maximum = np.einsum("ij,ij->i", grad, t1.sum(axis=1)) < 0
        # the two sides of a crossing must agree on the sign of q1 (no ridge through q1 = 0)
        same_sign = np.abs(corner_values(q_sign, faces)[segs.face].sum(axis=1)) == 3
        # and lie outside the band (its ends, not only a corner of the face)
        ndotv_e = segs.interpolate(ndotv_c)
        outside = (ndotv_e >= band).all(axis=1)
        strength = segs.interpolate(strength_c)
        keep = maximum & same_sign & outside
        segs, strength = segs.subset(keep), strength[keep]
        ends = segs.points(ctx.vertices, faces)
        parts.append(
            from_segments("apparent", segs, ends, strength=strength, weight=strength * kappa)
        )
    # 2. the contour, where q1 has its (clamped) maximum
    contour = find_segments(ndotv_c, ctx.topology.face_edges, strong)
    if len(contour):
        strength = contour.interpolate(strength_c)
        ends = contour.points(ctx.vertices, faces)
        parts.append(
            from_segments("apparent", contour, ends, strength=strength, weight=strength * kappa)
        )
    if not parts:
        return Curves.empty("apparent")
    return Curves.concat(parts)
