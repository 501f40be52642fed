"""The linestyle Blender extension, headless in the ``bpy`` module (``make test-blender``).

The extension zip is built and installed with Blender's own extension tools, then driven through its
operators on a procedural character (armature + mesh, < 10k vertices, 48 frames): keyframes from
Grease Pencil drawings, renders of 8 frames, cancellation, errors as reports, and Blender's own pxr
afterwards. Jobs run in their background thread; the tests drive the timer callback (no event loop).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

if importlib.util.find_spec("bpy") is None:
    _py313 = shutil.which("python3.13")
    pytest.skip(
        f"the Blender tests need the bpy module (Python 3.13; this is Python "
        f"{sys.version_info.major}.{sys.version_info.minor}, python3.13 "
        f"{'found at ' + _py313 if _py313 else 'not found'}): run `make test-blender`",
        allow_module_level=True,
    )

import bpy  # noqa: E402

pytestmark = pytest.mark.slow

sys.path.insert(0, str(ROOT / "integrations" / "blender"))
import demo_scene  # noqa: E402

ADDON = "bl_ext.user_default.linestyle"
FRAMES_8 = [3, 9, 15, 21, 27, 33, 39, 45]
KEY_FRAME = 21


def _blender_ext() -> Path:
    return Path(bpy.utils.resource_path("LOCAL")) / "scripts/addons_core/bl_pkg/cli/blender_ext.py"


@pytest.fixture(scope="module")
def addon(tmp_path_factory):
    """Build the extension zip with Blender's builder, install and enable it with Blender's
    extension operator; the SDK comes from this checkout (a development build without wheels)."""
    out = tmp_path_factory.mktemp("ext")
    subprocess.run(
        [
            sys.executable,
            str(_blender_ext()),
            "build",
            "--source-dir",
            str(ROOT / "integrations/blender/linestyle_blender"),
            "--output-dir",
            str(out),
        ],
        check=True,
        capture_output=True,
    )
    (zip_path,) = out.glob("linestyle-*.zip")
    result = bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo="user_default", enable_on_install=True
    )
    assert result == {"FINISHED"}
    prefs = bpy.context.preferences.addons[ADDON].preferences
    prefs.sdk_path = str(ROOT / "sdk")
    # A step budget, not a time budget: the same embedding on a loaded machine as on an idle one.
    prefs.embed_seconds = 600.0
    prefs.embed_steps = 12
    mod = importlib.import_module(ADDON)
    return type(
        "Addon",
        (),
        {
            name: importlib.import_module(f"{ADDON}.{name}")
            for name in ("ops", "jobs", "shot", "gp", "engine", "ui", "props")
        }
        | {"module": mod, "zip": zip_path},
    )


@pytest.fixture(scope="module")
def scene(addon, tmp_path_factory):
    scene, body, rig = demo_scene.build_scene(frames=48, resolution=(320, 240))
    scene.linestyle.output_dir = str(tmp_path_factory.mktemp("frames"))
    scene.linestyle.sidecar_dir = str(tmp_path_factory.mktemp("sidecar"))
    importlib.import_module(f"{ADDON}.host").sdk()  # the SDK (and Blender's pxr) importable
    return scene


def wait(addon, timeout=600.0):
    job = addon.jobs.current()
    assert job is not None, "no job was started"
    job.wait(timeout)
    return job


def _sdk():
    import linestyle

    return linestyle


# ---- registration and panels ---------------------------------------------------------------------
def test_extension_registers_headless(addon, scene):
    assert ADDON in bpy.context.preferences.addons  # survived the scene reset too
    for name in (
        "LINESTYLE_OT_render",
        "LINESTYLE_OT_add_keyframe",
        "LINESTYLE_OT_cancel",
        "LINESTYLE_PT_main",
        "LINESTYLE_PT_keyframes",
        "LINESTYLE_UL_keyframes",
    ):
        assert hasattr(bpy.types, name), name
    assert bpy.types.LINESTYLE_PT_main.bl_context == "render"
    import tomllib

    manifest = tomllib.loads(
        (ROOT / "integrations/blender/linestyle_blender/blender_manifest.toml").read_text()
    )
    assert tuple(int(v) for v in manifest["blender_version_min"].split(".")) <= bpy.app.version
    assert manifest["blender_version_min"] == "5.3.0"  # the version these tests run on
    assert "wheels" not in manifest or not any("usd_core" in w for w in manifest["wheels"])


class Recorder:
    """A stand-in for ``UILayout`` that records what a ``draw()`` asks for and checks it against the
    real API: each method and keyword must be a ``UILayout`` function parameter, each icon one of
    Blender's, each attribute set a ``UILayout`` property, each property and operator must exist."""

    _FUNCS = bpy.types.UILayout.bl_rna.functions
    _PROPS = {p.identifier for p in bpy.types.UILayout.bl_rna.properties}
    _ICONS = set(_FUNCS["label"].parameters["icon"].enum_items.keys())

    def __init__(self, log=None):
        object.__setattr__(self, "log", [] if log is None else log)

    def __setattr__(self, name, value):
        assert name in self._PROPS, f"UILayout has no attribute {name!r}"
        object.__setattr__(self, name, value)

    def _check(self, method, kw):
        assert method in self._FUNCS, f"UILayout has no {method}()"
        params = self._FUNCS[method].parameters
        for key in kw:
            assert key in params, f"UILayout.{method}() has no keyword {key!r}"
        if "icon" in kw:
            assert kw["icon"] in self._ICONS, f"no icon {kw['icon']!r}"

    def _child(self, kind, **kw):
        self._check(kind, kw)
        self.log.append((kind, kw))
        return Recorder(self.log)

    def row(self, **kw):
        return self._child("row", **kw)

    def column(self, **kw):
        return self._child("column", **kw)

    def box(self, **kw):
        return self._child("box", **kw)

    def prop(self, data, name, **kw):
        self._check("prop", kw)
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        self.log.append(("prop", {"data": data, "name": name, **kw}))

    def operator(self, idname, **kw):
        self._check("operator", kw)
        module, op = idname.split(".")
        cls = getattr(bpy.types, f"{module.upper()}_OT_{op}", None)
        assert cls is not None, f"operator {idname} is not registered"
        rna = getattr(getattr(bpy.ops, module), op).get_rna_type().properties

        class OpProps:
            def __setattr__(self, name, value):
                assert name in rna, f"operator {idname} has no property {name!r}"
                object.__setattr__(self, name, value)

        props = OpProps()
        self.log.append(("operator", {"idname": idname, "props": props, **kw}))
        return props

    def label(self, **kw):
        self._check("label", kw)
        self.log.append(("label", kw))

    def separator(self, **kw):
        self._check("separator", kw)
        self.log.append(("separator", kw))

    def progress(self, **kw):
        self._check("progress", kw)
        assert 0.0 <= kw.get("factor", 0.0) <= 1.0
        self.log.append(("progress", kw))

    def template_list(self, list_type, list_id, data, prop, active_data, active_prop, **kw):
        self._check("template_list", kw)
        assert hasattr(bpy.types, list_type), list_type
        assert prop in data.bl_rna.properties and active_prop in active_data.bl_rna.properties
        self.log.append(("template_list", {"type": list_type, "prop": prop}))

    def ops(self):
        return [kw["idname"] for kind, kw in self.log if kind == "operator"]

    def props(self):
        return [kw["name"] for kind, kw in self.log if kind == "prop"]


