"""Render the documentation images of docs/blender.md headless (bpy 5.3 on Python 3.13).

    PYTHONPATH=sdk .venv-blender/bin/python integrations/blender/make_doc_images.py docs/images

Writes ``blender_walkthrough.png`` (per frame: Blender's Workbench render of the character, the
linestyle frame as generated and in the keyframe's learned appearance (the default), the Grease
Pencil result rendered by Blender, and the two over each other) and
``blender_keyframe.png`` (the Grease Pencil keyframe sketch — NPR preview — over the Workbench view).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import bpy
import numpy as np
from PIL import Image

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))

import demo_scene  # noqa: E402
import linestyle_blender as addon  # noqa: E402
from linestyle_blender import jobs, ops, prefs  # noqa: E402

SHOW = (9, 21, 33, 45)


def workbench(scene, path: Path, frame: int, show_mesh=True, show_gp=(), size=(320, 240)):
    r = scene.render
    r.engine = "BLENDER_WORKBENCH"
    r.film_transparent = False
    r.resolution_x, r.resolution_y = size
    r.image_settings.color_mode = "RGB"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "SINGLE"
    scene.display.shading.single_color = (0.75, 0.78, 0.85)
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    scene.world.color = (1.0, 1.0, 1.0)
    scene.view_settings.view_transform = "Standard"  # white paper stays white, ink black
    for ob in scene.objects:
        if ob.type == "MESH":
            ob.hide_render = not show_mesh
        elif ob.type == "GREASEPENCIL":
            ob.hide_render = ob.name not in show_gp
    r.filepath = str(path)
    scene.frame_set(frame)
    bpy.ops.render.render(write_still=True)
    return np.asarray(Image.open(path).convert("RGB"))


def label(img: np.ndarray, text: str) -> np.ndarray:
    from PIL import ImageDraw

    im = Image.fromarray(img)
    ImageDraw.Draw(im).text((4, 2), text, fill=(200, 30, 30))
    return np.asarray(im)


def main(out: Path) -> None:
    addon.register()
    prefs.override(sdk_path=str(ROOT / "sdk"), embed_seconds=4.0, embed_steps=30)
    scene, _, _ = demo_scene.build_scene(frames=48, resolution=(320, 240))
    tmp = Path(tempfile.mkdtemp())
    s = scene.linestyle
    s.output_dir = str(tmp / "frames")
    scene.frame_set(21)
    for name in ("contours", "suggestive", "ridges", "valleys", "apparent"):
        setattr(s, f"npr_{name}", name in ("contours", "suggestive"))
    s.npr_level = 1
    bpy.ops.linestyle.npr_preview()
    sketch = workbench(scene, tmp / "sketch.png", 21, show_gp=(ops.SKETCH,), size=(640, 480))
    bpy.ops.linestyle.add_keyframe()
    jobs.current().wait()
    frames = ",".join(map(str, SHOW))
    s.use_appearance = False
    s.output_dir = str(tmp / "generated")
    bpy.ops.linestyle.render(frames=frames)
    jobs.current().wait()
    s.use_appearance = True
    s.output_dir = str(tmp / "frames")
    bpy.ops.linestyle.render()
    job = jobs.current()
    job.wait()
    assert job.error is None, job.error_text
    rows = []
    for t in SHOW:
        shaded = workbench(scene, tmp / f"wb{t}.png", t)
        lines = np.asarray(
            Image.open(Path(s.output_dir) / f"frame.{t:04d}.png").convert("RGB").resize((320, 240))
        )
        generated = np.asarray(
            Image.open(tmp / "generated" / f"frame.{t:04d}.png").convert("RGB").resize((320, 240))
        )
        gp_only = workbench(scene, tmp / f"gp{t}.png", t, show_mesh=False, show_gp=(ops.RESULT,))
        both = workbench(scene, tmp / f"both{t}.png", t, show_gp=(ops.RESULT,))
        rows.append(
            np.concatenate(
                [
                    label(shaded, f"Workbench, frame {t}"),
                    label(generated, "as generated (appearance off)"),
                    label(lines, "linestyle frame (PNG, default)"),
                    label(gp_only, "Grease Pencil result"),
                    label(both, "Workbench + Grease Pencil"),
                ],
                axis=1,
            )
        )
    out.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate(rows, axis=0)).save(out / "blender_walkthrough.png")
    Image.fromarray(label(sketch, "keyframe sketch (NPR preview) at frame 21")).save(
        out / "blender_keyframe.png"
    )
    print("wrote", out / "blender_walkthrough.png", out / "blender_keyframe.png")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "images")
