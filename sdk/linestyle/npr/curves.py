"""``Curves``: chained object-space polylines of one family before projection and visibility.

Families produce segments (zero crossings inside faces, or mesh edges) with a *strength* per segment
in units of the sequence's scales (:mod:`linestyle.npr.levels`); :func:`from_segments` /
:func:`from_edges` chain them, and :func:`assign_levels` turns strengths into the highest level at
which each segment is drawn — a threshold on the strength *and* a minimum on the run it belongs to
(the connected stretch above that level's threshold must be long / strong enough, Ohtake et al. 2004
§4's ridge-strength filter), which removes the speckle of short isolated pieces on scanned meshes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .chain import chain_segments
from .lineset import run_labels, split_polylines
from .zero_crossings import Segments

__all__ = ["Curves", "assign_levels", "from_edges", "from_segments"]


@dataclass(frozen=True, eq=False)
class Curves:
    """Chained 3D polylines of one family.

    Attributes
    ----------
    family : str
    points : (p, 3) float64 world space
    offsets : (c + 1,) int64
    closed : (c,) bool
    face : (p - c,) int64 the face each segment lies in (for visibility)
    strength : (p - c,) float64 per-segment strength (``inf`` for families without levels)
    weight : (p - c,) float64 what a segment contributes to its run's total (for the run filter)
    """

    family: str
    points: np.ndarray
    offsets: np.ndarray
    closed: np.ndarray
    face: np.ndarray
    strength: np.ndarray
    weight: np.ndarray

    def __len__(self) -> int:
        return len(self.closed)

    @property
    def segment_count(self) -> int:
        return len(self.points) - len(self.closed)

    @classmethod
    def empty(cls, family: str) -> Curves:
        z = np.zeros(0)
        return cls(
            family,
            np.zeros((0, 3)),
            np.zeros(1, np.int64),
            np.zeros(0, bool),
            np.zeros(0, np.int64),
            z,
            z,
        )

    @classmethod
    def concat(cls, parts: list[Curves]) -> Curves:
        """Curves of one family one after another (chains are not joined)."""
        family = parts[0].family if parts else ""
        parts = [p for p in parts if p.segment_count]
        if not parts:
            return cls.empty(family)
        if len(parts) == 1:
            return parts[0]
        offsets, base = [np.zeros(1, np.int64)], 0
        for p in parts:
            offsets.append(p.offsets[1:] + base)
            base += len(p.points)
        return cls(
            parts[0].family,
            np.concatenate([p.points for p in parts]),
            np.concatenate(offsets),
            np.concatenate([p.closed for p in parts]),
            np.concatenate([p.face for p in parts]),
            np.concatenate([p.strength for p in parts]),
            np.concatenate([p.weight for p in parts]),
        )

    def split(self, seg_keep: np.ndarray, *seg_arrays: np.ndarray):
        """The runs of kept segments as new curves (and the matching rows of ``seg_arrays``)."""
        seg_keep = np.asarray(seg_keep, bool)
        if seg_keep.all():
            return (self, *seg_arrays)
        pts, segs, offsets, poly, closed = split_polylines(
            self.points, self.offsets, self.closed, seg_keep
        )
        out = Curves(
            self.family,
            self.points[pts],
            offsets,
            closed,
            self.face[segs],
            self.strength[segs],
            self.weight[segs],
        )
        return (out, *(a[segs] for a in seg_arrays))

    def segment_lengths(self) -> np.ndarray:
        start = segment_starts(self.offsets, len(self.points))
        d = self.points[start + 1] - self.points[start]
        return np.sqrt(np.einsum("ij,ij->i", d, d))


def segment_starts(offsets: np.ndarray, n_points: int) -> np.ndarray:
    is_last = np.zeros(n_points, bool)
    is_last[offsets[1:] - 1] = True
    return np.flatnonzero(~is_last)


def from_segments(
    family: str,
    segments: Segments,
    ends: np.ndarray,  # (s, 2, 3) world positions of both ends
    strength: np.ndarray | None = None,  # (s, 2) per-end strength
    weight: np.ndarray | None = None,  # (s, 2) per-end run weight density (per unit length)
) -> Curves:
    """Chain zero-crossing segments through the mesh edges their ends lie on."""
    if len(segments) == 0:
        return Curves.empty(family)
    chains = chain_segments(segments.edge)
    seg, end = chains.point_ends()
    points = ends[seg, end]
    order = chains.segment
    face = segments.face[order]
    n = len(order)
    if strength is None:
        seg_strength = np.full(n, np.inf)
    else:
        seg_strength = np.minimum(strength[order, 0], strength[order, 1])
    offsets = chains.point_offsets
    start = segment_starts(offsets, len(points))
    d = points[start + 1] - points[start]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    if weight is None:
        seg_weight = length
    else:
        seg_weight = 0.5 * (weight[order, 0] + weight[order, 1]) * length
    return Curves(family, points, offsets, chains.closed, face, seg_strength, seg_weight)


def from_edges(
    family: str,
    edges: np.ndarray,  # (k, 2) vertex ids
    edge_face: np.ndarray,  # (k,) a face on each edge
    vertices: np.ndarray,
    strength: np.ndarray | None = None,  # (k,) per edge
) -> Curves:
    """Chain mesh edges (boundaries, creases) through shared vertices."""
    if len(edges) == 0:
        return Curves.empty(family)
    chains = chain_segments(edges)
    seg, end = chains.point_ends()
    points = vertices[edges[seg, end]]
    order = chains.segment
    offsets = chains.point_offsets
    start = segment_starts(offsets, len(points))
    d = points[start + 1] - points[start]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    seg_strength = np.full(len(order), np.inf) if strength is None else strength[order]
    return Curves(family, points, offsets, chains.closed, edge_face[order], seg_strength, length)


def assign_levels(
    curves: Curves,
    thresholds: np.ndarray,  # (4,) strength thresholds of levels 0..3, non-decreasing
    run_minimum: np.ndarray,  # (4,) minimum run total weight per level, non-decreasing
    length_minimum: np.ndarray | None = None,  # (4,) or per segment (k, 4): minimum run length
) -> np.ndarray:
    """The highest level (−1 = never) at which every segment is drawn, ``(p − c,) int8``.

    ``length_minimum`` per segment (``(k, 4)``, e.g. relative to each segment's own mesh) applies
    to a run the largest minimum of its segments."""
    thresholds = np.asarray(thresholds, np.float64)
    run_minimum = np.asarray(run_minimum, np.float64)
    length_minimum = (
        np.zeros(len(thresholds)) if length_minimum is None else np.asarray(length_minimum, float)
    )
    seg_length = curves.segment_lengths() if length_minimum.any() else None
    k = curves.segment_count
    level = np.full(k, -1, np.int8)
    if k == 0:
        return level
    base = (curves.strength[:, None] >= thresholds[None, :]).sum(axis=1) - 1
    for lev in range(len(thresholds)):
        keep = base >= lev
        if not keep.any():
            break
        labels, n_runs = run_labels(curves.offsets, curves.closed, keep)
        total = np.bincount(labels[keep], weights=curves.weight[keep], minlength=n_runs)
        good = keep.copy()
        passed = total >= run_minimum[lev]
        if seg_length is not None:
            run_length = np.bincount(labels[keep], weights=seg_length[keep], minlength=n_runs)
            if length_minimum.ndim == 2:
                run_min = np.zeros(n_runs)
                np.maximum.at(run_min, labels[keep], length_minimum[keep, lev])
                passed &= run_length >= run_min
            else:
                passed &= run_length >= length_minimum[lev]
        good[keep] = passed[labels[keep]]
        level[good] = lev
    return level
