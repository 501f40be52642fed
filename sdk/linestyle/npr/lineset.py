"""``LineSet``: visible NPR polylines in image coordinates, labelled by family and level.

Polylines are stored flat (structure of arrays): all points one after another, ``offsets`` delimiting
polylines, a family code per polyline and a *level* per segment (two consecutive points) — the
highest of the four named levels (0 = most lines … 3 = fewest) at which the segment is still drawn.
A level is therefore a mask over the lines of a family and never needs a second extraction
(:meth:`LineSet.at_level`). Families without levels (contours, boundaries) have level 3 everywhere.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["FAMILIES", "LEVELS", "LineSet", "run_labels", "split_polylines", "split_runs"]

#: Every line family, in drawing / SVG order.
FAMILIES = (
    "contours",
    "boundaries",
    "suggestive",
    "ridges",
    "valleys",
    "apparent",
    "creases",
    "materials",
)
#: Families whose four levels differ (the others are the same at every level).
LEVELED = ("suggestive", "ridges", "valleys", "apparent", "creases")
LEVELS = (0, 1, 2, 3)
_CODE = {name: i for i, name in enumerate(FAMILIES)}


def family_code(name: str) -> int:
    return _CODE[name]


@dataclass(frozen=True, eq=False)
class LineSet:
    """Polylines in pixel coordinates (x right, y down; pixel (i, j) centre at (j + .5, i + .5)).

    Attributes
    ----------
    size : (width, height)
    points : (p, 2) float64
    offsets : (c + 1,) int64
        Polyline ``i`` is ``points[offsets[i]:offsets[i + 1]]`` (at least two points).
    family : (c,) int8
        Index into :data:`FAMILIES`.
    closed : (c,) bool
        Closed polylines repeat their first point at the end.
    level : (p - c,) int8
        Highest level (0..3) at which each segment is drawn, in :meth:`segment_starts` order.
    depth : (p,) float32
        View depth of every point (positive distance along the viewing axis).
    min_length : float
        Pieces shorter than this many pixels are dropped when a level mask splits a polyline.
    """

    size: tuple[int, int]
    points: np.ndarray
    offsets: np.ndarray
    family: np.ndarray
    closed: np.ndarray
    level: np.ndarray
    depth: np.ndarray
    min_length: float = 0.0

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def empty(cls, size: tuple[int, int], min_length: float = 0.0) -> LineSet:
        return cls(
            size=tuple(size),
            points=np.zeros((0, 2)),
            offsets=np.zeros(1, np.int64),
            family=np.zeros(0, np.int8),
            closed=np.zeros(0, bool),
            level=np.zeros(0, np.int8),
            depth=np.zeros(0, np.float32),
            min_length=min_length,
        )

    @classmethod
    def concat(cls, parts: Iterable[LineSet], size=None) -> LineSet:
        parts = list(parts)
        if not parts:
            return cls.empty(size or (1, 1))
        size = tuple(size or parts[0].size)
        offsets = [np.zeros(1, np.int64)]
        base = 0
        for p in parts:
            offsets.append(p.offsets[1:] + base)
            base += len(p.points)
        return cls(
            size=size,
            points=np.concatenate([p.points for p in parts]),
            offsets=np.concatenate(offsets),
            family=np.concatenate([p.family for p in parts]),
            closed=np.concatenate([p.closed for p in parts]),
            level=np.concatenate([p.level for p in parts]),
            depth=np.concatenate([p.depth for p in parts]),
            min_length=parts[0].min_length,
        )

    # -- inspection ---------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.family)

    def __repr__(self) -> str:
        names = {FAMILIES[c]: int(n) for c, n in zip(*np.unique(self.family, return_counts=True))}
        return f"LineSet({self.size[0]}x{self.size[1]}, {len(self)} polylines, {names})"

    @property
    def families(self) -> list[str]:
        """Names of the families present, in :data:`FAMILIES` order."""
        return [FAMILIES[c] for c in np.unique(self.family)]

    def polylines(self) -> list[np.ndarray]:
        """The polylines as a list of ``(k, 2)`` arrays (views into :attr:`points`)."""
        return [self.points[a:b] for a, b in zip(self.offsets[:-1], self.offsets[1:])]

    def segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every drawn segment: ``start (k, 2)``, ``end (k, 2)`` and its ``level (k,)`` (int8)."""
        start = self.segment_starts()
        return self.points[start], self.points[start + 1], self.level

    def segment_starts(self) -> np.ndarray:
        """Index of the first point of every segment, ``(k,)`` with ``k = p − c``."""
        return self._segment_index[0]

    def segment_polyline(self) -> np.ndarray:
        """The polyline of every segment, ``(k,)``."""
        return self._segment_index[1]

    @functools.cached_property
    def _segment_index(self) -> tuple[np.ndarray, np.ndarray]:
        counts = np.diff(self.offsets) - 1
        poly = np.repeat(np.arange(len(counts)), counts)
        return np.arange(len(poly)) + poly, poly

    def length(self) -> np.ndarray:
        """Pixel length of every polyline, ``(c,)``."""
        return np.bincount(
            self.segment_polyline(), weights=self._segment_length, minlength=len(self)
        )

    @functools.cached_property
    def _segment_length(self) -> np.ndarray:
        starts = self.segment_starts()
        d = self.points[starts + 1] - self.points[starts]
        return np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)

    # -- selection ----------------------------------------------------------------------------
    def of(self, families: str | Iterable[str]) -> LineSet:
        """The polylines of one family or several."""
        if isinstance(families, str):
            families = (families,)
        codes = [_check_family(f) for f in families]
        return self._take(np.isin(self.family, codes))

    def at_level(self, family: str, level: int) -> LineSet:
        """The lines of ``family`` drawn at ``level`` (0 = most … 3 = fewest)."""
        return self.select({family: level})

    def select(self, levels: Mapping[str, int]) -> LineSet:
        """The union of several families, each at its own level: ``{"ridges": 1, "contours": 0}``."""
        return split_runs(self, self.select_mask(levels), 0.0)

    def select_mask(self, levels: Mapping[str, int]) -> np.ndarray:
        """Which segments :meth:`select` keeps, ``(p − c,) bool`` in :meth:`segment_starts` order.

        A segment is kept when its family is selected, its level is at least the family's selected
        level, and the run of such segments it belongs to is at least :attr:`min_length` px long.
        """
        poly_of_seg = self.segment_polyline()
        seg_family = self.family[poly_of_seg]
        seg_keep = np.zeros(len(poly_of_seg), bool)
        for name, lev in levels.items():
            code = _check_family(name)
            lev = check_level(name, lev)
            seg_keep |= (seg_family == code) & (self.level >= lev)
        if self.min_length > 0 and seg_keep.any():
            seg_len = self._segment_length
            labels, n_runs = run_labels(self.offsets, self.closed, seg_keep)
            total = np.bincount(labels[seg_keep], weights=seg_len[seg_keep], minlength=n_runs)
            seg_keep[seg_keep] = total[labels[seg_keep]] >= self.min_length
        return seg_keep

    def _take(self, keep_poly: np.ndarray) -> LineSet:
        idx = np.flatnonzero(keep_poly)
        counts = np.diff(self.offsets)[idx]
        starts = self.offsets[idx]
        pts = _ranges(starts, counts)
        segs = _ranges(starts - idx, counts - 1)
        return LineSet(
            size=self.size,
            points=self.points[pts],
            offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            family=self.family[idx],
            closed=self.closed[idx],
            level=self.level[segs],
            depth=self.depth[pts],
            min_length=self.min_length,
        )


