"""The SDK work behind the operators; plain functions on SDK objects, safe to run in a thread.

Nothing here touches Blender data: the worker thread hands results to the main thread as events.
Keyframes live in the model's square (the camera conformed to it by fitting, as ``linestyle embed``
does); frames are generated at the SDK's working frame of the Blender frame (the scene's aspect at
the model's pixel density, :func:`linestyle.delivery.working_size`) and written at the scene's
render size from their strokes.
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


def geometry(seq, model, size=None):
    """The geometry cache (maps, GeoNet features) at ``size`` (default the model's square, where
    keyframes are embedded; renders use the working frame)."""
    from linestyle.render import GeometryCache

    return GeometryCache.of(seq, model, tuple(size or model.size), RENDERER)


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
    from linestyle.selection import bands_for

    code, report = model.embed(
        drawing, maps, method=method, steps=steps, time_budget=seconds,
        **bands_for(model, seq, float(t), tuple(model.size), RENDERER),
    )  # fmt: skip
    return np.asarray(code, dtype=np.float32), report, drawing


def learn_appearance(seq, model, t: float, strokes, code) -> dict | None:
    """The keyframe's stroke appearance (width, taper, dashes, pressure profile) learned from the
    sketch's pen strokes paired with the model's own drawing at ``t`` (G(g_t, z*)); None when the
    sketch has nothing to learn from (logged)."""
    ls = sdk()
    from linestyle.strokes.appearance import learn_appearance as learn

    generic = geometry(seq, model).draw([float(t)], np.asarray(code, np.float32)[None])[0]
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
    """Motion vectors from frame ``t0`` to ``t1`` at ``size``, filled (every pixel moves with its
    nearest surface pixel, :func:`linestyle.metrics.fill_motion`, what the stroke work does with
    them first) and cached on the sequence: they depend on the geometry only, so re-rendering
    after a keyframe change reuses them, filling included (a distance transform per frame)."""
    from linestyle.metrics import fill_motion
    from linestyle.strokes.pipeline import SequenceMotion

    key = ("linestyle_blender.motion", tuple(size))
    store = seq.cache.get(key)
    if store is None:
        store = seq.cache[key] = {"source": SequenceMotion(seq, tuple(size), RENDERER)}
    if (t0, t1) not in store:
        store[(t0, t1)] = fill_motion(np.asarray(store["source"](t0, t1), dtype=np.float32))
    return store[(t0, t1)]


def working_size(seq, model, frame_size) -> tuple[int, int]:
    """The SDK's working frame of the Blender frame: the scene's aspect at the model's pixel density
    (:func:`linestyle.delivery.working_size`, what ``linestyle render --size`` generates at)."""
    from linestyle.delivery import working_size as sdk_working_size

    size = tuple(max(16, int(round(float(v)))) for v in frame_size)
    return sdk_working_size(size, tuple(model.size), seq.camera(seq.time_codes[0]))


def density_ratio(camera, work, model_size) -> float:
    """Pixels per window unit of the working frame over the model square's (1 unless the working
    frame was shrunk into one tile): keyframe lengths and widths scale by it."""
    lw, rw, _, _ = camera.window(tuple(work))
    lm, rm, _, _ = camera.window(tuple(model_size))
    return (work[0] / (rw - lw)) / (model_size[0] / (rm - lm))


def frame_drawer(seq, model, keys, work):
    """``draw(t)``: the drawing of time ``t`` generated at the working size ``work`` (one model tile
    when it fits, the SDK's tiles otherwise), with the geometry cached on the sequence."""
    from linestyle.render import GeometryCache, resolve_keyframes

    cache = GeometryCache.of(seq, model, tuple(work), RENDERER)
    keys = resolve_keyframes(seq, model, keys)
    square = tuple(work) == tuple(model.size)

    def draw(t: float) -> np.ndarray:
        z = keys.codes_at([t])
        if square:
            d = cache.draw([t], z)[0]
        else:
            d = cache.tiled_drawing(t, z[0])
        return np.asarray(d, dtype=np.float32)

    return draw


def working_drawings(seq, model, keys, work, times):
    """``(t, drawing)`` for each time, generated at the working size (:func:`frame_drawer`)."""
    draw = frame_drawer(seq, model, keys, work)
    for t in times:
        yield t, draw(t)


def plan_runs(times, first: float, holds: dict) -> list[list[tuple[float, list]]]:
    """The drawn frames as tracking runs: ``[[(h, shown times), ...], ...]``.

    Strokes are tracked from frame to frame within a run. Run 0 starts at the first frame (shown
    first) and runs forward; the frames before it are tracked backward from it (a run seeded with
    the first frame, not shown again), so identity holds on both sides of the frame the artist is
    on. When few frames lie before it, the forward part is cut in two (the second half seeded with
    the frame before it): two runs of similar length go to two cores.
    """
    drawn = sorted(set(holds.values()))
    shown = {h: [t for t in times if holds[t] == h] for h in drawn}
    hf = holds[first]
    i = drawn.index(hf)
    forward, back = drawn[i:], drawn[:i][::-1]
    runs = []
    if len(back) >= len(drawn) // 4 or len(forward) < 8:
        runs.append([(h, shown[h]) for h in forward])
    else:
        half = (len(forward) + 1) // 2
        runs.append([(h, shown[h]) for h in forward[:half]])
        runs.append([(forward[half - 1], [])] + [(h, shown[h]) for h in forward[half:]])
    if back:
        runs.append([(hf, [])] + [(h, shown[h]) for h in back])
    return runs


def to_frame_pixels(strokes, work, image_size):
    """Strokes in working pixels → pixels of the image (the scene's render size): points and widths
    scale with the frame, so the PNG shows what the Grease Pencil object renders at that size."""
    sx, sy = image_size[0] / work[0], image_size[1] / work[1]
    return [
        s.replace(points=s.points * (sx, sy), thickness=np.asarray(s.thickness) * sy)
        for s in strokes
    ]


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
    image_size=None,
    worker=None,
) -> dict:
    """Render every frame (``first`` first), write images/SVGs, emit
    ``("frame", t, strokes, camera, work)`` (strokes in pixels of the working frame ``work``).

    Frames are generated at the SDK's working frame of the Blender frame (``frame_size``: the
    scene's aspect) and written at ``image_size`` (the scene's render size) from their strokes.

    The work is spread over the cores: a generator thread runs the model (ONNX Runtime releases
    the GIL) and everything that reads the shot (geometry, motion vectors, cameras: one thread
    touches the Sequence); the stroke work — vectorise and, with ``appearance`` and keyframes that
    carry a learned stroke appearance, the restyle (strokes tracked with the shot's motion vectors,
    :class:`linestyle.strokes.appearance.AppearanceStyler`) — runs in this thread for the tracking
    run that starts at the first frame, and in ``worker`` (a :class:`.workers.StrokeWorker`
    process; None: here too) for the others (:func:`plan_runs`). The first frame is generated and
    drawn first, so it reaches Blender before the others. Cancellation is checked before every
    frame. With ``usd_curves`` every frame's strokes go to ``out_dir/strokes.usda``. Returns
    timings (seconds, and CPU seconds of each thread and of the worker).
    """
    import itertools
    import queue
    import threading

    ls = sdk()
    from linestyle.imaging import atomic_write, write_drawing
    from linestyle.render import frame_filename, hold_times
    from linestyle.strokes import render_svg, vectorise
    from linestyle.strokes.appearance import AppearanceStyler, appearances_of
    from linestyle.strokes.render import rasterise

    work = working_size(seq, model, frame_size)
    image_size = tuple(int(v) for v in (image_size or work))
    apps = appearances_of(keys) if (appearance and keys is not None) else {}
    times = list(seq.time_codes if times is None else times)
    first = seq.check_time(float(first)) if first in times else times[0]
    holds = hold_times(seq, times, step)
    runs = plan_runs(times, first, holds)
    # entries[key] = (h, shown times, run number where tracking restarts else None, lane)
    lanes = [0, 0]
    entries: list[tuple[float, list, int | None, int]] = []
    for r, run in enumerate(runs):
        lane = 0 if (r == 0 or worker is None) else (1 if lanes[1] <= lanes[0] else 0)
        lanes[lane] += len(run)
        for i, (h, shown) in enumerate(run):
            entries.append((h, shown, r if i == 0 else None, lane))
    stats = {
        "first_frame_s": None,
        "frames": 0,
        "work": list(work),
        "image": list(image_size),
        "runs": [len(run) for run in runs],
        "worker_frames": lanes[1],
        "strokes_s": 0.0,
        "write_s": 0.0,
        "generate_cpu_s": 0.0,
        "strokes_cpu_s": 0.0,
        "worker_cpu_s": 0.0,
        "appearance": bool(apps),
        "threads": int(getattr(model, "threads", 0) or 0),
    }
    styler_size = None
    styler = None
    if apps:
        scale = density_ratio(seq.camera(first), work, tuple(model.size))
        # The styler scales keyframe lengths by size[1] / keyframe height: the density ratio.
        styler_size = (work[0], float(next(iter(apps.values())).size[1]) * scale)
        styler = AppearanceStyler(apps, styler_size, extrapolate=keys.extrapolate, ease=keys.ease)
    t0 = time.perf_counter()
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)

    items: queue.Queue = queue.Queue()
    stop = threading.Event()
    jid = f"{id(job)}-{t0}"
    if lanes[1]:
        appearances = {float(k.time): k.appearance for k in keys if k.appearance} if apps else {}

        def listen(message) -> None:
            if message[0] == "dead" or (len(message) > 1 and message[1] == jid):
                items.put(("worker", message))

        worker.listener = listen
        extrapolate = keys.extrapolate if keys is not None else "hold"
        ease = bool(keys.ease) if keys is not None else False
        worker.send(("begin", jid, appearances, styler_size, extrapolate, ease))

    # -- generator thread: the model and the shot ------------------------------------------------
    cams: dict[float, object] = {}

    def produce() -> None:
        c0 = time.thread_time()
        try:
            draw = frame_drawer(seq, model, keys, work)
            seeds = {h for h, shown, run, _ in entries if run is not None and not shown}
            kept: dict[float, np.ndarray] = {}
            previous: dict[int, float] = {}
            by_lane = [[k for k, e in enumerate(entries) if e[3] == lane] for lane in (0, 1)]
            order = [k for pair in itertools.zip_longest(*by_lane) for k in pair if k is not None]
            for key in order:
                if stop.is_set() or job.cancelled:
                    return
                h, shown, run, lane = entries[key]
                drawing = kept.pop(h, None)
                if drawing is None:
                    drawing = draw(h)
                    if h in seeds:
                        kept[h] = drawing
                if key == 0:
                    stats["first_generate_cpu_s"] = time.thread_time() - c0
                lane_run = previous.get(lane)
                mv = None
                if apps and run is None and lane_run is not None:
                    mv = motion(seq, work, lane_run, h)
                previous[lane] = h
                for t in shown:
                    cams[t] = seq.frame(t).camera
                if lane == 0:
                    items.put(("frame", key, drawing, mv))
                else:
                    worker.send(("frame", jid, key, h, drawing, mv, run))
        except BaseException as exc:  # handed to the stroke thread, raised there
            items.put(("error", exc))
        finally:
            stats["generate_cpu_s"] = time.thread_time() - c0

    producer = threading.Thread(target=produce, name="linestyle generate", daemon=True)
    producer.start()

    # -- this thread: strokes, files, events -----------------------------------------------------
    all_strokes: dict[float, list] = {}
    c_strokes = 0.0
    left = len(entries)
    try:
        while left:
            job.check()
            try:
                item = items.get(timeout=0.05)
            except queue.Empty:
                continue
            if item[0] == "error":
                raise item[1]
            c1, t1 = time.thread_time(), time.perf_counter()
            if item[0] == "worker":
                message = item[1]
                if message[0] == "dead":
                    raise ls.LineStyleError(
                        "the linestyle stroke worker process stopped (see the system console); "
                        "render again"
                    )
                if message[0] == "error":
                    raise message[2]
                _, _, key, strokes, ink, cpu = message
                stats["worker_cpu_s"] += cpu
            else:
                _, key, drawing, mv = item
                h, _, run, _ = entries[key]
                ink = 1.0
                if styler is not None:
                    if run is not None and run > 0:
                        styler.restart(run)
                    strokes = styler.drawing(drawing, mv, float(h))
                    ink = styler.darkness
                else:
                    try:
                        strokes = vectorise(drawing)
                    except ls.DrawingError:  # a blank frame
                        strokes = []
            left -= 1
            h, shown, _, _ = entries[key]
            t2 = time.perf_counter()
            stats["strokes_s"] += t2 - t1
            for t in shown:
                job.check()  # a frame finished after Cancel is dropped
                t2 = time.perf_counter()
                if out_dir is not None:
                    frame = to_frame_pixels(strokes, work, image_size)
                    write_drawing(out_dir / frame_filename(t), rasterise(frame, image_size, ink))
                    if svg:
                        text = render_svg(frame, size=image_size)
                        with atomic_write(out_dir / frame_filename(t, ext="svg"), "w") as fh:
                            fh.write(text)
                stats["write_s"] += time.perf_counter() - t2
                stats["frames"] += 1
                if usd_curves:
                    all_strokes[float(t)] = strokes
                job.emit(("frame", float(t), strokes if vectors else None, cams[t], work))
                if stats["first_frame_s"] is None:
                    stats["first_frame_s"] = time.perf_counter() - t0
                    stats["first_strokes_cpu_s"] = c_strokes + time.thread_time() - c1
            c_strokes += time.thread_time() - c1
    finally:
        stop.set()
        if lanes[1]:
            worker.listener = None
            if left and worker.alive:
                try:
                    worker.send(("cancel", jid))
                except OSError:
                    pass
        producer.join()  # ends after at most the frame it is generating
        stats["strokes_cpu_s"] = c_strokes
    if usd_curves and out_dir is not None and all_strokes:
        from linestyle.usd.curves import write_curves

        ordered = sorted(all_strokes.items())
        path = write_curves(
            out_dir / "strokes.usda",
            ordered,
            size=work,
            camera=lambda t: seq.frame(t).camera,
            placement="camera",
            fps=float(getattr(seq, "fps", 24.0) or 24.0),
            up_axis=str(getattr(seq, "up_axis", "Z") or "Z"),
            shot=None,  # the shot lives in a temporary folder
        )
        stats["usd_curves"] = str(path)
    stats["total_s"] = time.perf_counter() - t0
    return stats