def draw(panel_cls):
    rec = Recorder()
    panel_cls.draw(type("P", (), {"layout": rec})(), bpy.context)
    return rec


def test_each_panel_draws_against_a_recording_layout(addon, scene):
    panels = {cls.__name__: cls for cls in addon.ui.classes if issubclass(cls, bpy.types.Panel)}
    assert set(panels) == {
        "LINESTYLE_PT_main",
        "LINESTYLE_PT_shot",
        "LINESTYLE_PT_keyframes",
        "LINESTYLE_PT_npr",
        "LINESTYLE_PT_render",
    }
    assert "linestyle.export_shot" in draw(panels["LINESTYLE_PT_shot"]).ops()
    keys = draw(panels["LINESTYLE_PT_keyframes"])
    assert {"linestyle.sketch", "linestyle.add_keyframe", "linestyle.write_sidecar"} <= set(
        keys.ops()
    )
    assert ("template_list", {"type": "LINESTYLE_UL_keyframes", "prop": "keyframes"}) in keys.log
    npr = draw(panels["LINESTYLE_PT_npr"])
    assert {
        "npr_contours",
        "npr_suggestive",
        "npr_ridges",
        "npr_valleys",
        "npr_apparent",
        "npr_level",
    } <= set(npr.props())
    assert "linestyle.npr_preview" in npr.ops()
    render = draw(panels["LINESTYLE_PT_render"])
    assert "linestyle.render" in render.ops() and "linestyle.cancel" not in render.ops()
    assert {"output_dir", "write_images", "write_gp", "write_svg", "write_usd_curves"} <= set(
        render.props()
    )


