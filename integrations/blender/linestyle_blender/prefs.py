"""Add-on preferences: where the SDK and the model come from, threads, embedding budget."""

from __future__ import annotations

import bpy

ADDON = __package__


class LINESTYLE_AddonPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON

    sdk_path: bpy.props.StringProperty(
        name="SDK folder",
        description="For development: the 'sdk' folder of a linestyle checkout (empty: the extension's wheels)",
        subtype="DIR_PATH",
        default="",
    )
    model_path: bpy.props.StringProperty(
        name="Model bundle",
        description="A linestyle model bundle folder or .zip (empty: the bundled default model)",
        subtype="FILE_PATH",
        default="",
    )
    threads: bpy.props.IntProperty(
        name="Threads",
        description="ONNX Runtime threads (0: automatic; the embedding uses every core, a "
        "render the cores beside its stroke work)",
        default=0,
        min=0,
        max=256,
    )
    embed_seconds: bpy.props.FloatProperty(
        name="Embedding time",
        description="Seconds the keyframe embedding may refine the style code (L-BFGS)",
        default=4.0,
        min=0.0,
        max=600.0,
    )
    embed_steps: bpy.props.IntProperty(
        name="Embedding steps", description="Most L-BFGS iterations", default=40, min=0, max=1000
    )
    stroke_worker: bpy.props.BoolProperty(
        name="Stroke worker process",
        description="Vectorise and restyle part of the frames in a second Python process (uses a "
        "second core; off: all stroke work in Blender's process)",
        default=True,
    )

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "sdk_path")
        layout.prop(self, "model_path")
        row = layout.row()
        row.prop(self, "threads")
        row.prop(self, "embed_seconds")
        row.prop(self, "embed_steps")
        layout.prop(self, "stroke_worker")


class _Defaults:
    """The preferences' defaults, when the add-on runs without a preferences entry (scripts)."""

    def __init__(self):
        for name in (
            "sdk_path",
            "model_path",
            "threads",
            "embed_seconds",
            "embed_steps",
            "stroke_worker",
        ):
            setattr(self, name, LINESTYLE_AddonPreferences.bl_rna.properties[name].default)


_override: dict = {}


def get():
    """The add-on preferences (or their defaults), with any :func:`override` applied."""
    addon = bpy.context.preferences.addons.get(ADDON)
    values = addon.preferences if addon is not None else _Defaults()
    if not _override:
        return values
    merged = _Defaults()
    for name in vars(merged):
        setattr(merged, name, _override.get(name, getattr(values, name)))
    return merged


def override(**values) -> None:
    """Set preference values for this session without touching the user's preferences (tests)."""
    _override.update(values)


classes = (LINESTYLE_AddonPreferences,)
