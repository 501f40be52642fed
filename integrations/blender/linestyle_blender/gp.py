"""Grease Pencil v3 (Blender 4.3+) ↔ SDK strokes in pixels of the model frame.

Both Grease Pencil objects the add-on makes — the *sketch* an artist draws a keyframe on and the
*result* holding the rendered strokes — are children of the scene camera, so their object space is
the camera's space (−Z forward, +Y up; the same convention as a USD camera). A point in camera space
projects to pixels through the SDK's camera window (the USD camera the exporter wrote, conformed to
the model's frame), so what the artist sees through the camera is what the model is given.

Pressure: Grease Pencil v3 bakes pen pressure into each point's ``radius`` (and ``opacity``) when a
stroke is drawn; a stroke's width per point (``Stroke.thickness``) is that radius projected to pixels.
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix

from .shot import ADDON_TAG

DEFAULT_RADIUS = 0.01  # Grease Pencil v3's radius where a drawing has no radius attribute
INK_MATERIAL = "linestyle ink"


# ---- camera space ↔ pixels ---------------------------------------------------------------------
def camera_to_pixels(points: np.ndarray, camera, size) -> tuple[np.ndarray, np.ndarray]:
    """Camera-space points (n, 3) → pixels (n, 2) of ``size`` and the depth along −Z (n,)."""
    width, height = size
    left, right, bottom, top = camera.window(size)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    depth = -p[:, 2]
    if camera.orthographic:
        sx, sy = p[:, 0], p[:, 1]
    else:
        safe = np.where(np.abs(depth) > 1e-9, depth, 1e-9)
        sx, sy = p[:, 0] / safe, p[:, 1] / safe
    xy = np.column_stack(
        [(sx - left) / (right - left) * width, (top - sy) / (top - bottom) * height]
    )
    return xy, depth


def pixel_size_at(camera, size, depth) -> np.ndarray:
    """Scene units per pixel on the plane at ``depth`` in front of the camera."""
    left, right, _, _ = camera.window(size)
    per = (right - left) / size[0]
    return np.full_like(np.asarray(depth, float), per) if camera.orthographic else per * depth


# ---- objects -----------------------------------------------------------------------------------
def ink_material():
    mat = bpy.data.materials.get(INK_MATERIAL)
    if mat is None or not mat.is_grease_pencil:
        mat = bpy.data.materials.new(INK_MATERIAL)
        bpy.data.materials.create_gpencil_data(mat)
        mat.grease_pencil.color = (0.0, 0.0, 0.0, 1.0)
        mat.grease_pencil.show_fill = False
    return mat


def camera_child(scene, name: str, role: str):
    """The add-on's Grease Pencil object ``name`` (``role`` = "sketch" | "result"), made on first use,
    parented to the scene camera with an identity parent inverse."""
    ob = bpy.data.objects.get(name)
    if ob is None or ob.type != "GREASEPENCIL":
        data = bpy.data.grease_pencils.new(name)
        ob = bpy.data.objects.new(name, data)
        ob[ADDON_TAG] = role
        data.materials.append(ink_material())
        data.layers.new("Lines" if role == "result" else "Keyframes", set_active=True)
    if ob.name not in scene.collection.all_objects:
        scene.collection.objects.link(ob)
    cam = scene.camera
    if cam is not None and ob.parent is not cam:
        ob.parent = cam
    ob.matrix_parent_inverse = Matrix.Identity(4)
    ob.location = (0.0, 0.0, 0.0)
    ob.rotation_euler = (0.0, 0.0, 0.0)
    if cam is not None:  # undo a scaled camera so object space stays camera space
        s = cam.matrix_world.to_scale()
        ob.scale = tuple(1.0 / max(abs(v), 1e-12) for v in s)
    return ob


def _layer(ob, name: str):
    layer = ob.data.layers.get(name)
    if layer is None:
        layer = ob.data.layers.new(name, set_active=True)
    return layer


def fresh_drawing(ob, layer_name: str, frame: int):
    """An empty drawing at ``frame`` of ``layer_name`` (replacing what was there)."""
    layer = _layer(ob, layer_name)
    if any(f.frame_number == frame for f in layer.frames):
        layer.frames.remove(frame)
    return layer.frames.new(frame).drawing


def _float_attr(drawing, name: str, data_type: str = "FLOAT"):
    attr = drawing.attributes.get(name)
    if attr is None:
        attr = drawing.attributes.new(name, data_type, "POINT")
    return attr


# ---- write strokes -----------------------------------------------------------------------------
def write_strokes(drawing, strokes, camera, size, distance: float, opacity=None) -> int:
    """Append SDK strokes (pixels of ``size``) to ``drawing`` on the plane ``distance`` in front of the
    camera; widths become radii. Returns the number of points written."""
    strokes = [s for s in strokes if len(s.points) >= 2]
    if not strokes:
        return 0
    counts = np.array([len(s.points) for s in strokes], dtype=np.int64)
    xy = np.concatenate([s.points for s in strokes])
    thick = np.concatenate([s.thickness for s in strokes])
    left, right, bottom, top = camera.window(size)
    sx = left + xy[:, 0] / size[0] * (right - left)
    sy = top - xy[:, 1] / size[1] * (top - bottom)
    scale = 1.0 if camera.orthographic else float(distance)
    pts = np.column_stack([sx * scale, sy * scale, np.full(len(xy), -float(distance))])
    radius = 0.5 * thick * (right - left) / size[0] * scale
    start = len(drawing.attributes["position"].data) if "position" in drawing.attributes else 0
    drawing.add_strokes([int(c) for c in counts])
    total = start + len(pts)
    pos = np.empty(total * 3, np.float32)
    drawing.attributes["position"].data.foreach_get("vector", pos)
    pos[start * 3 :] = pts.astype(np.float32).ravel()
    drawing.attributes["position"].data.foreach_set("vector", pos)
    rad_attr = _float_attr(drawing, "radius")
    rad = np.empty(total, np.float32)
    rad_attr.data.foreach_get("value", rad)
    rad[start:] = radius
    rad_attr.data.foreach_set("value", rad)
    if opacity is not None:
        op_attr = _float_attr(drawing, "opacity")
        op = np.ones(total, np.float32)
        op_attr.data.foreach_get("value", op)
        op[start:] = np.concatenate([np.broadcast_to(o, (c,)) for o, c in zip(opacity, counts)])
        op_attr.data.foreach_set("value", op)
    drawing.tag_positions_changed()
    return len(pts)


# ---- read strokes ------------------------------------------------------------------------------
def drawing_arrays(drawing) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(offsets (k+1,), positions (n,3), radius (n,), opacity (n,)) of a drawing, in object space."""
    k = len(drawing.curve_offsets)
    offsets = np.zeros(k, np.int32)
    if k:
        drawing.curve_offsets.foreach_get("value", offsets)
    n = int(offsets[-1]) if k else 0
    pos = np.zeros(n * 3, np.float32)
    if n:
        drawing.attributes["position"].data.foreach_get("vector", pos)
    radius = np.full(n, DEFAULT_RADIUS, np.float32)
    if n and "radius" in drawing.attributes:
        drawing.attributes["radius"].data.foreach_get("value", radius)
    opacity = np.ones(n, np.float32)
    if n and "opacity" in drawing.attributes:
        drawing.attributes["opacity"].data.foreach_get("value", opacity)
    return offsets, pos.reshape(-1, 3), radius, opacity


