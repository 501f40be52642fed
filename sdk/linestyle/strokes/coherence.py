"""Stroke identity across frames: match the strokes of consecutive frames by overlap after warping.

Vectorising each frame of an animation on its own gives strokes with no memory: their order,
direction, start point on closed loops and (after translation) their K nearest training lines
change from frame to frame, and the restyled animation *boils*. :class:`StrokeTracker` carries
identity from frame to frame:

1. the previous frame's strokes are sampled every ``spacing`` px and moved with the visibility
   buffer's motion vectors (:func:`warp_points`; background pixels next to a silhouette move with
   the nearest surface pixel, as in :func:`linestyle.metrics.fill_motion`);
2. every sample of a current stroke within ``radius`` px of a warped sample votes for that
   sample's stroke, and the other way round; the overlap of a pair is the Dice score
   ``(votes(cur → prev) + votes(prev → cur)) / (n_cur + n_prev)`` (:func:`match_strokes`);
3. pairs are assigned one-to-one by maximum total overlap (Hungarian), keeping those with
   overlap ≥ ``min_overlap``. A stroke that splits keeps its identity on its larger part;
4. a matched stroke keeps its track id, is turned to run the same way as its predecessor
   (the sign of the correlation between the arc positions of voting samples), a closed one is
   rolled to start where its predecessor started, and it keeps the track's ``seed`` and
   ``state`` (where :mod:`linestyle.strokes.pipeline` keeps its style neighbours and weights).

``boil=True`` switches all of this off (every stroke is new in every frame), for artists who want
the hand-drawn shimmer.

**Chunk-safe identity** (farm renders): identity is history, so a farm task that renders frames
13–24 must see the same history as one run of 1–24. Tracking therefore runs in *segments* that
start at fixed **anchor** frames of the shot (:func:`anchor_times`: the shot's first drawn frame,
every keyframe, and every ``every``-th drawn frame); :meth:`StrokeTracker.restart` begins a segment
with no previous strokes, and a track's id and seed depend only on (segment, order of birth in the
segment). A chunk that starts inside a segment replays the drawn frames from the segment's anchor
(:func:`replay_times`) without writing them, so its ids, seeds, stroke directions and style
neighbours equal those of one run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .bspline import Stroke, same_point

__all__ = [
    "Match",
    "StrokeTracker",
    "Track",
    "anchor_times",
    "match_strokes",
    "replay_times",
    "segment_index",
    "warp_points",
]


#: ``linestyle render --stroke-reset`` default: stroke identity restarts every N drawn frames
DEFAULT_STROKE_RESET = 48


def anchor_times(
    drawn: Sequence[float], keyframe_times: Sequence[float] = (), every: int = 0
) -> list[float]:
    """The frames where stroke tracking restarts: a deterministic function of the shot alone.

    Parameters
    ----------
    drawn : every drawn time code of the *whole shot* (with ``--step 2``, the frames on the hold
        grid anchored on the shot), in any order
    keyframe_times : keyframe time codes; each anchors the drawn frame that shows it (the latest
        drawn frame at or before it)
    every : also anchor every ``every``-th drawn frame from the first (0: only the first frame and
        the keyframes); bounds the frames a farm chunk replays

    Returns the sorted anchor times (a subset of ``drawn``; the first drawn frame is always one).
    """
    grid = np.unique(np.asarray(list(drawn), dtype=np.float64))
    if grid.size == 0:
        return []
    anchors = {float(grid[0])}
    for k in keyframe_times:
        i = int(np.searchsorted(grid, float(k), side="right")) - 1
        anchors.add(float(grid[max(i, 0)]))
    if every and every > 0:
        anchors.update(float(t) for t in grid[:: int(every)])
    return sorted(anchors)


def segment_index(t: float, anchors: Sequence[float]) -> int:
    """Index of the tracking segment that frame ``t`` belongs to (the latest anchor ≤ t)."""
    import bisect

    return max(bisect.bisect_right(list(anchors), float(t)) - 1, 0)


def replay_times(
    wanted: Sequence[float], drawn: Sequence[float], anchors: Sequence[float]
) -> list[float]:
    """The drawn frames a chunk must process so its tracking equals one run's.

    ``wanted``: the drawn frames the chunk outputs. Returns every drawn frame from the anchor of the
    earliest wanted frame to the latest wanted frame (gaps included: a resumed run whose middle frames
    exist still tracks through them), sorted. Frames not in ``wanted`` are tracked, not written.
    """
    if not len(wanted):
        return []
    lo, hi = min(wanted), max(wanted)
    start = anchors[segment_index(lo, anchors)] if len(anchors) else lo
    return sorted(float(t) for t in set(drawn) if start <= t <= hi)


def warp_points(points: np.ndarray, motion) -> np.ndarray:
    """Move pixel positions ``points (n, 2)`` (x, y) by a motion field ``(H, W, 2)`` (dx, dy).

    The field is sampled bilinearly at the points; undefined (NaN) motion is taken from the
    nearest pixel that has one (as :func:`linestyle.metrics.fill_motion` fills it, but only
    where the points need it). ``motion`` may also be a :class:`linestyle.metrics.MotionAtPoints`
    (one per frame, shared by every warp of that frame); None returns the points unchanged.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if motion is None or len(points) == 0:
        return points.copy()
    from ..metrics import MotionAtPoints

    if not isinstance(motion, MotionAtPoints):
        motion = MotionAtPoints(motion)
    return points + motion.at(points)


