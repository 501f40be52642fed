"""Operators. Every failure reaches the artist as one Blender report line that says what to do."""

from __future__ import annotations

import logging
import re
import shutil
import time
from pathlib import Path

import bpy

from . import engine, gp, jobs, prefs, workers
from .host import HostError, sdk
from .shot import ADDON_TAG, SESSION

log = logging.getLogger(__name__)

SKETCH = "LineStyle Sketch"
RESULT = "LineStyle Result"
SKETCH_LAYER = "Keyframes"
RESULT_LAYER = "Lines"

last_render_stats: dict = {}


# ---- errors → reports ----------------------------------------------------------------------------
def error_line(exc: BaseException) -> str:
    """One line for a report: the SDK's own message for user errors, else the type and message."""
    try:
        from linestyle import LineStyleError
    except ImportError:  # the SDK itself is missing
        LineStyleError = ()  # noqa: N806
    if isinstance(exc, (HostError, *((LineStyleError,) if LineStyleError else ()))):
        text = str(exc)
    else:
        log.error("linestyle failed", exc_info=exc)
        text = f"linestyle failed: {type(exc).__name__}: {exc} (details in the system console)"
    return " ".join(text.split())


def report_later(level: str, message: str) -> None:
    """A report from a timer (no operator running): through the internal report operator."""
    try:
        bpy.ops.linestyle.report(level=level, message=message)
    except Exception:  # reports must never raise
        print(f"linestyle {level}: {message}")


def _settings(context):
    return context.scene.linestyle


def _distance(scene) -> float:
    """Plane distance of the add-on's Grease Pencil strokes in front of the camera."""
    cam = scene.camera
    return max(2.0 * float(cam.data.clip_start), 1e-3) if cam else 0.2


def _frame_size(scene) -> tuple[float, float]:
    """The Blender frame's shape (its aspect, with the pixel aspect)."""
    r = scene.render
    return (r.resolution_x * r.pixel_aspect_x, r.resolution_y * r.pixel_aspect_y)


def _image_size(scene) -> tuple[int, int]:
    """The scene's render size in pixels (resolution × percentage)."""
    r = scene.render
    pct = r.resolution_percentage / 100.0
    return (max(16, round(r.resolution_x * pct)), max(16, round(r.resolution_y * pct)))


def _shot_and_model(scene, render: bool = False, worker=None):
    """The shot and the model; for ``render`` the model with the rendering thread count (the
    cores beside the stroke thread and the ``worker`` process, :meth:`Session.render_model_for`)."""
    p = prefs.get()
    sdk()
    seq = SESSION.shot_for(scene)
    if render:
        beside = 1 + (worker is not None)
        return seq, SESSION.render_model_for(p.model_path, p.threads, beside)
    model = SESSION.model_for(p.model_path, p.threads)
    return seq, model


def _tag_redraw() -> None:
    wm = bpy.context.window_manager
    for window in getattr(wm, "windows", ()):
        for area in window.screen.areas:
            if area.type in ("PROPERTIES", "VIEW_3D", "DOPESHEET_EDITOR"):
                area.tag_redraw()


def _sketch(scene):
    return next(
        (o for o in scene.objects if o.get(ADDON_TAG) == "sketch" and o.type == "GREASEPENCIL"),
        None,
    )


class _Base:
    """Runs ``run(context)`` and turns any error into one report line."""

    def execute(self, context):
        try:
            return self.run(context) or {"FINISHED"}
        except Exception as exc:
            message = error_line(exc)
            self.report({"ERROR"}, message)
            _settings(context).status = message
            return {"CANCELLED"}


# ---- shot ---------------------------------------------------------------------------------------
class LINESTYLE_OT_export_shot(_Base, bpy.types.Operator):
    """Export the scene to USD for linestyle (only when it changed since the last export)"""

    bl_idname = "linestyle.export_shot"
    bl_label = "Export Shot"
    force: bpy.props.BoolProperty(
        name="Force", description="Export even if unchanged", default=False
    )

    def run(self, context):
        if jobs.is_running():
            raise HostError("linestyle is busy; wait for it or press Cancel")
        sdk()
        before = SESSION.exports
        SESSION.shot_for(context.scene, force=self.force)
        s = _settings(context)
        if SESSION.exports > before:
            s.status = f"exported {len(SESSION.seq)} frames in {SESSION.export_seconds:.2f} s"
        else:
            s.status = "shot unchanged since the last export"
        self.report({"INFO"}, s.status)