# ---- the shot ------------------------------------------------------------------------------------
def test_export_writes_override_layer_and_is_cached(addon, scene):
    session = addon.shot.SESSION
    body = bpy.data.objects["Body"]
    assert len(body.data.vertices) <= 10_000
    assert bpy.ops.linestyle.export_shot(force=True) == {"FINISHED"}
    from pxr import Usd, UsdGeom  # Blender's own, put on sys.path by the add-on

    n = session.exports
    assert bpy.ops.linestyle.export_shot() == {"FINISHED"}
    assert session.exports == n, "an unchanged scene was exported again"
    assert "unchanged" in scene.linestyle.status
    stage = Usd.Stage.Open(str(session.shot))
    settings_path = stage.GetRootLayer().pseudoRoot.GetInfo("renderSettingsPrimPath")
    settings = stage.GetPrimAtPath(settings_path)
    (target,) = settings.GetRelationship("camera").GetTargets()
    assert stage.GetPrimAtPath(target).IsA(UsdGeom.Camera)
    assert str(target) == session.camera
    assert stage.GetStartTimeCode() == 1 and stage.GetEndTimeCode() == 48
    types = {p.GetTypeName() for p in stage.Traverse()}
    assert {"Skeleton", "BlendShape"} <= types  # UsdSkel and the shape key, not baked
    assert len(session.seq.time_codes) == 48
    # A change the export depends on re-exports; moving the playhead does not.
    scene.frame_set(30)
    assert bpy.ops.linestyle.export_shot() == {"FINISHED"} and session.exports == n
    body.data.vertices[0].co.x += 0.01
    assert bpy.ops.linestyle.export_shot() == {"FINISHED"} and session.exports == n + 1
    body.data.vertices[0].co.x -= 0.01


# ---- keyframes from Grease Pencil ----------------------------------------------------------------
def _set_npr(scene, families, level=1):
    s = scene.linestyle
    for name in ("contours", "suggestive", "ridges", "valleys", "apparent"):
        setattr(s, f"npr_{name}", name in families)
    s.npr_level = level


def test_sketch_strokes_round_trip_through_grease_pencil(addon, scene):
    """NPR preview writes strokes into the sketch under the camera; reading the sketch back gives
    the same pixels; a stroke with pen pressure (radius per point) keeps its widths."""
    ls = _sdk()
    scene.frame_set(KEY_FRAME)
    _set_npr(scene, ["contours"])
    assert bpy.ops.linestyle.npr_preview() == {"FINISHED"}
    session = addon.shot.SESSION
    seq, model = session.seq, session.model
    ob = bpy.data.objects[addon.ops.SKETCH]
    assert ob.parent == scene.camera and ob.type == "GREASEPENCIL"
    assert KEY_FRAME in addon.gp.sketch_frames(ob)
    written = addon.engine.npr_strokes(seq, KEY_FRAME, model.size, ["contours"], 1)
    cam = seq.frame(KEY_FRAME).camera
    read = addon.gp.sketch_strokes(
        ob, KEY_FRAME, cam, model.size, scene.camera.matrix_world, ls.strokes.Stroke
    )
    assert len(read) == len(written) > 3
    err = max(float(np.abs(a.points - b.points).max()) for a, b in zip(read, written))
    assert err < 0.02, f"pixel round trip through Grease Pencil is off by {err:.3f} px"
    werr = max(float(np.abs(a.thickness - b.thickness).max()) for a, b in zip(read, written))
    assert werr < 0.02
    # A pressure stroke drawn in camera space: radius rising along the stroke.
    layer = ob.data.layers[addon.ops.SKETCH_LAYER]
    drawing = next(f for f in layer.frames if f.frame_number == KEY_FRAME).drawing
    d = addon.ops._distance(scene)
    pressure = np.linspace(0.2, 1.0, 20)
    stroke = ls.strokes.Stroke(
        np.column_stack([np.linspace(60, 200, 20), np.full(20, 40.0)]), 3.0 * pressure
    )
    addon.gp.write_strokes(drawing, [stroke], cam, model.size, d)
    read = addon.gp.sketch_strokes(
        ob, KEY_FRAME, cam, model.size, scene.camera.matrix_world, ls.strokes.Stroke
    )
    np.testing.assert_allclose(read[-1].thickness, 3.0 * pressure, atol=0.02)
    # Leave the sketch as the silhouette drawing for the next test.
    assert bpy.ops.linestyle.npr_preview() == {"FINISHED"}


