"""The state of one studio session: a shot, a model, its keyframes and the drawing of every frame.

The interactive loop of the paper (§5, supplementary §3.2 and Fig. 3): the artist draws over a
shading reference, adds the drawing as a keyframe, and the animation updates. Embedding a drawing
takes seconds on a CPU, so an edit updates the shot **progressively**:

1. the keyframe's StyleNet code z0 = E_S(drawing, maps) (milliseconds) replaces its code at once;
2. the frames whose interpolated code changed — exactly those between the neighbouring keyframes
   (hold extrapolation: to the shot's end where there is no neighbour) — are regenerated nearest
   first, in growing batches (1, 3, 8, 8, …), so the edited frame and its neighbours come back first;
3. L-BFGS refines z from z0 (supplementary eq. 1; :func:`linestyle.embed.embed` with a time budget);
4. the same frames are regenerated with the refined code.

Every frame records the code it was drawn with, its ``version`` (a session-wide counter, so a client
asks "what changed since version N") and its ``stage``: ``"z0"`` while a keyframe it depends on is
not refined yet, ``"refined"`` once every keyframe it depends on is (frames styled by the bundle's
preset, before the first keyframe, are ``"refined"`` too: their code is final), ``"pending"`` before
it was first drawn. Which frames to redraw is decided by comparing codes, not by bookkeeping, so a
cancelled job never leaves stale frames behind: the next job redraws whatever differs.

g = GeoNet(maps) per frame is cached (:class:`linestyle.render.GeometryCache`), so an edit costs one
generator pass per changed frame.
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import tempfile
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import LineStyleError
from .jobs import JobContext, JobManager
from .journal import Journal, encode_key, model_id
from .security import SecurityConfig, StudioHTTPError, decode_image

log = logging.getLogger(__name__)

__all__ = ["FrameState", "KeyRecord", "StudioSession", "BATCHES", "code_hash"]

# Frames per generator call as a regeneration proceeds: the first frame alone (it is the one the
# artist looks at), then its neighbours, then full batches.
BATCHES = (1, 3, 8)
FRAME_STAGES = ("pending", "z0", "refined")
KEY_STAGES = ("queued", "z0", "refined")
NPR_CACHE_FRAMES = 8
FADED_INK = 0.12  # how dark the other line sets' objects show while drawing for one set
DEFAULT_LABEL = "sc1-rv1-ar0"
EXPORT_KINDS = ("png", "gif", "svg")
TRASH_KEEP = 32  # deleted keyframes kept for undo


@dataclass(eq=False)
class FrameState:
    """The current drawing of one frame and how it was made."""

    time: float
    version: int = 0
    stage: str = "pending"
    code: np.ndarray | None = None  # the style code it was generated with
    drawing: np.ndarray | None = None  # (H, W) float32, ink = 1
    png: dict = field(default_factory=dict)  # variant → encoded bytes of this version


@dataclass(eq=False)
class KeyRecord:
    """A keyframe of the session: the artist's drawing and the code embedded from it."""

    time: float
    drawing: np.ndarray | None  # (H, W) float32 ink = 1, conformed to the model size
    stage: str = "queued"  # "queued" (no code yet) → "z0" → "refined"
    code: np.ndarray | None = None
    z0: np.ndarray | None = None
    refine: bool = True
    report: dict | None = None
    source: str = "upload"  # "upload" | "sidecar"
    drawing_hash: str | None = None
    drawing_path: str | None = None  # where the sidecar says the drawing is (sidecar keyframes)
    revision: int = 0
    # The stroke appearance learned from the drawing (linestyle.strokes.appearance, JSON dict) and
    # its share of ink with no generated line to follow, which other frames cannot reproduce
    # (None = not learned yet).
    appearance: dict | None = None
    unpaired_ink: float | None = None

    def to_dict(self) -> dict:
        return {
            "frame": self.time,
            "stage": self.stage,
            "refine": self.refine,
            "source": self.source,
            "revision": self.revision,
            "has_drawing": self.drawing is not None,
            "drawing_hash": self.drawing_hash,
            "code_hash": code_hash(self.code),
            "unpaired_ink": self.unpaired_ink,
            "report": _short_report(self.report),
        }


def code_hash(code) -> str | None:
    """sha256 (16 hex) of a style code's float32 bytes: equal codes, equal hashes."""
    if code is None:
        return None
    return hashlib.sha256(np.ascontiguousarray(code, np.float32).tobytes()).hexdigest()[:16]


def array_hash(drawing) -> str:
    return hashlib.sha256(np.ascontiguousarray(drawing, np.float32).tobytes()).hexdigest()


def _key_fingerprint(rec: KeyRecord) -> tuple:
    return (rec.drawing_hash, code_hash(rec.code))


def _short_report(report: dict | None) -> dict | None:
    if not report:
        return None
    keep = ("method", "z0_loss", "final_loss", "iterations", "evaluations", "seconds", "stopped")
    return {k: report.get(k) for k in keep if k in report}


def _fmt(t: float) -> str:
    return str(int(t)) if float(t).is_integer() else f"{t:g}"


class _CancellableModel:
    """The model, seen by :func:`linestyle.embed.embed`, with a cancellation check (and a progress
    report) before every loss evaluation — so cancelling stops an L-BFGS run within one step."""

    def __init__(self, model, ctx: JobContext, on_eval):
        self._model = model
        self._ctx = ctx
        self._on_eval = on_eval

    def __getattr__(self, name):
        return getattr(self._model, name)

    def embed_loss_and_grad(self, *args, **kwargs):
        self._ctx.check()
        out = self._model.embed_loss_and_grad(*args, **kwargs)
        self._on_eval()
        return out

    def embed_loss(self, *args, **kwargs):
        self._ctx.check()
        out = self._model.embed_loss(*args, **kwargs)
        self._on_eval()
        return out