# ---- sketch and keyframes -----------------------------------------------------------------------
class LINESTYLE_OT_sketch(_Base, bpy.types.Operator):
    """Make (or select) the Grease Pencil sketch object under the camera, with a drawing at this frame,
    to draw a style keyframe over the camera view"""

    bl_idname = "linestyle.sketch"
    bl_label = "Draw Keyframe"

    def run(self, context):
        scene = context.scene
        if scene.camera is None:
            raise HostError("the scene has no camera; add one and make it the scene camera")
        ob = gp.camera_child(scene, SKETCH, "sketch")
        layer = ob.data.layers.get(SKETCH_LAYER) or ob.data.layers.new(SKETCH_LAYER)
        frame = scene.frame_current
        if not any(f.frame_number == frame for f in layer.frames):
            layer.frames.new(frame)
        ob.data.layers.active = layer
        for other in context.view_layer.objects.selected:
            other.select_set(False)
        context.view_layer.objects.active = ob
        ob.select_set(True)
        if not bpy.app.background and context.area is not None:
            try:
                bpy.ops.object.mode_set(mode="PAINT_GREASE_PENCIL")
            except RuntimeError:
                pass
            if context.area.type == "VIEW_3D":
                context.area.spaces.active.region_3d.view_perspective = "CAMERA"
        _settings(context).status = f"draw the keyframe at frame {frame}, then press Add Keyframe"


class LINESTYLE_OT_npr_preview(_Base, bpy.types.Operator):
    """Put the project's NPR lines of this frame into the sketch, as a starting drawing"""

    bl_idname = "linestyle.npr_preview"
    bl_label = "NPR Preview"

    def run(self, context):
        scene = context.scene
        s = _settings(context)
        if jobs.is_running():
            raise HostError("linestyle is busy; wait for it or press Cancel")
        seq, model = _shot_and_model(scene)
        frame = scene.frame_current
        strokes = engine.npr_strokes(seq, frame, model.size, s.npr_families(), s.npr_level)
        ob = gp.camera_child(scene, SKETCH, "sketch")
        drawing = gp.fresh_drawing(ob, SKETCH_LAYER, frame)
        n = gp.write_strokes(
            drawing, strokes, seq.frame(frame).camera, model.size, _distance(scene)
        )
        s.status = f"NPR preview: {len(strokes)} strokes ({n} points) at frame {frame}"
        self.report({"INFO"}, s.status)


class LINESTYLE_OT_add_keyframe(_Base, bpy.types.Operator):
    """Embed the sketch drawn at this frame as a style keyframe (in the background)"""

    bl_idname = "linestyle.add_keyframe"
    bl_label = "Add Keyframe"
    render_after: bpy.props.BoolProperty(
        name="Render after",
        description="Render the shot once the keyframe is embedded",
        default=False,
    )

    def run(self, context):
        scene = context.scene
        s = _settings(context)
        if jobs.is_running():
            raise HostError("linestyle is busy; wait for it or press Cancel")
        ob = _sketch(scene)
        frame = scene.frame_current
        if ob is None:
            raise HostError("no sketch yet: press Draw Keyframe and draw over the camera view")
        seq, model = _shot_and_model(scene)
        ls = sdk()
        cam = seq.frame(frame).camera
        strokes = gp.sketch_strokes(
            ob, frame, cam, model.size, scene.camera.matrix_world, ls.strokes.Stroke
        )
        if not strokes:
            have = ", ".join(map(str, gp.sketch_frames(ob))) or "none"
            raise ls.DrawingError(
                f"frame {frame}: the sketch has no strokes here (sketch frames: {have}); draw at "
                "this frame or jump to a sketch frame"
            )
        p = prefs.get()
        result = {}
        render_after = bool(self.render_after)  # the operator is gone when the job ends

        def work(job):
            job.check()
            code, report, _ = engine.embed_keyframe(
                seq, model, frame, strokes, p.embed_steps, p.embed_seconds
            )
            result["seconds"] = report.seconds
            job.check()
            appearance = engine.learn_appearance(seq, model, frame, strokes, code)
            job.emit(("keyframe", float(frame), code, report.as_dict(), strokes, appearance))

        def apply(event):
            _, t, code, report, strokes_, appearance = event
            store_keyframe(scene, t, code, report, strokes_, model, appearance)

        def done(job):
            if job.error is not None:
                s.status = error_line(job.error)
                report_later("ERROR", s.status)
                return
            s.status = f"keyframe at frame {frame} embedded in {result.get('seconds', 0):.1f} s"
            report_later("INFO", s.status)
            if render_after:
                bpy.ops.linestyle.render()

        s.status = f"embedding the keyframe at frame {frame} …"
        jobs.Job("embedding", work, apply, done, total=1).start()
        return {"FINISHED"}