def _add_keyframe(addon, scene, families, level=1):
    scene.frame_set(KEY_FRAME)
    _set_npr(scene, families, level)
    assert bpy.ops.linestyle.npr_preview() == {"FINISHED"}
    assert bpy.ops.linestyle.add_keyframe() == {"FINISHED"}
    job = wait(addon)
    assert job.error is None, job.error_text


def test_add_keyframe_embeds_and_stores_in_the_scene(addon, scene):
    exports = addon.shot.SESSION.exports
    _add_keyframe(addon, scene, ["contours"])
    s = scene.linestyle
    assert len(s.keyframes) == 1
    key = s.keyframes[0]
    model = addon.shot.SESSION.model
    assert key.frame == KEY_FRAME and key.code.shape == (model.z_dim,)
    assert np.isfinite(key.code).all() and float(np.abs(key.code).sum()) > 0
    assert key.report["final_loss"] <= key.report["z0_loss"]
    strokes = json.loads(key.strokes_json)
    assert len(strokes) > 3 and all(len(st["points"]) == len(st["thickness"]) for st in strokes)
    assert (key.drawing_width, key.drawing_height) == tuple(model.size)
    appearance = key.appearance  # learned from the sketch's pen strokes (widths = pressure)
    assert appearance is not None and appearance["width"] > 0
    assert addon.shot.SESSION.exports == exports  # only the keyframe changed: no re-export
    # A second keyframe, jump to it, delete it.
    scene.frame_set(40)
    assert bpy.ops.linestyle.npr_preview() == {"FINISHED"}
    assert bpy.ops.linestyle.add_keyframe() == {"FINISHED"}
    wait(addon)
    assert [k.frame for k in s.keyframes] == [KEY_FRAME, 40]
    row = Recorder()
    addon.ui.LINESTYLE_UL_keyframes.draw_item(
        None, bpy.context, row, s, s.keyframes[1], 0, s, "active_keyframe", 1
    )
    ops = [(kw["idname"], kw["props"].index) for kind, kw in row.log if kind == "operator"]
    assert ops == [("linestyle.keyframe_jump", 1), ("linestyle.keyframe_delete", 1)]
    scene.frame_set(1)
    assert bpy.ops.linestyle.keyframe_jump(index=1) == {"FINISHED"}
    assert scene.frame_current == 40
    assert bpy.ops.linestyle.keyframe_delete(index=1) == {"FINISHED"}
    assert [k.frame for k in s.keyframes] == [KEY_FRAME]


def test_keyframes_write_to_the_sidecar(addon, scene):
    from linestyle.usd import load_keyframes

    assert bpy.ops.linestyle.write_sidecar() == {"FINISHED"}
    folder = Path(scene.linestyle.sidecar_dir)
    assert (folder / "shot.linestyle.usda").is_file() and (folder / "scene.usdc").is_file()
    keys = load_keyframes(folder / "shot.usda")
    assert keys.times == [KEY_FRAME]
    assert np.array_equal(keys[KEY_FRAME].code, scene.linestyle.keyframes[0].code)  # bit for bit
    assert Path(keys[KEY_FRAME].drawing).is_file()


# ---- render --------------------------------------------------------------------------------------
def _iou(a, b):
    return float((a & b).sum()) / max(float((a | b).sum()), 1.0)


def _render(addon, scene, frames, **opts):
    s = scene.linestyle
    for k, v in opts.items():
        setattr(s, k, v)
    assert bpy.ops.linestyle.render(frames=",".join(map(str, frames))) == {"FINISHED"}
    job = wait(addon)
    assert job.error is None, job.error_text
    return job


def _frame(folder, t):
    from PIL import Image

    return 1.0 - np.asarray(Image.open(Path(folder) / f"frame.{t:04d}.png").convert("L")) / 255.0