def sketch_strokes(ob, frame: int, camera, size, cam_matrix_world, Stroke):
    """The strokes drawn on ``ob`` at exactly ``frame`` (every visible layer), in pixels of ``size``.

    ``cam_matrix_world`` is the scene camera's world matrix at that frame; ``Stroke`` the SDK class.
    """
    to_cam = np.asarray(cam_matrix_world.inverted() @ ob.matrix_world, dtype=np.float64)
    strokes = []
    for layer in ob.data.layers:
        if layer.hide:
            continue
        fr = next((f for f in layer.frames if f.frame_number == frame), None)
        if fr is None or fr.drawing is None:
            continue
        offsets, pos, radius, opacity = drawing_arrays(fr.drawing)
        if not len(pos):
            continue
        cam_pts = pos @ to_cam[:3, :3].T + to_cam[:3, 3]
        # Object-space radius → camera space (the mean scale of the object→camera transform).
        scale = float(np.cbrt(abs(np.linalg.det(to_cam[:3, :3]))))
        xy, depth = camera_to_pixels(cam_pts, camera, size)
        width_px = 2.0 * radius * scale / np.maximum(pixel_size_at(camera, size, depth), 1e-12)
        for a, b in zip(offsets[:-1], offsets[1:]):
            if b - a < 2 or np.any(depth[a:b] <= 0):
                continue
            strokes.append(
                Stroke(
                    xy[a:b],
                    np.maximum(width_px[a:b], 0.25),
                    id=f"gp{len(strokes)}",
                    family="sketch",
                )
            )
    return strokes


def sketch_frames(ob) -> list[int]:
    """Frames at which ``ob`` has a drawing with at least one stroke."""
    out = set()
    for layer in ob.data.layers:
        for f in layer.frames:
            if f.drawing is not None and len(f.drawing.curve_offsets) > 1:
                out.add(int(f.frame_number))
    return sorted(out)
