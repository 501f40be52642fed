"""Drawings and animations → coherent, restyled vector strokes (what ``linestyle restyle`` and
``linestyle render --stroke-style`` run).

One frame: raster drawing → :func:`~linestyle.strokes.vectorise.vectorise` (NPR line sets skip it:
:func:`strokes_from_lines`) → K-NN style translation (Freeman 2003, :mod:`.translation`).

An animation adds identity (:class:`~linestyle.strokes.coherence.StrokeTracker`): a stroke matched
to one of the previous frame keeps its track and, through it, its **style neighbours**. Freeman's
translation picks the K nearest training lines of each line independently; on an animation a
stroke whose shape drifts slightly crosses from one neighbour set to another and its style pops.
:class:`Restyler` keeps a tracked stroke's neighbour set and only re-solves the least-squares
weights for its new shape (so it still follows the content), and changes neighbours only when the
kept set fits the shape markedly worse (residual > ``refit`` × the fresh set's residual + ¼ px
RMS, or larger weights): a hysteresis. The number of pieces a long stroke is cut into is kept the
same way. On top, the *style offset* of a tracked stroke — its translated control points minus
its input's, i.e. the jags and the width profile — is blended with last frame's
(``inertia``), so the style holds still while the content follows the input at once.

On 24 frames of a turntable (contours at 256², restyled to brushy, bench/bench_restyle.py) this
lowers the motion-compensated flicker (:func:`linestyle.metrics.flicker`) from 0.97 to 0.77
(bunny) and 0.95 to 0.87 (spot) against translating every frame afresh; the input contours
themselves score 0.69 — the rest comes from strokes that split and merge between frames. With
``boil=True`` every frame is translated from scratch.

>>> from linestyle.strokes.pipeline import Restyler                          # doctest: +SKIP
>>> restyler = Restyler("brushy")                                            # doctest: +SKIP
>>> for drawing, motion in frames:                                           # doctest: +SKIP
...     strokes = restyler.drawing(drawing, motion)
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np

from ..errors import DrawingError, StrokeError
from .bspline import (
    DEFAULT_N_CONTROL,
    DEFAULT_N_SAMPLES,
    Stroke,
    evaluate_bspline,
    fit_bspline,
    resample,
)
from .coherence import StrokeTracker, Track, segment_index
from .translation import (
    DEFAULT_RCOND,
    MODES,
    _cut,
    _lengths,
    _rejoin,
    _total_turning,
    get_translator,
    line_vectors,
)
from .vectorise import vectorise

__all__ = [
    "IMAGE_SUFFIXES",
    "Restyler",
    "RenderStrokes",
    "SequenceMotion",
    "frame_images",
    "frame_time",
    "read_strokes",
    "restyle_frames",
    "strokes_from_lines",
]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


def strokes_from_lines(lines, width: float | None = None) -> list[Stroke]:
    """NPR polylines (a :class:`linestyle.npr.LineSet`) as strokes — no vectorisation needed.

    ``width`` defaults to the NPR drawing width (:func:`linestyle.npr.default_width`).
    """
    from ..npr import FAMILIES, default_width

    width = default_width(lines.size) if width is None else float(width)
    out = []
    for i, (poly, fam) in enumerate(zip(lines.polylines(), lines.family)):
        if len(poly) >= 2:
            out.append(Stroke(poly, width, id=f"n{i}", family=FAMILIES[int(fam)]))
    return out


def _batched_fit(basis: np.ndarray, y: np.ndarray, rcond: float) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares weights x (q, K) of y (q, D) on basis (q, K, D) and residual norms (q,)."""
    pinv = np.linalg.pinv(basis.transpose(0, 2, 1), rcond=rcond)  # (q, K, D)
    x = (pinv @ y[:, :, None])[..., 0]
    res = np.linalg.norm((x[:, None, :] @ basis)[:, 0] - y, axis=1)
    return x, res


