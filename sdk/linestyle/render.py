"""Render a whole shot: keyframe codes → per-frame style codes → drawings, through ONNX Runtime.

``render(seq, model, keyframes, size)`` is the integrators' API: an iterator of ``(time, drawing)``.
g = GeoNet(maps) is computed once per frame and cached on the sequence (replacing a keyframe re-renders
the shot without touching the geometry); generation is batched; inference never uses random noise (the
exported generator has noise off), so a constant style gives a stable animation.

The CLI (``linestyle render``) adds files: one PNG per frame named by time code, written atomically,
``--resume`` to skip finished frames, chunks (``--frames``) that are byte-identical to a single run, and a
preview GIF.
"""

from __future__ import annotations

import hashlib
import logging
import time as _time
from collections.abc import Callable, Iterable, Iterator
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["GeometryCache", "RenderStats", "frame_filename", "render", "resolve_keyframes"]


@dataclass
class RenderStats:
    """Seconds spent per stage of a render (for the benchmark and the progress line)."""

    frames: int = 0
    maps: float = 0.0
    geonet: float = 0.0
    generate: float = 0.0
    cached_geometry: int = 0
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "frames": self.frames,
            "maps_s": self.maps,
            "geonet_s": self.geonet,
            "generate_s": self.generate,
            "cached_geometry": self.cached_geometry,
            **self.extra,
        }


class GeometryCache:
    """Per-frame maps and g = GeoNet(maps) of one sequence at one size, for one model.

    Lives in ``seq.cache`` so every render of the sequence (a studio session, a re-render after a keyframe
    changed) reuses it.
    """

    def __init__(self, seq, model, size: tuple[int, int], renderer: str = "auto"):
        from .maps import MapMaker

        self.seq = seq
        self.model = model
        self.size = tuple(size)
        self.renderer = renderer
        self.maker = MapMaker(seq, self.size, renderer=renderer)
        self._maps: dict[float, np.ndarray] = {}
        self._face_ids: dict[float, np.ndarray] = {}
        self._g: dict[float, np.ndarray] = {}

    @classmethod
    def of(cls, seq, model, size, renderer="auto") -> GeometryCache:
        key = ("render", "geometry", id(model), tuple(size), renderer)
        cache = seq.cache.get(key)
        if cache is None:
            cache = cls(seq, model, size, renderer)
            seq.cache[key] = cache
        return cache

    def maps(self, t: float) -> np.ndarray:
        if t not in self._maps:
            m = self.maker.maps(t)
            self._maps[t] = m.data
            if getattr(m, "visibility", None) is not None:  # reused by the line-selection pass
                self._face_ids[t] = m.visibility.face_id
        return self._maps[t]

    def geometry(self, times: SequenceABC[float], stats: RenderStats | None = None) -> np.ndarray:
        """g for each time, (B, C, h, w), computing the missing ones in one batch."""
        missing = [t for t in times if t not in self._g]
        if missing:
            t0 = _time.perf_counter()
            batch = np.stack([self.maps(t) for t in missing])
            t1 = _time.perf_counter()
            if getattr(self.model, "uses_geometry", True):
                g = self.model.encode_geometry(batch)
            else:  # the vanilla baseline starts from a constant
                g = [None] * len(missing)
            t2 = _time.perf_counter()
            for t, gi in zip(missing, g, strict=True):
                self._g[t] = gi
            if stats is not None:
                stats.maps += t1 - t0
                stats.geonet += t2 - t1
        if stats is not None:
            stats.cached_geometry += len(times) - len(missing)
        gs = [self._g[t] for t in times]
        return None if gs[0] is None else np.stack(gs)

    def maps_batch(self, times: SequenceABC[float]) -> np.ndarray:
        return np.stack([self.maps(t) for t in times])

    def bands(
        self, times: SequenceABC[float], stats: RenderStats | None = None, codes=None
    ) -> np.ndarray:
        """(B, 13, H, W) line-selection bands of each time (:func:`linestyle.selection.frame_bands`);
        with ``codes``, only the families they draw are extracted."""
        from .selection import frame_bands

        groups = None
        if codes is not None and getattr(self.model, "selection", None) is not None:
            groups = self.model.selection.groups(self.model.selection_weights(codes))
        t0 = _time.perf_counter()
        out = np.stack(
            [
                frame_bands(self.seq, t, self.size, self.renderer, groups, self._face_ids.get(t))
                for t in times
            ]
        )
        if stats is not None:
            stats.extra["selection_s"] = stats.extra.get("selection_s", 0.0) + (
                _time.perf_counter() - t0
            )
        return out

    def draw(
        self, times: SequenceABC[float], codes: np.ndarray, stats: RenderStats | None = None
    ) -> np.ndarray:
        """(B, H, W) drawings of the model at ``times`` from style codes (B, z_dim): G from the
        cached g (and maps), plus the selected NPR bands where the codes select line families."""
        times = list(times)
        g = self.geometry(times, stats)
        t0 = _time.perf_counter()
        maps = self.maps_batch(times) if getattr(self.model, "needs_maps", True) else None
        needs = getattr(self.model, "needs_bands", None)
        if needs is not None and needs(codes):
            t1 = _time.perf_counter()
            bands = self.bands(times, stats, codes)
            t0 += _time.perf_counter() - t1
            out = self.model.generate(g, codes, maps, bands=bands)
        else:
            out = self.model.generate(g, codes, maps)
        if stats is not None:
            stats.generate += _time.perf_counter() - t0
        return np.asarray(out, np.float32).reshape((len(times),) + tuple(self.size[::-1]))

    def tiled_drawing(
        self, t: float, z: np.ndarray, stats: RenderStats | None = None
    ) -> np.ndarray:
        """The drawing of a working frame larger than the model, tile by tile (g per tile cached)."""
        from .delivery import crop_tiles, generate_tiled, pad_to_tiles, tile_origins

        t0 = _time.perf_counter()
        maps = self.maps(t)
        t1 = _time.perf_counter()
        key = ("tiles", t)
        g = self._g.get(key)
        if g is None and getattr(self.model, "uses_geometry", True):
            tile = int(self.model.resolution)
            canvas = pad_to_tiles(maps, tile)
            origins = tile_origins((canvas.shape[2], canvas.shape[1]), tile)
            g = self._g[key] = self.model.encode_geometry(crop_tiles(canvas, origins, tile))
        t2 = _time.perf_counter()
        out = generate_tiled(self.model, maps, z, g_tiles=g)
        needs = getattr(self.model, "needs_bands", None)
        if needs is not None and needs(z):
            out = self.model.selection.apply(
                out, self.model.selection_weights(z), self.bands([t], stats, z)[0]
            )
        if stats is not None:
            stats.maps += t1 - t0
            stats.geonet += t2 - t1
            stats.generate += _time.perf_counter() - t2
        return out


