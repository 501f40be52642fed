"""A procedural test character for the Blender integration: an armature bending a mesh, 48 frames.

Used by the tests (tests/blender), the bench (bench/bench_blender.py) and the documentation images
(integrations/blender/make_doc_images.py). Everything is built with bpy, no files are read.
"""

from __future__ import annotations

import math

import bpy
import mathutils


def build_scene(frames: int = 48, resolution: tuple[int, int] = (320, 240)):
    """Reset Blender to an empty file and build the character; return ``(scene, mesh, armature)``.

    A three-bone armature (root, spine, neck) deforms a subdivided capsule with a head-like bulge
    (9.6k vertices, automatic weights); the root walks, the spine and neck bend and twist, and an
    animated shape key ("Belly", exported as a USD blend shape) swells the waist mid-shot.
    """
    bpy.ops.wm.read_homefile(use_empty=True)  # keeps the preferences (and enabled extensions)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    scene.render.fps = 24
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100

    bpy.ops.mesh.primitive_cylinder_add(vertices=40, radius=0.32, depth=2.0, location=(0, 0, 1.0))
    body = bpy.context.object
    body.name = "Body"
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.subdivide(number_cuts=14)
    bpy.ops.object.mode_set(mode="OBJECT")
    # A head-like bulge near the top and a waist: radial scale by height.
    mesh = body.data
    for v in mesh.vertices:
        z = v.co.z  # local, −1 … 1
        r = 1.0 + 0.45 * math.exp(-(((z - 0.72) / 0.18) ** 2)) - 0.18 * math.exp(-((z / 0.25) ** 2))
        v.co.x *= r
        v.co.y *= r
    mesh.update()
    bpy.ops.object.shade_smooth()

    arm_data = bpy.data.armatures.new("Rig")
    rig = bpy.data.objects.new("Rig", arm_data)
    scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    root = arm_data.edit_bones.new("root")
    root.head, root.tail = (0, 0, 0.0), (0, 0, 0.7)
    spine = arm_data.edit_bones.new("spine")
    spine.head, spine.tail, spine.parent, spine.use_connect = (0, 0, 0.7), (0, 0, 1.4), root, True
    neck = arm_data.edit_bones.new("neck")
    neck.head, neck.tail, neck.parent, neck.use_connect = (0, 0, 1.4), (0, 0, 2.0), spine, True
    bpy.ops.object.mode_set(mode="OBJECT")
    for ob in scene.objects:
        ob.select_set(False)
    body.select_set(True)
    rig.select_set(True)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.parent_set(type="ARMATURE_AUTO")

    body.shape_key_add(name="Basis")
    belly = body.shape_key_add(name="Belly", from_mix=False)
    for v, kv in zip(mesh.vertices, belly.data):
        z = v.co.z
        grow = 1.0 + 0.35 * math.exp(-(((z + 0.1) / 0.3) ** 2))
        kv.co = (v.co.x * grow, v.co.y * grow, v.co.z)
    for f, value in ((1, 0.0), (frames // 2, 1.0), (frames, 0.2)):
        belly.value = value
        belly.keyframe_insert("value", frame=f)

    pose = rig.pose.bones
    for pb in pose:
        pb.rotation_mode = "XYZ"
    for f in range(1, frames + 1, 4):
        u = (f - 1) / max(frames - 1, 1)
        pose["root"].location = (0.0, 0.0, 0.0)
        pose["root"].rotation_euler = (0.0, 0.0, math.radians(25.0 * math.sin(2 * math.pi * u)))
        pose["spine"].rotation_euler = (
            math.radians(35.0 * math.sin(2 * math.pi * u)),
            0.0,
            math.radians(15.0 * math.cos(2 * math.pi * u)),
        )
        pose["neck"].rotation_euler = (
            math.radians(-30.0 * math.sin(4 * math.pi * u)),
            math.radians(20.0 * math.sin(2 * math.pi * u)),
            0.0,
        )
        for name in ("root", "spine", "neck"):
            pose[name].keyframe_insert("rotation_euler", frame=f)
        pose["root"].keyframe_insert("location", frame=f)
    rig.location = (0.0, 0.0, 0.0)
    rig.keyframe_insert("location", frame=1)
    rig.location = (0.6, 0.0, 0.0)
    rig.keyframe_insert("location", frame=frames)

    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = 50.0
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (3.9, -3.9, 1.9)
    target = mathutils.Vector((0.3, 0.0, 1.1))
    cam.rotation_euler = (target - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam

    light = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    scene.collection.objects.link(light)
    light.rotation_euler = (math.radians(40), 0, math.radians(30))
    scene.frame_set(1)
    return scene, body, rig


def render_mask(scene, path: str, size: tuple[int, int], frame: int, hide=()) -> None:
    """Blender's own render of the object mask (Workbench, transparent film, no anti-aliasing) at
    ``size``: the alpha channel of ``path`` is the mask. ``hide``: objects left out of the render."""
    r = scene.render
    saved = (
        r.engine,
        r.film_transparent,
        r.resolution_x,
        r.resolution_y,
        r.filepath,
        scene.display.render_aa,
        r.image_settings.color_mode,
        scene.frame_current,
    )
    hidden = [(ob, ob.hide_render) for ob in hide]
    try:
        for ob, _ in hidden:
            ob.hide_render = True
        r.engine = "BLENDER_WORKBENCH"
        r.film_transparent = True
        scene.display.render_aa = "OFF"
        r.resolution_x, r.resolution_y = size
        r.image_settings.color_mode = "RGBA"
        r.filepath = path
        scene.frame_set(frame)
        bpy.ops.render.render(write_still=True)
    finally:
        (
            r.engine,
            r.film_transparent,
            r.resolution_x,
            r.resolution_y,
            r.filepath,
            scene.display.render_aa,
            r.image_settings.color_mode,
            frame_now,
        ) = saved
        for ob, was in hidden:
            ob.hide_render = was
        scene.frame_set(frame_now)