class Restyler:
    """Translate the strokes of successive frames with stable identities and style neighbours.

    Parameters
    ----------
    target : style to draw in (None: only vectorise / track, no translation)
    source : style the input is drawn in (default ``"generic"``)
    k : nearest training lines per stroke (paper: 6)
    mode : ``"knn"``, ``"nearest"`` or ``"all"`` (see :mod:`linestyle.strokes.translation`)
    style_set : a :class:`~linestyle.strokes.StyleSet`, a path to one, or None (shipped set)
    boil : no frame-to-frame identity: every frame is translated from scratch
    refit : a tracked stroke changes neighbours when their residual exceeds ``refit`` × that of
        the fresh nearest set (plus ¼ px RMS)
    inertia : weight of last frame's style offset of a tracked stroke (0: none; see above)
    soft : use the translator's soft neighbour weighting instead of sticky neighbours
    residual : output = input + Σ xᵢ (targetᵢ − sourceᵢ) instead of Freeman's Σ xᵢ targetᵢ — the
        same where the K nearest fit the input exactly, but the fit's residual (which changes
        from frame to frame) stays out of the output (keyframe appearances use it)
    radius, min_overlap : matching tolerances (:func:`~linestyle.strokes.coherence.match_strokes`)
    n_points : points per output stroke piece
    vectorise_options : keyword arguments of :func:`~linestyle.strokes.vectorise.vectorise`
    """

    def __init__(
        self,
        target: str | None = "brushy",
        source: str = "generic",
        k: int = 6,
        mode: str = "knn",
        style_set=None,
        boil: bool = False,
        refit: float = 1.2,
        radius: float = 2.0,
        min_overlap: float = 0.3,
        n_control: int = DEFAULT_N_CONTROL,
        n_points: int = 96,
        rcond: float = DEFAULT_RCOND,
        seed: int = 0,
        inertia: float = 0.5,
        soft: float | None = None,
        vectorise_options: dict | None = None,
        residual: bool = False,
    ):
        if mode not in MODES:
            raise StrokeError(
                f"unknown translation mode {mode!r}; choose one of: {', '.join(MODES)}"
            )
        if k < 1:
            raise StrokeError(f"k must be at least 1; got {k}")
        self.target = target
        self.source = source
        self.k = int(k)
        self.mode = mode
        self.boil = bool(boil)
        self.refit = float(refit)
        self.n_control = int(n_control)
        self.n_points = int(n_points)
        self.rcond = float(rcond)
        self.inertia = float(np.clip(inertia, 0.0, 0.95))
        self.soft = soft
        self.residual = bool(residual)
        self.vectorise_options = dict(vectorise_options or {})
        self.translator = (
            get_translator(source, target, style_set, n_control) if target is not None else None
        )
        self.tracker = StrokeTracker(radius, min_overlap, boil=boil, seed=seed)
        self.neighbour_changes = 0  # tracked pieces whose neighbours were re-chosen (diagnostics)

    def restart(self, segment: int) -> None:
        """Begin a tracking segment (:meth:`StrokeTracker.restart`): no stroke keeps identity,
        neighbours or style offset across it. ``linestyle render`` calls it at every anchor frame,
        so that farm chunks equal one run (see :mod:`linestyle.strokes.coherence`)."""
        self.tracker.restart(segment)

    # -- one frame ---------------------------------------------------------------------------
    def drawing(self, drawing: np.ndarray, motion: np.ndarray | None = None) -> list[Stroke]:
        """Vectorise and restyle one raster frame (an empty frame gives no strokes)."""
        try:
            strokes = vectorise(drawing, **self.vectorise_options)
        except DrawingError:
            if np.asarray(drawing).ndim != 2:
                raise
            strokes = []
        return self.strokes(strokes, motion)

    def strokes(self, strokes: Sequence[Stroke], motion: np.ndarray | None = None) -> list[Stroke]:
        """Track and restyle one frame's strokes; ``motion`` maps the previous frame to this one."""
        tracked, tracks = self.tracker.update(list(strokes), motion)
        if self.translator is None or not tracked:
            return tracked
        return self._translate(tracked, tracks)

    def _pieces(self, strokes: list[Stroke], tracks: list[Track]) -> np.ndarray:
        tr = self.translator
        samples = resample(strokes, DEFAULT_N_SAMPLES)
        need = np.maximum(
            _lengths(samples) / tr.split_length, _total_turning(samples) / tr.split_turning
        )
        pieces = np.maximum(np.ceil(need), 1).astype(np.int64)
        for i, t in enumerate(tracks):
            kept = t.state.get("pieces")
            # Keep the track's piece count while it is within 10 % of what the length asks for.
            if (
                kept is not None
                and kept * 1.1 >= need[i]
                and kept <= max(np.ceil(need[i] * 1.1), 1)
            ):
                pieces[i] = kept
        return pieces

    def _translate(self, strokes: list[Stroke], tracks: list[Track]) -> list[Stroke]:
        tr = self.translator
        lengths = np.array([s.length for s in strokes])
        live = lengths > 1e-9
        pieces = self._pieces(strokes, tracks)
        parts, spans, owner = [], [], []
        for i in np.flatnonzero(live):
            if pieces[i] == 1:
                parts.append(strokes[i])
                spans.append(None)
            else:
                cut, span = _cut(strokes[i], int(pieces[i]))
                parts.extend(cut)
                spans.append(span)
            owner.extend([i] * int(pieces[i]))
        out: list[Stroke] = list(strokes)
        if not parts:
            return out
        owner = np.array(owner)
        control = fit_bspline(resample(parts, DEFAULT_N_SAMPLES), self.n_control)
        vectors, mean = line_vectors(control)
        if self.mode == "all" or self.soft is not None:
            translated = tr.translate_vectors(vectors, self.k, self.mode, self.soft, self.rcond)
        else:
            k = 1 if self.mode == "nearest" else self.k
            idx, _ = tr.neighbours(vectors, k)
            if self.mode == "knn":
                x, res = _batched_fit(tr.source_vectors[idx], vectors, self.rcond)
            # Tracked pieces keep their neighbours unless those fit clearly worse.
            first = np.r_[0, np.cumsum(pieces[live])[:-1]]
            piece_of = np.arange(len(owner)) - np.repeat(first, pieces[live])
            kept_idx = np.full_like(idx, -1)
            for p, (i, j) in enumerate(zip(owner, piece_of)):
                old = tracks[i].state.get("neighbours")
                if old is not None and len(old) == pieces[i] and old.shape[1] == k:
                    kept_idx[p] = old[j]
            has = kept_idx[:, 0] >= 0
            if has.any():
                if self.mode == "knn":
                    xk, rk = _batched_fit(
                        tr.source_vectors[kept_idx[has]], vectors[has], self.rcond
                    )
                    dim = vectors.shape[1]
                    tol = self.refit * res[has] + 0.25 * np.sqrt(dim / 3.0)
                    # Nearly collinear neighbours can fit the source with large opposite weights
                    # that explode in the target style: the kept set must not need them.
                    wk, wf = np.abs(xk).sum(axis=1), np.abs(x[has]).sum(axis=1)
                    stay = (rk <= tol) & (wk <= np.maximum(self.refit * wf, wf + 0.5))
                else:  # nearest: keep the paired line while it is within refit × the nearest
                    dk = np.linalg.norm(tr.source_vectors[kept_idx[has, 0]] - vectors[has], axis=1)
                    dn = np.linalg.norm(tr.source_vectors[idx[has, 0]] - vectors[has], axis=1)
                    stay = dk <= self.refit * dn + 0.25 * np.sqrt(vectors.shape[1] / 3.0)
                    xk = np.ones((int(has.sum()), 1))
                rows = np.flatnonzero(has)
                self.neighbour_changes += int((~stay).sum())
                idx[rows[stay]] = kept_idx[rows[stay]]
                if self.mode == "knn":
                    x[rows[stay]] = xk[stay]
            if self.mode == "nearest":
                x = np.ones((len(idx), 1))
            if self.residual:
                # Input + the neighbours' style deltas: the fit residual stays out of the output.
                delta = tr.target_vectors[idx] - tr.source_vectors[idx]
                translated = vectors + (x[:, None, :] @ delta)[:, 0]
                # Widths are not sizes: the weights also scale the neighbours to the input's
                # length (Σx ≠ 1), which must not scale the pen. Thickness deltas are averaged.
                total = x.sum(axis=1, keepdims=True)
                total = np.where(np.abs(total) < 0.25, np.sign(total) * 0.25 + (total == 0), total)
                translated[:, 2::3] = (
                    vectors[:, 2::3] + (x[:, None, :] @ delta[:, :, 2::3])[:, 0] / total
                )
            else:
                translated = (x[:, None, :] @ tr.target_vectors[idx])[:, 0]
            for i in np.flatnonzero(live):
                sel = owner == i
                tracks[i].state["neighbours"] = idx[sel].copy()
                tracks[i].state["weights"] = x[sel].copy()
        if self.inertia > 0:
            # Style offset inertia: a tracked piece's offset from its input (the jags, the width
            # profile) is blended with last frame's, so the style does not flicker while the
            # content follows the input at once.
            offset = translated - vectors
            first = np.r_[0, np.cumsum(pieces[live])[:-1]]
            for i, f0 in zip(np.flatnonzero(live), first):
                p = int(pieces[i])
                old = tracks[i].state.get("offset")
                if old is not None and old.shape == offset[f0 : f0 + p].shape:
                    offset[f0 : f0 + p] = (
                        self.inertia * old + (1 - self.inertia) * offset[f0 : f0 + p]
                    )
                tracks[i].state["offset"] = offset[f0 : f0 + p].copy()
            translated = vectors + offset
        for i in np.flatnonzero(live):
            tracks[i].state["pieces"] = int(pieces[i])
        ctrl = translated.reshape(control.shape)
        ctrl[:, :, :2] += mean[:, None, :]
        curves = evaluate_bspline(ctrl, self.n_points)
        at = 0
        for i, span in zip(np.flatnonzero(live), spans):
            src = strokes[i]
            if span is None:
                curve = curves[at]
                at += 1
            else:
                p = len(span)
                curve = _rejoin(curves[at : at + p], span, self.n_points * p)
                at += p
            out[i] = Stroke(
                curve[:, :2], np.maximum(curve[:, 2], 0.0), id=src.id, family=src.family
            )
        return out


