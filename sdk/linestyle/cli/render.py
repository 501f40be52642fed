"""``linestyle render``: the whole shot, from keyframes to PNG frames and a preview."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import click

from ..errors import DrawingError, KeyframeError, OutputError
from . import (
    THREADS,
    camera_option,
    echo_result,
    frames_option,
    json_option,
    model_option,
    output_option,
    parse_size_option,
    progress,
    quiet,
    renderer_option,
    subdivide_option,
)

log = logging.getLogger(__name__)


def _parse_keyframe(text: str) -> tuple[float, Path]:
    if "=" not in text:
        raise click.BadParameter(f"{text!r} is not T=drawing.png", param_hint="--keyframe")
    t, path = text.split("=", 1)
    try:
        return float(t), Path(path)
    except ValueError:
        raise click.BadParameter(f"{t!r} is not a frame number", param_hint="--keyframe") from None


def embed_keyframe_drawings(seq, model, pairs, size, renderer, cache_dir: Path | None, report=None):
    """Embed each (time, drawing path) once; codes are cached by drawing content, frame, size and model.

    Returns :class:`linestyle.Keyframes`.
    """
    import json

    import numpy as np

    from ..imaging import atomic_write
    from ..keyframes import Keyframes
    from ..maps import MapMaker
    from ..render import content_hash, model_fingerprint
    from ..selection import bands_for

    keys = Keyframes()
    maker = None
    # keyframes are embedded as the model was trained: the drawing and the maps film-fitted into the
    # model's square (the same pixel density as the delivery's working frames, linestyle.delivery)
    work = tuple(model.size)
    for t, path in pairs:
        t = seq.check_time(t)
        if not Path(path).is_file():
            raise DrawingError(f"{path}: keyframe drawing not found (frame {t:g}); check the path")
        digest = content_hash(path)
        key = f"{digest[:16]}-{model_fingerprint(model)[:12]}-{t:g}-{size[0]}x{size[1]}"
        cached = cache_dir / f"{key}.npy" if cache_dir is not None else None
        cached_app = cache_dir / f"{key}.appearance.json" if cache_dir is not None else None
        maps = drawing = appearance = None
        if cached is not None and cached.is_file():
            z = np.load(cached)
        else:
            from ..imaging import read_drawing

            maker = maker or MapMaker(seq, work, renderer=renderer)
            maps = maker.maps(t)
            drawing = read_drawing(path, size=work)
            z, rep = model.embed(drawing, maps, **bands_for(model, seq, t, work, renderer))
            if report is not None:
                report(t, path, rep)
            if cached is not None:
                with atomic_write(cached) as f:
                    np.save(f, np.asarray(z, np.float32))
        # The stroke appearance: learned once per drawing content, kept beside the code.
        if cached_app is not None and cached_app.is_file():
            appearance = json.loads(cached_app.read_text())
        else:
            from ..embed import keyframe_appearance
            from ..imaging import read_drawing

            maker = maker or MapMaker(seq, work, renderer=renderer)
            maps = maps if maps is not None else maker.maps(t)
            drawing = drawing if drawing is not None else read_drawing(path, size=work)
            app = keyframe_appearance(
                model, drawing, maps, z, **bands_for(model, seq, t, work, renderer)
            )
            appearance = app.to_dict()
            log.info("%s: stroke appearance %s", path, app.summary())
            if report is not None and app.unpaired_ink >= 0.05:
                click.echo(
                    f"{path}: {app.unpaired_ink:.0%} of the ink has no generated line to follow "
                    "(hatching, free arcs); it is not carried to other frames",
                    err=True,
                )
            if cached_app is not None:
                with atomic_write(cached_app, "w") as f:
                    f.write(json.dumps(appearance))
        keys.add(
            t,
            np.asarray(z, np.float32),
            drawing=str(path),
            drawing_hash=digest,
            appearance=appearance,
            model_fingerprint=model_fingerprint(model),
        )
    return keys


@click.command("render")
@click.argument("stage", type=click.Path(path_type=Path))
@output_option("Output folder for the frames.", "out")
@model_option
@camera_option
@subdivide_option
@click.option("--size", default=None, metavar="N|WxH", help="Output size (default: the model's).")
@frames_option
@click.option(
    "--step",
    default=1,
    show_default=True,
    type=click.IntRange(1, 8),
    help="Render on twos (2) or threes (3): each drawing is held that many frames.",
)
@click.option(
    "--keyframe",
    "keyframes",
    multiple=True,
    metavar="T=DRAWING",
    help="A keyframe drawing at frame T (repeatable). Default: the shot's sidecar keyframes.",
)
@click.option(
    "--style",
    default=None,
    metavar="PRESET",
    help="A style preset of the bundle (e.g. sc2-rv1-ar0) when there are no keyframes.",
)
@click.option(
    "--preview",
    default=None,
    type=click.Path(path_type=Path),
    help="Also write a preview animation (.gif or .mp4).",
)
@click.option("--resume", is_flag=True, help="Skip frames whose PNG already exists.")
@click.option("--transparent", is_flag=True, help="Black ink on a transparent background.")
@renderer_option
@click.option("--threads", default=0, type=THREADS, help="ONNX Runtime threads (0: all cores).")
@click.option(
    "--batch",
    default=8,
    show_default=True,
    type=click.IntRange(1, 64),
    help="Frames per generator call.",
)
@click.option(
    "--stroke-style",
    default=None,
    metavar="STYLE",
    help="How strokes look: 'keyframe' redraws every frame's strokes in the width, taper, dashes "
    "and wobble learned from the keyframe drawings (when they have one); 'as-generated' keeps "
    "the model's drawing; or a named stroke style (generic, jaggy, brushy). Default: the "
    "shot's sidecar setting, else keyframe.",
)
@click.option("--svg", is_flag=True, help="Also write each frame's strokes as frame.NNNN.svg.")
@click.option(
    "--usd-curves",
    default=None,
    type=click.Path(dir_okay=False, path_type=Path),
    help="Also write the strokes of every frame as time-sampled USD BasisCurves (.usda).",
)
@click.option("--boil", is_flag=True, help="Stroke styles: no stroke identity across frames.")
@click.option(
    "--stroke-reset",
    default=48,
    show_default=True,
    type=click.IntRange(0, None),
    metavar="N",
    help="Stroke styles: stroke identity restarts at keyframes and every N drawn frames (0: only "
    "at keyframes); a farm chunk replays at most N-1 frames before its first to match one run.",
)
@json_option
@click.option(
    "--line-sets",
    "line_sets",
    is_flag=True,
    help="Draw each line set of the sidecar in its own keyframes' style, with the rest of the "
    "scene occluding it: the composite plus a PNG layer per set (OUT/<set>/), SVG groups and USD "
    "curve scopes.",
)
def render_command(
    stage,
    out,
    model_path,
    camera,
    size,
    frames,
    step,
    keyframes,
    style,
    preview,
    resume,
    transparent,
    renderer,
    threads,
    batch,
    stroke_style=None,
    svg=False,
    usd_curves=None,
    boil=False,
    stroke_reset=48,
    as_json=False,
    line_sets=False,
    subdivide="auto",
):
    """Render every frame of STAGE in the style of its keyframes.

    Keyframes come from --keyframe, else from the shot's sidecar layer (`linestyle keyframes add`),
    else the bundle's default style. Frames are named by time code (frame.0001.png) and written
    atomically; --frames chunks with --resume are safe to run as many farm tasks at once and give the
    same bytes as one run.

    \b
    Examples:
      linestyle render examples/shots/cesiumman_walk_skel.usdc -o out/walk --preview out/walk.gif
      linestyle render shot.usd -o out/ --keyframe 12=key12.png --keyframe 40=key40.png --step 2
      linestyle render shot.usd -o out/ --frames 1:24 --resume      # one farm chunk
      linestyle render shot.usd -o out/ --stroke-style brushy --svg --usd-curves out/lines.usda
      linestyle render shot.usd -o out/ --line-sets --svg     # a layer per line set
    """
    from ..imaging import write_drawing
    from ..manifest import check_manifest, keyframes_digest, versions, write_manifest
    from ..raster import Rasterizer
    from ..render import (
        RenderStats,
        frame_filename,
        hold_times,
        model_fingerprint,
        render,
        resolve_keyframes,
    )
    from ..stage import open_stage
    from ._settings import apply_interpolation, shot_settings

    # Precedence flag > sidecar > stage/bundle default (cli/_settings.py).
    chosen = shot_settings(
        stage,
        model=model_path,
        camera=camera,
        size=parse_size_option(size) if size else None,
        stroke_style=stroke_style,
    )
    stroke_style = chosen.stroke_style or "keyframe"
    # The camera order (--camera > sidecar > render settings > only camera) is the stage's own.
    seq = open_stage(stage, camera=camera, subdivide=subdivide)
    model = chosen.load_model(threads=threads or None)
    size = tuple(chosen.size) if chosen.size else tuple(model.size)
    times = seq.select(frames)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".linestyle-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(
            f"{out}: cannot write frames here ({exc.strerror}); choose -o elsewhere"
        ) from None
    pairs = [_parse_keyframe(k) for k in keyframes]
    seen: dict[float, Path] = {}
    for t, drawing_path in pairs:
        code = seq.check_time(t)
        if code in seen:
            raise KeyframeError(
                f"--keyframe: frame {code:g} is given twice ({seen[code]} and {drawing_path}); "
                "give one drawing per frame"
            )
        seen[code] = drawing_path
    # One concrete backend for the whole render, the same on every host (never chosen by DISPLAY),
    # and recorded in the manifest.
    with Rasterizer(size, renderer) as probe_raster:
        backend = probe_raster.backend
    if line_sets:
        from ..errors import ConfigError
        from ..linesets import LineSets

        if pairs:
            raise ConfigError(
                "--keyframe cannot be combined with --line-sets: add each set's keyframes with "
                "`linestyle keyframes add STAGE --frame T --drawing D.png --line-set NAME`"
            )
        sets = LineSets.of_shot(stage)
        if not sets:
            raise ConfigError(
                f"{stage}: no line sets in the sidecar; define them with `linestyle keyframes "
                "line-set STAGE NAME /Root/Prim`"
            )
        _render_line_sets(
            seq,
            model,
            sets,
            out,
            size,
            times,
            step,
            style,
            resume,
            backend,
            batch,
            stroke_style,
            svg,
            usd_curves,
            boil,
            preview,
            as_json,
            transparent,
            stroke_reset,
        )
        return
    keys = None
    if pairs:

        def report(t, path, rep):
            if not quiet():
                loss = getattr(rep, "final_loss", None)
                click.echo(
                    f"embedded {path} at frame {t:g}"
                    + (f" (loss {loss:.4g})" if loss is not None else ""),
                    err=True,
                )

        keys = embed_keyframe_drawings(
            seq, model, pairs, size, backend, out / ".linestyle-cache", report
        )
        apply_interpolation(keys, chosen)
    if seq.camera_path is None:
        log.info("%s: no camera in the stage; using an automatic camera", stage)
    resolved_keys = resolve_keyframes(seq, model, keys, style)
    # --stroke-style keyframe (the default): the keyframes' learned appearance, when they have one.
    appearances = {}
    if stroke_style == "keyframe":
        from ..strokes.appearance import appearances_of

        appearances = appearances_of(resolved_keys)
        if not appearances:
            log.info("no keyframe has a stroke appearance; strokes are drawn as generated")
    if stroke_style == "as-generated" or (stroke_style == "keyframe" and not appearances):
        stroke_style = None
    settings = {
        "model": model_fingerprint(model),
        "keyframes": keyframes_digest(resolved_keys),
        "style": style,
        "stroke_style": stroke_style,
        "svg": bool(svg),
        "boil": bool(boil) if (stroke_style or svg or usd_curves) else None,
        "stroke_reset": int(stroke_reset) if (stroke_style or svg or usd_curves) else None,
        "size": list(size),
        "step": int(step),
        "camera": seq.camera_path,
        "transparent": bool(transparent),
        "renderer": backend,
        "versions": versions(),
    }
    changed = check_manifest(out, settings, resume)
    if changed:
        log.warning(
            "%s: re-rendering with changed settings (%s); frames outside --frames keep the old "
            "ones",
            out,
            ", ".join(changed),
        )
        import shutil

        shutil.rmtree(out / ".linestyle-cache" / "strokes", ignore_errors=True)
    write_manifest(out, settings)

    todo = times
    if resume:
        done, damaged, stale = finished_frames(out, times, size)
        todo = [t for t in times if t not in done]
        if not quiet() and (done or damaged or stale):
            click.echo(
                f"resume: {len(done)} of {len(times)} frames already written"
                + (f"; re-rendering {len(damaged)} unreadable or truncated "
                   f"({', '.join(p.name for p in damaged[:3])}{' …' if len(damaged) > 3 else ''})"
                   if damaged else "")
                + (f"; removed {len(stale)} stale temporary file(s)" if stale else ""),
                err=True,
            )  # fmt: skip
    stats = RenderStats()
    start = time.perf_counter()
    written = []
    replayed = 0
    if todo:
        holds = hold_times(seq, todo, step)
        needed = sorted(set(holds.values()))
        strokes_on = bool(stroke_style or svg or usd_curves)
        anchors = None
        if strokes_on:
            # Chunk-safe stroke identity: replay from the segment's anchor (strokes/coherence.py).
            from ..strokes.coherence import anchor_times, replay_times

            grid = sorted(set(hold_times(seq, seq.time_codes, step).values()))
            anchors = anchor_times(grid, resolved_keys.times if not boil else (), stroke_reset)
            needed = replay_times(needed, grid, anchors)
        frames_iter = render(
            seq,
            model,
            resolved_keys,
            size=size,
            times=needed,
            renderer=backend,
            batch=batch,
            style=style,
            stats=stats,
        )
        strokes_out = None
        if strokes_on:
            from ..strokes.pipeline import RenderStrokes

            strokes_out = RenderStrokes(
                seq,
                size,
                stroke_style,
                out if svg else None,
                usd_curves,
                boil,
                backend,
                holds,
                anchors=anchors,
                store_dir=out / ".linestyle-cache" / "strokes" if usd_curves else None,
                appearances=appearances,
                keyframes=resolved_keys,
            )
            frames_iter = strokes_out.wrap(frames_iter)
        with progress(length=len(todo), label="rendering") as bar:
            for t, drawing in frames_iter:
                for u in (u for u in todo if holds[u] == t):
                    path = out / frame_filename(u)
                    write_drawing(path, drawing, transparent=transparent)
                    written.append(path)
                    bar.update(1)
        if strokes_out is not None:
            strokes_out.finish(todo)
            replayed = len(strokes_out.replayed)
    elapsed = time.perf_counter() - start
    if preview is not None:
        from ..imaging import read_drawing

        _write_preview(
            preview, [read_drawing(out / frame_filename(t)) for t in times], seq.fps, step
        )
    fps = len(written) / elapsed if elapsed > 0 and written else 0.0
    echo_result(
        f"wrote {len(written)} frames to {out} ({fps:.1f} frames/s)"
        + (f"; preview {preview}" if preview else ""),
        {
            "output": str(out),
            "frames": [str(p) for p in written],
            "skipped": len(times) - len(todo),
            "replayed": replayed,
            "seconds": round(elapsed, 3),
            "preview": str(preview) if preview else None,
            "usd_curves": str(usd_curves) if usd_curves else None,
            "settings": settings,
            "stats": stats.as_dict(),
        },
        as_json,
    )


def _render_line_sets(
    seq,
    model,
    sets,
    out,
    size,
    times,
    step,
    style,
    resume,
    renderer,
    batch,
    stroke_style,
    svg,
    usd_curves,
    boil,
    preview,
    as_json=False,
    transparent=False,
    stroke_reset=48,
):
    """``render --line-sets``: composite + a layer per set, per frame (see linestyle.linesets_io)."""
    from ..errors import ConfigError
    from ..imaging import read_drawing
    from ..linesets import render_line_sets
    from ..linesets_io import LineSetStrokes, layer_path, write_frame_layers
    from ..manifest import check_manifest, keyframes_digest, versions, write_manifest
    from ..render import RenderStats, frame_filename, hold_times, model_fingerprint
    from ..usd import load_keyframes

    if transparent:
        raise ConfigError(
            "--transparent with --line-sets: the layers OUT/<set>/ are already transparent PNGs"
        )
    from ..keyframes import Keyframes
    from ..linesets import display_name, set_keyframes
    from ..render import preset_code

    names = sets.assign(seq).names
    stored = load_keyframes(seq.path)
    if stored is not None and len(stored):
        from ..render import refresh_keyframes

        stored = refresh_keyframes(seq, model, stored, size, renderer)
    fallback = Keyframes({float(seq.time_codes[0]): preset_code(model, style)})
    per_set = {
        display_name(k): v
        for k, v in set_keyframes(stored, sets, fallback, str(seq.path), quiet=True).items()
    }
    if stroke_style == "keyframe":
        from ..strokes.appearance import appearances_of

        if not any(appearances_of(k) for k in per_set.values()):
            log.info("no keyframe has a stroke appearance; strokes are drawn as generated")
            stroke_style = None
    if stroke_style == "as-generated":
        stroke_style = None
    settings = {
        "model": model_fingerprint(model),
        "keyframes": keyframes_digest(stored) if stored is not None and len(stored) else None,
        "keyframe_sets": [k.line_set for k in stored] if stored is not None else [],
        "line_sets": sets.to_dict(),
        "style": style,
        "stroke_style": stroke_style,
        "svg": bool(svg),
        "boil": bool(boil) if (stroke_style or svg or usd_curves) else None,
        "stroke_reset": int(stroke_reset) if (stroke_style or svg or usd_curves) else None,
        "size": list(size),
        "step": int(step),
        "camera": seq.camera_path,
        "renderer": renderer,
        "versions": versions(),
    }
    changed = check_manifest(out, settings, resume)
    if changed:
        log.warning("%s: re-rendering with changed settings (%s)", out, ", ".join(changed))
        import shutil

        shutil.rmtree(out / ".linestyle-cache" / "strokes", ignore_errors=True)
    write_manifest(out, settings)
    stats = RenderStats()
    todo = times
    if resume:
        todo = [
            t
            for t in times
            if not (
                (out / frame_filename(t)).is_file()
                and all(layer_path(out, n, t).is_file() for n in names)
            )
        ]
        skipped = len(times) - len(todo)
        if skipped and not quiet():
            click.echo(f"resume: {skipped} of {len(times)} frames already written", err=True)
    start = time.perf_counter()
    written = 0
    replayed = 0
    if todo:
        holds = hold_times(seq, todo, step)
        needed = sorted(set(holds.values()))
        vector = None
        if stroke_style or svg or usd_curves:
            # Chunk-safe stroke identity per set: each set's tracking restarts at its own anchors
            # (its keyframes, every --stroke-reset drawn frames); a chunk replays from the earliest
            # segment anchor of any set (strokes/coherence.py), so it equals one run.
            from ..strokes.coherence import anchor_times, replay_times

            grid = sorted(set(hold_times(seq, seq.time_codes, step).values()))
            anchors = {
                n: anchor_times(grid, per_set[n].times if not boil else (), stroke_reset)
                for n in names
            }
            needed = sorted({t for n in names for t in replay_times(needed, grid, anchors[n])})
            vector = LineSetStrokes(
                seq,
                size,
                names,
                stroke_style,
                out if svg else None,
                usd_curves,
                boil,
                renderer,
                holds,
                keyframes=per_set,
                anchors=anchors,
                store_dir=out / ".linestyle-cache" / "strokes" if usd_curves else None,
            )
        frames_iter = render_line_sets(
            seq,
            model,
            sets,
            size=size,
            times=needed,
            renderer=renderer,
            batch=batch,
            style=style,
            stats=stats,
        )
        with progress(length=len(todo), label="rendering line sets") as bar:
            for frame in frames_iter:
                if vector is not None:
                    frame = vector.frame(frame)
                for u in (u for u in todo if holds[u] == frame.time):
                    write_frame_layers(out, u, frame.composite, frame.layers, frame.order)
                    written += 1
                    bar.update(1)
        if vector is not None:
            vector.finish(todo)
            replayed = len(vector.replayed)
    elapsed = time.perf_counter() - start
    if preview is not None:
        _write_preview(
            preview, [read_drawing(out / frame_filename(t)) for t in times], seq.fps, step
        )
    fps = written / elapsed if elapsed > 0 and written else 0.0
    echo_result(
        f"wrote {written} frames with {len(names)} line-set layers ({', '.join(names)}) to "
        f"{out} ({fps:.1f} frames/s)",
        {
            "output": str(out),
            "frames": written,
            "line_sets": names,
            "skipped": len(times) - len(todo),
            "replayed": replayed,
            "seconds": round(elapsed, 3),
            "usd_curves": str(usd_curves) if usd_curves else None,
            "settings": settings,
            "stats": stats.as_dict(),
        },
        as_json,
    )


def finished_frames(out: Path, times, size: tuple[int, int]):
    """What ``--resume`` may keep: (time codes whose frame decodes completely at ``size``, frame
    files that do not and will be re-rendered, stale temporary files that were removed).

    A frame counts as finished only when it is a PNG of the expected size that decodes to the
    last row (a 0-byte or truncated file from a killed run, or another size, is re-rendered).
    Temporary files of interrupted atomic writes of these frames (``.<frame>.*.tmp``) are deleted.
    """
    import contextlib
    import warnings

    from PIL import Image

    from ..render import frame_filename

    stale = []
    done, damaged = set(), []
    for t in times:
        path = out / frame_filename(t)
        # Only this run's frames: a farm chunk running beside it owns its own temporary files.
        for tmp in sorted(out.glob(f".{path.name}.*.tmp")):
            with contextlib.suppress(OSError):
                tmp.unlink()
                stale.append(tmp)
        if not path.is_file():
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                with Image.open(path) as img:
                    ok = img.format == "PNG" and tuple(img.size) == tuple(size)
                    if ok:
                        img.load()
        except Exception:  # Pillow's truncated / corrupt file errors are several types
            ok = False
        if ok:
            done.add(t)
        else:
            damaged.append(path)
    return done, damaged, stale


def _write_preview(path: Path, drawings, fps: float, step: int = 1) -> None:
    """A GIF (or MP4 when imageio's ffmpeg plugin is installed) of the frames, atomically."""
    import imageio.v3 as iio
    import numpy as np

    from ..imaging import atomic_write, to_uint8

    frames = [to_uint8(1.0 - np.clip(d, 0, 1)) for d in drawings]
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise OutputError(f"{path}: the preview must be a .gif or .mp4 file")
    with atomic_write(path) as f:
        if suffix == ".gif":
            iio.imwrite(f, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
        else:
            try:
                iio.imwrite(f, np.stack(frames), extension=".mp4", fps=fps)
            except Exception as exc:  # imageio-ffmpeg missing
                raise OutputError(
                    f"{path}: cannot write MP4 ({exc}); install imageio-ffmpeg or use .gif"
                ) from None


command = render_command
