"""The scene as a USD shot: Blender's own exporter + a small override layer, re-exported on change.

``scene.usdc`` is written by ``bpy.ops.wm.usd_export`` (animation, armatures as UsdSkel, shape keys as
blend shapes) into a temporary folder; ``shot.usda`` (the shot the SDK opens) sublayers it and adds

* a ``UsdRender.Settings`` prim ``/Render/linestyle`` whose ``camera`` is the scene camera, and the
  stage's ``renderSettingsPrimPath`` pointing at it,
* ``visibility = invisible`` overs for objects hidden in renders and for the add-on's own Grease
  Pencil objects,
* the time range, fps, up axis and meters per unit (a stage reads those from its root layer only).

:func:`fingerprint` hashes what the export depends on (objects, transforms, mesh data, shape keys,
bones, animation curves, frame range, camera); :class:`Session` re-exports only when it changes, so
a new keyframe re-renders with the cached geometry.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import bpy
import numpy as np

log = logging.getLogger(__name__)

ADDON_TAG = "linestyle_role"  # custom property on the add-on's own objects ("sketch", "result")


def is_addon_object(ob) -> bool:
    return bool(ob.get(ADDON_TAG))


def _fcurves(action):
    """Every F-curve of an action, for layered (4.4+) and legacy actions."""
    for layer in getattr(action, "layers", ()):
        for strip in layer.strips:
            for bag in getattr(strip, "channelbags", ()):
                yield from bag.fcurves
    yield from getattr(action, "fcurves", ())


def _hash_array(h, collection, attr: str, width: int, dtype=np.float32) -> None:
    n = len(collection)
    buf = np.empty(n * width, dtype=dtype)
    if n:
        collection.foreach_get(attr, buf)
    h.update(np.int64(n).tobytes())
    h.update(buf.tobytes())


def _hash_animation(h, id_block) -> None:
    ad = getattr(id_block, "animation_data", None)
    if ad is None:
        return
    actions = [ad.action] if ad.action is not None else []
    for track in ad.nla_tracks:
        actions += [s.action for s in track.strips if s.action is not None]
    for act in actions:
        h.update(act.name.encode())
        for fc in _fcurves(act):
            h.update(f"{fc.data_path}[{fc.array_index}]{fc.mute}".encode())
            _hash_array(h, fc.keyframe_points, "co", 2)
            _hash_array(h, fc.keyframe_points, "handle_left", 2)
            _hash_array(h, fc.keyframe_points, "handle_right", 2)
    for drv in ad.drivers:
        h.update(f"{drv.data_path}{drv.driver.expression}".encode())


def _animated_paths(id_block) -> set[str]:
    ad = getattr(id_block, "animation_data", None)
    if ad is None:
        return set()
    actions = [ad.action] if ad.action is not None else []
    for track in ad.nla_tracks:
        actions += [s.action for s in track.strips if s.action is not None]
    paths = {fc.data_path for act in actions for fc in _fcurves(act)}
    return paths | {d.data_path for d in ad.drivers}


CAMERA_FIELDS = (
    "type",
    "lens",
    "sensor_width",
    "sensor_height",
    "sensor_fit",
    "shift_x",
    "shift_y",
    "clip_start",
    "clip_end",
    "ortho_scale",
)
_TRANSFORM = ("location", "rotation_euler", "rotation_quaternion", "rotation_axis_angle", "scale")


def _hash_static(h, owner, prefix: str, animated: set[str]) -> None:
    """Hash the transform channels that no F-curve drives (animated ones come from the curves: the
    current frame's value must not change the fingerprint)."""
    for attr in _TRANSFORM:
        if f"{prefix}{attr}" not in animated:
            h.update(np.asarray(tuple(getattr(owner, attr)), dtype=np.float64).tobytes())
    h.update(getattr(owner, "rotation_mode", "").encode())


def fingerprint(scene) -> str:
    """A hash that changes whenever the USD export of ``scene`` would change."""
    h = hashlib.sha256()
    r = scene.render
    cam = scene.camera
    h.update(
        repr(
            (
                scene.frame_start,
                scene.frame_end,
                scene.frame_step,
                r.fps,
                r.fps_base,
                r.resolution_x,
                r.resolution_y,
                r.pixel_aspect_x,
                r.pixel_aspect_y,
                cam.name if cam else None,
                scene.unit_settings.scale_length,
            )
        ).encode()
    )
    for ob in sorted(scene.objects, key=lambda o: o.name):
        if is_addon_object(ob):
            continue
        h.update(
            repr(
                (
                    ob.name,
                    ob.type,
                    ob.parent.name if ob.parent else None,
                    ob.parent_type,
                    ob.parent_bone,
                    ob.hide_render,
                    ob.data.name if ob.data else None,
                )
            ).encode()
        )
        animated = _animated_paths(ob)
        _hash_static(h, ob, "", animated)
        h.update(np.asarray(ob.matrix_parent_inverse, dtype=np.float64).tobytes())
        for mod in ob.modifiers:
            h.update(repr((mod.type, mod.name, mod.show_render)).encode())
            target = getattr(mod, "object", None)
            if target is not None:
                h.update(target.name.encode())
        for con in ob.constraints:
            h.update(repr((con.type, con.name, con.mute, con.influence)).encode())
        _hash_animation(h, ob)
        data = ob.data
        if ob.type == "MESH":
            _hash_array(h, data.vertices, "co", 3)
            _hash_array(h, data.loops, "vertex_index", 1, np.int32)
            _hash_array(h, data.polygons, "loop_total", 1, np.int32)
            for group in ob.vertex_groups:
                h.update(group.name.encode())
            for v in data.vertices:  # weights: small meshes only reach here per change check
                for g in v.groups:
                    h.update(np.float32(g.weight).tobytes())
            keys = data.shape_keys
            if keys is not None:
                kanim = _animated_paths(keys)
                for kb in keys.key_blocks:
                    value = None if f'key_blocks["{kb.name}"].value' in kanim else kb.value
                    h.update(repr((kb.name, value, kb.mute, kb.relative_key.name)).encode())
                    _hash_array(h, kb.data, "co", 3)
                _hash_animation(h, keys)
        elif ob.type == "ARMATURE":
            _hash_array(h, data.bones, "head_local", 3)
            _hash_array(h, data.bones, "tail_local", 3)
            h.update(repr([b.name for b in data.bones]).encode())
            for pb in ob.pose.bones:
                h.update(pb.name.encode())
                _hash_static(h, pb, f'pose.bones["{pb.name}"].', animated)
        elif ob.type == "CAMERA":
            canim = _animated_paths(data)
            h.update(
                repr(
                    tuple(None if name in canim else getattr(data, name) for name in CAMERA_FIELDS)
                ).encode()
            )
            _hash_animation(h, data)
        elif data is not None:
            _hash_animation(h, data)
    return h.hexdigest()


def _object_prims(stage) -> dict[str, list]:
    """Blender object name → prims the exporter wrote for it (``userProperties:blender:object_name``)."""
    found: dict[str, list] = {}
    for prim in stage.TraverseAll():
        attr = prim.GetAttribute("userProperties:blender:object_name")
        if attr and attr.HasValue():
            found.setdefault(str(attr.Get()), []).append(prim)
    return found


def _camera_prim(stage, cam_ob, prims: dict) -> str | None:
    from pxr import UsdGeom

    if cam_ob is None:
        return None
    for prim in prims.get(cam_ob.name, []):
        for p in [prim, *prim.GetChildren()]:
            if p.IsA(UsdGeom.Camera):
                return str(p.GetPath())
    # Exporters that do not author the object name: the camera prim under an Xform of that name.
    for p in stage.Traverse():
        if p.IsA(UsdGeom.Camera) and p.GetParent().GetName() in (cam_ob.name, cam_ob.data.name):
            return str(p.GetPath())
    return None


def write_override(export: Path, shot: Path, scene) -> str | None:
    """Write ``shot`` (sublayering ``export``); return the scene camera's prim path."""
    from pxr import Gf, Sdf, Usd, UsdGeom

    linestyle = __import__("linestyle")
    stage = Usd.Stage.Open(str(export))
    prims = _object_prims(stage)
    camera = _camera_prim(stage, scene.camera, prims)
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.subLayerPaths.append("./" + export.name)
    src = stage.GetRootLayer()
    for key in (
        "startTimeCode",
        "endTimeCode",
        "timeCodesPerSecond",
        "framesPerSecond",
        "upAxis",
        "metersPerUnit",
        "defaultPrim",
    ):
        if src.pseudoRoot.HasInfo(key):
            layer.pseudoRoot.SetInfo(key, src.pseudoRoot.GetInfo(key))
    layer.startTimeCode = float(scene.frame_start)
    layer.endTimeCode = float(scene.frame_end)
    if camera is not None:
        Sdf.CreatePrimInLayer(layer, "/Render").specifier = Sdf.SpecifierDef
        layer.GetPrimAtPath("/Render").typeName = "Scope"
        spec = Sdf.CreatePrimInLayer(layer, "/Render/linestyle")
        spec.specifier = Sdf.SpecifierDef
        spec.typeName = "RenderSettings"
        rel = Sdf.RelationshipSpec(spec, "camera", custom=False)
        rel.targetPathList.explicitItems = [Sdf.Path(camera)]
        res = Sdf.AttributeSpec(spec, "resolution", Sdf.ValueTypeNames.Int2, Sdf.VariabilityUniform)
        res.default = Gf.Vec2i(int(scene.render.resolution_x), int(scene.render.resolution_y))
        layer.pseudoRoot.SetInfo("renderSettingsPrimPath", "/Render/linestyle")
    for ob in scene.objects:
        if not (ob.hide_render or is_addon_object(ob)):
            continue
        for prim in prims.get(ob.name, []):
            spec = Sdf.CreatePrimInLayer(layer, prim.GetPath())
            vis = Sdf.AttributeSpec(spec, "visibility", Sdf.ValueTypeNames.Token)
            vis.default = UsdGeom.Tokens.invisible
    text = layer.ExportToString()
    with linestyle.imaging.atomic_write(shot, "w") as fh:
        fh.write(text)
    return camera


def export_scene(scene, folder: Path) -> tuple[Path, str | None, float]:
    """Export ``scene`` into ``folder``; return the shot path, camera prim path and seconds taken."""
    t0 = time.perf_counter()
    folder.mkdir(parents=True, exist_ok=True)
    export = folder / "scene.usdc"
    tmp = folder / "scene.tmp.usdc"
    ctx = bpy.context.copy()
    ctx["scene"] = scene
    with bpy.context.temp_override(scene=scene):
        result = bpy.ops.wm.usd_export(
            filepath=str(tmp),
            check_existing=False,
            export_animation=True,
            export_armatures=True,
            export_shapekeys=True,
            only_deform_bones=True,
            export_materials=False,
            generate_preview_surface=False,
            export_textures_mode="KEEP",
            export_lights=False,
            export_hair=False,
            export_volumes=False,
            export_uvmaps=False,
            export_mesh_colors=False,
            export_custom_properties=True,
            author_blender_name=True,
            evaluation_mode="RENDER",
            convert_orientation=False,
            root_prim_path="/root",
        )
    if "FINISHED" not in result or not tmp.is_file():
        raise RuntimeError(f"Blender's USD exporter did not write {tmp}")
    tmp.replace(export)
    shot = folder / "shot.usda"
    camera = write_override(export, shot, scene)
    return shot, camera, time.perf_counter() - t0


def render_threads(beside: int = 1, cores: int | None = None) -> int:
    """ONNX Runtime threads for rendering: the cores left beside ``beside`` busy stroke streams
    (at least one)."""
    cores = int(cores or os.cpu_count() or 1)
    return max(1, cores - int(beside))


@dataclass
class Session:
    """What stays loaded between operators: the export, the opened Sequence, the model."""

    folder: Path | None = None
    fingerprint: str | None = None
    shot: Path | None = None
    camera: str | None = None
    seq: object = None
    model: object = None
    model_key: tuple | None = None
    render_model: object = None
    exports: int = 0
    export_seconds: float = 0.0
    timings: dict = field(default_factory=dict)

    def ensure_folder(self) -> Path:
        if self.folder is None:
            self.folder = Path(tempfile.mkdtemp(prefix="linestyle-blender-"))
        return self.folder

    def shot_for(self, scene, force: bool = False):
        """The opened Sequence of ``scene``, exporting only when the scene changed."""
        linestyle = __import__("linestyle")
        if scene.camera is None:
            raise linestyle.StageError(
                f"scene {scene.name!r} has no camera; add one and make it the scene camera"
            )
        fp = fingerprint(scene)
        if force or fp != self.fingerprint or self.seq is None:
            # A new folder per export: pxr keeps a layer it has opened (the previous Sequence
            # holds it), so the same path opened again would show the previous export.
            folder = self.ensure_folder() / f"shot{self.exports + 1}"
            previous = Path(self.shot).parent if self.shot is not None else None
            self.shot, self.camera, self.export_seconds = export_scene(scene, folder)
            self.exports += 1
            self.seq = linestyle.open_stage(self.shot, camera=self.camera)
            self.fingerprint = fp
            if previous is not None and previous != folder:
                shutil.rmtree(previous, ignore_errors=True)
            log.info("exported %s in %.2f s", self.shot, self.export_seconds)
        return self.seq

    def model_for(self, path: str, threads: int):
        linestyle = __import__("linestyle")
        key = (path or "", int(threads))
        if self.model is None or self.model_key != key:
            self.model = linestyle.load_model(
                bpy.path.abspath(path) if path else None, threads=threads or None
            )
            self.model_key = key
        return self.model

    def render_model_for(self, path: str, threads: int, beside: int = 1):
        """The model renders run with: the bundle of :meth:`model_for`, with ONNX Runtime threads
        = ``threads``, or for 0 (automatic) the cores left beside ``beside`` streams of stroke
        work (the stroke thread, the stroke worker process), at least one. The generator then
        shares the cores with the stroke work instead of oversubscribing them (on 2 cores: one
        ORT thread beside the strokes, where 2 ran on top of them before); the embedding keeps
        every core (:meth:`model_for`: it runs alone, for a fixed time)."""
        base = self.model_for(path, threads)
        n = int(threads) if threads else max(1, render_threads(beside))
        if n == base.threads:
            return base
        if (
            self.render_model is None
            or self.render_model.bundle is not base.bundle
            or self.render_model.threads != n
        ):
            self.render_model = type(base)(base.bundle, threads=n, spin=base.spin)
        return self.render_model

    def close(self) -> None:
        if self.folder is not None:
            shutil.rmtree(self.folder, ignore_errors=True)
        self.__init__()


SESSION = Session()