def _follows_the_mesh(addon, scene, tmp_path, frames):
    """Each rendered frame (PNG at the scene's render size, and the Grease Pencil result read back
    through the camera) has its ink on Blender's own object mask; the SDK's coverage at the working
    frame matches Blender's mask there. Returns the IoU per frame."""
    from PIL import Image
    from scipy import ndimage

    ls = _sdk()
    s = scene.linestyle
    session = addon.shot.SESSION
    seq, model = session.seq, session.model
    image = addon.ops._image_size(scene)
    work = addon.engine.working_size(seq, model, addon.ops._frame_size(scene))
    assert abs(work[0] / work[1] - image[0] / image[1]) < 0.02  # the scene's aspect
    result = bpy.data.objects[addon.ops.RESULT]
    assert result.parent == scene.camera
    gp_frames = {f.frame_number: f for f in result.data.layers[addon.ops.RESULT_LAYER].frames}
    assert set(frames) <= set(gp_frames)
    cache = addon.engine.geometry(seq, model, work)
    hide = [o for o in scene.objects if o.type == "GREASEPENCIL"]
    ious = []
    for t in frames:
        drawing = _frame(s.output_dir, t)
        assert drawing.shape == (image[1], image[0])  # the scene's render size
        assert len(gp_frames[t].drawing.curve_offsets) - 1 > 0
        sdk_mask = cache.maps(float(t))[1] > 0  # depth > 0: covered by the mesh
        assert sdk_mask.shape == (work[1], work[0])
        mask_png = tmp_path / f"mask{t}-{work[0]}.png"
        demo_scene.render_mask(scene, str(mask_png), work, t, hide=hide)
        ious.append(_iou(sdk_mask, np.asarray(Image.open(mask_png))[..., 3] > 127))
        full_png = tmp_path / f"mask{t}-{image[0]}.png"
        demo_scene.render_mask(scene, str(full_png), image, t, hide=hide)
        near = ndimage.binary_dilation(np.asarray(Image.open(full_png))[..., 3] > 127, iterations=3)
        ink = drawing > 0.5
        assert ink.sum() > 50
        assert (ink & near).sum() / ink.sum() > 0.97, f"frame {t}: ink off the mesh"
        # The Grease Pencil strokes, projected back through the camera at the render size.
        back = addon.gp.sketch_strokes(
            result, t, seq.frame(t).camera, image, scene.camera.matrix_world, ls.strokes.Stroke
        )
        gp_ink = ls.strokes.rasterise(back, image) > 0.5
        assert gp_ink.sum() > 50
        assert (gp_ink & near).sum() / gp_ink.sum() > 0.97, f"frame {t}: Grease Pencil off the mesh"
        assert _iou(gp_ink, ink) > 0.5, f"frame {t}: the PNG and the Grease Pencil differ"
    return ious


def test_render_8_frames_follows_the_mesh(addon, scene, tmp_path):
    # The strokes as generated (the appearance restyle is covered by the style test below).
    job = _render(
        addon, scene, FRAMES_8, write_svg=True, write_usd_curves=True, use_appearance=False
    )
    s = scene.linestyle
    assert job.count == 8 and "rendered 8 frames" in s.status
    stats = addon.ops.last_render_stats
    assert stats["work"] == [256, 192]  # 320x240 at the model's density
    assert stats["worker_frames"] > 0 and stats["worker_cpu_s"] > 0  # the second process drew
    # The generator shares the cores with the stroke thread and the worker process (ONNX Runtime
    # gets the cores beside them, at least one: no oversubscription); the embedding, which runs
    # alone, keeps every core.
    cores = os.cpu_count() or 1
    assert stats["threads"] == addon.shot.render_threads(2) == max(1, cores - 2)
    assert addon.shot.SESSION.model.threads == cores
    assert [addon.shot.render_threads(b, c) for b, c in ((1, 1), (2, 2), (1, 2), (2, 16))] == [
        1,
        1,
        1,
        14,
    ]
    for t in FRAMES_8:
        assert (Path(s.output_dir) / f"frame.{t:04d}.svg").is_file()
    ious = _follows_the_mesh(addon, scene, tmp_path, FRAMES_8)
    print("silhouette IoU per frame:", np.round(ious, 4).tolist())
    assert min(ious) >= 0.98, f"silhouette IoU per frame: {np.round(ious, 4).tolist()}"
    from pxr import Usd

    curves = Usd.Stage.Open(str(Path(s.output_dir) / "strokes.usda"))
    prim = next(p for p in curves.Traverse() if p.GetTypeName() == "BasisCurves")
    assert sorted(prim.GetAttribute("points").GetTimeSamples()) == FRAMES_8
    s.write_svg = s.write_usd_curves = False
    s.use_appearance = True


