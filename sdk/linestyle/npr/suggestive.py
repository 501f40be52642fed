"""Suggestive contours (DeCarlo, Finkelstein, Rusinkiewicz, Santella 2003).

Points where the radial curvature ``kr`` vanishes and grows towards the viewer: ``kr = 0`` with
``Dw kr > 0`` (§3, definition 2). Following §4 the zero crossings of kr are found inside faces and kept
where the derivative test, normalised by ``n·v`` as in the paper's implementation, exceeds a
threshold, on front-facing surface seen at least θc = 10° away from the normal; the threshold (scaled by the feature size squared) and a
minimum run length in feature sizes (:mod:`linestyle.npr.levels`) remove the unstable, speckled
zero crossings of nearly flat or noisy regions.
"""

from __future__ import annotations

import numpy as np

from .context import FrameContext
from .curves import Curves, from_segments
from .zero_crossings import any3, corner_values, find_segments, max3

__all__ = ["THETA_C_DEGREES", "suggestive_contours"]

THETA_C_DEGREES = 10.0
COS_THETA_C = float(np.cos(np.radians(THETA_C_DEGREES)))


def suggestive_contours(ctx: FrameContext) -> Curves:
    view = ctx.view
    faces = ctx.faces
    kappa = ctx.levels.kappa
    ndotv_c = ctx.ndotv_corners
    # front-facing faces only (a corner may touch the contour)
    front = any3(ndotv_c > 0)
    dwkr_c = corner_values(view.dwkr, faces)
    # faces where the test cannot reach the lowest level are skipped early: with n·v > 0 at the
    # corners, an interpolated ratio never exceeds the largest corner ratio (mediant inequality)
    lowest = ctx.levels.thresholds("suggestive")[0] * kappa * kappa
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(ndotv_c > 0, dwkr_c / ndotv_c, -np.inf)
    front &= (max3(ratio) >= lowest) | (any3(ndotv_c <= 0) & any3(dwkr_c > 0))
    segs = find_segments(corner_values(view.kr, faces), ctx.topology.face_edges, front)
    if len(segs) == 0:
        return Curves.empty("suggestive")
    ndotv_e = segs.interpolate(ndotv_c)
    dwkr_e = segs.interpolate(dwkr_c)
    # DeCarlo et al.'s angle criterion: the view must be at least θc away from the normal, where
    # the radial direction (and so kr's zero set) is ill-defined
    valid = (ndotv_e > 0) & (ndotv_e < COS_THETA_C)
    with np.errstate(divide="ignore", invalid="ignore"):
        test = np.where(valid, dwkr_e / ndotv_e, -np.inf) / (kappa * kappa)
    keep = (test > 0).any(axis=1)
    segs = segs.subset(keep)
    test = test[keep]
    ends = segs.points(ctx.vertices, faces)
    weight = np.full(test.shape, kappa)
    return from_segments("suggestive", segs, ends, strength=test, weight=weight)