def store_keyframe(scene, t, code, report, strokes, model, appearance=None) -> int:
    """Add (or replace) the keyframe at ``t`` in the scene; return its index."""
    from linestyle.render import model_fingerprint

    s = scene.linestyle
    index = next((i for i, k in enumerate(s.keyframes) if abs(k.frame - t) < 1e-6), None)
    if index is None:
        item = s.keyframes.add()
        index = len(s.keyframes) - 1
    else:
        item = s.keyframes[index]
    item.frame = float(t)
    item.code = code
    import json

    item.report_json = json.dumps(report, default=float)
    item.set_strokes(strokes, model.size)
    item.model_fingerprint = model_fingerprint(model)
    item.appearance_json = json.dumps(appearance) if appearance else ""
    # Keep the list ordered by frame.
    order = sorted(range(len(s.keyframes)), key=lambda i: s.keyframes[i].frame)
    for target, source in enumerate(order):
        current = [k.frame for k in s.keyframes].index(s.keyframes[source].frame)
        if current != target:
            s.keyframes.move(current, target)
    index = [k.frame for k in s.keyframes].index(float(t))
    s.active_keyframe = index
    _tag_redraw()
    return index


class LINESTYLE_OT_keyframe_jump(_Base, bpy.types.Operator):
    """Go to the frame of this keyframe"""

    bl_idname = "linestyle.keyframe_jump"
    bl_label = "Jump to Keyframe"
    index: bpy.props.IntProperty(name="Index", default=-1)

    def run(self, context):
        s = _settings(context)
        i = self.index if self.index >= 0 else s.active_keyframe
        if not 0 <= i < len(s.keyframes):
            raise HostError(f"no keyframe number {i + 1}; there are {len(s.keyframes)}")
        context.scene.frame_set(int(round(s.keyframes[i].frame)))
        s.active_keyframe = i


class LINESTYLE_OT_keyframe_delete(_Base, bpy.types.Operator):
    """Delete this style keyframe"""

    bl_idname = "linestyle.keyframe_delete"
    bl_label = "Delete Keyframe"
    index: bpy.props.IntProperty(name="Index", default=-1)

    def run(self, context):
        s = _settings(context)
        i = self.index if self.index >= 0 else s.active_keyframe
        if not 0 <= i < len(s.keyframes):
            raise HostError(f"no keyframe number {i + 1}; there are {len(s.keyframes)}")
        frame = s.keyframes[i].frame
        s.keyframes.remove(i)
        s.active_keyframe = min(s.active_keyframe, max(len(s.keyframes) - 1, 0))
        s.status = f"deleted the keyframe at frame {frame:g}"


def _abs_dir(path: str, fallback: str) -> Path:
    if not path or (path.startswith("//") and not bpy.data.filepath):
        return SESSION.ensure_folder() / fallback
    return Path(bpy.path.abspath(path))