def test_tracking_runs_start_at_the_current_frame(addon):
    """The current frame is drawn first and tracked forward; the frames before it are tracked
    backward from it (seeded with it, not shown twice); every frame is shown once."""
    plan = addon.engine.plan_runs
    times = [float(t) for t in range(1, 49)]
    holds = {t: t for t in times}
    runs = plan(times, 21.0, holds)
    assert runs[0][0] == (21.0, [21.0]) and [h for h, _ in runs[0]] == times[20:]
    assert runs[1][0] == (21.0, []) and [h for h, _ in runs[1][1:]] == times[:20][::-1]
    # At the start of the shot: the forward part in two runs of similar length.
    runs = plan(times, 1.0, holds)
    assert [len(r) for r in runs] == [24, 25] and runs[1][0] == (24.0, [])
    for first in (1.0, 21.0, 48.0):
        shown = [t for run in plan(times, first, holds) for _, ts in run for t in ts]
        assert sorted(shown) == times
    # On twos: a held drawing is drawn once and shown on both frames.
    holds2 = {t: t - (t - 1) % 2 for t in times}
    runs = plan(times, 22.0, holds2)
    assert runs[0][0] == (21.0, [21.0, 22.0])
    assert sorted(t for run in runs for _, ts in run for t in ts) == times


def test_a_16_9_scene_renders_16_9_frames_that_follow_the_mesh(addon, scene, tmp_path):
    """The working frame follows the scene's aspect (not a crop of the model's square): a 16:9
    scene gives 16:9 frames at its render size, generated at 256x144."""
    r = scene.render
    before = (r.resolution_x, r.resolution_y, scene.linestyle.output_dir)
    r.resolution_x, r.resolution_y = 384, 216
    scene.linestyle.output_dir = str(tmp_path / "wide")
    try:
        frames = [3, 21, 45]
        _render(addon, scene, frames, use_appearance=False)
        assert addon.ops.last_render_stats["work"] == [256, 144]
        assert addon.ops.last_render_stats["image"] == [384, 216]
        ious = _follows_the_mesh(addon, scene, tmp_path, frames)
        print("16:9 silhouette IoU per frame:", np.round(ious, 4).tolist())
        assert min(ious) >= 0.98, f"silhouette IoU per frame: {np.round(ious, 4).tolist()}"
    finally:
        r.resolution_x, r.resolution_y, scene.linestyle.output_dir = before
        scene.linestyle.use_appearance = True


def _chamfer(a, b):
    from scipy import ndimage

    ia, ib = a > 0.5, b > 0.5
    if not ia.any() or not ib.any():
        return float("inf")
    da = ndimage.distance_transform_edt(~ib)[ia].mean()
    db = ndimage.distance_transform_edt(~ia)[ib].mean()
    return float(da + db) / 2


def test_keyframe_style_is_used(addon, scene, tmp_path):
    """A silhouette-only keyframe and an all-families keyframe: each render is nearer (chamfer) to
    its own keyframe's style (the NPR drawing of those families at that frame) on ≥ 7 of 8 frames."""
    from linestyle.npr import draw

    ls = _sdk()
    session = addon.shot.SESSION
    styles = {
        "silhouette": (["contours"], 1),
        "all": (["contours", "suggestive", "ridges", "valleys", "apparent"], 1),
    }
    renders = {}
    for name, (families, level) in styles.items():
        _add_keyframe(addon, scene, families, level)
        assert len(scene.linestyle.keyframes) == 1
        out = tmp_path / name
        scene.linestyle.output_dir = str(out)
        _render(addon, scene, FRAMES_8)
        renders[name] = {t: _frame(out, t) for t in FRAMES_8}
        assert addon.ops.last_render_stats["appearance"]  # redrawn in the learned appearance
    seq = session.seq
    # The motion vectors the restyle tracked with are cached filled (no NaN left to fill again).
    work = tuple(addon.ops.last_render_stats["work"])
    fields = [v for k, v in seq.cache[("linestyle_blender.motion", work)].items() if k != "source"]
    assert len(fields) >= 4 and all(np.isfinite(f).all() for f in fields)
    wins = {name: 0 for name in styles}
    table = []
    image = addon.ops._image_size(scene)
    for t in FRAMES_8:
        refs = {}
        for name, (families, level) in styles.items():
            lines = ls.npr.extract(
                seq,
                float(t),
                size=image,
                lines=families,
                levels={f: level for f in families if f != "contours"} or None,
                renderer="embree",
            )
            refs[name] = draw(lines)
        for name, other in (("silhouette", "all"), ("all", "silhouette")):
            own = _chamfer(renders[name][t], refs[name])
            cross = _chamfer(renders[name][t], refs[other])
            wins[name] += own < cross
            table.append((t, name, round(own, 2), round(cross, 2)))
    print("style wins:", wins, "(t, style, own, other):", table)
    assert wins["silhouette"] >= 7 and wins["all"] >= 7, (
        f"wins {wins}; (t, style, own, other) {table}"
    )