class StudioSession:
    """One opened shot with one model: frames, keyframes, jobs, exports.

    Parameters
    ----------
    seq : :class:`linestyle.Sequence`.
    model : :class:`linestyle.Model`.
    output_dir : where exports, saved keyframe drawings go (created on first use).
    embed_budget : seconds of L-BFGS per keyframe (the refinement step).
    embed_steps : maximum L-BFGS iterations per keyframe.
    style : bundle preset used where there are no keyframes (default: the bundle's default).
    renderer : visibility backend ("auto", "gl", "embree").
    security : limits for uploads (a :class:`SecurityConfig`; only its image limits are used here).
    warm : start a job that draws every frame at once (the app does; tests may not).
    """

    def __init__(
        self,
        seq,
        model,
        output_dir: str | os.PathLike,
        *,
        embed_budget: float = 10.0,
        embed_steps: int = 100,
        style: str | None = None,
        renderer: str = "auto",
        security: SecurityConfig | None = None,
        warm: bool = True,
        size: tuple[int, int] | None = None,
        stroke_style: str | None = None,
        extrapolate: str | None = None,
        ease: bool | None = None,
    ):
        from ..render import GeometryCache, preset_code

        self.seq = seq
        self.model = model
        self.output_dir = Path(output_dir)
        self.embed_budget = float(embed_budget)
        self.embed_steps = int(embed_steps)
        self.renderer = renderer
        # The shot's settings (create_app resolves them: argument > sidecar > model/default).
        # The studio draws and embeds at the model's resolution; exports and saves use the shot's
        # (delivery) resolution, drawn as ``linestyle render`` draws it.
        self.size = tuple(model.size)
        self.delivery_size = tuple(int(v) for v in size) if size else self.size
        # the exports' stroke style when the page names none ("keyframe"/"as-generated": raw)
        self.stroke_style = (
            None if stroke_style in (None, "", "keyframe", "as-generated") else stroke_style
        )
        self.extrapolate = extrapolate or "hold"
        self.ease = bool(ease)
        self.security = security or SecurityConfig(token="")
        self.times: list[float] = [float(t) for t in seq.time_codes]
        self._index = {t: i for i, t in enumerate(self.times)}
        self.cache = GeometryCache.of(seq, model, self.size, renderer)
        # Line sets: the artist draws for one set at a time (its maps only); the other sets'
        # keyframes wait in _set_records and their objects are shown faded.
        from ..linesets import LineSets

        self._base_cache = self.cache
        self.line_sets = LineSets.of_shot(seq)
        self.active_set = ""
        self._set_records: dict[str, dict] = {}
        self.style_name = style or model.default_preset
        self.default_code = preset_code(model, style) if model.presets else None
        self.lock = threading.RLock()  # session state: frames, records, version
        self.geometry_lock = threading.RLock()  # the rasterizer and the per-frame caches
        # NPR extraction takes ~1 s a frame: its own lock, so it never delays an edit's frames.
        self.npr_lock = threading.Lock()
        self.stroke_lock = threading.Lock()
        self._restylers: dict[str, object] = {}
        self.version = 0
        self.frames = {t: FrameState(t) for t in self.times}
        self.records: dict[float, KeyRecord] = {}
        self._npr: OrderedDict[float, dict] = OrderedDict()
        self._stroke_styles: tuple[str, ...] | None = None
        self._split = _split_generators(model)
        self.jobs = JobManager()
        # Deleted keyframes, newest last, kept whole so that an undo restores them exactly.
        # (line set, frame) -> record.
        self.trash: OrderedDict[tuple[str, float], KeyRecord] = OrderedDict()
        self.notices: list[str] = []  # one-line messages for the page (restored work, ...)
        self.journal_error: str | None = None
        # (line set, frame) -> fingerprint of what the sidecar holds
        self._saved: dict[tuple[str, float], tuple] = {}
        self._load_sidecar()
        self._saved = self._fingerprints()
        self.journal = Journal(self.output_dir, seq.path)
        self.model_id = model_id(model)
        self.restored: dict = {"keyframes": [], "drafts": [], "journal": str(self.journal.folder)}
        pending = self._restore_journal()
        self.restored["drafts"] = self.journal.draft_times(self.times)
        if pending:
            focus = min(pending)
            self.jobs.submit("restore", lambda ctx: self._edit_job(ctx, focus), frame=focus)
        elif warm:
            self.jobs.submit("initial", self._initial_job, frame=self.times[0])

    # ------------------------------------------------------------------------------------------
    # frames and keyframes
    # ------------------------------------------------------------------------------------------
    def frame_time(self, text: str | float, status: int = 404) -> float:
        """A time code of the shot from client text (a plain decimal number), else HTTP ``status``
        (404 for a path, 400 for a form field); 400 for text that is not a number at all."""
        s = str(text).strip()
        if not s or len(s) > 32 or not all(c in "0123456789.-" for c in s) or s.count(".") > 1:
            raise StudioHTTPError(400, f"frame {s[:40]!r} is not a frame number (e.g. 12 or 12.5)")
        try:
            t = float(s)
        except ValueError:
            raise StudioHTTPError(400, f"frame {s!r} is not a frame number") from None
        for tc in self.times:
            if abs(tc - t) < 1e-6:
                return tc
        raise StudioHTTPError(
            status,
            f"frame {s} is not a frame of the shot ({_fmt(self.times[0])}..{_fmt(self.times[-1])}, "
            f"{len(self.times)} frames)",
        )

    def keyframes(self):
        """The keyframes of the active line set that have a code, as :class:`linestyle.Keyframes`."""
        from ..keyframes import Keyframes

        with self.lock:
            keys = Keyframes(z_dim=self.model.z_dim, extrapolate=self.extrapolate, ease=self.ease)
            for rec in sorted(self.records.values(), key=lambda r: r.time):
                if rec.code is not None:
                    keys.add(
                        rec.time,
                        rec.code,
                        rec.drawing_path,
                        rec.drawing_hash,
                        rec.report,
                        model_fingerprint=self._fingerprint(),
                    )
            return keys

    # ------------------------------------------------------------------------------------------
    # line sets
    # ------------------------------------------------------------------------------------------
    @property
    def line_set_names(self) -> list[str]:
        """``["default", *sets]`` when the shot has line sets, else ``[]``."""
        from ..linesets import display_name

        return [display_name(k) for k in self.line_sets.keys] if self.line_sets else []

    @property
    def active_set_name(self) -> str | None:
        from ..linesets import display_name

        return display_name(self.active_set) if self.line_sets else None

    def select_line_set(self, name: str):
        """Draw for line set ``name`` from now on: its keyframes, its own maps (the rest of the
        scene as background) and the other sets faded; returns the job redrawing the shot."""
        from ..linesets import LineSetError, SetGeometryCache

        if not self.line_sets:
            raise StudioHTTPError(404, "the shot has no line sets (linestyle keyframes line-set)")
        try:
            key = self.line_sets.check(str(name))
        except LineSetError as exc:
            raise StudioHTTPError(404, str(exc)) from None
        with self.lock:
            if key != self.active_set:
                self._set_records[self.active_set] = self.records
                self.records = self._set_records.pop(key, {})
                self.active_set = key
                assignment = self.line_sets.assign(self.seq)
                with self.geometry_lock:
                    self.cache = SetGeometryCache(
                        self._base_cache, assignment, assignment.index(key)
                    )
                for fs in self.frames.values():  # every frame is redrawn for this set
                    fs.code = None
            focus = self.times[0]
            return self.jobs.submit(
                "line-set", lambda ctx: {"frames": self.regenerate(ctx, focus)}, frame=focus,
                supersede=True,
            )  # fmt: skip

    def _set_labels(self, t: float):
        """(pixel labels, active set index) of frame ``t``, or None without line sets."""
        if not hasattr(self.cache, "labels"):
            return None
        with self.geometry_lock:
            return self.cache.labels(t), self.cache.index

    def _faded(self, t: float, drawing: np.ndarray) -> np.ndarray:
        """The active set's drawing (clipped to zero on the other sets' pixels) over the other
        sets' objects faded to a light tone."""
        from ..linesets import clip_layer

        got = self._set_labels(t)
        if got is None:
            return drawing
        labels, index = got
        others = (labels >= 0) & (labels != index)
        return np.maximum(clip_layer(drawing, labels, index), np.float32(FADED_INK) * others)

    @property
    def model_selects(self) -> bool:
        """Whether the bundle's codes carry line selection (:mod:`linestyle.selection`)."""
        return getattr(self.model, "selection", None) is not None

    def _set_target(self, t: float, drawing: np.ndarray) -> np.ndarray:
        """A keyframe drawing for the active set: ink off the set ignored (one-line notice)."""
        from ..embed import training_stroke_width
        from ..linesets import display_name, set_drawing

        got = self._set_labels(t)
        if got is None:
            return drawing
        labels, index = got
        kept, ignored = set_drawing(
            drawing, labels, index, 2.0 * training_stroke_width(self.size) + 1
        )
        if ignored > 0.005:
            log.warning(
                "line set %r, frame %s: %.1f%% of the drawing's ink lies outside the set and was "
                "ignored", display_name(self.active_set), _fmt(t), 100.0 * ignored,
            )  # fmt: skip
        return kept

    def _targets(self) -> tuple[np.ndarray, list[str]]:
        """The code every frame should be drawn with, and the stage that code is at."""
        with self.lock:
            coded = sorted((r for r in self.records.values() if r.code is not None),
                           key=lambda r: r.time)  # fmt: skip
            if not coded:
                if self.default_code is None:
                    raise LineStyleError(
                        f"{self.model.path}: the bundle has no style presets; add a keyframe"
                    )
                codes = np.repeat(self.default_code[None], len(self.times), axis=0)
                return codes, ["refined"] * len(self.times)
            keys = self.keyframes()
            codes = keys.codes_at(self.times)
            key_t = np.array([r.time for r in coded])
            refined = np.array([r.stage == "refined" for r in coded])
            t = np.array(self.times)
            nxt = np.clip(np.searchsorted(key_t, t - 1e-9), 0, len(coded) - 1)
            prv = np.clip(np.searchsorted(key_t, t + 1e-9) - 1, 0, len(coded) - 1)
            ok = refined[nxt] & refined[prv]
            return codes, ["refined" if v else "z0" for v in ok]

    def _publish(self, t: float, drawing: np.ndarray | None, code: np.ndarray, stage: str) -> int:
        with self.lock:
            fs = self.frames[t]
            self.version += 1
            fs.version = self.version
            fs.stage = stage
            fs.code = np.array(code, np.float32, copy=True)
            if drawing is not None:
                fs.drawing = np.asarray(drawing, np.float32)
                fs.png = {}
            return fs.version

    def _bands(self, times: list[float], codes=None) -> np.ndarray:
        """(B, 13, H, W) line-selection bands of the frames (the active line set's, with sets);
        with ``codes``, only the families they draw."""
        with self.geometry_lock:
            return self.cache.bands(times, None, codes)

    def _generate(self, times: list[float], codes: np.ndarray) -> np.ndarray:
        from ..selection import add_selected, generator_codes

        full = codes
        codes = generator_codes(self.model, codes)
        with self.geometry_lock:
            g = self.cache.geometry(times)
            maps = self.cache.maps_batch(times) if getattr(self.model, "needs_maps", True) else None
        if self._split is not None and len(times) >= 4:
            # Two single-threaded sessions on two halves of the batch: ~15-20 % less CPU per frame
            # than one session with two intra-op threads, and the same pixels.
            pool, models = self._split
            half = (len(times) + 1) // 2
            parts = [slice(0, half), slice(half, len(times))]
            futures = [
                pool.submit(m.generate, None if g is None else g[p], codes[p],
                            None if maps is None else maps[p])
                for m, p in zip(models, parts, strict=True)
            ]  # fmt: skip
            out = np.concatenate([np.asarray(f.result(), np.float32) for f in futures])
        else:
            out = np.asarray(self.model.generate(g, codes, maps), np.float32)
        out = out.reshape(len(times), self.size[1], self.size[0])
        return add_selected(self.model, out, full, lambda: self._bands(times, full))

    def regenerate(self, ctx: JobContext | None, focus: float, span=(0.0, 1.0)) -> int:
        """Redraw every frame whose code or stage differs from its target, nearest ``focus``
        first, in growing batches; returns how many frames were drawn."""
        codes, stages = self._targets()
        with self.lock:
            todo, restage = [], []
            for i, t in enumerate(self.times):
                fs = self.frames[t]
                if fs.code is None or fs.drawing is None or not np.array_equal(fs.code, codes[i]):
                    todo.append(t)
                elif fs.stage != stages[i]:
                    restage.append(t)
        for t in restage:  # same pixels, new stage (a refinement that kept z0)
            i = self._index[t]
            self._publish(t, None, codes[i], stages[i])
        todo.sort(key=lambda t: (abs(t - focus), t))
        done = 0
        sizes = list(BATCHES)
        while done < len(todo):
            if ctx is not None:
                ctx.check()
            n = sizes.pop(0) if len(sizes) > 1 else sizes[0]
            chunk = todo[done : done + n]
            idx = [self._index[t] for t in chunk]
            out = self._generate(chunk, codes[idx])
            if ctx is not None:
                ctx.check()  # a cancelled job publishes nothing more
            for t, i, d in zip(chunk, idx, out, strict=True):
                self._publish(t, d, codes[i], stages[i])
            done += len(chunk)
            if ctx is not None:
                ctx.mark("first_frame")
                lo, hi = span
                ctx.progress(
                    lo + (hi - lo) * done / len(todo),
                    message=f"{done}/{len(todo)} frames, nearest frame {_fmt(focus)} first",
                    frame=focus,
                )
        return done

    def _initial_job(self, ctx: JobContext) -> dict:
        ctx.progress(0.0, "drawing", "drawing every frame")
        n = self.regenerate(ctx, self.times[0])
        self.stroke_styles()  # warm the stroke-style list while nobody waits for it
        return {"frames": n}

    # ------------------------------------------------------------------------------------------
    # images
    # ------------------------------------------------------------------------------------------
    def maps(self, t: float) -> np.ndarray:
        with self.geometry_lock:
            return self.cache.maps(t)

    def shading(self, t: float) -> np.ndarray:
        """The shading reference of the paper's UI (supp. Fig. 3): a grey headlight shading from
        N·V, white background — (H, W) uint8."""
        m = self._base_cache.maps(t) if hasattr(self.cache, "labels") else self.maps(t)
        covered = m[1] > 0  # depth is 0 on the background only (DESIGN §4)
        grey = 0.30 + 0.65 * np.clip(m[0], 0.0, 1.0)
        got = self._set_labels(t)
        if got is not None:  # the other line sets faded towards white
            labels, index = got
            grey = np.where((labels >= 0) & (labels != index), 1.0 - 0.25 * (1.0 - grey), grey)
        return np.where(covered, np.rint(grey * 255), 255).astype(np.uint8)

    def map_preview(self, t: float, channel: str) -> np.ndarray:
        from ..maps import CHANNELS, PREVIEW_RANGES, _lut

        if channel not in CHANNELS:
            raise StudioHTTPError(
                404, f"no geometry map {channel!r}; channels are {', '.join(CHANNELS)}"
            )
        m = self.maps(t)
        c = CHANNELS.index(channel)
        lo, hi = PREVIEW_RANGES[channel]
        lut = _lut()
        u = np.clip((m[c] - lo) * ((len(lut) - 1) / (hi - lo)), 0, len(lut) - 1)
        out = lut[np.rint(np.nan_to_num(u)).astype(np.intp)]
        out[~(m[1] > 0)] = 255
        return out

    def npr(self, t: float, label: str) -> np.ndarray:
        """The NPR drawing of a family/level mix (``sc1-rv2-ar0``) at frame ``t``: (H, W) ink."""
        from ..dataset import compose, parse_label
        from ..errors import DatasetError

        try:
            style = parse_label(label)
        except DatasetError:
            raise StudioHTTPError(
                400, f"NPR label {str(label)[:40]!r} is not sc{{i}}-rv{{j}}-ar{{k}} with 0..3"
            ) from None
        if style.kind != "npr":
            raise StudioHTTPError(400, f"{label}: only sc{{i}}-rv{{j}}-ar{{k}} mixes are drawn")
        with self.npr_lock:
            layers = self._npr.get(t)
            if layers is None:
                from ..npr import layers as npr_layers

                raw = npr_layers(self.seq, t, self.size, renderer=self.renderer)
                layers = {
                    k: np.rint(np.clip(v, 0, 1) * 255).astype(np.uint8) for k, v in raw.items()
                }
                self._npr[t] = layers
                while len(self._npr) > NPR_CACHE_FRAMES:
                    self._npr.popitem(last=False)
            else:
                self._npr.move_to_end(t)
        return compose(layers, style.label).astype(np.float32) / 255.0

    def drawing(self, t: float) -> tuple[np.ndarray, int, str]:
        """The current drawing of frame ``t``, its version and stage (drawn now if never drawn)."""
        with self.lock:
            fs = self.frames[t]
            if fs.drawing is not None:
                return fs.drawing, fs.version, fs.stage
        codes, stages = self._targets()
        i = self._index[t]
        d = self._generate([t], codes[i : i + 1])[0]
        with self.lock:
            fs = self.frames[t]
            if fs.drawing is None:  # nobody drew it meanwhile
                self._publish(t, d, codes[i], stages[i])
            return fs.drawing, fs.version, fs.stage

    def drawing_png(
        self, t: float, transparent: bool = False, stroke_style: str | None = None
    ) -> tuple[bytes, int, str]:
        """PNG bytes of the current drawing (optionally redrawn in a stroke style), its version
        and stage; encoded once per version."""
        if stroke_style is not None:
            self.check_stroke_style(stroke_style)
        drawing, version, stage = self.drawing(t)
        key = ("rgba" if transparent else "grey") + (f":{stroke_style}" if stroke_style else "")
        with self.lock:
            fs = self.frames[t]
            cached = fs.png.get(key) if fs.version == version else None
        if cached is None:
            if stroke_style is not None:
                drawing = self.restyle(drawing, stroke_style)
            cached = encode_drawing(self._faded(t, drawing), transparent)
            with self.lock:
                if fs.version == version:
                    fs.png[key] = cached
        return cached, version, stage

    def restyle(self, drawing: np.ndarray, stroke_style: str) -> np.ndarray:
        """One frame vectorised and redrawn in ``stroke_style`` (no frame-to-frame tracking: a
        preview for the style picker; exports track strokes across frames)."""
        from ..strokes.pipeline import Restyler
        from ..strokes.render import rasterise

        with self.stroke_lock:
            restyler = self._restylers.get(stroke_style)
            if restyler is None:
                restyler = self._restylers[stroke_style] = Restyler(stroke_style, boil=True)
            strokes = restyler.drawing(drawing)
        if not strokes:
            return np.zeros_like(np.asarray(drawing, np.float32))
        return np.asarray(rasterise(strokes, self.size), np.float32)

    def check_stroke_style(self, stroke_style: str) -> None:
        styles = self.stroke_styles()
        if stroke_style not in styles:
            raise StudioHTTPError(
                400,
                f"unknown stroke style {str(stroke_style)[:40]!r}; styles are "
                f"{', '.join(styles) or 'none (the stroke module is unavailable)'}",
            )

    def key_drawing(self, t: float) -> np.ndarray:
        with self.lock:
            rec = self.records.get(t)
        if rec is None:
            raise StudioHTTPError(404, f"no keyframe at frame {_fmt(t)}")
        if rec.drawing is None:
            raise StudioHTTPError(404, f"the keyframe at frame {_fmt(t)} has no drawing")
        return rec.drawing

    # ------------------------------------------------------------------------------------------
    # edits
    # ------------------------------------------------------------------------------------------
    def read_upload(self, data: bytes) -> np.ndarray:
        """An uploaded drawing as (H, W) ink = 1 conformed to the model size (fit, never stretch).

        The format and the pixel dimensions are checked from the header before decoding."""
        from ..imaging import read_drawing, write_bytes

        decode_image(data, self.security)  # raises 400 / 413
        with tempfile.TemporaryDirectory(prefix="linestyle-studio-") as tmp:
            path = Path(tmp) / "upload.img"  # a name chosen here, never by the client
            write_bytes(path, data)  # disk full: OutputError → 507
            ink = read_drawing(path, size=self.size)
        if float(ink.max(initial=0.0)) < 0.05:
            raise StudioHTTPError(400, "the drawing is empty (no ink); draw some lines first")
        return ink

    def add_keyframe(self, t: float, drawing: np.ndarray, refine: bool = True, replace=None):
        """Add (``replace=False``), replace (``True``) or set (``None``) the keyframe at ``t``;
        returns the job that embeds it and updates the shot."""
        with self.lock:
            old = self.records.get(t)
            if replace is False and old is not None:
                raise StudioHTTPError(
                    409,
                    f"frame {_fmt(t)} is already a keyframe; replace it with PUT "
                    f"/api/keyframes/{_fmt(t)}",
                )
            if replace is True and old is None:
                raise StudioHTTPError(
                    404,
                    f"no keyframe at frame {_fmt(t)} to replace; add it with POST /api/keyframes",
                )
            rec = KeyRecord(
                t,
                np.asarray(drawing, np.float32),
                refine=bool(refine),
                drawing_hash=array_hash(drawing),
                revision=(old.revision + 1) if old is not None else 0,
            )
            # Until z0 is known the old code (if any) keeps styling the shot.
            if old is not None:
                rec.code = old.code
            self.records[t] = rec
            self.trash.pop((self.active_set, t), None)  # no undo of an older one over this one
            kind = "replace" if old is not None else "add"
            job = self.jobs.submit(kind, lambda ctx: self._edit_job(ctx, t), frame=t,
                                   supersede=True)  # fmt: skip
        # The drawing is in the keyframe now: the frame's draft is done with.
        self.journal.drop_draft(t)
        self._journal()
        return job

    def delete_keyframe(self, t: float):
        """Delete the keyframe at ``t``; it is kept (drawing, codes, report) so that
        :meth:`restore_keyframe` can bring it back exactly."""
        with self.lock:
            rec = self.records.pop(t, None)
            if rec is None:
                raise StudioHTTPError(404, f"no keyframe at frame {_fmt(t)}; {self._have()}")
            self.trash.pop((self.active_set, t), None)
            self.trash[(self.active_set, t)] = rec
            while len(self.trash) > TRASH_KEEP:
                self.trash.popitem(last=False)
            job = self.jobs.submit("delete", lambda ctx: self._edit_job(ctx, t), frame=t,
                                   supersede=True)  # fmt: skip
        self._journal()
        return job

    def restore_keyframe(self, t: float):
        """Undo the deletion of the keyframe at ``t``: the same drawing, codes, stage and report."""
        with self.lock:
            if t in self.records:
                raise StudioHTTPError(
                    409, f"frame {_fmt(t)} is a keyframe again; delete it before restoring"
                )
            rec = self.trash.pop((self.active_set, t), None)
            if rec is None:
                raise StudioHTTPError(
                    404, f"no deleted keyframe at frame {_fmt(t)} to restore (the undo window "
                    "closed or the studio restarted)",
                )  # fmt: skip
            self.records[t] = rec
            job = self.jobs.submit("restore", lambda ctx: self._edit_job(ctx, t), frame=t,
                                   supersede=True)  # fmt: skip
        self._journal()
        return job

    def refine_keyframe(self, t: float):
        with self.lock:
            rec = self.records.get(t)
            if rec is None:
                raise StudioHTTPError(404, f"no keyframe at frame {_fmt(t)}; {self._have()}")
            if rec.drawing is None:
                raise StudioHTTPError(
                    409, f"the keyframe at frame {_fmt(t)} has no drawing to refine against"
                )
            rec.refine = True
            if rec.stage == "refined":
                rec.stage = "z0"
            return self.jobs.submit("refine", lambda ctx: self._edit_job(ctx, t), frame=t,
                                    supersede=True)  # fmt: skip

    def _have(self) -> str:
        if not self.records:
            return "there are no keyframes"
        return "keyframes are at " + ", ".join(_fmt(t) for t in sorted(self.records))

    def _edit_job(self, ctx: JobContext, focus: float) -> dict:
        """Bring the shot up to date after an edit at ``focus``: z0 for new keyframes and the
        frames they change (nearest first), then L-BFGS refinement and the same frames again.

        Keyframes left unfinished by cancelled jobs are completed too, after the focus."""

        def by_distance(records):
            return sorted(records, key=lambda r: (abs(r.time - focus), r.time))

        done = {"z0": [], "refined": [], "frames": 0}
        # Phase 1: StyleNet codes, then the frames they change.
        ctx.progress(0.0, "z0", "StyleNet code", frame=focus)
        with self.lock:
            queued = by_distance(r for r in self.records.values() if r.stage == "queued")
        if not queued:
            done["frames"] += self.regenerate(ctx, focus, (0.0, 0.3))
        for rec in queued:
            ctx.check()
            ctx.progress(ctx.job.progress, "z0", f"StyleNet code of frame {_fmt(rec.time)}",
                         frame=rec.time)  # fmt: skip
            z0 = self._z0(rec)
            with self.lock:
                if self.records.get(rec.time) is not rec:
                    continue
                rec.z0, rec.code, rec.stage = z0, z0, "z0"
                rec.report = rec.appearance = rec.unpaired_ink = None
            self._journal()
            done["z0"].append(rec.time)
            done["frames"] += self.regenerate(ctx, rec.time, (0.0, 0.3))
        ctx.mark("z0_done")
        # Phase 2: refinement (L-BFGS), then the same frames again.
        with self.lock:
            pending = by_distance(
                r for r in self.records.values()
                if r.stage == "z0" and r.refine and r.drawing is not None
            )  # fmt: skip
        for n, rec in enumerate(pending):
            ctx.check()
            lo = 0.3 + 0.7 * n / len(pending)
            hi = 0.3 + 0.7 * (n + 1) / len(pending)
            z, report = self._refine(ctx, rec, (lo, lo + 0.8 * (hi - lo)))
            with self.lock:
                if self.records.get(rec.time) is not rec:
                    continue
                rec.code, rec.stage, rec.report = z, "refined", report
                rec.appearance = rec.unpaired_ink = None  # learned again for the new code
            self._journal()
            done["refined"].append(rec.time)
            ctx.progress(lo + 0.8 * (hi - lo), "refined", f"refined frame {_fmt(rec.time)}",
                         frame=rec.time)  # fmt: skip
            done["frames"] += self.regenerate(ctx, rec.time, (lo + 0.8 * (hi - lo), hi))
        # Phase 3: the stroke appearance of every keyframe that has a code but none yet (it is
        # paired with the frame the model generates from that code: after refinement).
        with self.lock:
            need = by_distance(
                r for r in self.records.values()
                if r.code is not None and r.appearance is None and r.drawing is not None
                and (r.stage == "refined" or not r.refine)
            )  # fmt: skip
        for rec in need:
            ctx.check()
            ctx.progress(ctx.job.progress, "appearance",
                         f"stroke appearance of frame {_fmt(rec.time)}", frame=rec.time)  # fmt: skip
            code = rec.code
            app = self._appearance(rec, code)
            with self.lock:
                if self.records.get(rec.time) is not rec or rec.code is not code:
                    continue
                rec.appearance = app.to_dict() if app is not None else {}
                rec.unpaired_ink = rec.appearance.get("unpaired_ink")  # as the sidecar keeps it
            self._journal()
        # Anything else that differs (stage-only changes, a delete with nothing to refine).
        done["frames"] += self.regenerate(ctx, focus)
        ctx.mark("refined_done")
        return done

    def _z0(self, rec: KeyRecord) -> np.ndarray:
        """z0 = StyleNet(drawing, maps) of the keyframe, drawing prepared like the training data
        (the start of supplementary §2's optimisation)."""
        from ..embed import prepare_drawing, training_stroke_width

        maps = self.maps(rec.time)
        target = prepare_drawing(
            self._set_target(rec.time, rec.drawing), training_stroke_width(self.size)
        )
        kw = {"bands": self._bands([rec.time])[0]} if self.model_selects else {}
        return np.asarray(self.model.encode_style(target, maps, **kw), np.float32).reshape(-1)

    def _appearance(self, rec: KeyRecord, code: np.ndarray):
        """The stroke appearance of a keyframe drawing against G(g, code) at its frame, or None
        where it cannot be learned (no strokes on one side: logged)."""
        from ..embed import keyframe_appearance

        try:
            drawing = self._set_target(rec.time, rec.drawing)  # the active line set's ink
            kw = {"bands": self._bands([rec.time])[0]} if self.model_selects else {}
            return keyframe_appearance(self.model, drawing, self.maps(rec.time), code, **kw)
        except LineStyleError as exc:
            log.warning("frame %s: no stroke appearance (%s)", _fmt(rec.time), exc)
            return None

    def _refine(self, ctx: JobContext, rec: KeyRecord, span) -> tuple[np.ndarray, dict]:
        from ..embed import embed

        maps = self.maps(rec.time)
        start = time.perf_counter()
        budget = self.embed_budget
        lo, hi = span

        def on_eval():
            frac = min((time.perf_counter() - start) / max(budget, 1e-3), 1.0)
            ctx.progress(lo + (hi - lo) * frac, "refine", f"L-BFGS on frame {_fmt(rec.time)}",
                         frame=rec.time)  # fmt: skip

        ctx.progress(lo, "refine", f"L-BFGS on frame {_fmt(rec.time)}", frame=rec.time)
        proxy = _CancellableModel(self.model, ctx, on_eval)
        target = self._set_target(rec.time, rec.drawing)
        kw = {"bands": self._bands([rec.time])[0]} if self.model_selects else {}
        z, report = embed(
            proxy, target, maps, method="gradient", steps=self.embed_steps, time_budget=budget,
            **kw,
        )  # fmt: skip
        return np.asarray(z, np.float32).reshape(-1), report.as_dict()

    # ------------------------------------------------------------------------------------------
    # status
    # ------------------------------------------------------------------------------------------
    def status(self, since: int = 0) -> dict:
        with self.lock:
            frames = [
                {"frame": fs.time, "version": fs.version, "stage": fs.stage}
                for fs in self.frames.values()
                if fs.version > since
            ]
            counts = {s: 0 for s in FRAME_STAGES}
            for fs in self.frames.values():
                counts[fs.stage] += 1
            version = self.version
        active = [j.to_dict() for j in self.jobs.list(active_only=True)]
        return {
            "version": version,
            "frames": frames,
            "stages": counts,
            "jobs": active,
            "unsaved": self.unsaved(),
            "journal_error": self.journal_error,
        }

    def keyframe_list(self) -> list[dict]:
        with self.lock:
            out = []
            for t in sorted(self.records):
                rec = self.records[t]
                d = rec.to_dict()
                d["saved"] = self._saved.get((self.active_set, t)) == _key_fingerprint(rec)
                out.append(d)
            return out

    # ------------------------------------------------------------------------------------------
    # unsaved changes and the journal
    # ------------------------------------------------------------------------------------------
    def _all_records(self) -> list[tuple[str, KeyRecord]]:
        """(line set, record) of every line set's keyframes (the active set's are self.records)."""
        with self.lock:
            by_set = {**self._set_records, self.active_set: self.records}
            return [(k, r[t]) for k, r in sorted(by_set.items()) for t in sorted(r)]

    def _fingerprints(self) -> dict[tuple[str, float], tuple]:
        return {
            (k, r.time): _key_fingerprint(r) for k, r in self._all_records() if r.code is not None
        }

    def unsaved(self) -> dict:
        """What *Save to shot* would change: keyframes new or changed since the sidecar was read
        or written, and keyframes the sidecar holds that were deleted here (frames of every line
        set)."""
        with self.lock:
            now = {(k, r.time): _key_fingerprint(r) for k, r in self._all_records()}
            changed = [key for key, fp in now.items() if self._saved.get(key) != fp]
            deleted = [key for key in self._saved if key not in now]
        return {"count": len(changed) + len(deleted), "changed": sorted(t for _, t in changed),
                "deleted": sorted(t for _, t in deleted)}  # fmt: skip

    def _journal_state(self) -> tuple[dict, dict]:
        with self.lock:
            drawings, keys = {}, []
            for line_set, rec in self._all_records():
                name = None
                if rec.drawing is not None:
                    digest = array_hash(rec.drawing)
                    drawings[digest] = rec.drawing
                    name = f"drawing-{digest[:16]}.npy"
                keys.append({**encode_key(rec, name), "line_set": line_set})
            unsaved = self.unsaved()["count"]
        state = {
            "shot": str(Path(str(self.seq.path)).resolve()),
            "model": self.model_id,
            "model_path": str(self.model.path),
            "size": list(self.size),
            "z_dim": self.model.z_dim,
            "unsaved": unsaved,
            "written": time.time(),
            "keyframes": keys,
        }
        return state, drawings

    def _journal(self) -> None:
        """Write the keyframes to the journal now (never raises: a journal that cannot be written
        is reported on the page and in the log, and the edit goes on)."""
        try:
            state, drawings = self._journal_state()
            self.journal.write(state, drawings)
            self.journal_error = None
        except Exception as exc:  # noqa: BLE001 - OutputError, OSError, a full disk...
            self.journal_error = (
                f"the keyframe journal {self.journal.folder} cannot be written: {exc}"
            )
            log.error("%s", self.journal_error)

    def _restore_journal(self) -> list[float]:
        """Start from the journal when it holds unsaved work for this shot; returns the frames
        whose keyframes still need embedding or refinement."""
        state = self.journal.load()
        if state is None or not state.get("unsaved"):
            return []
        shot = str(Path(str(self.seq.path)).resolve())
        if state.get("shot") != shot:
            log.warning("%s is the journal of %s, not %s; ignored", self.journal.folder,
                        state.get("shot"), shot)  # fmt: skip
            return []
        same_model = state.get("model") == self.model_id and state.get("z_dim") == self.model.z_dim
        sets: dict[str, dict[float, KeyRecord]] = {"": {}}  # line set -> frame -> record
        for key in state.get("keyframes", []):
            try:
                t = self.frame_time(key["frame"])
            except (StudioHTTPError, KeyError, TypeError):
                log.warning("journal keyframe at %s is not a frame of the shot; skipped",
                            key.get("frame"))  # fmt: skip
                continue
            drawing = key.get("drawing")
            if drawing is not None and tuple(drawing.shape) != (self.size[1], self.size[0]):
                drawing = None
            code, z0 = key.get("code"), key.get("z0")
            rec = KeyRecord(
                t,
                drawing,
                stage=key.get("stage", "queued"),
                code=code,
                z0=z0,
                refine=bool(key.get("refine", True)),
                report=key.get("report"),
                source=key.get("source", "upload"),
                drawing_hash=key.get("drawing_hash"),
                drawing_path=key.get("drawing_path"),
                revision=int(key.get("revision", 0)),
                appearance=key.get("appearance"),
                unpaired_ink=key.get("unpaired_ink"),
            )
            if not same_model or code is None or code.shape != (self.model.z_dim,):
                if drawing is None:
                    log.warning("journal keyframe %s: no drawing to embed again; skipped",
                                _fmt(t))  # fmt: skip
                    continue
                rec.code = rec.z0 = rec.report = rec.appearance = rec.unpaired_ink = None
                rec.stage, rec.refine = "queued", True
            sets.setdefault(str(key.get("line_set") or ""), {})[t] = rec
        with self.lock:  # the session starts on the default line set
            self.records = records = sets.pop("")
            self._set_records = sets
            self.active_set = ""
        frames = sorted(records)
        self.restored["keyframes"] = frames
        what = ", ".join(_fmt(t) for t in frames) or "none"
        note = (
            f"restored {len(frames)} keyframe(s) from the journal (frames {what}) with changes "
            "not saved to the shot: Save to shot keeps them"
        )
        if not same_model:
            note += "; the model changed, so they are embedded again from their drawings"
        self.notices.append(note)
        log.info("%s: %s", self.journal.folder, note)
        return [t for t, r in records.items()
                if r.stage == "queued" or (r.stage == "z0" and r.refine and r.drawing is not None)]  # fmt: skip

    # ------------------------------------------------------------------------------------------
    # drafts: the sheet of a frame that is not a keyframe yet
    # ------------------------------------------------------------------------------------------
    def put_draft(self, t: float, data: bytes) -> None:
        decode_image(data, self.security)  # a PNG within the limits, or 400 / 413
        self.journal.put_draft(t, data)

    def draft(self, t: float) -> bytes:
        data = self.journal.draft(t)
        if data is None:
            raise StudioHTTPError(404, f"no draft at frame {_fmt(t)}")
        return data

    def drop_draft(self, t: float) -> bool:
        return self.journal.drop_draft(t)

    def draft_times(self) -> list[float]:
        return self.journal.draft_times(self.times)

    # ------------------------------------------------------------------------------------------
    # what the model did with a keyframe drawing
    # ------------------------------------------------------------------------------------------
    def compare(self, t: float) -> tuple[dict, np.ndarray]:
        """The keyframe's drawing against the frame generated at ``t`` now: the embedding's loss,
        the share of the artist's ink that the generated frame does not reproduce (farther than
        ``radius`` pixels from any generated ink) and the share of generated ink the artist did not
        draw; also the (H, W) bool mask of the dropped ink."""
        from scipy import ndimage

        with self.lock:
            rec = self.records.get(t)
        if rec is None:
            raise StudioHTTPError(404, f"no keyframe at frame {_fmt(t)}; {self._have()}")
        if rec.drawing is None:
            raise StudioHTTPError(404, f"the keyframe at frame {_fmt(t)} has no drawing")
        generated, version, stage = self.drawing(t)
        radius = max(1, int(round(max(self.size) / 128)))
        ball = ndimage.generate_binary_structure(2, 1)
        mine = rec.drawing > 0.5
        theirs = np.asarray(generated) > 0.5
        near_theirs = ndimage.binary_dilation(theirs, ball, iterations=radius)
        near_mine = ndimage.binary_dilation(mine, ball, iterations=radius)
        dropped = mine & ~near_theirs
        n_mine, n_theirs = int(mine.sum()), int(theirs.sum())
        report = rec.report or {}
        info = {
            "frame": t,
            "stage": rec.stage,
            "frame_stage": stage,
            "version": version,
            "loss": report.get("final_loss"),
            "z0_loss": report.get("z0_loss"),
            "method": report.get("method"),
            "radius": radius,
            "ink": n_mine,
            "generated_ink": n_theirs,
            "dropped_ink": float(dropped.sum() / n_mine) if n_mine else 0.0,
            "added_ink": float((theirs & ~near_mine).sum() / n_theirs) if n_theirs else 0.0,
            "unpaired_ink": rec.unpaired_ink,
        }
        return info, dropped

    def stroke_styles(self) -> tuple[str, ...]:
        if self._stroke_styles is None:
            try:
                from ..strokes import load_style_set

                self._stroke_styles = tuple(load_style_set().style_names)
            except Exception as exc:  # the stroke module is optional for the studio
                log.warning("stroke styles unavailable: %s", exc)
                self._stroke_styles = ()
        return self._stroke_styles

    # ------------------------------------------------------------------------------------------
    # sidecar
    # ------------------------------------------------------------------------------------------
    def _load_sidecar(self) -> None:
        from ..imaging import read_drawing
        from ..usd import load_keyframes

        stored = load_keyframes(self.seq.path)
        if stored is None or not len(stored):
            return
        from ..render import refresh_keyframes

        # codes from another model: re-embedded from their drawings (or a one-line error)
        stored = refresh_keyframes(self.seq, self.model, stored, self.size, self.renderer)
        stored.check_z_dim(self.model.z_dim, str(self.model.path))
        for key in stored:
            t = self.frame_time(key.time) if key.time in self else None
            if t is None:
                log.warning("sidecar keyframe at %s is not a frame of the shot; skipped", key.time)
                continue
            drawing = None
            if key.drawing and Path(key.drawing).is_file():
                try:
                    drawing = read_drawing(key.drawing, size=self.size)
                except LineStyleError as exc:
                    log.warning("keyframe drawing %s: %s", key.drawing, exc)
            records = (
                self.records if not key.line_set else self._set_records.setdefault(key.line_set, {})
            )
            records[t] = KeyRecord(
                t,
                drawing,
                stage="refined",
                code=np.asarray(key.code, np.float32),
                refine=False,
                report=key.report,
                source="sidecar",
                drawing_hash=key.drawing_hash,
                drawing_path=key.drawing,
                appearance=key.appearance,
                unpaired_ink=(key.appearance or {}).get("unpaired_ink"),
            )
        log.info("%s: %d keyframes from the sidecar", self.seq.path, len(self.records))

    def _fingerprint(self) -> str:
        """The fingerprint of the session's model, recorded with every saved keyframe code."""
        from ..render import model_fingerprint

        return model_fingerprint(self.model)

    def __contains__(self, t) -> bool:
        return any(abs(float(t) - tc) < 1e-6 for tc in self.times)

    def save(self) -> dict:
        """Write the keyframes that have a code to the shot's sidecar layer; uploaded drawings are
        written to ``output_dir/keyframes/`` and referenced from the sidecar with their hash."""
        from ..imaging import write_drawing
        from ..keyframes import Keyframes, file_sha256
        from ..render import frame_filename
        from ..usd import save_keyframes, sidecar_lock

        # One writer per sidecar at a time (two studio requests, or the CLI): the drawings and the
        # sidecar that names them are written together.
        with sidecar_lock(self.seq.path):
            keys = Keyframes(z_dim=self.model.z_dim, extrapolate=self.extrapolate, ease=self.ease)
            skipped, unrefined = [], []
            with self.lock:  # every line set's keyframes (the active set's are in self.records)
                by_set = {**self._set_records, self.active_set: self.records}
                records = [(k, r[t]) for k, r in by_set.items() for t in sorted(r)]
                saved = {(k, r.time): _key_fingerprint(r) for k, r in records if r.code is not None}
                # codes, stages and reports as of now (a refinement may finish while this writes)
                snap = {(k, r.time): (r.code, r.stage, r.report, r.appearance) for k, r in records}
            for line_set, rec in records:
                if (line_set, rec.time) not in saved:
                    skipped.append(rec.time)
                    continue
                code, stage, report, appearance = snap[(line_set, rec.time)]
                if stage != "refined":
                    unrefined.append(rec.time)
                path, digest = rec.drawing_path, rec.drawing_hash
                if rec.source == "upload" and rec.drawing is not None:
                    prefix = f"key-{line_set}" if line_set else "key"
                    out = self.output_dir / "keyframes" / frame_filename(rec.time, prefix=prefix)
                    write_drawing(out, rec.drawing)
                    path, digest = str(out.resolve()), file_sha256(out)
                keys.add(
                    rec.time,
                    code,
                    path,
                    digest,
                    report,
                    appearance or None,
                    line_set=line_set,
                    model_fingerprint=self._fingerprint(),
                )
            sidecar = save_keyframes(
                self.seq.path,
                keys,
                model=str(Path(self.model.path).resolve()),
                size=self.delivery_size,
                camera=getattr(self.seq, "camera_path", None) or None,
                z_dim=self.model.z_dim,
            )
        with self.lock:
            self._saved = saved
        self._journal()
        return {
            "sidecar": str(sidecar),
            "keyframes": keys.times,
            "skipped": skipped,
            "unrefined": unrefined,
            "unsaved": self.unsaved(),
        }

    # ------------------------------------------------------------------------------------------
    # export
    # ------------------------------------------------------------------------------------------
    def export(self, kind: str, stroke_style: str | None = None):
        if kind not in EXPORT_KINDS:
            raise StudioHTTPError(400, f"export kind {str(kind)[:20]!r}: choose png, gif or svg")
        if stroke_style is None:
            stroke_style = self.stroke_style  # the sidecar's lineStyle:strokeStyle, if any
        elif stroke_style in ("keyframe", "as-generated"):
            stroke_style = None  # explicitly raw
        if stroke_style is not None:
            self.check_stroke_style(stroke_style)
        return self.jobs.submit(
            "export", lambda ctx: self._export_job(ctx, kind, stroke_style), lane="export"
        )

    def _current_drawings(self, ctx: JobContext) -> list[np.ndarray]:
        """Every frame drawn with the current codes (reusing frames that are up to date)."""
        codes, _ = self._targets()
        out: list[np.ndarray | None] = []
        missing = []
        with self.lock:
            for i, t in enumerate(self.times):
                fs = self.frames[t]
                ok = fs.drawing is not None and fs.code is not None
                if ok and np.array_equal(fs.code, codes[i]):
                    out.append(fs.drawing)
                else:
                    out.append(None)
                    missing.append(i)
        for start in range(0, len(missing), 8):
            ctx.check()
            idx = missing[start : start + 8]
            drawn = self._generate([self.times[i] for i in idx], codes[idx])
            for i, d in zip(idx, drawn, strict=True):
                out[i] = d
            ctx.progress(0.3 * (start + len(idx)) / len(missing), "drawing")
        return out

    def _export_job(self, ctx: JobContext, kind: str, stroke_style: str | None) -> dict:
        from ..cli.render import _write_preview
        from ..imaging import write_drawing
        from ..render import frame_filename

        if self.delivery_size != self.size:
            drawings = self._delivered_drawings(ctx)
        else:
            drawings = self._current_drawings(ctx)
        stamp = time.strftime("%Y%m%d-%H%M%S")
        stem = Path(str(self.seq.path)).name.split(".")[0] or "shot"
        name = f"{stem}-{stamp}-{kind}" + (f"-{stroke_style}" if stroke_style else "")
        base = self.output_dir
        n = 1
        while (base / name).exists() or (base / f"{name}.gif").exists():
            n += 1
            name = f"{stem}-{stamp}-{kind}-{n}"
        files: list[Path] = []
        frames = list(zip(self.times, drawings, strict=True))
        if stroke_style is not None or kind == "svg":
            frames = self._strokes(
                ctx, frames, stroke_style, base / name if kind == "svg" else None
            )
            if kind == "svg":
                files = sorted((base / name).glob("*.svg"))
        if kind == "png":
            folder = base / name
            for i, (t, d) in enumerate(frames):
                ctx.check()
                files.append(write_drawing(folder / frame_filename(t), d))
                ctx.progress(0.6 + 0.4 * (i + 1) / len(frames), "writing")
        elif kind == "gif":
            path = base / f"{name}.gif"
            ctx.progress(0.7, "writing")
            _write_preview(path, [d for _, d in frames], self.seq.fps)
            files.append(path)
        return {
            "kind": kind,
            "stroke_style": stroke_style,
            "folder": str(base.resolve()),
            "files": [str(p.relative_to(base)) for p in files],
            "frames": len(self.times),
        }

    def _delivered_drawings(self, ctx: JobContext) -> list[np.ndarray]:
        """Every frame at the delivery resolution, drawn by :func:`linestyle.render.render` (the
        same pixels ``linestyle render --size`` writes for these keyframes)."""
        from ..keyframes import Keyframes
        from ..render import render

        keys = self.keyframes()
        if not len(keys):
            keys = Keyframes({self.times[0]: self.default_code}, z_dim=self.model.z_dim)
        out = []
        for i, (_, d) in enumerate(
            render(self.seq, self.model, keys, size=self.delivery_size, renderer=self.renderer)
        ):
            ctx.check()
            out.append(np.asarray(d, np.float32))
            ctx.progress(0.3 * (i + 1) / len(self.times), "drawing")
        return out

    def _strokes(self, ctx, frames, style, svg_dir):
        """Vectorise every frame (:mod:`linestyle.strokes`), restyle into ``style`` (None: keep the
        generated look), write SVGs to ``svg_dir``; returns the frames to write as rasters."""
        try:
            from ..strokes.pipeline import RenderStrokes
        except ImportError as exc:  # pragma: no cover - the strokes module ships with the SDK
            raise StudioHTTPError(501, f"stroke export is unavailable ({exc})") from None
        from ..strokes.coherence import DEFAULT_STROKE_RESET, anchor_times

        # stroke identity restarts where render's does (keyframes, every DEFAULT_STROKE_RESET
        # frames), so an export's strokes are render's for the same keyframes
        anchors = anchor_times(self.times, self.keyframes().times, DEFAULT_STROKE_RESET)
        size = self.delivery_size
        strokes = RenderStrokes(
            self.seq, size, style, svg_dir, None, False, self.renderer, anchors=anchors
        )
        out = []
        try:
            for i, (t, d) in enumerate(strokes.wrap(iter(frames))):
                ctx.check()
                out.append((t, d))
                ctx.progress(0.3 + 0.3 * (i + 1) / len(frames), "strokes")
        finally:
            strokes.finish(None)
        return out

    def close(self) -> None:
        self.jobs.close()
        if self._split is not None:
            self._split[0].shutdown(wait=False)