class SequenceMotion:
    """Motion vectors between frames of a shot, from its visibility buffers (cached per time).

    ``motion(t0, t1)`` is the (H, W, 2) displacement of the pixels of frame ``t0`` to frame
    ``t1`` (:func:`linestyle.raster.motion_vectors`; NaN where undefined).
    """

    def __init__(self, seq, size: tuple[int, int], renderer: str = "auto"):
        self.seq = seq
        self.size = tuple(size)
        self.renderer = renderer
        self._raster = None
        self._buffers: dict[float, object] = {}

    def __call__(self, t0: float, t1: float) -> np.ndarray:
        from ..raster import Rasterizer, motion_vectors

        if self._raster is None:
            self._raster = Rasterizer(self.size, self.renderer)
        f0, f1 = self.seq.frame(t0), self.seq.frame(t1)
        if t0 not in self._buffers:
            self._buffers = {t0: self._raster.render(f0)}
        return motion_vectors(self._buffers[t0], f0, f1, self.size)

    def close(self) -> None:
        if self._raster is not None:
            self._raster.close()
            self._raster = None


def restyle_frames(
    frames: Iterable[tuple[float, np.ndarray]],
    restyler: Restyler,
    motion: Callable[[float, float], np.ndarray | None] | None = None,
) -> Iterator[tuple[float, list[Stroke]]]:
    """Restyle an animation: ``(t, drawing)`` pairs in time order → ``(t, strokes)``.

    ``motion(t_previous, t)`` gives the motion field between consecutive frames (e.g. a
    :class:`SequenceMotion`); None assumes no motion.
    """
    previous = None
    for t, drawing in frames:
        mv = motion(previous, t) if (motion is not None and previous is not None) else None
        yield t, restyler.drawing(drawing, mv)
        previous = t