def test_cancel_stops_within_one_frame(addon, scene):
    s = scene.linestyle
    s.write_svg = False
    assert bpy.ops.linestyle.render() == {"FINISHED"}
    job = addon.jobs.current()
    while job.count < 3 and job.poll() is not None:
        time.sleep(0.005)
    assert job.count >= 3, job.error_text
    # While it runs, the panels show the progress and a Cancel button instead of Render.
    for panel in (addon.ui.LINESTYLE_PT_main, addon.ui.LINESTYLE_PT_render):
        rec = draw(panel)
        assert "linestyle.cancel" in rec.ops() and "linestyle.render" not in rec.ops()
        (progress,) = [kw for kind, kw in rec.log if kind == "progress"]
        assert 0 < progress["factor"] < 1
    assert bpy.ops.linestyle.cancel() == {"FINISHED"}
    job.wait(120)
    assert job.cancelled and job.error is None
    assert job.count < 48
    assert max(job.emit_times) < job.cancelled_at, "frames were still produced after Cancel"
    gaps = np.diff([job.started_at, *job.emit_times])
    stop = job.finished_at - job.cancelled_at
    assert stop <= 1.5 * float(gaps.max()) + 0.25, (
        f"stopped {stop:.2f} s after Cancel; a frame takes up to {gaps.max():.2f} s"
    )
    assert "cancelled" in s.status


def test_errors_reach_the_artist_as_one_line_reports(addon, scene):
    s = scene.linestyle
    with pytest.raises(RuntimeError) as err:
        bpy.ops.linestyle.render(frames="100-120")
    assert "outside the shot" in str(err.value) and "\n" not in str(err.value).strip()
    scene.frame_set(5)  # no sketch drawing here
    with pytest.raises(RuntimeError) as err:
        bpy.ops.linestyle.add_keyframe()
    assert "frame 5" in str(err.value) and "draw" in str(err.value)
    assert s.status.startswith("frame 5")
    cam = scene.camera
    scene.camera = None
    try:
        with pytest.raises(RuntimeError) as err:
            bpy.ops.linestyle.render()
        assert "has no camera" in str(err.value)
    finally:
        scene.camera = cam


def test_blender_pxr_still_works_afterwards(addon, scene, tmp_path):
    import pxr
    from pxr import Usd, UsdGeom, UsdImagingGL

    assert Path(bpy.utils.resource_path("LOCAL")) in Path(pxr.__file__).resolve().parents
    assert "usd-core" not in {
        d.metadata["Name"].lower() for d in importlib.metadata.distributions()
    }
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.Sphere.Define(stage, "/s")
    assert stage.GetPrimAtPath("/s").IsA(UsdGeom.Sphere)
    assert hasattr(UsdImagingGL, "Engine") and len(UsdImagingGL.Engine.GetRendererPlugins()) >= 1
    # Blender's own USD exporter and importer (the same pxr) after the SDK ran in this process.
    path = tmp_path / "again.usdc"
    assert bpy.ops.wm.usd_export(filepath=str(path), export_animation=False) == {"FINISHED"}
    before = set(bpy.data.objects)
    assert bpy.ops.wm.usd_import(filepath=str(path)) == {"FINISHED"}
    assert any(o.type == "MESH" for o in set(bpy.data.objects) - before)


def test_extension_disables_cleanly(addon, scene):
    """Disabling the extension unregisters its types and the scene property, and removes the
    temporary export."""
    folder = addon.shot.SESSION.folder
    assert folder is not None and folder.exists()
    bpy.ops.preferences.addon_disable(module=ADDON)
    assert not hasattr(bpy.types, "LINESTYLE_OT_render")
    assert not hasattr(bpy.types.Scene, "linestyle")
    assert not folder.exists()
