"""The SDK work behind the operators; plain functions on SDK objects, safe to run in a thread.

Nothing here touches Blender data: the worker thread hands results to the main thread as events.
Frames are generated at the model's square resolution (the SDK conforms the USD camera to it by
fitting, so the square holds the whole Blender frame) and the Blender frame is cropped out of it.
"""

from __future__ import annotations

import importlib.util
import logging
import time
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

# Never an OpenGL context of our own inside Blender's process where embree exists (x86-64);
# elsewhere (arm64: no embreex wheel) the SDK's own choice (EGL/OSMesa, off Blender's context).
RENDERER = "embree" if importlib.util.find_spec("embreex") is not None else "auto"


def sdk():
    import linestyle

    return linestyle


def keyframes_from(settings):
    """The scene's stored keyframes as an SDK :class:`Keyframes`."""
    ls = sdk()
    keys = ls.Keyframes(extrapolate=settings.extrapolation, ease=settings.interpolation == "ease")
    for k in settings.keyframes:
        keys.add(k.frame, k.code, report=k.report or None, appearance=k.appearance or None)
    return keys


def geometry(seq, model):
    from linestyle.render import GeometryCache

    return GeometryCache.of(seq, model, tuple(model.size), RENDERER)


def embed_keyframe(seq, model, t: float, strokes, steps: int, seconds: float):
    """Embed the sketch ``strokes`` (pixels of the model frame) drawn at frame ``t``.

    Returns ``(code, report, drawing)``.
    """
    ls = sdk()
    from linestyle.strokes import rasterise

    t = seq.check_time(float(t))
    size = tuple(model.size)
    if not strokes:
        raise ls.DrawingError(
            f"frame {t:g}: the sketch has no strokes at this frame; draw over the camera view "
            "(or press NPR preview) first"
        )
    drawing = rasterise(strokes, size)
    if float(drawing.max()) < 0.05:
        raise ls.DrawingError(
            f"frame {t:g}: the sketch's strokes fall outside the camera view; draw inside the frame"
        )
    maps = geometry(seq, model).maps(t)
    method = "gradient" if steps > 0 and seconds > 0 else "stylenet"
    code, report = model.embed(drawing, maps, method=method, steps=steps, time_budget=seconds)
    return np.asarray(code, dtype=np.float32), report, drawing


def learn_appearance(seq, model, t: float, strokes, code) -> dict | None:
    """The keyframe's stroke appearance (width, taper, dashes, pressure profile) learned from the
    sketch's pen strokes paired with the model's own drawing at ``t`` (G(g_t, z*)); None when the
    sketch has nothing to learn from (logged)."""
    ls = sdk()
    from linestyle.strokes.appearance import learn_appearance as learn

    g = geometry(seq, model)
    gt = g.geometry([float(t)])
    maps = g.maps_batch([float(t)]) if getattr(model, "needs_maps", True) else None
    generic = model.generate(gt, np.asarray(code, np.float32)[None], maps)[0]
    try:
        return learn(
            list(strokes), np.asarray(generic, np.float32), size=tuple(model.size)
        ).to_dict()
    except ls.LineStyleError as exc:
        log.warning("frame %g: no stroke appearance learned (%s)", t, exc)
        return None


def npr_strokes(seq, t: float, size, families, level: int):
    """The project's NPR lines of frame ``t`` (families at ``level``) as SDK strokes in pixels."""
    ls = sdk()
    from linestyle.npr import extract
    from linestyle.npr.draw import default_width
    from linestyle.npr.lineset import FAMILIES
    from linestyle.strokes import Stroke

    if not families:
        raise ls.ConfigError("NPR preview: tick at least one line family")
    t = seq.check_time(float(t))
    lines = extract(
        seq,
        t,
        size=tuple(size),
        lines=tuple(families),
        levels={f: int(level) for f in families if f != "contours"} or None,
        renderer=RENDERER,
    )
    width = default_width(tuple(size))
    out = []
    for i, (poly, code) in enumerate(zip(lines.polylines(), lines.family, strict=True)):
        if len(poly) >= 2:
            out.append(
                Stroke(poly, np.full(len(poly), width), id=f"npr{i}", family=FAMILIES[int(code)])
            )
    return out


def motion(seq, size, t0: float, t1: float):
    """Motion vectors from frame ``t0`` to ``t1`` at ``size``, cached on the sequence: they depend
    on the geometry only, so re-rendering after a keyframe change reuses them."""
    from linestyle.strokes.pipeline import SequenceMotion

    key = ("linestyle_blender.motion", tuple(size))
    store = seq.cache.get(key)
    if store is None:
        store = seq.cache[key] = {"source": SequenceMotion(seq, tuple(size), RENDERER)}
    if (t0, t1) not in store:
        store[(t0, t1)] = store["source"](t0, t1)
    return store[(t0, t1)]