class LINESTYLE_OT_write_sidecar(_Base, bpy.types.Operator):
    """Write the shot, its sidecar layer (keyframes and settings) and the keyframe drawings to the
    sidecar folder, for `linestyle render` or a render farm"""

    bl_idname = "linestyle.write_sidecar"
    bl_label = "Write Sidecar"

    def run(self, context):
        scene = context.scene
        s = _settings(context)
        if jobs.is_running():
            raise HostError("linestyle is busy; wait for it or press Cancel")
        seq, model = _shot_and_model(scene)
        ls = sdk()
        from linestyle.imaging import write_drawing
        from linestyle.render import frame_filename
        from linestyle.strokes import rasterise
        from linestyle.usd import save_keyframes

        folder = _abs_dir(s.sidecar_dir, "sidecar")
        folder.mkdir(parents=True, exist_ok=True)
        src = Path(SESSION.shot).parent
        for name in ("scene.usdc", "shot.usda"):
            tmp = folder / f".{name}.tmp"
            shutil.copyfile(src / name, tmp)
            tmp.replace(folder / name)
        keys = engine.keyframes_from(s)
        stored = ls.Keyframes(extrapolate=keys.extrapolate, ease=keys.ease)
        for k in s.keyframes:
            drawing = folder / "drawings" / frame_filename(k.frame, prefix="key")
            write_drawing(
                drawing,
                rasterise(k.strokes(ls.strokes.Stroke), (k.drawing_width, k.drawing_height)),
            )
            stored.add(
                k.frame,
                k.code,
                drawing=str(drawing),
                drawing_hash=ls.keyframes.file_sha256(drawing),
                report=k.report or None,
                appearance=k.appearance,
            )
        path = save_keyframes(
            folder / "shot.usda",
            stored,
            model=prefs.get().model_path or None,
            size=tuple(model.size),
            camera=SESSION.camera,
            z_dim=model.z_dim,
        )
        s.status = f"wrote {path} ({len(stored)} keyframes)"
        self.report({"INFO"}, s.status)