def frame_images(folder: str | Path) -> list[Path]:
    """The image files of a frames folder, in name order; DrawingError when there are none."""
    folder = Path(folder)
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise DrawingError(
            f"{folder}: no frame images (.png, .jpg, …) in this folder; point at the folder "
            "that holds the rendered frames"
        )
    return files


def frame_time(path: str | Path) -> float:
    """The time code in a frame file name: ``frame.0012.png`` → 12, ``frame.0012.500.png`` → 12.5
    (the names ``linestyle render`` writes); DrawingError when the name has none."""
    import re

    name = Path(path).name
    match = re.search(r"(\d+)(?:\.(\d+))?\.[A-Za-z]+$", name)
    if not match:
        raise DrawingError(
            f"{path}: no frame number in the file name; name frames like frame.0012.png"
        )
    whole, frac = match.groups()
    return float(f"{whole}.{frac}") if frac else float(whole)


def read_strokes(path: str | Path, threshold: float = 0.5) -> tuple[list[Stroke], tuple[int, int]]:
    """Strokes of a drawing file: an SVG's stroked paths, or a raster image vectorised.

    Returns the strokes and the drawing size (width, height). DrawingError when it has no lines.
    """
    path = Path(path)
    if path.suffix.lower() == ".svg":
        from .svgio import read_svg_strokes, svg_size

        strokes = read_svg_strokes(path)
        size = svg_size(path, strokes)
        if not strokes:
            raise DrawingError(f"{path}: the SVG has no stroked lines to restyle")
        return strokes, size
    from ..imaging import read_drawing

    ink = read_drawing(path)
    try:
        strokes = vectorise(ink, threshold=threshold)
    except DrawingError as exc:
        raise DrawingError(f"{path}: {exc}") from None
    return strokes, (ink.shape[1], ink.shape[0])


