"""Ridges and valleys (Ohtake, Belyaev, Seidel 2004).

A ridge is where the larger-magnitude principal curvature k1 > 0 has a maximum along its own line of
curvature: ``e = ∂k1/∂d1 = 0`` with e decreasing along d1; a valley is the same for a minimum of
k1 < 0 (a ridge of −k1). The principal direction d1 has no sign, so per face d1 is oriented like the
face's first corner and e negated at the corners that were flipped before interpolating (§3); the
extremum test uses the face gradient of the oriented e against the face's mean oriented d1.
Strength is the anisotropy ``(±k1 − |k2|)`` in units of the curvature scale, and runs must carry
enough ``∫ strength κ ds`` (the paper's ridge-strength filter), see :mod:`linestyle.npr.levels`.
"""

from __future__ import annotations

import numpy as np

from .context import FrameContext
from .curves import Curves, from_edges, from_segments
from .zero_crossings import corner_values, face_gradients, find_segments, max3

__all__ = ["ridges", "ridges_and_valleys", "valleys"]

E_NOISE = 1e-3  # |∂k1/∂d1| below this fraction of κ² is numerical noise


def _extrema(ctx: FrameContext, sign: float, family: str, signs=None) -> Curves:
    curv = ctx.curvature
    faces = ctx.faces
    kappa = ctx.levels.kappa
    k1 = sign * curv.k1
    strength_v = (k1 - np.abs(curv.k2)) / kappa
    strength_c = corner_values(strength_v, faces)
    # an end's strength interpolates the corners': faces below the lowest level cannot draw
    lowest = ctx.levels.thresholds(family)[0]
    candidate = max3(strength_c) >= lowest
    if signs is None:
        signs = ctx.d1_signs
    e_c = corner_values(sign * curv.dcurv[:, 0], faces) * signs
    # A zero crossing of e where e is only rounding noise (k1 constant, as around a cylinder) is no
    # extremum: e must reach a small fraction of κ² (a real ridge of width w has |e| ~ κ / w).
    candidate &= np.abs(e_c).max(axis=1) >= E_NOISE * kappa * kappa
    segs = find_segments(e_c, ctx.topology.face_edges, candidate)
    if len(segs) == 0:
        return _hard_edges(ctx, sign, family)
    grad = face_gradients(ctx.vertices, faces, e_c, segs.face)
    d1 = curv.d1[faces[segs.face]] * signs[segs.face][:, :, None]
    direction = d1.sum(axis=1)
    maximum = np.einsum("ij,ij->i", grad, direction) < 0
    strength = segs.interpolate(strength_c)
    keep = maximum & (strength > 0).any(axis=1)
    segs, strength = segs.subset(keep), strength[keep]
    ends = segs.points(ctx.vertices, faces)
    weight = np.maximum(strength, 0.0) * kappa
    found = from_segments(family, segs, ends, strength=strength, weight=weight)
    return Curves.concat([found, _hard_edges(ctx, sign, family)])


def _hard_edges(ctx: FrameContext, sign: float, family: str) -> Curves:
    """Authored hard edges sharper than the lowest crease level: convex ones are ridges, concave
    ones valleys, at every level (curvature is infinite there; the split mesh's faces are flat)."""
    seams = ctx.seams
    if seams is None:
        return Curves.empty(family)
    edges, f, _, angle = seams
    lowest = np.radians(ctx.levels.thresholds("creases")[0])
    which = np.flatnonzero(sign * angle >= lowest)
    if not len(which):
        return Curves.empty(family)
    curves = from_edges(family, edges[which], f[which], ctx.vertices)
    # infinite strength and run weight: only the run-length minimum can drop a hard edge
    return Curves(
        curves.family,
        curves.points,
        curves.offsets,
        curves.closed,
        curves.face,
        curves.strength,
        np.full(len(curves.weight), np.inf),
    )


def ridges(ctx: FrameContext, signs=None) -> Curves:
    """Maxima of k1 > 0 along d1."""
    return _extrema(ctx, 1.0, "ridges", signs)


def valleys(ctx: FrameContext, signs=None) -> Curves:
    """Minima of k1 < 0 along d1."""
    return _extrema(ctx, -1.0, "valleys", signs)


def ridges_and_valleys(ctx: FrameContext) -> tuple[Curves, Curves]:
    return ridges(ctx), valleys(ctx)