def frame_filename(t: float, prefix: str = "frame", ext: str = "png") -> str:
    """``frame.0012.png`` for integer time codes, ``frame.0012.500.png`` for fractional ones."""
    if float(t).is_integer():
        return f"{prefix}.{int(t):04d}.{ext}"
    whole, frac = f"{t:.3f}".split(".")
    return f"{prefix}.{int(whole):04d}.{frac}.{ext}"


def resolve_keyframes(seq, model, keyframes=None, style: str | None = None):
    """Keyframes to use: the given ones, else the shot's sidecar, else a bundle preset (``style`` or the
    bundle's default), held over the whole shot."""
    from .keyframes import Keyframes

    if keyframes is not None and not isinstance(keyframes, Keyframes):
        keyframes = Keyframes(dict(keyframes))
    if keyframes is not None and len(keyframes):
        return keyframes
    if style is None:
        from .usd import load_keyframes

        stored = load_keyframes(seq.path)
        if stored is not None and any(k.line_set for k in stored):
            # without line sets the whole frame is drawn in the default set's style
            others = len([k for k in stored if k.line_set])
            stored = stored.of_set("")
            log.info(
                "%s: %d keyframe(s) of line sets are not used without line sets "
                "(render --line-sets draws them)",
                seq.path,
                others,
            )
        if stored is not None and len(stored):
            log.info("%s: using %d keyframes from the sidecar", seq.path, len(stored))
            return refresh_keyframes(seq, model, stored)
    return Keyframes({float(seq.time_codes[0]): preset_code(model, style)})