class RenderStrokes:
    """The stroke outputs of ``linestyle render``: restyled frames, SVGs, a USD curves layer.

    :meth:`wrap` sits between :func:`linestyle.render` and the frame writer: it vectorises each
    generated drawing, tracks its strokes with the shot's motion vectors, translates them into
    ``style`` (None: keeps the drawing) and yields the drawing to write; it writes
    ``frame.NNNN.svg`` beside the PNGs when ``svg_dir`` is set (for every frame that holds the
    drawing, as with ``--step``), and keeps the strokes for :meth:`finish`, which writes the
    ``UsdGeomBasisCurves`` layer.

    Farm chunks: tracking restarts at every time in ``anchors`` (see
    :func:`linestyle.strokes.coherence.anchor_times`); a chunk feeds the drawn frames from its
    segment's anchor (:func:`~linestyle.strokes.coherence.replay_times`) and, with ``holds``, only
    the frames some output frame holds are written. With ``store_dir`` every frame's strokes are
    also kept there (one ``.npz`` per frame) and :meth:`finish` writes the curves layer from *all*
    the frames stored there, under a lock — so each chunk of a farm render leaves a layer with
    every frame finished so far, and the last one leaves the same bytes as one run.

    ``style="keyframe"`` redraws the strokes in the appearance learned from the keyframes
    (``appearances``: time → :class:`~linestyle.strokes.appearance.Appearance`, interpolated like
    the codes of ``keyframes``; :class:`~linestyle.strokes.appearance.AppearanceStyler`).
    """

    def __init__(
        self,
        seq,
        size: tuple[int, int],
        style: str | None = None,
        svg_dir: str | Path | None = None,
        usd_path: str | Path | None = None,
        boil: bool = False,
        renderer: str = "auto",
        holds: dict | None = None,
        anchors: Sequence[float] | None = None,
        store_dir: str | Path | None = None,
        appearances: dict | None = None,
        keyframes=None,
        **restyler_options,
    ):
        self.seq = seq
        self.size = tuple(size)
        self.style = style
        self.svg_dir = Path(svg_dir) if svg_dir is not None else None
        self.usd_path = Path(usd_path) if usd_path is not None else None
        self.holds = holds
        self.anchors = sorted(float(a) for a in anchors) if anchors else None
        self.store_dir = Path(store_dir) if store_dir is not None else None
        self.ink = 1.0
        if style == "keyframe":
            from .appearance import AppearanceStyler

            if not appearances:
                raise StrokeError(
                    "--stroke-style keyframe: no keyframe has a learned stroke appearance; add "
                    "the keyframe drawing again or choose --stroke-style as-generated"
                )
            self.restyler = AppearanceStyler(
                appearances,
                self.size,
                extrapolate=getattr(keyframes, "extrapolate", "hold"),
                ease=bool(getattr(keyframes, "ease", False)),
                boil=boil,
            )
        else:
            self.restyler = Restyler(style, boil=boil, **restyler_options)
        self.motion = SequenceMotion(seq, self.size, renderer)
        self.strokes: dict[float, list[Stroke]] = {}
        self.replayed: list[float] = []  # drawn frames tracked but not written (chunk replay)
        self._previous: float | None = None
        self._anchor_set = set(self.anchors or ())

    def wrap(
        self, frames: Iterable[tuple[float, np.ndarray]]
    ) -> Iterator[tuple[float, np.ndarray]]:
        from ..imaging import atomic_write
        from ..render import frame_filename
        from .render import grey, rasterise, render_svg

        for t, drawing in frames:
            t = float(t)
            if self.anchors is not None and (t in self._anchor_set or self._previous is None):
                self.restyler.restart(segment_index(t, self.anchors))
                self._previous = None
            mv = self.motion(self._previous, t) if self._previous is not None else None
            self._previous = t
            if self.style == "keyframe":
                strokes = self.restyler.drawing(drawing, mv, t)
                self.ink = self.restyler.darkness
            else:
                strokes = self.restyler.drawing(drawing, mv)
            shown = [u for u, h in self.holds.items() if h == t] if self.holds is not None else [t]
            if not shown:
                self.replayed.append(t)
                yield t, drawing
                continue
            self.strokes[t] = strokes
            if self.store_dir is not None:
                for u in shown:
                    save_frame_strokes(self.store_dir, u, strokes)
            if self.svg_dir is not None:
                text = render_svg(strokes, self.size, color=grey(self.ink))
                for u in shown:
                    with atomic_write(self.svg_dir / frame_filename(u, ext="svg"), "w") as f:
                        f.write(text)
            if self.style is not None:
                drawing = (
                    rasterise(strokes, self.size, self.ink)
                    if strokes
                    else np.zeros_like(np.asarray(drawing, np.float32))
                )
            yield t, drawing

    def finish(self, times: Sequence[float] | None = None) -> Path | None:
        """Write the USD curves layer (one sample per frame of ``times``, default every frame
        drawn; with ``store_dir``, every frame stored there); returns its path, or None without
        ``usd_path``."""
        self.motion.close()
        if self.usd_path is None:
            return None
        from ..usd.curves import write_curves

        write = lambda frames: write_curves(  # noqa: E731
            self.usd_path,
            frames,
            self.size,
            lambda t: self.seq.frame(t).camera,
            fps=self.seq.fps,
            up_axis=str(getattr(self.seq, "up_axis", "Y")),
        )
        if self.store_dir is not None:
            with _store_lock(self.store_dir):
                frames = load_stored_strokes(self.store_dir)
                return write(frames) if frames else None
        if not self.strokes:
            return None
        holds = self.holds or {t: t for t in self.strokes}
        times = list(times) if times is not None else sorted(self.strokes)
        frames = [
            (u, self.strokes[holds.get(u, u)]) for u in times if holds.get(u, u) in self.strokes
        ]
        return write(frames)


