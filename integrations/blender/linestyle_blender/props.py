"""Scene data of the add-on: keyframes (embedded, stored in the .blend) and render settings."""

from __future__ import annotations

import json

import bpy
import numpy as np

FAMILIES = (
    ("contours", "Contours", "Silhouettes and occluding contours (with mesh boundaries)"),
    ("suggestive", "Suggestive", "Suggestive contours"),
    ("ridges", "Ridges", "Ridges"),
    ("valleys", "Valleys", "Valleys"),
    ("apparent", "Apparent ridges", "Apparent ridges"),
)


def _code_to_text(code) -> str:
    # float32 → Python float is exact, and repr round-trips a float: the code survives bit for bit.
    return json.dumps([float(v) for v in np.asarray(code, dtype=np.float32).reshape(-1)])


class LINESTYLE_Keyframe(bpy.types.PropertyGroup):
    """One style keyframe: the frame, the embedded style code and the drawing it came from."""

    frame: bpy.props.FloatProperty(name="Frame", description="Scene frame of the keyframe")
    code_json: bpy.props.StringProperty(name="Style code", description="float32 code as JSON")
    strokes_json: bpy.props.StringProperty(
        name="Drawing", description="The keyframe drawing as vector strokes (JSON, model pixels)"
    )
    drawing_width: bpy.props.IntProperty(name="Drawing width", default=256)
    drawing_height: bpy.props.IntProperty(name="Drawing height", default=256)
    report_json: bpy.props.StringProperty(name="Embedding report", description="JSON")
    model_fingerprint: bpy.props.StringProperty(name="Model", description="Bundle fingerprint")
    appearance_json: bpy.props.StringProperty(
        name="Stroke appearance",
        description="Width, taper, dashes and pressure profile learned from the drawing (JSON)",
    )

    @property
    def code(self) -> np.ndarray:
        return np.asarray(json.loads(self.code_json or "[]"), dtype=np.float32)

    @code.setter
    def code(self, value) -> None:
        self.code_json = _code_to_text(value)

    def strokes(self, Stroke) -> list:
        data = json.loads(self.strokes_json or "[]")
        return [
            Stroke(
                np.asarray(s["points"], float),
                np.asarray(s["thickness"], float),
                id=s.get("id"),
                family=s.get("family"),
            )
            for s in data
        ]

    def set_strokes(self, strokes, size) -> None:
        self.strokes_json = json.dumps(
            [
                {
                    "id": s.id,
                    "family": s.family,
                    "points": np.round(s.points, 3).tolist(),
                    "thickness": np.round(s.thickness, 3).tolist(),
                }
                for s in strokes
            ]
        )
        self.drawing_width, self.drawing_height = int(size[0]), int(size[1])

    @property
    def report(self) -> dict:
        return json.loads(self.report_json) if self.report_json else {}

    @property
    def appearance(self) -> dict | None:
        return json.loads(self.appearance_json) if self.appearance_json else None


class LINESTYLE_Settings(bpy.types.PropertyGroup):
    keyframes: bpy.props.CollectionProperty(type=LINESTYLE_Keyframe)
    active_keyframe: bpy.props.IntProperty(name="Active keyframe", default=0)

    output_dir: bpy.props.StringProperty(
        name="Output",
        description="Folder of the rendered frames (frame.0001.png …); empty: beside the .blend",
        subtype="DIR_PATH",
        default="//linestyle/",
    )
    write_images: bpy.props.BoolProperty(
        name="Image sequence", description="Write frame.NNNN.png", default=True
    )
    write_gp: bpy.props.BoolProperty(
        name="Grease Pencil",
        description="Put the vectorised strokes of every frame in a Grease Pencil object",
        default=True,
    )
    write_svg: bpy.props.BoolProperty(name="SVG", description="Write frame.NNNN.svg", default=False)
    write_usd_curves: bpy.props.BoolProperty(
        name="USD curves",
        description="Write strokes.usda: the strokes of every frame as time-sampled BasisCurves",
        default=False,
    )
    use_appearance: bpy.props.BoolProperty(
        name="Keyframe appearance",
        description="Redraw every frame's strokes in the appearance (width, taper, dashes, pen "
        "pressure) learned from the keyframe drawings; off: the strokes as generated",
        default=True,
    )
    step: bpy.props.IntProperty(
        name="Step", description="Render on ones (1), twos (2) …", default=1, min=1, max=8
    )
    interpolation: bpy.props.EnumProperty(
        name="Interpolation",
        items=(
            ("linear", "Linear", "Linear between keyframes"),
            ("ease", "Ease", "Smoothstep between keyframes"),
        ),
        default="linear",
    )
    extrapolation: bpy.props.EnumProperty(
        name="Outside keyframes",
        items=(
            ("hold", "Hold", "Hold the first/last keyframe's style"),
            ("linear", "Linear", "Continue the first/last segment"),
        ),
        default="hold",
    )
    sidecar_dir: bpy.props.StringProperty(
        name="Sidecar folder",
        description="Where 'Write sidecar' puts the shot, its sidecar layer and the keyframe drawings",
        subtype="DIR_PATH",
        default="//linestyle_shot/",
    )
    # NPR preview: which families, at which level (0 = most lines … 3 = fewest).
    npr_contours: bpy.props.BoolProperty(name="Contours", default=True)
    npr_suggestive: bpy.props.BoolProperty(name="Suggestive", default=False)
    npr_ridges: bpy.props.BoolProperty(name="Ridges", default=False)
    npr_valleys: bpy.props.BoolProperty(name="Valleys", default=False)
    npr_apparent: bpy.props.BoolProperty(name="Apparent ridges", default=False)
    npr_level: bpy.props.IntProperty(
        name="Level", description="0 = most lines … 3 = fewest", default=1, min=0, max=3
    )

    # Shown by the panels (written by the add-on, from the main thread only).
    status: bpy.props.StringProperty(name="Status", default="")
    progress: bpy.props.FloatProperty(name="Progress", subtype="PERCENTAGE", min=0, max=100)

    def npr_families(self) -> list[str]:
        return [name for name, _, _ in FAMILIES if getattr(self, f"npr_{name}")]


classes = (LINESTYLE_Keyframe, LINESTYLE_Settings)


def register() -> None:
    bpy.types.Scene.linestyle = bpy.props.PointerProperty(type=LINESTYLE_Settings)


def unregister() -> None:
    del bpy.types.Scene.linestyle
