"""Lines as curvature-adaptive open uniform cubic B-splines of (x, y, thickness) (Freeman 2003, §3).

A line is a polyline with a thickness per point (:class:`Stroke`). To turn it into the fixed-length
vector that the K-nearest-neighbour translation works on, we

1. resample it to a fixed number of points, evenly spaced in arc length (:func:`resample`) — the
   turning angle τ below depends on the sampling density, so it must be fixed;
2. give every sample a spline parameter t whose rate dt/ds grows with the local turning angle, so
   that control points cluster at bends and corners (:func:`curvature_parameter`);
3. fit an open uniform (clamped) cubic B-spline with ``n_control`` control points of
   (x, y, thickness) by least squares, for all strokes at once (:func:`fit_bspline`).

The parameterisation
--------------------
The paper prints ``dt/ds = 1 + π/2 + atan(2.2 * (3.5 + |τ|))`` (τ in degrees). For |τ| ≥ 0 that
argument is ≥ 7.7, where atan has already saturated: dt/ds would vary by less than 5 % between a
straight run and a right angle, which cannot produce the clustering the paper describes and shows
(Fig. 7). The text calls it a *saturating (sigmoidal) nonlinearity*; a sigmoid **centred** at
|τ| = 3.5° is what matches, so we use::

    dt/ds = 1 + π/2 + atan(2.2 * (|τ| − 3.5))        (τ in degrees)

which is ≈ 1.13 on straight runs, 2.57 at 3.5° and saturates at 1 + π ≈ 4.14 on bends: a bend gets
up to 3.7× more parameter range (hence control points) per unit of arc length than a straight run.

τ is "the angular difference between sequential line segments". On the resampled polyline we
take the angle between the chords joining each sample to the samples ``span`` steps before and
after it, divided by ``span``: the turning per segment averaged over a small window (``span=1`` is
the literal segment-to-segment angle). On a smooth curve this equals the fine-sampling τ (a 140°
arc over 128 samples: 1.1° per segment, below the threshold, so arcs are parameterised almost by
arc length and similar arcs get similar control points), while a sharp corner is seen at full
strength by every sample within ``span`` of it. dt/ds is then smoothed over 5 samples so t has no
kinks. With the defaults (128 samples, span 3) a corner raises dt/ds over about nine samples and
attracts two or three more control points than a straight run of the same length; only curves
turning faster than about 3.5° per segment (≈ 450° over a line) count as bends everywhere.
(A first version compared the raw window angle with 3.5°; every arc of about 150° then sat on the
threshold, similar arcs got very different control points, and K-NN fits of arcs failed.)

Reversal and similarity transforms (scale, rotation, mirror) leave |τ| and the normalised arc
length unchanged, so fitting commutes with them: the control points of a transformed line are the
transformed control points (:func:`linestyle.strokes.styleset.amplify_controls` relies on this).

Shapes: ``points (n, 2)`` in image pixels (x right, y down); ``thickness (n,)`` is the full stroke
width in pixels; control points are ``(k, N, 3)`` float64 arrays of (x, y, thickness).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import StrokeError

__all__ = [
    "DEFAULT_N_CONTROL",
    "DEFAULT_N_SAMPLES",
    "DEFAULT_SPAN",
    "Stroke",
    "as_strokes",
    "bspline_basis",
    "curvature_parameter",
    "evaluate_bspline",
    "fit_bspline",
    "resample",
    "strokes_from_controls",
    "to_beziers",
    "turning_angles",
]

DEFAULT_N_CONTROL = 20
DEFAULT_N_SAMPLES = 128
DEFAULT_SPAN = 3
DEGREE = 3


@dataclass(frozen=True, eq=False)
class Stroke:
    """One line of a drawing: a polyline with a width at every point.

    Parameters
    ----------
    points : (n, 2) float64
        Positions in image pixels (x right, y down), n ≥ 1.
    thickness : (n,) float64, optional
        Full stroke width in pixels at each point (default 1.0 everywhere).
    id : str, optional
        A name carried through translation (a style-set line id, an SVG element id).
    family : str, optional
        What kind of line it is (e.g. ``"contour"``), carried through translation.
    """

    points: np.ndarray
    thickness: np.ndarray = field(default=None)  # type: ignore[assignment]
    id: str | None = None
    family: str | None = None

    def __post_init__(self) -> None:
        pts = np.array(self.points, dtype=np.float64, copy=True)
        name = f"stroke {self.id!r}" if self.id is not None else "stroke"
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
            raise StrokeError(f"{name}: points must be an (n, 2) array with n ≥ 1; got {pts.shape}")
        if self.thickness is None:
            thick = np.ones(len(pts))
        else:
            thick = np.array(self.thickness, dtype=np.float64, copy=True).reshape(-1)
            if thick.size == 1:
                thick = np.full(len(pts), float(thick[0]))
        if thick.shape != (len(pts),):
            raise StrokeError(f"{name}: thickness has {thick.size} values for {len(pts)} points")
        if not (np.isfinite(pts).all() and np.isfinite(thick).all()):
            raise StrokeError(f"{name}: points or thickness are not finite numbers")
        pts.setflags(write=False)
        thick.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "thickness", thick)

    def __len__(self) -> int:
        return len(self.points)

    @property
    def length(self) -> float:
        """Arc length of the polyline in pixels."""
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    def replace(self, **changes) -> Stroke:
        """A copy with some fields changed (``points``, ``thickness``, ``id``, ``family``)."""
        values = {
            "points": self.points,
            "thickness": self.thickness,
            "id": self.id,
            "family": self.family,
        }
        values.update(changes)
        return Stroke(**values)


def same_point(p, q) -> bool:
    """``np.allclose(p, q)`` for two finite 2-D points (default tolerances), without its cost: the
    closed-stroke test of every stroke of every frame."""
    x0, y0 = float(p[0]), float(p[1])
    x1, y1 = float(q[0]), float(q[1])
    return abs(x0 - x1) <= 1e-08 + 1e-05 * abs(x1) and abs(y0 - y1) <= 1e-08 + 1e-05 * abs(y1)


def as_strokes(strokes: Stroke | Sequence[Stroke], what: str = "input") -> list[Stroke]:
    """Check that ``strokes`` is a non-empty sequence of :class:`Stroke` (or one stroke)."""
    if isinstance(strokes, Stroke):
        return [strokes]
    strokes = list(strokes)
    if not strokes:
        raise StrokeError(f"{what}: no strokes given; pass at least one Stroke")
    for i, s in enumerate(strokes):
        if not isinstance(s, Stroke):
            raise StrokeError(f"{what}: item {i} is {type(s).__name__}, not a Stroke")
    return strokes


def resample(strokes: Stroke | Sequence[Stroke], n_samples: int = DEFAULT_N_SAMPLES) -> np.ndarray:
    """Resample strokes to ``n_samples`` points evenly spaced in arc length, all at once.

    Returns
    -------
    samples : (k, n_samples, 3) float64
        x, y and thickness at each sample; thickness is interpolated linearly in arc length.
        A stroke of zero length (one point, or all points equal) gives n copies of its point.
    """
    strokes = as_strokes(strokes)
    if n_samples < 2:
        raise StrokeError(f"n_samples must be at least 2; got {n_samples}")
    # A one-point stroke is a dot: give it two coincident points so it spans [0, 1] like the rest.
    rows = [np.column_stack([s.points, s.thickness]) for s in strokes]
    rows = [np.vstack([r, r]) if len(r) == 1 else r for r in rows]
    counts = np.array([len(r) for r in rows])
    data = np.concatenate(rows)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    owner = np.repeat(np.arange(len(strokes)), counts)
    # Arc length along each stroke, normalised to [0, 1] per stroke; strokes are laid side by side
    # on one axis at offsets 2i so that a single np.interp serves them all.
    seg = np.linalg.norm(np.diff(data[:, :2], axis=0), axis=1)
    seg[starts[1:] - 1] = 0.0  # no segment between the last point of one stroke and the next
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    arc -= arc[starts][owner]
    total = np.zeros(len(strokes))
    np.maximum.at(total, owner, arc)
    # Zero-length strokes: spread the points evenly over [0, 1] (they coincide anyway).
    index_in = np.arange(len(data)) - starts[owner]
    denom = np.maximum(counts - 1, 1)[owner]
    u = np.where(total[owner] > 0, arc / np.where(total > 0, total, 1.0)[owner], index_in / denom)
    # Strictly increasing within a stroke is not needed by np.interp, but repeated points make
    # duplicate abscissae; a tiny ramp keeps the order stable.
    axis = 2.0 * owner + u + 1e-12 * index_in
    target = 2.0 * np.arange(len(strokes))[:, None] + np.linspace(0.0, 1.0, n_samples)[None, :]
    target = target.reshape(-1)
    out = np.empty((len(strokes) * n_samples, 3))
    for c in range(3):
        out[:, c] = np.interp(target, axis, data[:, c])
    out = out.reshape(len(strokes), n_samples, 3)
    ends = starts + counts - 1
    out[:, 0], out[:, -1] = data[starts], data[ends]  # exact end points
    return out


def turning_angles(samples: np.ndarray, span: int = DEFAULT_SPAN) -> np.ndarray:
    """|τ| in degrees at every sample: the angle between the chords to ``span`` samples before/after.

    ``samples`` is (k, n, ≥2); returns (k, n) with zeros at the two end samples.
    """
    xy = np.asarray(samples, dtype=np.float64)[..., :2]
    n = xy.shape[1]
    span = int(max(1, min(span, n - 1)))
    # Edge-padded copies shifted by ±span: chords to the samples span steps back and ahead.
    padded = np.concatenate(
        [np.repeat(xy[:, :1], span, axis=1), xy, np.repeat(xy[:, -1:], span, axis=1)], axis=1
    )
    back = xy - padded[:, :n]
    ahead = padded[:, 2 * span :] - xy
    cross = back[..., 0] * ahead[..., 1] - back[..., 1] * ahead[..., 0]
    dot = back[..., 0] * ahead[..., 0] + back[..., 1] * ahead[..., 1]
    tau = np.degrees(np.abs(np.arctan2(cross, dot)))
    # Where a chord has zero length (an end sample, a repeated point) there is no turning.
    degenerate = ((back[..., 0] == 0) & (back[..., 1] == 0)) | (
        (ahead[..., 0] == 0) & (ahead[..., 1] == 0)
    )
    return np.where(degenerate, 0.0, tau)


def parameter_rate(tau_degrees: np.ndarray) -> np.ndarray:
    """dt/ds = 1 + π/2 + atan(2.2 (|τ| − 3.5)), τ in degrees (the paper's formula, de-garbled)."""
    return 1.0 + np.pi / 2.0 + np.arctan(2.2 * (np.abs(tau_degrees) - 3.5))


def curvature_parameter(samples: np.ndarray, span: int = DEFAULT_SPAN) -> np.ndarray:
    """Spline parameter t ∈ [0, 1] for each sample, advancing faster where the line turns.

    ``samples`` (k, n, ≥2) evenly spaced in arc length (see :func:`resample`); returns (k, n).
    t integrates dt/ds (:func:`parameter_rate`, smoothed over 5 samples) over arc length with the
    trapezoid rule.
    """
    samples = np.asarray(samples, dtype=np.float64)
    # Turning per segment, averaged over the window: smooth curves keep their fine-sampling τ,
    # a corner is seen (at full strength) by all samples within span of it.
    rate = parameter_rate(turning_angles(samples, span) / span)
    # A 5-sample running mean: the sigmoid is steep (2.2 per degree), and a rate that jumps where
    # |τ| crosses 3.5° puts a kink in x(t) that a cubic follows badly (max error on a right angle:
    # 0.70 px unsmoothed, 0.38 px smoothed; 1.55 px with t even in arc length).
    pad = np.pad(rate, ((0, 0), (2, 2)), mode="edge")
    csum = np.concatenate([np.zeros((len(pad), 1)), np.cumsum(pad, axis=1)], axis=1)
    rate = (csum[:, 5:] - csum[:, :-5]) / 5.0
    ds = np.linalg.norm(np.diff(samples[..., :2], axis=1), axis=-1)
    k, n = rate.shape
    # Zero-length strokes: fall back to even spacing in the sample index.
    ds = np.where(ds.sum(axis=1, keepdims=True) > 0, ds, 1.0)
    dt = 0.5 * (rate[:, 1:] + rate[:, :-1]) * ds
    t = np.concatenate([np.zeros((k, 1)), np.cumsum(dt, axis=1)], axis=1)
    return t / t[:, -1:]


def clamped_knots(n_control: int) -> np.ndarray:
    """Knot vector of an open uniform (clamped) cubic B-spline with ``n_control`` control points."""
    if n_control < DEGREE + 1:
        raise StrokeError(f"n_control must be at least {DEGREE + 1}; got {n_control}")
    inner = np.linspace(0.0, 1.0, n_control - DEGREE + 1)
    return np.concatenate([np.zeros(DEGREE), inner, np.ones(DEGREE)])


def _cox_de_boor(t: np.ndarray, n_control: int) -> np.ndarray:
    """Reference basis by the Cox–de Boor recursion: (m,) parameters → (m, n_control)."""
    knots = clamped_knots(n_control)
    flat = np.clip(np.asarray(t, dtype=np.float64).reshape(-1, 1), 0.0, 1.0)
    n_spans = n_control - DEGREE
    span = np.minimum(np.floor(flat[:, 0] * n_spans).astype(np.int64), n_spans - 1) + DEGREE
    basis = np.zeros((flat.shape[0], len(knots) - 1))
    basis[np.arange(len(flat)), span] = 1.0
    for p in range(1, DEGREE + 1):
        left = knots[: len(knots) - p - 1]
        den1 = knots[p : len(knots) - 1] - left
        den2 = knots[p + 1 :] - knots[1 : len(knots) - p]
        a = np.divide(flat - left, den1, out=np.zeros((len(flat), len(den1))), where=den1 > 0)
        b = np.divide(
            knots[p + 1 :] - flat, den2, out=np.zeros((len(flat), len(den2))), where=den2 > 0
        )
        basis = a * basis[:, :-1] + b * basis[:, 1:]
    return basis


@functools.lru_cache(maxsize=16)
def _span_polynomials(n_control: int) -> np.ndarray:
    """(spans, 4 powers, 4 functions): on span j the basis functions j..j+3 are cubics in the
    local parameter u ∈ [0, 1]; their monomial coefficients, from the reference recursion."""
    n_spans = n_control - DEGREE
    u = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
    t = (np.arange(n_spans)[:, None] + u[None, :]) / n_spans
    t[-1, -1] = 1.0
    values = _cox_de_boor(t.reshape(-1), n_control).reshape(n_spans, 4, n_control)
    local = np.stack([values[j, :, j : j + 4] for j in range(n_spans)])  # (spans, 4 u, 4 fn)
    vander_inv = np.linalg.inv(np.vander(u, 4, increasing=True))
    coeffs = np.einsum("pu,suf->spf", vander_inv, local)
    coeffs.setflags(write=False)
    return coeffs


def _local_basis(t: np.ndarray, n_control: int) -> tuple[np.ndarray, np.ndarray]:
    """First basis index (m,) and the four non-zero basis values (m, 4) at flat parameters t."""
    n_spans = n_control - DEGREE
    x = np.clip(np.asarray(t, dtype=np.float64).reshape(-1), 0.0, 1.0) * n_spans
    span = np.minimum(x.astype(np.int64), n_spans - 1)
    u = x - span
    powers = np.stack([np.ones_like(u), u, u * u, u * u * u], axis=1)
    values = (powers[:, None, :] @ _span_polynomials(n_control)[span])[:, 0]
    return span, values


def bspline_basis(t: np.ndarray, n_control: int) -> np.ndarray:
    """Values of the ``n_control`` clamped cubic B-spline basis functions at parameters ``t``.

    ``t`` any shape with values in [0, 1]; returns ``t.shape + (n_control,)`` (dense; at most four
    non-zeros per row). Evaluated from per-span cubic polynomials tabulated once from the
    Cox–de Boor recursion; t = 1 belongs to the last span.
    """
    t = np.asarray(t, dtype=np.float64)
    clamped_knots(n_control)  # validates n_control
    span, values = _local_basis(t, n_control)
    basis = np.zeros((span.size, n_control))
    rows = np.arange(span.size)[:, None]
    basis[rows, span[:, None] + np.arange(4)] = values
    return basis.reshape(t.shape + (n_control,))


def fit_bspline(
    strokes: Stroke | Sequence[Stroke] | np.ndarray,
    n_control: int = DEFAULT_N_CONTROL,
    n_samples: int = DEFAULT_N_SAMPLES,
    span: int = DEFAULT_SPAN,
    adaptive: bool = True,
) -> np.ndarray:
    """Least-squares cubic B-spline fit of many strokes at once.

    Parameters
    ----------
    strokes : Stroke, sequence of Stroke, or (k, n, 3) array of samples from :func:`resample`
    n_control : number N of control points per stroke (paper: 20 → 60-dimensional line vectors)
    n_samples : points per stroke after arc-length resampling
    span : chord span for the turning angle τ (:func:`turning_angles`)
    adaptive : False spaces t evenly in arc length (the paper's Fig. 7 "equally spaced" baseline)

    Returns
    -------
    control : (k, N, 3) float64
        Control points (x, y, thickness) in the strokes' own pixel coordinates. The first and last
        are the line's end points exactly (a clamped spline passes through them); the others are
        the least-squares fit to all samples given those ends.
    """
    if isinstance(strokes, np.ndarray):
        samples = np.asarray(strokes, dtype=np.float64)
        if samples.ndim != 3 or samples.shape[2] != 3:
            raise StrokeError(f"samples must be (k, n, 3); got {samples.shape}")
    else:
        samples = resample(strokes, n_samples)
    k, n, _ = samples.shape
    if adaptive:
        t = curvature_parameter(samples, span)
    else:
        t = np.broadcast_to(np.linspace(0.0, 1.0, n), (k, n))
    basis = bspline_basis(t, n_control)  # (k, n, N)
    # The clamped spline starts at its first control point and ends at its last: pin those to the
    # line's end points (so lines keep meeting where they met) and fit the rest by least squares.
    first, last = samples[:, :1, :], samples[:, -1:, :]
    residual = samples - basis[:, :, :1] * first - basis[:, :, -1:] * last
    inner = basis[:, :, 1:-1]
    inner_t = inner.transpose(0, 2, 1)
    normal = inner_t @ inner
    rhs = inner_t @ residual
    # A whisper of ridge keeps spans with few samples (and zero-length strokes) solvable.
    scale = np.trace(normal, axis1=1, axis2=2)[:, None, None] / n_control
    normal = normal + 1e-10 * scale * np.eye(n_control - 2)
    return np.concatenate([first, np.linalg.solve(normal, rhs), last], axis=1)


def evaluate_bspline(
    control: np.ndarray, n_points: int = 64, t: np.ndarray | None = None
) -> np.ndarray:
    """Points on the splines: (k, N, 3) control points → (k, n_points, 3) at evenly spaced t.

    Pass ``t`` ((n,) or (k, n), values in [0, 1]) to evaluate elsewhere. Evenly spaced t puts more
    points where control points cluster, i.e. at bends.
    """
    control = np.asarray(control, dtype=np.float64)
    single = control.ndim == 2
    if single:
        control = control[None]
    if t is None:
        t = np.linspace(0.0, 1.0, n_points)
    basis = bspline_basis(t, control.shape[1])
    out = basis @ control  # (n, N) or (k, n, N) times (k, N, 3)
    return out[0] if single else out


# Bernstein basis at u = 0, 1/3, 2/3, 1; its inverse turns four curve values into Bézier points.
_U4 = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
_BERNSTEIN = np.stack(
    [(1 - _U4) ** 3, 3 * _U4 * (1 - _U4) ** 2, 3 * _U4**2 * (1 - _U4), _U4**3], axis=1
)
_BERNSTEIN_INV = np.linalg.inv(_BERNSTEIN)


def to_beziers(control: np.ndarray) -> np.ndarray:
    """Convert B-splines to chains of cubic Béziers (exactly: each span is one cubic).

    ``control`` (k, N, 3) or (N, 3) → (k, N − 3, 4, 3) (or (N − 3, 4, 3)): for each span its four
    Bézier control points (x, y, thickness); span j ends where span j + 1 starts.
    """
    control = np.asarray(control, dtype=np.float64)
    single = control.ndim == 2
    if single:
        control = control[None]
    n_control = control.shape[1]
    n_spans = n_control - DEGREE
    t = (np.arange(n_spans)[:, None] + _U4[None, :]) / n_spans  # (spans, 4)
    t[-1, -1] = 1.0
    values = np.einsum("sui,kic->ksuc", bspline_basis(t, n_control), control)
    beziers = np.einsum("vu,ksuc->ksvc", _BERNSTEIN_INV, values)
    return beziers[0] if single else beziers


def strokes_from_controls(
    control: np.ndarray,
    n_points: int = 64,
    like: Sequence[Stroke] | None = None,
    min_thickness: float = 0.0,
) -> list[Stroke]:
    """Evaluate (k, N, 3) control points into :class:`Stroke` objects (ids/families from ``like``)."""
    curves = evaluate_bspline(control, n_points)
    if curves.ndim == 2:
        curves = curves[None]
    thick = np.maximum(curves[..., 2], min_thickness)
    out = []
    for i in range(len(curves)):
        ref = like[i] if like is not None else None
        out.append(
            Stroke(
                curves[i, :, :2],
                thick[i],
                id=ref.id if ref is not None else None,
                family=ref.family if ref is not None else None,
            )
        )
    return out