def save_frame_strokes(folder: str | Path, t: float, strokes: Sequence[Stroke]) -> Path:
    """Keep one frame's strokes in ``folder`` as ``frame.NNNN.npz`` (exact float64, atomically)."""
    from ..imaging import atomic_write
    from ..render import frame_filename

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    counts = np.array([len(s.points) for s in strokes], np.int64)
    arrays = {
        "time": np.float64(t),
        "counts": counts,
        "points": (np.concatenate([s.points for s in strokes]) if strokes else np.zeros((0, 2))),
        "thickness": (np.concatenate([s.thickness for s in strokes]) if strokes else np.zeros(0)),
        "ids": np.array(["" if s.id is None else s.id for s in strokes], dtype=str),
        "has_id": np.array([s.id is not None for s in strokes], bool),
        "families": np.array(["" if s.family is None else s.family for s in strokes], dtype=str),
        "has_family": np.array([s.family is not None for s in strokes], bool),
    }
    path = folder / frame_filename(t, ext="npz")
    with atomic_write(path) as f:
        np.savez(f, **arrays)
    return path


def load_stored_strokes(folder: str | Path) -> list[tuple[float, list[Stroke]]]:
    """Every frame kept by :func:`save_frame_strokes` in ``folder``, in time order."""
    out = []
    for path in sorted(Path(folder).glob("frame.*.npz")):
        with np.load(path, allow_pickle=False) as z:
            bounds = np.concatenate([[0], np.cumsum(z["counts"])])
            pts, thick = z["points"], z["thickness"]
            strokes = [
                Stroke(
                    pts[a:b],
                    thick[a:b],
                    id=str(z["ids"][i]) if z["has_id"][i] else None,
                    family=str(z["families"][i]) if z["has_family"][i] else None,
                )
                for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:]))
            ]
            out.append((float(z["time"]), strokes))
    return sorted(out, key=lambda item: item[0])


class _store_lock:
    """An exclusive lock on a stroke store (``fcntl.flock``; no-op where fcntl is missing)."""

    def __init__(self, folder: Path):
        self.path = Path(folder) / ".lock"
        self._fd = None

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            import fcntl
        except ImportError:  # Windows: chunks on one machine only
            return self
        import os

        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        fcntl.flock(self._fd, fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        if self._fd is not None:
            import os

            os.close(self._fd)  # closing releases the flock
            self._fd = None
