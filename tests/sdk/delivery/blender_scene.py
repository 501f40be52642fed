"""Run inside Blender's Python (bpy): build a scene, export it to USD in centimetres and save
Blender's own evaluated world-space vertices. Usage: python blender_scene.py OUT_DIR"""

import sys
from pathlib import Path

import bpy
import numpy as np

out = Path(sys.argv[-1])
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.frame_start, scene.frame_end = 1, 3
scene.render.resolution_x, scene.render.resolution_y = 1920, 1080

# a blob with an animated shape key (exported as a UsdSkel blend shape)
bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, segments=24, ring_count=12, location=(-1.2, 0, 0))
blob = bpy.context.active_object
blob.name = "Blob"
bpy.ops.object.shade_smooth()
blob.shape_key_add(name="Basis")
key = blob.shape_key_add(name="Bulge")
for v in key.data:
    if v.co.z > 0:
        v.co = v.co * 1.4
key.value = 0.0
key.keyframe_insert("value", frame=1)
key.value = 1.0
key.keyframe_insert("value", frame=3)

# a flat-shaded crate (authored normals with hard edges)
bpy.ops.mesh.primitive_cube_add(size=1.2, location=(1.4, 0.2, -0.2), rotation=(0.3, 0.2, 0.6))
crate = bpy.context.active_object
crate.name = "Crate"
bpy.ops.object.shade_flat()

# the main camera under a non-uniformly scaled rig, a second camera beside it
bpy.ops.object.empty_add(location=(0, -1.0, 0.5))
rig = bpy.context.active_object
rig.name = "Rig"
rig.scale = (1.0, 2.0, 0.5)
bpy.ops.object.camera_add(location=(0, -7.0, 1.0), rotation=(1.45, 0, 0))
cam = bpy.context.active_object
cam.name = "CamMain"
cam.parent = rig
cam.matrix_parent_inverse = rig.matrix_world.inverted()
scene.camera = cam
bpy.ops.object.camera_add(location=(8, 0, 1), rotation=(1.45, 0, 1.57))
bpy.context.active_object.name = "CamSide"

bpy.ops.wm.usd_export(
    filepath=str(out / "scene.usda"),
    export_animation=True,
    export_shapekeys=True,
    export_normals=True,
    convert_scene_units="CENTIMETERS",
)
arrays = {}
for frame in (1, 2, 3):
    scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for ob in (blob, crate):
        ev = ob.evaluated_get(depsgraph)
        mesh = ev.to_mesh()
        co = np.array([ev.matrix_world @ v.co for v in mesh.vertices])
        arrays[f"{ob.name}_{frame}"] = co
        ev.to_mesh_clear()
    arrays[f"cam_{frame}"] = np.array(cam.matrix_world)
np.savez(out / "blender.npz", **arrays)
print("exported", out)