def _check_family(name: str) -> int:
    if name not in _CODE:
        raise ConfigError(f"unknown line family {name!r}; choose from {', '.join(FAMILIES)}")
    return _CODE[name]


def check_level(family: str, level) -> int:
    """``level`` as an int in 0..3 (ints or "0".."3"), else a one-line ConfigError."""
    if isinstance(level, (int, np.integer)) and not isinstance(level, bool) and 0 <= level <= 3:
        return int(level)
    if isinstance(level, str) and level.strip() in {"0", "1", "2", "3"}:
        return int(level)
    raise ConfigError(
        f"unknown level {level!r} for {family}; levels are 0 (most lines) .. 3 (fewest)"
    )


def run_labels(offsets: np.ndarray, closed: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, int]:
    """Label maximal runs of kept segments: ``(labels (k,), n_runs)``, −1 for dropped segments.

    A run through the seam of a closed polyline (kept at both its first and last segment) is one run.
    """
    n_poly = len(closed)
    n_seg = np.diff(offsets) - 1
    seg_off = np.concatenate([[0], np.cumsum(n_seg)]).astype(np.int64)
    k = int(seg_off[-1])
    keep = np.asarray(keep, bool)
    labels = np.full(k, -1, np.int64)
    if k == 0:
        return labels, 0
    first = np.zeros(k, bool)
    first[seg_off[:-1][n_seg > 0]] = True
    prev = np.concatenate([[False], keep[:-1]]) & ~first
    start = keep & ~prev
    ids = np.cumsum(start) - 1
    labels[keep] = ids[keep]
    n_runs = int(start.sum())
    # merge the last run of a closed polyline into its first when both touch the seam
    has = n_seg > 0
    first_seg = seg_off[:-1]
    last_seg = seg_off[1:] - 1
    wrap = closed & has
    wrap_idx = np.flatnonzero(wrap)
    if len(wrap_idx):
        fs, ls = first_seg[wrap_idx], last_seg[wrap_idx]
        merge = keep[fs] & keep[ls] & (labels[fs] != labels[ls])
        if merge.any():
            remap = np.arange(max(n_runs, 1))
            remap[labels[ls[merge]]] = labels[fs[merge]]
            labels[keep] = remap[labels[keep]]
    del n_poly
    return labels, n_runs


