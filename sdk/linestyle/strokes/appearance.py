"""Stroke appearance learned from a keyframe: width, taper, dashes, wobble and ink, per keyframe.

The embedding carries *which* lines a keyframe has; this module carries *how they look*. The artist's
keyframe (a raster, an SVG, or pen strokes with pressure) is paired with the **generic** lines the
model draws at that frame — G(g_t0, z*) vectorised, the same kind of input every other frame will
have — and a per-keyframe style is learned from the pairs (Freeman, Tenenbaum & Pasztor 2003: the
examples are the artist's own keyframe):

Pairing (sub-curve matching)
    Both drawings are sampled every pixel of arc length. Each artist sample is projected on the
    nearest generic sample within ``radius`` (≈ the artist's half width + 3 px) whose tangent is
    within 45°; its signed normal offset and thickness are binned along that generic line's arc.
    Covered bins of one generic line form *runs* (gaps up to ``max_gap`` px — dash gaps — are
    bridged by interpolation); each run is one pair (generic sub-curve, artist sub-curve =
    generic + offset·normal with the artist's thickness). One artist stroke may so cover several
    generic lines and one generic line may be covered by several artist strokes. Artist samples
    that find no generic line are **unpaired ink** (hatching, free arcs): reported as a
    percentage, not silently dropped.
Width and taper
    ``width`` is the median full width of the artist strokes ≥ 20 px (distance-transform medial
    width for rasters, as :func:`~linestyle.strokes.vectorise.vectorise` measures it). The
    **taper** envelope is the median, over artist strokes, of thickness / stroke median at
    0–25 % of arc length from the start and from the end (``TAPER_U``); it is applied to the true
    ends of every rendered stroke. (The K-NN below also carries thickness as its third coordinate,
    but long strokes are translated in pieces, and a taper learned by pieces would pinch every
    piece join; the K-NN target thickness is therefore the artist's divided by the envelope.)
Shape and thickness modulation (Freeman K-NN)
    Pairs are cut into pieces of at most ``PIECE_LENGTH`` px, fitted as cubic B-splines of
    (x, y, thickness) and amplified; an input line is fitted by its K nearest generic pieces and
    the same weights applied to their artist pieces (:class:`~.translation.StyleTranslator`).
    Freeman's 96× amplification assumes a direction-free style; a keyframe has 10–50 strokes, so
    the amplification is **measured**: the leave-one-line-out K-NN error of each candidate
    (none; 4 rotations; + mirror; + reversal) is computed on the pairs and the best kept
    (``amplification`` and ``amplification_errors``). Scales are not amplified: an artist's 2-px
    line stays 2 px on a longer stroke.
Direction
    Pen and SVG strokes know their direction. Every stroke is oriented so that its chord runs
    along ``direction`` (the mean unit chord of pen/SVG strokes; left-to-right and top-to-bottom
    for rasters, which carry none), generic lines at the keyframe and new stroke tracks at render
    the same way, so a handed pressure profile (heavy start, light end) is kept.
Dashes
    The keyframe's ink is sampled along each pair's artist sub-curve; interior on/off runs give
    the dash pattern (median ``dash_on`` / ``dash_off`` px) and its ``dash_phase`` at the run
    start. A line is dashed when gaps cover ≥ 10 % of paired runs with at least three gaps and
    the pattern is regular (coefficient of variation ≤ 0.5 for gaps, ≤ 0.6 for dashes).
Jitter and darkness
    ``jitter`` is the RMS high-frequency normal offset of the artist's strokes about their generic
    lines (px); ``darkness`` the median ink level on the artist's strokes (1 = black).

Everything is in the keyframe's pixel grid (``size``); :class:`AppearanceStyler` scales to the
output size. :meth:`Appearance.to_dict` is the JSON stored beside the code in a keyframe (JSON or
the sidecar's ``lineStyle:keyframes:appearances``), so farm workers never re-derive it.

>>> app = learn_appearance(keyframe_ink, generic_ink)            # doctest: +SKIP
>>> app.width, app.dash_on, app.unpaired_ink                     # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import DrawingError, StrokeError
from .bspline import DEFAULT_N_CONTROL, DEFAULT_N_SAMPLES, Stroke, fit_bspline, resample
from .translation import StyleTranslator, _total_turning, line_vectors

__all__ = [
    "AMPLIFICATIONS",
    "APPEARANCE_FORMAT",
    "Appearance",
    "AppearanceStyler",
    "TAPER_U",
    "appearances_of",
    "apply_envelope",
    "dash_stroke",
    "generated_strokes",
    "learn_appearance",
    "line_ink",
    "orient",
    "pen_strokes",
]

APPEARANCE_FORMAT = "linestyle.appearance"
APPEARANCE_VERSION = 1
TAPER_U = np.linspace(0.0, 0.25, 11)  # arc fractions at which the end envelope is stored
PIECE_LENGTH = 64.0  # px: longest K-NN training piece (render pieces are cut the same way)
MIN_STROKE = 20.0  # px: strokes measured for width and taper
AMPLIFICATIONS = ("none", "rotate", "rotate+mirror", "rotate+mirror+reverse")
ROTATIONS = 24  # amplification angles (every 15°): a keyframe has few lines, shots rotate freely
REGISTRATION_SIGMA = 10.0  # px: offsets slower than this (Gaussian σ along the line) are not style
RASTER_DIRECTION = (np.sqrt(0.5), np.sqrt(0.5))  # left-to-right, top-to-bottom
# px RMS: the offset between two centrelines traced from independently pixel-quantised rasters
# (√2 × 1/√12 px) — the jitter a keyframe shows with no wobble at all. Vector keyframes (pen,
# SVG) have one quantised side: 1/√12.
WOBBLE_NOISE_RASTER = float(np.sqrt(2.0 / 12.0))
WOBBLE_NOISE_VECTOR = float(np.sqrt(1.0 / 12.0))


# ---------------------------------------------------------------------------------------------
# small geometry helpers
def _arc(points: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _dense(stroke: Stroke, step: float = 1.0):
    """Points every ``step`` px: (m,2) positions, (m,) thickness, (m,) arc, (m,2) unit tangents."""
    s = _arc(stroke.points)
    total = s[-1]
    n = max(int(np.ceil(total / step)) + 1, 2)
    grid = np.linspace(0.0, total, n)
    if total <= 0:
        pts = np.repeat(stroke.points[:1], n, axis=0)
        return pts, np.full(n, stroke.thickness[0]), grid, np.tile([1.0, 0.0], (n, 1))
    pts = np.column_stack([np.interp(grid, s, stroke.points[:, c]) for c in range(2)])
    thick = np.interp(grid, s, stroke.thickness)
    tan = np.gradient(pts, axis=0)
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-12)
    return pts, thick, grid, tan


LINE_WINDOW = 9  # px: window of the local line-ink level (a line's centre is within reach)
LINE_FLOOR = 0.25  # ink under half of this is never line (the model's grey haze)


def line_ink(drawing: np.ndarray) -> np.ndarray:
    """A generated drawing with each line scaled to its own ink level, to vectorise at ½.

    The model draws lines whose ink varies along them (a silhouette crisp on one side, grey on
    the other): any one threshold for the whole frame either breaks the grey parts into
    fragments or merges nearby crisp lines. Each pixel is divided by the largest ink within
    ``LINE_WINDOW`` px (at least ``LINE_FLOOR``), so every line is cut at half *its own* level
    (its full width at half maximum); a drawing whose lines reach full ink is cut at ½ exactly
    as before, and pixels between two nearby lines keep their level relative to those lines (a
    thin anti-aliased line whose centre pixels reach only 0.6 is cut at 0.3: it stays whole)."""
    from scipy import ndimage

    d = np.clip(np.nan_to_num(np.asarray(drawing, dtype=np.float32)), 0.0, None)
    if d.ndim != 2:
        return d
    # Where no pixel within reach reaches the floor the level is the floor: d / floor. Only the
    # box around ink at or over the floor needs the window maximum.
    out = np.clip(d / LINE_FLOOR, 0.0, 1.0)
    rows = np.flatnonzero((d >= LINE_FLOOR).any(axis=1))
    if rows.size:
        cols = np.flatnonzero((d >= LINE_FLOOR).any(axis=0))
        m = LINE_WINDOW // 2 + 1
        r0, r1 = max(rows[0] - m, 0), min(rows[-1] + 1 + m, d.shape[0])
        c0, c1 = max(cols[0] - m, 0), min(cols[-1] + 1 + m, d.shape[1])
        sub = d[r0:r1, c0:c1]
        level = ndimage.maximum_filter(sub, size=LINE_WINDOW, mode="constant")
        # (at the frame's edge "constant" pads with 0, as on the whole frame; inside, the box's
        # margin is under the floor, so a window reaching past it sees the same maximum)
        out[r0:r1, c0:c1] = np.clip(sub / np.maximum(level, LINE_FLOOR), 0.0, 1.0)
    return out


CENTRE_SHIFT = 0.75  # px: the most the sub-pixel centring moves a traced point (vectorise's bound)
CENTRE_SMOOTH = 1.5  # px: Gaussian σ along the line of the centring offsets


def centre_on_ink(strokes: list[Stroke], ink: np.ndarray, iterations: int = 1) -> list[Stroke]:
    """Strokes moved, along their normals, onto the centroid of the ink across them.

    A traced centreline sits on the skeleton's pixel grid (smoothed by at most ¾ px): as a line
    of the model's drawing moves by a fraction of a pixel from frame to frame, its trace stays
    and then jumps a pixel — what a crisp 1-px line redrawn from it shows as flicker. The
    ink-weighted mean offset across the line (within its half width + 1.5 px, at most
    ``CENTRE_SHIFT``, smoothed along the line) follows the drawing's own sub-pixel position."""
    from scipy import ndimage

    from .vectorise import _smooth_all

    live = [i for i, s in enumerate(strokes) if len(s.points) >= 3]
    if not live:
        return list(strokes)
    out = list(strokes)
    pts = [strokes[i].points.astype(np.float64) for i in live]
    counts = np.array([len(p) for p in pts])
    reach = np.concatenate([0.5 * strokes[i].thickness + 1.5 for i in live])
    # 17 samples across each point's own reach (every ⅛ of it): uniform per point, so the
    # spacing cancels in the centroid
    across = np.linspace(-1.0, 1.0, 17)
    closed = [bool(np.all(np.abs(p[0] - p[-1]) <= 1e-6)) for p in pts]
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    last = first + counts - 1
    for _ in range(iterations):
        allp = np.concatenate(pts)
        tan = np.empty_like(allp)  # np.gradient of each stroke, all at once
        tan[1:-1] = 0.5 * (allp[2:] - allp[:-2])
        tan[first] = allp[first + 1] - allp[first]
        tan[last] = allp[last] - allp[last - 1]
        tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-12)
        nrm = np.column_stack([-tan[:, 1], tan[:, 0]])
        offs = reach[:, None] * across[None, :]
        xs = allp[:, None, 0] + offs * nrm[:, None, 0]
        ys = allp[:, None, 1] + offs * nrm[:, None, 1]
        v = ndimage.map_coordinates(ink, [ys - 0.5, xs - 0.5], order=1, mode="constant")
        mass = v.sum(axis=1)
        c = np.where(mass > 1e-3, (v * offs).sum(axis=1) / np.maximum(mass, 1e-9), 0.0)
        c = np.clip(c, -CENTRE_SHIFT, CENTRE_SHIFT)
        parts = np.split(c, np.cumsum(counts)[:-1])
        parts = _smooth_all([q[:, None] for q in parts], CENTRE_SMOOTH, closed)
        c = np.concatenate([q[:, 0] for q in parts])
        allp = allp + c[:, None] * nrm
        pts = np.split(allp, np.cumsum(counts)[:-1])
        for p, z in zip(pts, closed):
            if z:
                p[-1] = p[0]
    # never more than CENTRE_SHIFT from the trace in all
    for i, p in zip(live, pts):
        d = p - strokes[i].points
        n = np.linalg.norm(d, axis=1, keepdims=True)
        p = strokes[i].points + d * np.minimum(1.0, CENTRE_SHIFT / np.maximum(n, 1e-12))
        out[i] = strokes[i].replace(points=p)
    return out