def _split_generators(model):
    """(thread pool, two single-threaded copies of the model) for batched generation on two or more
    cores, or None (one core, a one-thread model, or a model that is not a bundle Model)."""
    from concurrent.futures import ThreadPoolExecutor

    from ..model import Model

    if not isinstance(model, Model) or model.threads < 2 or (os.cpu_count() or 1) < 2:
        return None
    models = [Model(model.bundle, threads=1, spin=getattr(model, "spin", False)) for _ in range(2)]
    return ThreadPoolExecutor(2, thread_name_prefix="studio-generate"), models


def encode_drawing(drawing: np.ndarray, transparent: bool = False) -> bytes:
    """PNG bytes of a drawing: black ink on white (grey PNG), or black ink on transparent (RGBA)."""
    from PIL import Image

    from ..imaging import to_uint8

    ink = np.clip(np.asarray(drawing, np.float32), 0.0, 1.0)
    if transparent:
        rgba = np.zeros(ink.shape + (4,), np.uint8)
        rgba[..., 3] = to_uint8(ink)
        img = Image.fromarray(rgba)
    else:
        img = Image.fromarray(to_uint8(1.0 - ink))
    buf = io.BytesIO()
    img.save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a uint8 (H, W) or (H, W, 3) image."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, np.uint8)).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()