def refresh_keyframes(seq, model, keys, size=None, renderer: str = "auto", cache=None):
    """``keys`` with every code that came from another model re-embedded from its stored drawing.

    A keyframe whose ``model_fingerprint`` differs from ``model``'s was embedded with another
    bundle, and its code means nothing to this one. Its drawing (path stored with it) is embedded
    again through :meth:`linestyle.Model.embed` at its frame, with one notice for the whole set;
    keyframes of an unknown model (no fingerprint) are used as they are. ``cache`` (a dict, default
    one kept on ``seq.cache``) holds re-embedded codes by drawing hash, frame and model.

    Raises
    ------
    KeyframeError : a keyframe from another model whose drawing is gone (its frame and path named).
    """
    from .errors import KeyframeError
    from .keyframes import Keyframes

    mine = model_fingerprint(model)
    stale = [k for k in keys if k.model_fingerprint and k.model_fingerprint != mine]
    if not stale:
        return keys
    where = getattr(seq, "path", "shot")
    for k in stale:
        if not k.drawing or not Path(k.drawing).is_file():
            raise KeyframeError(
                f"{where}: keyframe at frame {k.time:g} was embedded with another model "
                f"({k.model_fingerprint[:12]}, this is {mine[:12]}) and its drawing "
                f"{k.drawing or '(none stored)'} is gone; re-add the keyframe with "
                "`linestyle keyframes add` or render with the model it came from"
            )
    log.warning(
        "%s: %d keyframe(s) were embedded with another model (%s); re-embedding their drawings "
        "with %s (%s)",
        where,
        len(stale),
        ", ".join(sorted({k.model_fingerprint[:12] for k in stale})),
        model.path,
        mine[:12],
    )
    from .imaging import read_drawing
    from .maps import MapMaker

    size = tuple(size or model.size)
    cache = cache if cache is not None else seq.cache.setdefault(("render", "reembedded"), {})
    maker = None
    stale_ids = {id(k) for k in stale}
    out = Keyframes(z_dim=model.z_dim, extrapolate=keys.extrapolate, ease=keys.ease)
    for k in keys:
        if id(k) not in stale_ids:
            out.add(
                k.time,
                k.code,
                k.drawing,
                k.drawing_hash,
                k.report,
                k.appearance,
                line_set=k.line_set,
                model_fingerprint=k.model_fingerprint,
            )
            continue
        digest = content_hash(k.drawing)
        if k.drawing_hash and digest != k.drawing_hash:
            log.warning(
                "%s: keyframe drawing %s changed since it was embedded; embedding it as it is now",
                where,
                k.drawing,
            )
        key = (digest, float(k.time), size, mine)
        if key not in cache:
            maker = maker or MapMaker(seq, size, renderer=renderer)
            drawing = read_drawing(k.drawing, size=size)
            from .selection import bands_for

            z, rep = model.embed(
                drawing, maker.maps(k.time), **bands_for(model, seq, k.time, size, renderer)
            )
            cache[key] = (
                np.asarray(z, np.float32),
                rep.as_dict() if hasattr(rep, "as_dict") else None,
            )
        z, report = cache[key]
        out.add(
            k.time,
            z,
            k.drawing,
            digest,
            report,
            k.appearance,
            line_set=k.line_set,
            model_fingerprint=mine,
        )
    return out


def preset_code(model, style: str | None = None) -> np.ndarray:
    """The code of a named style preset of the bundle (default: the bundle's default preset)."""
    from .errors import BundleError

    name = style or model.default_preset
    if name is None or name not in model.presets:
        known = ", ".join(sorted(model.presets)[:8]) or "none"
        raise BundleError(
            f"{model.path}: no style preset {name!r} in this bundle (presets: {known}); "
            "pick one with --style or give keyframes"
        )
    return np.asarray(model.presets[name], dtype=np.float32)


def model_fingerprint(model) -> str:
    """A short hash that changes whenever the bundle's files change (cache keys of embedded codes)."""
    import json

    manifest = getattr(model, "manifest", None)
    if manifest is None:  # a stand-in without a bundle (tests): its path is all there is
        return hashlib.sha256(str(getattr(model, "path", "")).encode()).hexdigest()
    files = manifest.get("files", manifest)
    if isinstance(manifest.get("style_code"), dict):  # line selection changes what codes mean
        files = {"files": files, "style_code": manifest["style_code"]}
    return hashlib.sha256(json.dumps(files, sort_keys=True, default=str).encode()).hexdigest()