def _ranges(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenated ``arange(s, s + c)`` for every (s, c), vectorised."""
    counts = np.asarray(counts, np.int64)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    first = np.cumsum(counts) - counts
    return np.repeat(starts - first, counts) + np.arange(total)


def split_runs(lines: LineSet, seg_keep: np.ndarray, min_length: float = 0.0) -> LineSet:
    """Split polylines into maximal runs of kept segments; drop runs shorter than ``min_length`` px.

    ``seg_keep`` is ``(p − c,)`` in :meth:`LineSet.segment_starts` order. A closed polyline kept
    whole stays closed; a closed polyline cut somewhere is reopened at a cut so the run through its
    seam stays one piece.
    """
    if len(lines) == 0:
        return lines
    pts, segs, offsets, poly, closed = split_polylines(
        lines.points, lines.offsets, lines.closed, seg_keep, min_length
    )
    if len(poly) == 0:
        return LineSet.empty(lines.size, lines.min_length)
    return LineSet(
        size=lines.size,
        points=lines.points[pts],
        offsets=offsets,
        family=lines.family[poly],
        closed=closed,
        level=lines.level[segs],
        depth=lines.depth[pts],
        min_length=lines.min_length,
    )


def split_polylines(
    points: np.ndarray,  # (p, d)
    offsets: np.ndarray,  # (c + 1,)
    closed: np.ndarray,  # (c,)
    seg_keep: np.ndarray,  # (p - c,)
    min_length: float = 0.0,
):
    """Runs of kept segments as index arrays into the input (see :func:`split_runs`).

    Returns ``(point_index (q,), segment_index (q − r,), offsets (r + 1,), polyline_index (r,),
    closed (r,))`` for the r runs that are at least ``min_length`` long (in ``points`` units).
    """
    n_poly = len(closed)
    n_pts = np.diff(offsets)
    n_seg = n_pts - 1
    seg_off = np.concatenate([[0], np.cumsum(n_seg)]).astype(np.int64)
    seg_keep = np.asarray(seg_keep, bool)
    kept_per_poly = np.bincount(
        np.repeat(np.arange(n_poly), n_seg), weights=seg_keep, minlength=n_poly
    ).astype(np.int64)
    whole = kept_per_poly == n_seg
    # rotate partially kept closed polylines so that they start right after a dropped segment
    rotate = closed & ~whole & (kept_per_poly > 0)
    point_src = np.arange(len(points))
    seg_src = np.arange(len(seg_keep))
    if rotate.any():
        idx = np.flatnonzero(rotate)
        first_drop = np.full(n_poly, -1, np.int64)
        g = np.flatnonzero(~seg_keep)
        poly_of_g = np.searchsorted(seg_off, g, side="right") - 1
        # reversed assignment leaves the smallest index per polyline
        first_drop[poly_of_g[::-1]] = (g - seg_off[poly_of_g])[::-1]
        r = first_drop[idx]
        n = n_seg[idx]
        # points k = 0..n of the rotated polyline are source points (r + 1 + k) mod n
        local = _ranges(np.zeros(len(idx), np.int64), n + 1)
        rep_r, rep_n = np.repeat(r, n + 1), np.repeat(n, n + 1)
        dst = _ranges(offsets[idx], n + 1)
        point_src[dst] = offsets[np.repeat(idx, n + 1)] + (rep_r + 1 + local) % rep_n
        local_s = _ranges(np.zeros(len(idx), np.int64), n)
        rep_r, rep_n = np.repeat(r, n), np.repeat(n, n)
        dst_s = _ranges(seg_off[idx], n)
        seg_src[dst_s] = seg_off[np.repeat(idx, n)] + (rep_r + 1 + local_s) % rep_n
    seg_keep = seg_keep[seg_src]
    # segment g starts at point g + poly(g)
    poly_of_seg = np.repeat(np.arange(n_poly), n_seg)
    start_pt = np.arange(len(seg_keep)) + poly_of_seg
    first_of_poly = np.zeros(len(seg_keep), bool)
    first_of_poly[seg_off[:-1][n_seg > 0]] = True
    prev_kept = np.concatenate([[False], seg_keep[:-1]]) & ~first_of_poly
    run_start = seg_keep & ~prev_kept
    run_id = np.cumsum(run_start) - 1
    kept = np.flatnonzero(seg_keep)
    rid = run_id[kept]
    if min_length > 0 and len(kept):
        a, b = point_src[start_pt[kept]], point_src[start_pt[kept] + 1]
        d = points[b] - points[a]
        seg_len = np.sqrt(np.einsum("ij,ij->i", d, d))
        run_len = np.bincount(rid, weights=seg_len, minlength=int(run_start.sum()))
        good = run_len[rid] >= min_length
        kept, rid = kept[good], rid[good]
    if len(kept) == 0:
        z = np.zeros(0, np.int64)
        return z, z, np.zeros(1, np.int64), z, np.zeros(0, bool)
    # points: start of every kept segment, plus the end of each run's last segment
    new_run = np.ones(len(kept), bool)
    new_run[1:] = rid[1:] != rid[:-1]
    run_first = np.flatnonzero(new_run)
    run_last = np.append(run_first[1:], len(kept)) - 1
    seg_counts = run_last - run_first + 1
    pt_off = np.concatenate([[0], np.cumsum(seg_counts + 1)]).astype(np.int64)
    src = np.empty(int(pt_off[-1]), np.int64)
    is_end = np.zeros(len(src), bool)
    is_end[pt_off[1:] - 1] = True
    src[~is_end] = start_pt[kept]
    src[is_end] = start_pt[kept[run_last]] + 1
    poly = poly_of_seg[kept[run_first]]
    return point_src[src], seg_src[kept], pt_off, poly, closed[poly] & whole[poly]