# ---- render -------------------------------------------------------------------------------------
class LINESTYLE_OT_render(_Base, bpy.types.Operator):
    """Draw every frame of the shot in the keyframes' style (in the background; Cancel stops it)"""

    bl_idname = "linestyle.render"
    bl_label = "Render Lines"
    frames: bpy.props.StringProperty(
        name="Frames",
        description="Frames to render, e.g. '1,7,13' or '10-20' (empty: the preview range when it is "
        "on, else the scene range)",
        default="",
    )

    def _times(self, scene, seq) -> list[float]:
        ls = sdk()
        have = set(seq.time_codes)
        if self.frames.strip():
            out = []
            for part in self.frames.replace(" ", "").split(","):
                m = re.fullmatch(r"(-?\d+)(?:-(-?\d+))?", part)
                if m is None:
                    raise ls.ConfigError(
                        f"frames {self.frames!r}: use frame numbers like '1,7,13' or '10-20'"
                    )
                a, b = int(m.group(1)), int(m.group(2) or m.group(1))
                out += list(range(a, b + 1))
        elif scene.use_preview_range:
            out = list(range(scene.frame_preview_start, scene.frame_preview_end + 1))
        else:
            return list(seq.time_codes)
        missing = [f for f in out if float(f) not in have]
        if missing:
            raise ls.ConfigError(
                f"frames {missing[:5]} are outside the shot ({seq.time_codes[0]:g}-"
                f"{seq.time_codes[-1]:g}); pick frames in the scene's frame range"
            )
        return sorted({float(f) for f in out})

    def run(self, context):
        scene = context.scene
        s = _settings(context)
        if jobs.is_running():
            raise HostError("linestyle is busy; wait for it or press Cancel")
        worker = workers.get() if prefs.get().stroke_worker else None
        seq, model = _shot_and_model(scene, render=True, worker=worker)
        keys = engine.keyframes_from(s)
        if len(keys):
            keys.check_z_dim(model.z_dim, "the keyframes (embedded with another model)")
            keys.check_shot(seq)
        out_dir = (
            _abs_dir(s.output_dir, "render")
            if (s.write_images or s.write_svg or s.write_usd_curves)
            else None
        )
        times = self._times(scene, seq)
        frame_size = _frame_size(scene)
        distance = _distance(scene)
        result_ob = gp.camera_child(scene, RESULT, "result") if s.write_gp else None
        if result_ob is not None:
            layer = result_ob.data.layers.get(RESULT_LAYER) or result_ob.data.layers.new(
                RESULT_LAYER
            )
            for f in [f.frame_number for f in layer.frames if float(f.frame_number) in times]:
                layer.frames.remove(f)
        first = float(scene.frame_current)
        total = len(times)
        opts = dict(
            svg=s.write_svg,
            vectors=s.write_gp,
            step=s.step,
            usd_curves=s.write_usd_curves,
            appearance=s.use_appearance,
            times=times,
            image_size=_image_size(scene),
        )
        started = time.perf_counter()

        def work(job):
            job.stats = engine.render_frames(
                job,
                seq,
                model,
                keys if len(keys) else None,
                first,
                out_dir,
                frame_size,
                worker=worker,
                **opts,
            )

        def apply(event):
            _, t, strokes, cam, work = event
            if result_ob is not None and strokes is not None:
                drawing = gp.fresh_drawing(result_ob, RESULT_LAYER, int(round(t)))
                gp.write_strokes(drawing, strokes, cam, work, distance)
            job.count += 1
            s.progress = 100.0 * job.count / max(total, 1)
            s.status = f"rendering: {job.count}/{total} frames"
            _tag_redraw()

        def done(job):
            last_render_stats.clear()
            last_render_stats.update(getattr(job, "stats", {}) or {})
            last_render_stats["wall_s"] = time.perf_counter() - started
            last_render_stats["frames_applied"] = job.count
            if job.error is not None:
                s.status = error_line(job.error)
                report_later("ERROR", s.status)
            elif job.cancelled:
                s.status = f"cancelled after {job.count}/{total} frames"
                report_later("WARNING", s.status)
            else:
                where = f" → {out_dir}" if out_dir is not None else ""
                s.status = (
                    f"rendered {job.count} frames in {last_render_stats['wall_s']:.1f} s{where}"
                )
                report_later("INFO", s.status)
            _tag_redraw()

        s.progress = 0.0
        s.status = f"rendering: 0/{total} frames"
        job = jobs.Job("render", work, apply, done, total=total)
        job.start()
        return {"FINISHED"}


class LINESTYLE_OT_cancel(_Base, bpy.types.Operator):
    """Stop the running linestyle job (a render stops within one frame)"""

    bl_idname = "linestyle.cancel"
    bl_label = "Cancel"

    def run(self, context):
        job = jobs.current()
        if job is None or not jobs.is_running():
            self.report({"INFO"}, "nothing is running")
            return {"CANCELLED"}
        job.cancel()
        _settings(context).status = f"cancelling the {job.name} …"


class LINESTYLE_OT_report(bpy.types.Operator):
    """Show a linestyle message in Blender's status bar and Info editor"""

    bl_idname = "linestyle.report"
    bl_label = "linestyle Report"
    bl_options = {"INTERNAL"}
    level: bpy.props.EnumProperty(
        items=(("INFO", "Info", ""), ("WARNING", "Warning", ""), ("ERROR", "Error", "")),
        default="INFO",
    )
    message: bpy.props.StringProperty()

    def execute(self, context):
        self.report({self.level}, self.message)
        return {"FINISHED"}


classes = (
    LINESTYLE_OT_export_shot,
    LINESTYLE_OT_sketch,
    LINESTYLE_OT_npr_preview,
    LINESTYLE_OT_add_keyframe,
    LINESTYLE_OT_keyframe_jump,
    LINESTYLE_OT_keyframe_delete,
    LINESTYLE_OT_write_sidecar,
    LINESTYLE_OT_render,
    LINESTYLE_OT_cancel,
    LINESTYLE_OT_report,
)