def generated_strokes(drawing: np.ndarray, centre: bool = False) -> list[Stroke]:
    """The strokes of a generated drawing (:func:`line_ink`, cut at ½; with ``centre``,
    :func:`centre_on_ink` — what every rendered frame gets); [] for an empty one."""
    from .vectorise import vectorise

    try:
        ink = line_ink(drawing)
        strokes = vectorise(ink, threshold=0.5)
        return centre_on_ink(strokes, ink) if centre else strokes
    except DrawingError:
        if np.asarray(drawing).ndim != 2:
            raise
        return []


def orient(strokes: Sequence[Stroke], direction) -> list[Stroke]:
    """Strokes turned so that each runs along ``direction`` (chord · direction ≥ 0).

    Closed strokes are left as they are."""
    d = np.asarray(direction, dtype=np.float64)
    out = []
    for s in strokes:
        chord = s.points[-1] - s.points[0]
        closed = len(s.points) > 3 and np.linalg.norm(chord) < 1e-6
        if not closed and float(chord @ d) < 0:
            s = s.replace(points=s.points[::-1], thickness=s.thickness[::-1])
        out.append(s)
    return out


def pen_strokes(
    polylines: Sequence, pressures: Sequence | None = None, max_width: float = 4.0
) -> list[Stroke]:
    """Strokes of a pen (the studio's): ``polylines[i]`` (n, 2) px in drawing order and
    ``pressures[i]`` (n,) in [0, 1]; full width = pressure × ``max_width`` (pen pressure → width)."""
    out = []
    for i, pts in enumerate(polylines):
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        if pressures is None:
            p = np.ones(len(pts))
        else:
            p = np.clip(np.asarray(pressures[i], dtype=np.float64).reshape(-1), 0.0, 1.0)
            if p.shape != (len(pts),):
                raise StrokeError(
                    f"pen stroke {i}: {p.size} pressure values for {len(pts)} points; "
                    "give one pressure per point"
                )
        out.append(Stroke(pts, np.maximum(p * float(max_width), 0.05), id=f"p{i}", family="pen"))
    return out