def render(
    seq,
    model,
    keyframes=None,
    size: tuple[int, int] | None = None,
    times: Iterable[float] | None = None,
    step: int = 1,
    renderer: str = "auto",
    batch: int = 8,
    style: str | None = None,
    on_frame: Callable[[float, np.ndarray, RenderStats], None] | None = None,
    stats: RenderStats | None = None,
) -> Iterator[tuple[float, np.ndarray]]:
    """Generate every frame of a shot: an iterator of ``(time, drawing (H,W) float32 ink=1)``.

    Parameters
    ----------
    seq : :class:`linestyle.Sequence`.
    model : a :class:`linestyle.Model` (``linestyle.load_model()``).
    keyframes : :class:`linestyle.Keyframes` or ``{time: z}``; default the shot's sidecar, else the
        bundle's default style preset (or ``style``).
    size : (width, height), any aspect up to 4096 a side; default the model's resolution. Other
        sizes work at the model's pixel density (tiled) and are drawn at ``size`` from the
        vectorised strokes snapped to the mesh's lines (:mod:`linestyle.delivery`).
    times : time codes to render (default all); ``step=2`` renders on twos — each drawing is held for
        two frames, as hand animation often is.
    batch : frames per ONNX Runtime call.
    on_frame : called as ``on_frame(t, drawing, stats)`` after each frame (progress for integrators).
    """
    from .delivery import check_size, deliver, working_size

    size = check_size(tuple(size or model.size))
    # Any size: the model works at its own pixel density (the working size, tiled) and the frame is
    # drawn at ``size`` from the vectorised strokes, snapped to the mesh's lines (linestyle.delivery).
    work = working_size(size, model.size, seq.camera(seq.time_codes[0]))
    tiled = work != tuple(model.size)
    keys = resolve_keyframes(seq, model, keyframes, style)
    keys.check_z_dim(model.z_dim, str(model.path))
    keys.check_shot(seq)
    times = list(seq.time_codes if times is None else [seq.check_time(t) for t in times])
    holds = hold_times(seq, times, step)
    drawn_times = sorted(set(holds.values()))
    cache = GeometryCache.of(seq, model, work, renderer)
    stats = stats if stats is not None else RenderStats()
    drawn: dict[float, np.ndarray] = {}
    pending = list(times)
    for start in range(0, len(drawn_times), batch):
        chunk = drawn_times[start : start + batch]
        z = keys.codes_at(chunk)
        if tiled:
            out = [cache.tiled_drawing(t, zt, stats) for t, zt in zip(chunk, z, strict=True)]
        else:
            out = cache.draw(chunk, z, stats)
        for t, d in zip(chunk, out, strict=True):
            d = np.asarray(d, dtype=np.float32)
            if tuple(size) != tuple(model.size):
                t0 = _time.perf_counter()
                d = deliver(d, size, seq, t, renderer, stats=stats.extra)
                stats.extra["deliver_s"] = stats.extra.get("deliver_s", 0.0) + (
                    _time.perf_counter() - t0
                )
            drawn[t] = d
        # Yield every frame whose hold frame is ready, in order.
        while pending and holds[pending[0]] in drawn:
            t = pending.pop(0)
            drawing = drawn[holds[t]]
            stats.frames += 1
            if on_frame is not None:
                on_frame(t, drawing, stats)
            yield t, drawing
        # Forget drawings no pending frame holds any more.
        needed = {holds[t] for t in pending}
        for t in list(drawn):
            if t not in needed:
                del drawn[t]


def hold_times(seq, times, step: int = 1) -> dict[float, float]:
    """The frame whose drawing each time shows when rendering on ``step`` s.

    The grid is anchored on the shot's first time code, not on the selection, so ``--frames`` chunks
    of a farm render hold the same drawings as one run over the whole shot.
    """
    step = max(1, int(step))
    index = {t: i for i, t in enumerate(seq.time_codes)}
    return {t: seq.time_codes[index[t] - index[t] % step] for t in times}


def content_hash(path: str | Path) -> str:
    """sha256 of a file's bytes (keyframe drawings are embedded once per content)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