def crop_box(seq, model, t: float, frame_size) -> tuple[int, int, int, int]:
    from .gp import frame_crop

    return frame_crop(seq.frame(t).camera, tuple(model.size), tuple(frame_size))


def render_frames(
    job,
    seq,
    model,
    keys,
    first: float,
    out_dir: Path | None,
    frame_size,
    svg: bool,
    vectors: bool,
    step: int = 1,
    times=None,
    usd_curves: bool = False,
    appearance: bool = True,
) -> dict:
    """Render every frame (``first`` first), write images/SVGs, emit ``("frame", t, strokes, camera)``.

    With ``appearance`` and keyframes that carry a learned stroke appearance, every frame's strokes
    are redrawn in it (:class:`linestyle.strokes.pipeline.RenderStrokes` with ``style="keyframe"``:
    strokes tracked with the shot's motion vectors, in time order; the first frame is previewed
    on its own, then the sequence runs in order). Checks ``job`` for cancellation before every
    frame. With ``usd_curves`` the strokes of every frame are written to ``out_dir/strokes.usda``
    (BasisCurves under the camera) at the end. Returns timings.
    """
    ls = sdk()
    from linestyle.imaging import atomic_write, write_drawing
    from linestyle.render import frame_filename
    from linestyle.strokes import render_svg, vectorise
    from linestyle.strokes.appearance import AppearanceStyler, appearances_of
    from linestyle.strokes.render import rasterise

    size = tuple(model.size)
    apps = appearances_of(keys) if (appearance and keys is not None) else {}
    times = list(seq.time_codes if times is None else times)
    first = seq.check_time(float(first)) if first in times else times[0]
    order = [[first], [t for t in times if t != first]]
    stats = {
        "first_frame_s": None,
        "frames": 0,
        "vectorise_s": 0.0,
        "write_s": 0.0,
        "appearance": bool(apps),
    }
    t0 = time.perf_counter()
    strokes_of: dict[int, list] = {}
    all_strokes: dict[float, list] = {}
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    for chunk in order:
        if not chunk:
            continue
        job.check()
        frames = ls.render(seq, model, keys, times=chunk, step=step, renderer=RENDERER, batch=1)
        styler = None
        if apps:
            styler = AppearanceStyler(apps, size, extrapolate=keys.extrapolate, ease=keys.ease)
        previous = None
        for t, drawing in frames:
            job.check()  # a frame finished after Cancel is dropped
            cam = seq.frame(t).camera
            x0, y0, x1, y1 = crop_box(seq, model, t, frame_size)
            t1 = time.perf_counter()
            strokes = None
            if styler is not None:
                mv = motion(seq, size, previous, float(t)) if previous is not None else None
                previous = float(t)
                strokes = styler.drawing(drawing, mv, float(t))
                drawing = rasterise(strokes, size, styler.darkness)
            elif vectors or svg or usd_curves:
                key = id(drawing)
                strokes = strokes_of.get(key)
                if strokes is None:
                    strokes = vectorise(drawing)
                    strokes_of = {key: strokes}  # holds on twos share one drawing
            t2 = time.perf_counter()
            if out_dir is not None:
                write_drawing(out_dir / frame_filename(t), drawing[y0:y1, x0:x1])
                if svg:
                    shifted = [s.replace(points=s.points - (x0, y0)) for s in strokes]
                    text = render_svg(shifted, size=(x1 - x0, y1 - y0))
                    with atomic_write(out_dir / frame_filename(t, ext="svg"), "w") as fh:
                        fh.write(text)
            t3 = time.perf_counter()
            stats["vectorise_s"] += t2 - t1
            stats["write_s"] += t3 - t2
            stats["frames"] += 1
            if stats["first_frame_s"] is None:
                stats["first_frame_s"] = time.perf_counter() - t0
            if usd_curves:
                all_strokes[float(t)] = strokes
            job.emit(("frame", float(t), strokes if vectors else None, cam))
    if usd_curves and out_dir is not None and all_strokes:
        from linestyle.usd.curves import write_curves

        ordered = sorted(all_strokes.items())
        path = write_curves(
            out_dir / "strokes.usda",
            ordered,
            size=size,
            camera=lambda t: seq.frame(t).camera,
            placement="camera",
            fps=float(getattr(seq, "fps", 24.0) or 24.0),
            up_axis=str(getattr(seq, "up_axis", "Z") or "Z"),
            shot=None,  # the shot lives in a temporary folder
        )
        stats["usd_curves"] = str(path)
    stats["total_s"] = time.perf_counter() - t0
    return stats