def _envelope(u: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Taper multiplier at arc fractions u ∈ [0, 1]: start profile × end profile (1 beyond 25 %)."""
    u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    a = np.interp(u, TAPER_U, start, right=1.0)
    b = np.interp(1.0 - u, TAPER_U, end, right=1.0)
    return a * b


def apply_envelope(stroke: Stroke, start: np.ndarray, end: np.ndarray) -> Stroke:
    """The stroke with its thickness multiplied by the end-taper envelope."""
    pts = stroke.points
    closed = len(pts) > 3 and bool(
        np.all(np.abs(pts[0] - pts[-1]) <= 1e-8 + 1e-5 * np.abs(pts[-1]))
    )
    if closed:  # a closed stroke has no ends to taper
        return stroke
    if np.all(start >= 1.0) and np.all(end >= 1.0) and np.all(start <= 1.0) and np.all(end <= 1.0):
        return stroke  # a flat envelope (no taper learned) changes nothing
    s = _arc(pts)
    if s[-1] <= 0:
        return stroke
    return stroke.replace(thickness=stroke.thickness * _envelope(s / s[-1], start, end))


def dash_stroke(stroke: Stroke, on: float, off: float, phase: float = 0.0) -> list[Stroke]:
    """Cut a stroke into dashes: ink on ``[k·P − phase, k·P − phase + on]`` of its arc (P = on + off).

    Each dash is its own sub-stroke (SVG sub-path, USD curve); its centreline is shortened by the
    round caps' radius at each end so the *visible* dash is ``on`` px long. Ids get ``.d<k>``.
    """
    period = on + off
    if off <= 0 or on <= 0 or period <= 0:
        return [stroke]
    s = _arc(stroke.points)
    total = s[-1]
    if total <= 0:
        return [stroke]
    k0 = int(np.floor((0.0 + phase) / period)) - 1
    k1 = int(np.ceil((total + phase) / period)) + 1
    out = []
    for k in range(k0, k1 + 1):
        a = k * period - phase
        b = a + on
        a, b = max(a, 0.0), min(b, total)
        if b - a <= 1e-6:
            continue
        mid = 0.5 * (a + b)
        r = 0.5 * float(np.interp(mid, s, stroke.thickness))
        cap = min(r, 0.45 * (b - a))
        a2, b2 = a + (cap if a > 0 else 0.0), b - (cap if b < total else 0.0)
        inner = (s > a2) & (s < b2)
        grid = np.concatenate([[a2], s[inner], [b2]])
        pts = np.column_stack([np.interp(grid, s, stroke.points[:, c]) for c in range(2)])
        th = np.interp(grid, s, stroke.thickness)
        sid = f"{stroke.id}.d{k}" if stroke.id is not None else f"d{k}"
        out.append(Stroke(pts, th, id=sid, family=stroke.family))
    return out


# ---------------------------------------------------------------------------------------------
@dataclass(eq=False)
class Appearance:
    """The stroke style of one keyframe (see the module docstring). Lengths in keyframe pixels."""

    size: tuple[int, int]
    width: float
    taper_start: np.ndarray
    taper_end: np.ndarray
    dash_on: float = 0.0
    dash_off: float = 0.0
    dash_phase: float = 0.0
    jitter: float = 0.0
    darkness: float = 1.0
    direction: tuple[float, float] = RASTER_DIRECTION
    direction_known: bool = False
    amplification: str = "rotate"
    amplification_errors: dict = field(default_factory=dict)
    source_controls: np.ndarray = field(default_factory=lambda: np.zeros((0, DEFAULT_N_CONTROL, 3)))
    target_controls: np.ndarray = field(default_factory=lambda: np.zeros((0, DEFAULT_N_CONTROL, 3)))
    piece_lines: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    generic_width: float = 1.0
    unpaired_ink: float = 0.0
    paired_strokes: int = 0
    artist_strokes: int = 0
    _translator: list = field(default_factory=list, repr=False)

    @property
    def dashed(self) -> bool:
        return self.dash_on > 0 and self.dash_off > 0

    @property
    def wobble_gain(self) -> float:
        """How much of the K-NN's shape offset (wobble) is the artist's, not tracing noise.

        The measured ``jitter`` j of a keyframe drawn with no wobble at all is the noise n of
        pairing two traced centrelines (``WOBBLE_NOISE_*``; 0.28–0.42 px on Spot's width,
        taper and dash keyframes). Its K-NN offsets are that noise, and they wobble every later
        line differently in every frame (the flicker of a 1-px keyframe: 1.69× the model's).
        The offset is therefore kept whole from j ≥ 1.25 n, dropped at j ≤ n, and scaled
        linearly between (a jaggy keyframe: 0.5–1.1 px)."""
        n = WOBBLE_NOISE_VECTOR if self.direction_known else WOBBLE_NOISE_RASTER
        return float(np.clip((float(self.jitter) - n) / (0.25 * n), 0.0, 1.0))

    def summary(self) -> str:
        """One line for the user: width, taper, dashes, wobble, ink, unpaired ink %."""
        dash = f"dashes {self.dash_on:.1f} on / {self.dash_off:.1f} off" if self.dashed else "solid"
        taper = 0.5 * (self.taper_start[1] + self.taper_end[1])  # at 2.5 % of arc length
        return (
            f"width {self.width:.2f} px, ends at {taper:.0%} of it, {dash}, jitter "
            f"{self.jitter:.2f} px, ink {self.darkness:.2f}, {self.paired_strokes} pairs; "
            f"unpaired ink {self.unpaired_ink:.1%}"
        )

    # -- K-NN ------------------------------------------------------------------------------------
    def translator(self) -> StyleTranslator | None:
        """The Freeman translator of this keyframe's pairs (None when nothing was paired)."""
        if not len(self.source_controls):
            return None
        if not self._translator:
            self._translator.append(
                _build_translator(
                    self.source_controls, self.target_controls, self.piece_lines, self.amplification
                )
            )
        return self._translator[0]

    # -- JSON ------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        def r(a, nd=3):
            return np.round(np.asarray(a, dtype=np.float64), nd).tolist()

        return {
            "format": APPEARANCE_FORMAT,
            "version": APPEARANCE_VERSION,
            "size": [int(self.size[0]), int(self.size[1])],
            "width": round(float(self.width), 4),
            "taper_start": r(self.taper_start),
            "taper_end": r(self.taper_end),
            "dash": [round(float(v), 3) for v in (self.dash_on, self.dash_off, self.dash_phase)],
            "jitter": round(float(self.jitter), 4),
            "darkness": round(float(self.darkness), 4),
            "direction": [round(float(v), 6) for v in self.direction],
            "direction_known": bool(self.direction_known),
            "amplification": self.amplification,
            "amplification_errors": {
                k: round(float(v), 4) for k, v in self.amplification_errors.items()
            },
            "generic_width": round(float(self.generic_width), 4),
            "unpaired_ink": round(float(self.unpaired_ink), 4),
            "paired_strokes": int(self.paired_strokes),
            "artist_strokes": int(self.artist_strokes),
            "pieces": {
                "generic": r(self.source_controls, 2),
                "artist": r(self.target_controls, 2),
                "line": [int(v) for v in self.piece_lines],
            },
        }

    @classmethod
    def from_dict(cls, data, source: str = "appearance") -> Appearance:
        try:
            if data.get("format") != APPEARANCE_FORMAT:
                raise ValueError(f"format is {data.get('format')!r}, not {APPEARANCE_FORMAT!r}")
            if int(data.get("version", 0)) > APPEARANCE_VERSION:
                raise ValueError(
                    f"version {data['version']} is newer than this linestyle reads "
                    f"({APPEARANCE_VERSION}); upgrade linestyle"
                )
            pieces = data.get("pieces", {})
            src = np.asarray(pieces.get("generic", []), dtype=np.float64)
            tgt = np.asarray(pieces.get("artist", []), dtype=np.float64)
            n_control = src.shape[1] if src.ndim == 3 else DEFAULT_N_CONTROL
            src = src.reshape(-1, n_control, 3)
            tgt = tgt.reshape(-1, n_control, 3)
            if src.shape != tgt.shape:
                raise ValueError("generic and artist pieces differ in shape")
            on, off, phase = (float(v) for v in data.get("dash", (0.0, 0.0, 0.0)))
            app = cls(
                size=(int(data["size"][0]), int(data["size"][1])),
                width=float(data["width"]),
                taper_start=np.asarray(data["taper_start"], dtype=np.float64).reshape(len(TAPER_U)),
                taper_end=np.asarray(data["taper_end"], dtype=np.float64).reshape(len(TAPER_U)),
                dash_on=on,
                dash_off=off,
                dash_phase=phase,
                jitter=float(data.get("jitter", 0.0)),
                darkness=float(data.get("darkness", 1.0)),
                direction=tuple(float(v) for v in data.get("direction", RASTER_DIRECTION)),
                direction_known=bool(data.get("direction_known", False)),
                amplification=str(data.get("amplification", "rotate")),
                amplification_errors=dict(data.get("amplification_errors", {})),
                source_controls=src,
                target_controls=tgt,
                piece_lines=np.asarray(pieces.get("line", np.arange(len(src))), dtype=np.int64),
                generic_width=float(data.get("generic_width", 1.0)),
                unpaired_ink=float(data.get("unpaired_ink", 0.0)),
                paired_strokes=int(data.get("paired_strokes", 0)),
                artist_strokes=int(data.get("artist_strokes", 0)),
            )
            if app.amplification not in AMPLIFICATIONS:
                raise ValueError(f"unknown amplification {app.amplification!r}")
            if not (np.isfinite(app.width) and app.width > 0):
                raise ValueError(f"width {app.width} is not a positive number")
            return app
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise StrokeError(
                f"{source}: not a readable stroke appearance ({exc}); re-learn it by adding the "
                "keyframe again"
            ) from None


# ---------------------------------------------------------------------------------------------
# amplification and the translator
def _amplified(control: np.ndarray, mode: str) -> tuple[np.ndarray, int]:
    """(k, N, 3) → (k·T, N, 3) copies under the transforms of ``mode``, line-major; T."""
    angles = (0.0,) if mode == "none" else tuple(np.arange(0.0, 360.0, 360.0 / ROTATIONS))
    mirrors = (False, True) if "mirror" in mode else (False,)
    reverses = (False, True) if "reverse" in mode else (False,)
    centre = control[:, :, :2].mean(axis=1, keepdims=True)
    local = control[:, :, :2] - centre
    copies = []
    for ang in angles:
        a = np.radians(ang)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        for mirror in mirrors:
            m = rot @ (np.diag([-1.0, 1.0]) if mirror else np.eye(2))
            for rev in reverses:
                xy = local @ m.T + centre
                c = np.concatenate([xy, control[:, :, 2:3]], axis=-1)
                copies.append(c[:, ::-1] if rev else c)
    out = np.stack(copies, axis=1)  # (k, T, N, 3)
    return out.reshape(-1, control.shape[1], 3), len(copies)


def _build_translator(source, target, lines, mode) -> StyleTranslator:
    src, n_copies = _amplified(np.asarray(source, np.float64), mode)
    tgt, _ = _amplified(np.asarray(target, np.float64), mode)
    src_vec, _ = line_vectors(src)
    tgt_vec, _ = line_vectors(tgt)
    from .bspline import evaluate_bspline

    curves = evaluate_bspline(np.asarray(source, np.float64), DEFAULT_N_SAMPLES)
    turning = _total_turning(curves)
    return StyleTranslator(
        source="generic",
        target="keyframe",
        n_control=src.shape[1],
        source_vectors=src_vec,
        target_vectors=tgt_vec,
        line_ids=np.repeat(np.asarray(lines), n_copies),
        transform=np.tile(np.arange(n_copies), len(source)),
        split_length=PIECE_LENGTH,
        split_turning=float(max(turning.max(), 360.0)),
        _sq_norms=(src_vec**2).sum(axis=1),
    )


def _loo_error(source, target, lines, mode, k: int = 6, rcond: float = 1e-2) -> float:
    """Leave-one-line-out K-NN error (px RMS over control points) of amplification ``mode``."""
    from .pipeline import _batched_fit

    src, n_copies = _amplified(source, mode)
    tgt, _ = _amplified(target, mode)
    sv, _ = line_vectors(src)
    tv, _ = line_vectors(tgt)
    owner = np.repeat(np.asarray(lines), n_copies)
    q, _ = line_vectors(source)
    want, _ = line_vectors(target)
    d2 = (q**2).sum(1)[:, None] - 2 * q @ sv.T + (sv**2).sum(1)[None]
    d2[np.asarray(lines)[:, None] == owner[None, :]] = np.inf
    kk = int(min(k, np.isfinite(d2).sum(axis=1).min()))
    if kk < 1:
        return float("inf")
    idx = np.argsort(d2, axis=1)[:, :kk]
    x, _ = _batched_fit(sv[idx], q, rcond)
    pred = (x[:, None, :] @ tv[idx])[:, 0]
    err = (pred - want).reshape(len(q), -1, 3)
    return float(np.sqrt((err**2).sum(-1).mean()))


# ---------------------------------------------------------------------------------------------
def _ink_profile(ink, pts, nrm, reach, darkness):
    """Ink integrated along the normal at each point (px of width)."""
    from scipy import ndimage

    offs = np.arange(-float(reach.max()), float(reach.max()) + 1e-9, 0.25)
    xs = pts[:, None, 0] + offs[None, :] * nrm[:, None, 0]
    ys = pts[:, None, 1] + offs[None, :] * nrm[:, None, 1]
    vals = ndimage.map_coordinates(ink, [ys - 0.5, xs - 0.5], order=1, mode="constant")
    vals = np.where(np.abs(offs)[None, :] <= reach[:, None], vals, 0.0)
    return 0.25 * vals.sum(axis=1) / max(darkness, 0.05)


def _ink_width(stroke: Stroke, ink: np.ndarray, darkness: float) -> Stroke:
    """The stroke with its width measured as the ink integrated across it (÷ darkness), and its
    ends extended along their tangents to where the ink really ends.

    The distance-transform width of :func:`~.vectorise.vectorise` cannot see below about one
    pixel (a thresholded anti-aliased line is at least one pixel wide) and thinning stops short
    of a pointed tip, so a taper to a point would measure as a blunt taper to 1 px; the integral
    of anti-aliased coverage along the normal is the width at any size. It is capped at the
    distance-transform width + 1.5 px, so a crossing line does not count."""
    from scipy import ndimage

    pts, guess = stroke.points, stroke.thickness
    closed = len(pts) > 3 and np.allclose(pts[0], pts[-1])
    if len(pts) < 2 or stroke.length < 2.0:
        return stroke
    if not closed:
        ends = []
        for p, th, q in (
            (pts[0], guess[0], pts[min(3, len(pts) - 1)]),
            (pts[-1], guess[-1], pts[max(-4, -len(pts))]),
        ):
            d = p - q
            d /= max(np.linalg.norm(d), 1e-12)
            steps = np.arange(1, int(np.ceil(2 * (th + 3.0))) + 1) * 0.5
            cand = p[None, :] + steps[:, None] * d[None, :]
            nrm = np.tile([-d[1], d[0]], (len(cand), 1))
            wid = _ink_profile(ink, cand, nrm, np.full(len(cand), 0.5 * th + 1.5), darkness)
            n_ok = int(np.argmin(np.concatenate([wid >= 0.15, [False]])))
            ends.append(cand[:n_ok])
        pts = np.vstack([ends[0][::-1], pts, ends[1]])
        guess = np.concatenate(
            [np.full(len(ends[0]), guess[0]), guess, np.full(len(ends[1]), guess[-1])]
        )
    tan = np.gradient(pts, axis=0)
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-12)
    nrm = np.column_stack([-tan[:, 1], tan[:, 0]])
    width = _ink_profile(ink, pts, nrm, 0.5 * guess + 1.5, darkness)
    width = np.clip(width, 0.05, guess + 1.5)
    width = ndimage.gaussian_filter1d(width, 1.0, mode="nearest")
    return stroke.replace(points=pts, thickness=width)


def _artist_strokes(keyframe, size):
    """(strokes, ink raster, direction known) of a keyframe raster, SVG path or pen strokes."""
    from .render import rasterise
    from .vectorise import vectorise

    if isinstance(keyframe, np.ndarray):
        ink = np.clip(np.asarray(keyframe, dtype=np.float32), 0.0, 1.0)
        if ink.ndim != 2:
            raise DrawingError(f"a keyframe drawing is (H, W); got shape {ink.shape}")
        # A little under half the ink level: thin anti-aliased lines (1 px) stay connected.
        return vectorise(ink, threshold=0.4 * max(float(ink.max()), 0.1)), ink, False
    strokes = list(keyframe)
    if not strokes or not all(isinstance(s, Stroke) for s in strokes):
        raise DrawingError("a keyframe is a raster (H, W) array or a list of Stroke objects")
    if size is None:
        hi = np.max([s.points.max(axis=0) + s.thickness.max() for s in strokes], axis=0)
        size = (int(np.ceil(hi[0])) + 1, int(np.ceil(hi[1])) + 1)
    return strokes, rasterise(strokes, size), True


def learn_appearance(
    keyframe,
    generic,
    size: tuple[int, int] | None = None,
    radius: float | None = None,
    max_gap: float | None = None,
    darkness: float | None = None,
    k: int = 6,
) -> Appearance:
    """Learn a keyframe's stroke appearance from the artist's drawing and the generic lines.

    Parameters
    ----------
    keyframe : the artist's drawing: an (H, W) ink raster (ink = 1), or strokes (SVG strokes from
        :func:`~.svgio.read_svg_strokes`, pen strokes from :func:`pen_strokes`) in pixels
    generic : the model's drawing at the keyframe frame, G(g_t0, z*): an (H, W) raster (vectorised
        here) or its strokes
    size : (width, height) of the keyframe grid (default: the raster's)
    radius : pairing distance in px (default: artist half width + 3)
    max_gap : longest uncovered stretch of a generic line bridged inside one pair (dash gaps)
    darkness : ink level of stroke input (default: 1; rasters measure it)
    """
    from scipy import ndimage
    from scipy.spatial import cKDTree

    if isinstance(keyframe, np.ndarray) and size is None:
        size = (keyframe.shape[1], keyframe.shape[0])
    if isinstance(generic, np.ndarray):
        if size is None:
            size = (generic.shape[1], generic.shape[0])
        generic = generated_strokes(generic)
    generic = [g for g in generic if g.length > 0]
    artist, ink, known = _artist_strokes(keyframe, size)
    size = (ink.shape[1], ink.shape[0])
    artist = [a for a in artist if a.length > 0]
    if not artist:
        raise DrawingError("the keyframe has no strokes to learn an appearance from")

    # Direction: pen / SVG strokes know it; rasters use the left-to-right, top-to-bottom rule.
    direction = np.array(RASTER_DIRECTION)
    if known:
        chords = np.array([a.points[-1] - a.points[0] for a in artist])
        norms = np.linalg.norm(chords, axis=1)
        ok = norms > 1e-6
        if ok.any():
            mean = (chords[ok] / norms[ok, None]).mean(axis=0)
            if np.linalg.norm(mean) >= 0.3:
                direction = mean / np.linalg.norm(mean)
            else:
                known = False
    if not known:
        artist = orient(artist, direction)
    generic = orient(generic, direction)

    # Darkness, then (rasters) each stroke's width from the ink across it.
    if darkness is None:
        if isinstance(keyframe, np.ndarray):
            pts = np.concatenate([a.points for a in artist])
            th = np.concatenate([a.thickness for a in artist])
            vals = ndimage.map_coordinates(ink, [pts[:, 1] - 0.5, pts[:, 0] - 0.5], order=1)
            # Only strokes wide enough to cover a pixel centre fully show the ink level.
            core = th >= 2.5
            darkness = float(np.median(vals[core])) if core.sum() >= 8 else 1.0
            darkness = float(np.clip(darkness, 0.05, 1.0))
        else:
            darkness = 1.0
    if isinstance(keyframe, np.ndarray):
        artist = [_ink_width(a, ink, darkness) for a in artist]
    lengths = np.array([a.length for a in artist])
    long_ = [a for a, ln in zip(artist, lengths) if ln >= MIN_STROKE] or artist
    # Median width away from the round caps / tips at the ends.
    samples = []
    for a in long_:
        _, th, s_, _ = _dense(a)
        away = np.minimum(s_, s_[-1] - s_) >= 0.5 * th + 1.0
        samples.append(th[away] if away.sum() >= 2 else th)
    width = max(float(np.median(np.concatenate(samples))), 0.3)

    # Taper envelope (thickness / stroke median at arc fractions from each end).
    starts, ends = [], []
    for a in artist:
        if a.length < max(MIN_STROKE, 4 * width):
            continue
        _, th, s, _ = _dense(a, 0.5)
        u = s / s[-1]
        mid = np.median(th[(u > 0.25) & (u < 0.75)]) if np.any((u > 0.25) & (u < 0.75)) else 0
        if mid <= 0:
            continue
        starts.append(np.interp(TAPER_U, u, th) / mid)
        ends.append(np.interp(1.0 - TAPER_U, u, th) / mid)
    if starts:
        taper_start = np.clip(np.median(starts, axis=0), 0.0, 1.5)
        taper_end = np.clip(np.median(ends, axis=0), 0.0, 1.5)
        taper_start[-1] = taper_end[-1] = 1.0
    else:
        taper_start = np.ones(len(TAPER_U))
        taper_end = np.ones(len(TAPER_U))

    app = Appearance(
        size=tuple(int(v) for v in size),
        width=width,
        taper_start=taper_start,
        taper_end=taper_end,
        darkness=darkness,
        direction=(float(direction[0]), float(direction[1])),
        direction_known=bool(known),
        artist_strokes=len(artist),
    )
    if not generic:
        app.unpaired_ink = 1.0
        return app
    app.generic_width = float(np.median(np.concatenate([g.thickness for g in generic])))

    # Dense samples of both drawings.
    g_pts, g_line, g_s, g_tan = [], [], [], []
    for i, g in enumerate(generic):
        p, _, s, t = _dense(g)
        g_pts.append(p)
        g_line.append(np.full(len(p), i))
        g_s.append(s)
        g_tan.append(t)
    g_pts, g_line = np.concatenate(g_pts), np.concatenate(g_line)
    g_s, g_tan = np.concatenate(g_s), np.concatenate(g_tan)
    g_nrm = np.column_stack([-g_tan[:, 1], g_tan[:, 0]])
    a_pts, a_th, a_u, a_tan, a_end = [], [], [], [], []
    for a in artist:
        p, th, s, t = _dense(a)
        a_pts.append(p)
        a_th.append(th)
        a_u.append(s / max(s[-1], 1e-9))
        a_tan.append(t)
        closed = len(a.points) > 3 and np.allclose(a.points[0], a.points[-1])
        a_end.append(np.full(len(s), np.inf) if closed else np.minimum(s, s[-1] - s))
    a_pts, a_th, a_end = np.concatenate(a_pts), np.concatenate(a_th), np.concatenate(a_end)
    a_u, a_tan = np.concatenate(a_u), np.concatenate(a_tan)
    radius = float(radius) if radius is not None else 0.5 * width + 6.0
    max_gap = float(max_gap) if max_gap is not None else max(12.0, 3.0 * width)
    tree = cKDTree(g_pts)
    kq = min(12, len(g_pts))
    dist, idx = tree.query(a_pts, kq, distance_upper_bound=radius)
    dist, idx = dist.reshape(len(a_pts), kq), idx.reshape(len(a_pts), kq)
    valid = np.isfinite(dist)
    safe = np.where(valid, idx, 0)
    align = np.abs((g_tan[safe] * a_tan[:, None, :]).sum(-1)) >= np.cos(np.radians(45))
    good = valid & align
    has = good.any(axis=1)
    first = np.argmax(good, axis=1)
    nearest = safe[np.arange(len(a_pts)), first]
    weight = np.maximum(a_th, 0.5)
    app.unpaired_ink = float(weight[~has].sum() / weight.sum())

    env = _envelope(a_u, taper_start, taper_end)
    m = nearest[has]
    line = g_line[m]
    offset = ((a_pts[has] - g_pts[m]) * g_nrm[m]).sum(axis=1)
    # K-NN target thickness without the taper: divided by the envelope where it is ≥ 0.6, and
    # carried flat across the thin tips (where a measured width ÷ a small envelope is noise).
    # Widths over twice the median are blobs where strokes cross or touch, not the pen.
    thick = np.minimum(a_th[has], 2.0 * width) / np.maximum(env[has], 0.2)
    # The round caps of a stroke's ends (a dash's) are not its width either.
    tvalid = ((env[has] >= 0.6) & (a_end[has] >= 0.5 * width + 1.0)).astype(np.float64)
    sbin = np.round(g_s[m]).astype(np.int64)

    pieces_src, pieces_tgt, piece_line = [], [], []
    on_runs, off_runs, phases, jit = [], [], [], []
    gap_total, run_total, n_runs = 0.0, 0.0, 0
    for li in np.unique(line):
        sel = line == li
        g = generic[li]
        gp, gth, gs, gt = _dense(g)
        gn = np.column_stack([-gt[:, 1], gt[:, 0]])
        nb = len(gs)
        cnt = np.bincount(sbin[sel], minlength=nb)[:nb].astype(np.float64)
        dsum = np.bincount(sbin[sel], offset[sel], minlength=nb)[:nb]
        tsum = np.bincount(sbin[sel], thick[sel] * tvalid[sel], minlength=nb)[:nb]
        tcnt = np.bincount(sbin[sel], tvalid[sel], minlength=nb)[:nb]
        covered = np.flatnonzero(cnt > 0)
        if covered.size < 2:
            continue
        breaks = np.flatnonzero(np.diff(covered) > max_gap + 1)
        for run in np.split(covered, breaks + 1):
            b0, b1 = int(run[0]), int(run[-1])
            if b1 - b0 < 8:
                continue
            bins = np.arange(b0, b1 + 1)
            d = np.interp(bins, run, dsum[run] / cnt[run])
            tb = run[tcnt[run] > 0]
            w = np.interp(bins, tb, tsum[tb] / tcnt[tb]) if tb.size else np.full(len(bins), width)
            base = gp[bins]
            art = base + d[:, None] * gn[bins]  # where the artist's line is (dash sampling)
            jit.append(d - ndimage.gaussian_filter1d(d, 4.0, mode="nearest"))
            # The style is the wobble about the generic line; the slow part of the offset is
            # registration (a keyframe drawn over other lines than G(g_t0, z*) draws, a hand
            # that traces a little beside the line), which would bend every later line.
            wob = d - ndimage.gaussian_filter1d(d, REGISTRATION_SIGMA, mode="nearest")
            styled = base + wob[:, None] * gn[bins]
            # Dash pattern: the keyframe's ink sampled along the artist sub-curve.
            fine = np.arange(b0, b1 + 1e-9, 0.5)
            fx = np.interp(fine, bins, art[:, 0])
            fy = np.interp(fine, bins, art[:, 1])
            fnx = np.interp(fine, bins, gn[bins, 0])
            fny = np.interp(fine, bins, gn[bins, 1])
            level = np.zeros(len(fine), np.float32)
            for o in np.linspace(-0.5 * width - 0.5, 0.5 * width + 0.5, 5):
                level = np.maximum(
                    level,
                    ndimage.map_coordinates(
                        ink, [fy + o * fny - 0.5, fx + o * fnx - 0.5], order=1, mode="constant"
                    ),
                )
            on = level >= 0.5 * darkness
            change = np.flatnonzero(np.diff(on.astype(np.int8))) + 1
            segs = np.split(np.arange(len(on)), change)
            inner = segs[1:-1]
            # Runs under 1.5 px are sampling noise on a wobbly line, not dashes.
            inner = [sg for sg in inner if len(sg) >= 3]
            for sg in inner:
                (on_runs if on[sg[0]] else off_runs).append(0.5 * len(sg))
            gaps = [sg for sg in inner if not on[sg[0]]]
            gap_total += 0.5 * sum(len(sg) for sg in gaps)
            run_total += 0.5 * len(on)
            first_on = next((sg for sg in inner if on[sg[0]]), None)
            if first_on is not None:
                phases.append(-0.5 * first_on[0])
            # K-NN pieces of at most PIECE_LENGTH px, overlapping by 20 %.
            n_p = int(np.ceil(len(bins) / PIECE_LENGTH))
            core = len(bins) / n_p
            for p in range(n_p):
                lo = int(max(0, np.floor(p * core - 0.2 * core)))
                hi = int(min(len(bins), np.ceil((p + 1) * core + 0.2 * core)))
                if hi - lo < 4:
                    continue
                src = np.column_stack([base[lo:hi], gth[bins[lo:hi]]])
                tgt = np.column_stack([styled[lo:hi], w[lo:hi]])
                pieces_src.append(src)
                pieces_tgt.append(tgt)
                piece_line.append(n_runs)
            n_runs += 1
    app.paired_strokes = n_runs
    if jit:
        app.jitter = float(np.sqrt(np.mean(np.concatenate(jit) ** 2)))
    n_gaps = len(off_runs)

    def cv(v):
        return float(np.std(v) / max(np.mean(v), 1e-9)) if len(v) else np.inf

    # Dashes are a regular pattern; the gaps a thin wobbly line leaves in the sampling are not.
    regular = cv(off_runs) <= 0.5 and cv(on_runs) <= 0.6
    if n_gaps >= 3 and run_total > 0 and gap_total / run_total >= 0.1 and on_runs and regular:
        app.dash_on = float(np.median(on_runs))
        app.dash_off = float(np.median(off_runs))
        period = app.dash_on + app.dash_off
        app.dash_phase = float(np.median(np.mod(phases, period))) if phases else 0.0
    if pieces_src:
        src = fit_bspline(
            resample([Stroke(p[:, :2], p[:, 2]) for p in pieces_src]), DEFAULT_N_CONTROL
        )
        tgt = fit_bspline(
            resample([Stroke(p[:, :2], p[:, 2]) for p in pieces_tgt]), DEFAULT_N_CONTROL
        )
        lines = np.asarray(piece_line, np.int64)
        app.source_controls, app.target_controls, app.piece_lines = src, tgt, lines
        # Reversal would swap a known pen direction's heavy start and light end: not a candidate.
        modes = [m for m in AMPLIFICATIONS if not (known and "reverse" in m)]
        errors = (
            {m: _loo_error(src, tgt, lines, m, k) for m in modes} if len(set(lines)) > 1 else {}
        )
        app.amplification_errors = errors
        if errors:
            app.amplification = min(modes, key=lambda m: (errors[m], AMPLIFICATIONS.index(m)))
    return app


# ---------------------------------------------------------------------------------------------
def _resample_to(stroke: Stroke, n: int) -> np.ndarray:
    """(n, 3) x, y, thickness evenly spaced in arc length."""
    return resample([stroke], n)[0]


def _warp(points: np.ndarray, motion) -> np.ndarray:
    """Points moved by a motion field (a :class:`linestyle.metrics.MotionAtPoints`, an array, or
    None)."""
    from .coherence import warp_points

    return warp_points(points, motion)


def _carried_phase(state: dict, stroke: Stroke, phase0: float, period: float, motion) -> float:
    """The dash phase of a tracked stroke, carried along it from frame to frame.

    The pattern is laid from the stroke's start; when the start moves along the line (the
    stroke grows or shrinks at that end between frames), the last frame's start, moved with the
    motion vectors, is found on this frame's stroke at arc s* and the phase shifted by s*, so the
    dashes stay where they were on the surface instead of sliding."""
    old = state.get("dash_start")
    phase = state.get("dash_phase", phase0)
    pts = stroke.points
    if old is not None and len(pts) >= 2:
        p = _warp(np.asarray(old, np.float64)[None], motion)[0]
        seg = np.diff(pts, axis=0)
        ln = np.maximum((seg**2).sum(axis=1), 1e-12)
        u = np.clip(((p - pts[:-1]) * seg).sum(axis=1) / ln, 0.0, 1.0)
        d = np.linalg.norm(pts[:-1] + u[:, None] * seg - p, axis=1)
        k = int(np.argmin(d))
        arc = np.concatenate([[0.0], np.cumsum(np.sqrt(ln))])
        s_star = arc[k] + u[k] * np.sqrt(ln[k])
        if k == 0 and u[0] == 0.0:  # before the start: the stroke grew there
            t0 = seg[0] / np.sqrt(ln[0])
            s_star = float(min((p - pts[0]) @ t0, 0.0))
        # A closed line's start is rolled to where its last start went: just after it (s* ≈ 0)
        # or just before it (s* ≈ the whole length) — the latter is a short step back, not a
        # step forward by the length (which would shift the pattern by length mod period).
        if np.linalg.norm(pts[-1] - pts[0]) <= 1.0 and s_star > 0.5 * arc[-1]:
            s_star -= arc[-1]
        if d[k] <= 4.0 + 0.05 * arc[-1]:
            phase = float(np.mod(phase - s_star, period))
    state["dash_phase"] = phase
    state["dash_start"] = pts[0].tolist()
    return phase


DASH_STEP = 0.25  # px: phase resolution of the dash registration


def _registered_phase(stroke: Stroke, on: float, period: float, carried: float, register) -> float:
    """The dash phase that puts this frame's dashes where the last frame's were, moved with the
    surface.

    Stroke identity breaks where the vectoriser splits or merges lines differently from frame to
    frame (on a turntable about half of the strokes), and a new track would start its pattern
    afresh from wherever its start now is: the dashes jump. Here the last frame's dashes and
    lines, warped by the motion vectors, are sampled along this stroke (every ½ px): where a
    last-frame line lies under it, each sample was ink or gap; the phase (every ``DASH_STEP``
    px) whose pattern agrees with most of them wins, the carried phase on ties. A stroke with
    under two periods under last frame's lines keeps the carried phase."""
    lines, dashes, width = register
    pts = stroke.points
    if len(pts) < 2:
        return carried
    from .coherence import _samples

    q, _, u = _samples([stroke], 0.5)
    arc = u * stroke.length
    d_line, _ = lines.query(q, distance_upper_bound=1.5)
    covered = np.isfinite(d_line)
    if covered.sum() * 0.5 < 2.0 * period:
        return carried
    d_dash, _ = dashes.query(q[covered], distance_upper_bound=0.5 * width + 0.75)
    was_on = np.isfinite(d_dash)
    phases = np.arange(0.0, period, DASH_STEP)
    pattern = np.mod(arc[covered][None, :] + phases[:, None], period) < on
    agree = (pattern == was_on[None, :]).mean(axis=1)
    gap = np.abs(np.mod(phases - carried + 0.5 * period, period) - 0.5 * period)
    best = np.flatnonzero(agree >= agree.max() - 1e-9)
    return float(phases[best[np.argmin(gap[best])]])


class AppearanceStyler:
    """Redraw every frame's strokes in the appearance of the keyframes around it.

    ``appearances`` maps keyframe time → :class:`Appearance`; between two keyframes the
    appearance interpolates with the same weight as the style codes (``extrapolate`` / ``ease``
    as in :class:`linestyle.Keyframes`). Each keyframe has its own K-NN translator; a stroke
    track keeps, per keyframe, its K nearest pieces (:class:`~.pipeline.Restyler`'s hysteresis),
    its direction and its dash phase, so the appearance does not pop. The translated strokes of
    the two keyframes are blended point by point (same arc fractions), then the end taper, the
    width and the dashes are applied. ``size`` is the output grid: lengths scale by its height
    over the keyframe's. ``inertia`` (0.85) blends a track's style offset with its last frame's
    (:class:`~.pipeline.Restyler`): a keyframe style is learned from a few lines, so its K-NN
    neighbours change more often than a full style set's (on a rotating synthetic shot a jaggy
    keyframe flickers 1.85× the unstyled lines at 0.5, 1.10× at 0.85).

    >>> styler = AppearanceStyler({0.0: app})                       # doctest: +SKIP
    >>> strokes = styler.style(t, vectorise(drawing), motion)       # doctest: +SKIP
    """

    def __init__(
        self,
        appearances,
        size: tuple[int, int] | None = None,
        extrapolate: str = "hold",
        ease: bool = False,
        k: int = 6,
        inertia: float = 0.85,
        boil: bool = False,
        n_points: int = 96,
    ):
        from ..keyframes import Keyframes
        from .coherence import StrokeTracker
        from .pipeline import Restyler

        items = sorted((float(t), a) for t, a in dict(appearances).items())
        if not items:
            raise StrokeError("no keyframe appearances to render with; add a keyframe drawing")
        self.times = [t for t, _ in items]
        self.appearances = [a for _, a in items]
        eye = np.eye(len(items), dtype=np.float32)
        self._weights = Keyframes(
            {t: eye[i] for i, t in enumerate(self.times)}, extrapolate=extrapolate, ease=ease
        )
        self.size = tuple(size) if size is not None else tuple(self.appearances[0].size)
        self.boil = bool(boil)
        self.tracker = StrokeTracker(boil=boil)
        self._restylers = []
        for app in self.appearances:
            r = Restyler(None, k=k, inertia=inertia, boil=boil, n_points=n_points, residual=True)
            r.translator = app.translator()
            self._restylers.append(r)
        self._shadow: list[dict] = [{} for _ in items]
        self._last_dashes = None  # (lines, dashes) of the last frame: dash phase registration
        self.darkness = 1.0

    def weights(self, t: float) -> np.ndarray:
        """The keyframe weights at time ``t`` (the codes' interpolation weights)."""
        return self._weights.codes_at([t])[0].astype(np.float64)

    def _scale(self, app: Appearance) -> float:
        return float(self.size[1]) / float(app.size[1])

    def _translated(self, j: int, strokes: list[Stroke], tracks) -> list[Stroke]:
        from .coherence import Track

        app, r = self.appearances[j], self._restylers[j]
        f = self._scale(app)
        if r.translator is None:
            return [s.replace(thickness=np.full(len(s), app.width * f)) for s in strokes]
        shadow = self._shadow[j]
        mine = []
        for t in tracks:
            if t.id not in shadow or self.boil:
                shadow[t.id] = Track(t.id, t.seed, t.born, t.last)
            mine.append(shadow[t.id])
        # The generic input's width is the model's, not a style: every input gets the keyframe's
        # generic width, so vectorisation noise in it cannot flicker the translated width.
        local = [
            s.replace(points=s.points / f, thickness=np.full(len(s), app.generic_width))
            for s in strokes
        ]
        out = r._translate(local, mine)
        gain = app.wobble_gain
        if gain < 1.0:
            # The wobble that is tracing noise is left out: positions = input + gain × offset
            # (the width profile stays the K-NN's).
            groups: dict[int, list[int]] = {}
            for i, (a, b) in enumerate(zip(local, out)):
                if len(a.points) >= 2 and len(b.points) >= 2:
                    groups.setdefault(len(b.points), []).append(i)
            for n, idx in groups.items():  # resampled together, per output point count
                xy = resample([local[i] for i in idx], n)[..., :2]
                for i, a in zip(idx, xy):
                    out[i] = out[i].replace(points=a + gain * (out[i].points - a))
        # Cheap batched check first; only strokes over the bound are corrected point by point.
        live = [i for i, (a, b) in enumerate(zip(local, out)) if a.length > 0 and b.length > 0]
        if live:
            a = resample([local[i] for i in live], 64)[..., :2]
            b = resample([out[i] for i in live], 64)[..., :2]
            rms = np.sqrt(((b - a) ** 2).sum(-1).mean(axis=1))
            cap = self._offset_bound(app)
            for i, r_ in zip(live, rms):
                if r_ > 0.9 * cap:
                    out[i] = self._bounded(app, local[i], out[i])
        if len(shadow) > 4 * len(tracks) + 256:  # forget tracks that ended
            live = {t.id for t in tracks}
            for tid in [tid for tid in shadow if tid not in live]:
                del shadow[tid]
        # K-NN weights may overshoot on an input unlike every piece: keep widths in the range
        # the artist drew.
        # An input unlike every piece (a line the artist did not draw) must not collapse either:
        # it keeps at least half the thinnest width the artist drew.
        top = 1.75 * float(np.median(app.target_controls[..., 2]))
        low = min(0.5 * float(np.percentile(app.target_controls[..., 2], 1)), top)
        return [
            o.replace(points=o.points * f, thickness=np.clip(o.thickness, max(low, 0.05), top) * f)
            for o in out
        ]

    @staticmethod
    def _offset_bound(app: Appearance) -> float:
        if not app._translator or len(app._translator) < 2:
            src, tgt = app.source_controls[..., :2], app.target_controls[..., :2]
            off = (tgt - tgt.mean(axis=1, keepdims=True)) - (src - src.mean(axis=1, keepdims=True))
            rms = float(np.median(np.sqrt((off**2).sum(-1).mean(axis=1)))) if len(src) else 0.0
            app._translator.append(2.0 * rms + 0.5)
        return app._translator[-1]

    def _bounded(self, app: Appearance, src: Stroke, out: Stroke) -> Stroke:
        """K-NN on an input unlike every piece can extrapolate into loops and blobs: the style
        offset (output − input, point by point along the arc) is shrunk to at most twice the
        median the keyframe's pairs show (+ ½ px)."""
        if src.length <= 0 or out.length <= 0:
            return out
        n = len(out.points)
        a = _resample_to(src, n)[:, :2]
        b = _resample_to(out, n)
        off = b[:, :2] - a
        rms = float(np.sqrt((off**2).sum(-1).mean()))
        cap = self._offset_bound(app)
        if rms <= cap:
            return out
        return out.replace(points=a + off * (cap / rms), thickness=b[:, 2])

    def style(self, t: float, strokes: Sequence[Stroke], motion=None) -> list[Stroke]:
        """Track and restyle one frame's strokes (in time order); ``motion`` maps the previous
        frame's pixels to this one's. Sets :attr:`darkness` to the frame's ink level."""
        if motion is not None:
            from ..metrics import MotionAtPoints

            # One sampler per frame: tracking and every dash phase warp points with it, and it
            # fills the undefined motion only where those points need it (not the whole frame).
            motion = MotionAtPoints(motion)
        w = self.weights(t)
        lead = int(np.argmax(w))
        strokes = orient([s for s in strokes if len(s) >= 1], self.appearances[lead].direction)
        tracked, tracks = self.tracker.update(strokes, motion)
        self.last_input = tracked  # the tracked generic strokes, in output order (diagnostics)
        if not tracked:
            self.darkness = float(
                np.clip(sum(wj * a.darkness for wj, a in zip(w, self.appearances)), 0, 1)
            )
            return []
        active = [j for j in range(len(w)) if abs(w[j]) > 1e-6]
        per = {j: self._translated(j, tracked, tracks) for j in active}
        start = sum(w[j] * self.appearances[j].taper_start for j in active)
        end = sum(w[j] * self.appearances[j].taper_end for j in active)
        on = sum(
            w[j] * self.appearances[j].dash_on * self._scale(self.appearances[j]) for j in active
        )
        off = sum(
            w[j] * self.appearances[j].dash_off * self._scale(self.appearances[j]) for j in active
        )
        phase0 = sum(
            w[j] * self.appearances[j].dash_phase * self._scale(self.appearances[j]) for j in active
        )
        self.darkness = float(
            np.clip(sum(w[j] * self.appearances[j].darkness for j in active), 0.05, 1.0)
        )
        start, end = np.clip(start, 0, 1.5), np.clip(end, 0, 1.5)
        dashed = on > 0.5 and off > 0.5
        register = self._dash_register(motion) if dashed and not self.boil else None
        out: list[Stroke] = []
        solid: list[Stroke] = []
        for i, (src, track) in enumerate(zip(tracked, tracks)):
            if len(active) == 1:
                s = per[active[0]][i]
            else:
                n = max(len(per[j][i]) for j in active)
                xyw = sum(w[j] * _resample_to(per[j][i], n) for j in active)
                s = Stroke(xyw[:, :2], np.maximum(xyw[:, 2], 0.05), id=src.id, family=src.family)
            s = apply_envelope(s, start, end)
            if dashed:
                phase = _carried_phase(track.state, s, float(phase0), on + off, motion)
                if register is not None:
                    phase = _registered_phase(s, on, on + off, phase, register)
                    track.state["dash_phase"] = phase
                out.extend(dash_stroke(s, on, off, phase))
                solid.append(s)
            else:
                out.append(s)
        if dashed and not self.boil:
            self._last_dashes = (solid, [d for d in out])
        return out

    def _dash_register(self, motion):
        """The last frame's dashes and lines moved into this frame (k-d trees of samples every
        ½ px), or None on a segment's first frame."""
        if self._last_dashes is None:
            return None
        from scipy.spatial import cKDTree

        from .coherence import _samples, warp_points

        lines, dashes = self._last_dashes
        if not lines or not dashes:
            return None
        lp, _, _ = _samples(lines, 0.5)
        dp, _, _ = _samples(dashes, 0.5)
        width = float(np.median(np.concatenate([d.thickness for d in dashes])))
        return cKDTree(warp_points(lp, motion)), cKDTree(warp_points(dp, motion)), width

    # -- the Restyler interface (what RenderStrokes drives) -------------------------------------
    def drawing(self, drawing: np.ndarray, motion=None, t: float | None = None) -> list[Stroke]:
        """Vectorise one generated frame and restyle it at time ``t`` (an empty frame → [])."""
        strokes = generated_strokes(drawing, centre=True)
        return self.style(self.times[0] if t is None else float(t), strokes, motion)

    def restart(self, segment: int = 0) -> None:
        """Begin a tracking segment: no stroke keeps identity, neighbours or dash phase across it
        (farm chunks replay from the segment's anchor, :mod:`linestyle.strokes.coherence`)."""
        restart = getattr(self.tracker, "restart", None)
        if restart is not None:
            restart(segment)
        else:
            from .coherence import StrokeTracker

            self.tracker = StrokeTracker(boil=self.boil)
        self._shadow = [{} for _ in self.appearances]
        self._last_dashes = None


def appearances_of(keyframes) -> dict[float, Appearance]:
    """The learned appearances of a :class:`linestyle.Keyframes` (keyframes without one are left
    out); StrokeError naming the frame when one is unreadable."""
    out = {}
    for k in keyframes:
        data = getattr(k, "appearance", None)
        if data:
            out[float(k.time)] = Appearance.from_dict(data, f"keyframe at frame {k.time:g}")
    return out