def _samples(
    strokes: Sequence[Stroke], spacing: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``spacing`` px along each stroke: xy (m, 2), stroke label (m,), arc in [0, 1].

    All strokes at once: they are laid end to end on one arc axis (a gap of 1 between strokes)
    and sampled with one interpolation per coordinate."""
    if not strokes:
        return np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros(0)
    pts = [np.asarray(s.points, dtype=np.float64).reshape(-1, 2) for s in strokes]
    counts = np.array([len(p) for p in pts], np.int64)
    data = np.concatenate(pts)
    k = len(pts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    owner_pt = np.repeat(np.arange(k), counts)
    seg = np.linalg.norm(np.diff(data, axis=0), axis=1) if len(data) > 1 else np.zeros(0)
    seg[starts[1:] - 1] = 0.0  # no segment from one stroke's last point to the next's first
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    arc -= arc[starts][owner_pt]
    total = arc[starts + counts - 1]
    n = np.maximum(np.ceil(total / spacing).astype(np.int64) + 1, 2)
    labels = np.repeat(np.arange(k), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    j = np.arange(labels.size) - first[labels]
    frac = j / (n[labels] - 1.0)
    g = frac * total[labels]  # np.linspace(0, total, n) per stroke
    # One axis: stroke i occupies [base_i, base_i + total_i], base_i = Σ_{<i} (total + 1).
    base = np.concatenate([[0.0], np.cumsum(total + 1.0)[:-1]])
    axis = base[owner_pt] + arc
    # a zero-length stroke gives n copies of its first point (np.interp picks the first of ties)
    xy = np.column_stack(
        [
            np.interp(base[labels] + g, axis, data[:, 0]),
            np.interp(base[labels] + g, axis, data[:, 1]),
        ]
    )
    zero = total[labels] <= 0
    if zero.any():
        xy[zero] = data[starts[labels[zero]]]
    arcs = np.where(total[labels] > 0, frac, 0.0)
    return xy, labels, arcs


@dataclass(frozen=True)
class Match:
    """One-to-one matches of current strokes to previous strokes.

    Attributes
    ----------
    current, previous : (m,) int64 indices of matched strokes
    overlap : (m,) Dice overlap in [0, 1]
    reversed : (m,) bool, the current stroke runs the other way
    start_arc : (m,) float, arc position (0..1) on the current stroke nearest the warped start of
        the previous one (used to roll closed strokes)
    """

    current: np.ndarray
    previous: np.ndarray
    overlap: np.ndarray
    reversed: np.ndarray
    start_arc: np.ndarray


def match_strokes(
    previous: Sequence[Stroke],
    current: Sequence[Stroke],
    motion: np.ndarray | None = None,
    radius: float = 2.0,
    min_overlap: float = 0.3,
    spacing: float = 1.0,
) -> Match:
    """Match ``current`` strokes to ``previous`` ones after warping ``previous`` by ``motion``.

    Parameters
    ----------
    previous, current : strokes of two consecutive frames (pixel coordinates)
    motion : (H, W, 2) motion of the previous frame's pixels to the current frame (dx, dy), as
        :func:`linestyle.raster.motion_vectors` returns it; None for a still camera and subject
    radius : px within which a sample counts as overlapping
    min_overlap : smallest Dice overlap of a kept match
    spacing : sampling step along the strokes (px)
    """
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial import cKDTree

    none = Match(*(np.zeros(0, np.int64),) * 2, np.zeros(0), np.zeros(0, bool), np.zeros(0))
    if not previous or not current:
        return none
    if motion is not None:
        from ..metrics import MotionAtPoints

        if not isinstance(motion, MotionAtPoints):
            motion = MotionAtPoints(motion)  # one sampler for both warps below
    pp, pl, pa = _samples(previous, spacing)
    pp = warp_points(pp, motion)
    cp, cl, ca = _samples(current, spacing)
    n_prev, n_cur = len(previous), len(current)
    d_cp, j_cp = cKDTree(pp).query(cp, distance_upper_bound=radius)
    d_pc, j_pc = cKDTree(cp).query(pp, distance_upper_bound=radius)
    hit_c = np.isfinite(d_cp)
    hit_p = np.isfinite(d_pc)
    votes = np.zeros((n_cur, n_prev))
    np.add.at(votes, (cl[hit_c], pl[j_cp[hit_c]]), 1.0)
    np.add.at(votes, (cl[j_pc[hit_p]], pl[hit_p]), 1.0)
    count_c = np.bincount(cl, minlength=n_cur).astype(np.float64)
    count_p = np.bincount(pl, minlength=n_prev).astype(np.float64)
    dice = votes / (count_c[:, None] + count_p[None, :])
    rows, cols = linear_sum_assignment(-dice)
    keep = dice[rows, cols] >= min_overlap
    rows, cols = rows[keep], cols[keep]
    if rows.size == 0:
        return none
    # Direction: correlation of arc positions of the samples that voted for the pair.
    slot = np.full((n_cur, n_prev), -1, np.int64)
    slot[rows, cols] = np.arange(len(rows))
    u_c = np.concatenate([ca[hit_c], ca[j_pc[hit_p]]])
    u_p = np.concatenate([pa[j_cp[hit_c]], pa[hit_p]])
    pair = np.concatenate([slot[cl[hit_c], pl[j_cp[hit_c]]], slot[cl[j_pc[hit_p]], pl[hit_p]]])
    ok = pair >= 0
    u_c, u_p, pair = u_c[ok], u_p[ok], pair[ok]
    m = len(rows)
    n = np.maximum(np.bincount(pair, minlength=m), 1)
    mc = np.bincount(pair, weights=u_c, minlength=m) / n
    mp = np.bincount(pair, weights=u_p, minlength=m) / n
    cov = np.bincount(pair, weights=(u_c - mc[pair]) * (u_p - mp[pair]), minlength=m)
    rev = cov < 0
    # Where the previous stroke started, on the current one.
    prev_start = warp_points(np.array([previous[j].points[0] for j in cols]), motion)
    start_arc = np.zeros(m)
    for k, (i, p0) in enumerate(zip(rows, prev_start)):
        sel = cl == i
        start_arc[k] = ca[sel][np.argmin(((cp[sel] - p0) ** 2).sum(axis=1))]
    return Match(rows.astype(np.int64), cols.astype(np.int64), dice[rows, cols], rev, start_arc)


@dataclass
class Track:
    """A stroke's identity over frames.

    Attributes
    ----------
    id : track number within its segment, in order of birth
    seed : random seed of any stochastic stylisation of this stroke (kept while it is matched);
        a function of (tracker seed, segment, id) only, never of earlier segments
    segment : the tracking segment (see the module docstring) the track was born in
    born, last : indices of the first and latest frame the stroke was seen in
    state : per-track data of later stages (style neighbours and weights of the translation)
    """

    id: int
    seed: int
    born: int
    last: int
    state: dict = field(default_factory=dict)
    segment: int = 0

    @property
    def name(self) -> str:
        """The output stroke name: ``s<id>`` in the first segment, ``s<segment>-<id>`` after
        (unique over the shot, and the same in every farm chunk)."""
        return f"s{self.id}" if self.segment == 0 else f"s{self.segment}-{self.id}"


def _reorient(stroke: Stroke, reverse: bool, start_arc: float | None) -> Stroke:
    pts, thick = stroke.points, stroke.thickness
    if reverse:
        pts, thick = pts[::-1], thick[::-1]
        if start_arc is not None:
            start_arc = 1.0 - start_arc
    closed = len(pts) > 3 and same_point(pts[0], pts[-1])
    if closed and start_arc is not None:
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        k = int(np.searchsorted(arc, start_arc * arc[-1]))
        k = min(max(k, 0), len(pts) - 2)
        if k > 0:
            pts = np.vstack([pts[k:-1], pts[: k + 1]])
            thick = np.concatenate([thick[k:-1], thick[: k + 1]])
    if pts is stroke.points:
        return stroke
    return stroke.replace(points=pts, thickness=thick)


class StrokeTracker:
    """Gives the strokes of successive frames stable identities (see the module docstring).

    >>> tracker = StrokeTracker()                                     # doctest: +SKIP
    >>> for strokes, motion in frames:                                # doctest: +SKIP
    ...     tracked, tracks = tracker.update(strokes, motion)

    Parameters
    ----------
    radius, min_overlap, spacing : see :func:`match_strokes`
    boil : never match: every stroke of every frame is a new track (a new seed, no kept state)
    seed : base of the per-track seeds
    """

    def __init__(
        self,
        radius: float = 2.0,
        min_overlap: float = 0.3,
        spacing: float = 1.0,
        boil: bool = False,
        seed: int = 0,
    ):
        self.radius = float(radius)
        self.min_overlap = float(min_overlap)
        self.spacing = float(spacing)
        self.boil = bool(boil)
        self.seed = int(seed)
        self.frame_index = -1
        self.segment = 0
        self._next_id = 0
        self._previous: list[Stroke] = []
        self._previous_tracks: list[Track] = []
        self.last_match: Match | None = None

    def restart(self, segment: int) -> None:
        """Begin tracking segment ``segment``: no previous strokes, ids counted from 0 again (named
        ``s<segment>-<id>``), seeds from (seed, segment, id). Call it at every anchor frame."""
        self.segment = int(segment)
        self._next_id = 0
        self._previous, self._previous_tracks = [], []
        self.last_match = None

    def _new_track(self) -> Track:
        tid = self._next_id
        self._next_id += 1
        key = [self.seed, tid] if self.segment == 0 else [self.seed, self.segment, tid]
        seed = int(np.random.SeedSequence(key).generate_state(1)[0])
        return Track(tid, seed, self.frame_index, self.frame_index, segment=self.segment)

    def update(
        self, strokes: Sequence[Stroke], motion: np.ndarray | None = None
    ) -> tuple[list[Stroke], list[Track]]:
        """Track one frame.

        Parameters
        ----------
        strokes : the frame's strokes
        motion : (H, W, 2) motion from the previous frame to this one (None: no motion)

        Returns
        -------
        strokes : the same strokes, named by :attr:`Track.name` (family kept), matched ones turned to
            run like their predecessors (closed ones also rolled to the same start)
        tracks : the :class:`Track` of each stroke
        """
        self.frame_index += 1
        strokes = list(strokes)
        tracks: list[Track | None] = [None] * len(strokes)
        out = list(strokes)
        if not self.boil and self._previous and strokes:
            match = match_strokes(
                self._previous, strokes, motion, self.radius, self.min_overlap, self.spacing
            )
            self.last_match = match
            for i, j, rev, arc in zip(
                match.current, match.previous, match.reversed, match.start_arc
            ):
                track = self._previous_tracks[j]
                track.last = self.frame_index
                tracks[i] = track
                out[i] = _reorient(strokes[i], bool(rev), float(arc))
        else:
            self.last_match = None
        for i, t in enumerate(tracks):
            if t is None:
                tracks[i] = self._new_track()
        out = [s.replace(id=t.name) for s, t in zip(out, tracks)]
        self._previous, self._previous_tracks = out, tracks  # type: ignore[assignment]
        return out, tracks  # type: ignore[return-value]
