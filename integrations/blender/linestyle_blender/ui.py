"""Panels in Properties → Render: Shot, Keyframes, NPR preview, Render."""

from __future__ import annotations

import bpy

from . import jobs
from .shot import SESSION


class LINESTYLE_UL_keyframes(bpy.types.UIList):
    bl_idname = "LINESTYLE_UL_keyframes"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.label(text=f"Frame {item.frame:g}", icon="KEYFRAME_HLT")
        report = item.report
        if report:
            row.label(text=f"loss {report.get('final_loss', 0):.4f}")
        if item.appearance_json:
            row.label(text="", icon="STROKE")
        op = row.operator("linestyle.keyframe_jump", text="", icon="TIME")
        op.index = index
        op = row.operator("linestyle.keyframe_delete", text="", icon="X")
        op.index = index


class _Panel:
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"


class LINESTYLE_PT_main(_Panel, bpy.types.Panel):
    bl_idname = "LINESTYLE_PT_main"
    bl_label = "linestyle"

    def draw(self, context):
        s = context.scene.linestyle
        layout = self.layout
        job = jobs.current()
        if jobs.is_running() and job is not None:
            row = layout.row()
            row.progress(factor=s.progress / 100.0, text=s.status or job.name)
            row.operator("linestyle.cancel", text="", icon="CANCEL")
        elif s.status:
            layout.label(text=s.status, icon="INFO")


class LINESTYLE_PT_shot(_Panel, bpy.types.Panel):
    bl_idname = "LINESTYLE_PT_shot"
    bl_label = "Shot"
    bl_parent_id = "LINESTYLE_PT_main"

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        col = layout.column()
        if scene.camera is None:
            col.label(text="Add a camera and make it the scene camera", icon="ERROR")
        else:
            col.label(text=f"Camera: {scene.camera.name}", icon="CAMERA_DATA")
        if SESSION.shot is not None:
            col.label(text=f"USD: {SESSION.exports} export(s), last {SESSION.export_seconds:.2f} s")
        row = col.row()
        row.enabled = not jobs.is_running()
        row.operator("linestyle.export_shot", icon="EXPORT").force = True


class LINESTYLE_PT_keyframes(_Panel, bpy.types.Panel):
    bl_idname = "LINESTYLE_PT_keyframes"
    bl_label = "Keyframes"
    bl_parent_id = "LINESTYLE_PT_main"

    def draw(self, context):
        layout = self.layout
        s = context.scene.linestyle
        busy = jobs.is_running()
        row = layout.row(align=True)
        row.enabled = not busy
        row.operator("linestyle.sketch", icon="GREASEPENCIL")
        row.operator("linestyle.add_keyframe", icon="KEYFRAME_HLT")
        layout.template_list(
            "LINESTYLE_UL_keyframes", "", s, "keyframes", s, "active_keyframe", rows=3
        )
        row = layout.row()
        row.prop(s, "interpolation")
        row.prop(s, "extrapolation")
        col = layout.column()
        col.enabled = not busy
        col.prop(s, "sidecar_dir")
        col.operator("linestyle.write_sidecar", icon="FILE")


class LINESTYLE_PT_npr(_Panel, bpy.types.Panel):
    bl_idname = "LINESTYLE_PT_npr"
    bl_label = "NPR Preview"
    bl_parent_id = "LINESTYLE_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        s = context.scene.linestyle
        col = layout.column(align=True)
        for name in ("contours", "suggestive", "ridges", "valleys", "apparent"):
            col.prop(s, f"npr_{name}")
        layout.prop(s, "npr_level")
        row = layout.row()
        row.enabled = not jobs.is_running()
        row.operator("linestyle.npr_preview", icon="OUTLINER_OB_GREASEPENCIL")


class LINESTYLE_PT_render(_Panel, bpy.types.Panel):
    bl_idname = "LINESTYLE_PT_render"
    bl_label = "Render"
    bl_parent_id = "LINESTYLE_PT_main"

    def draw(self, context):
        layout = self.layout
        s = context.scene.linestyle
        layout.prop(s, "output_dir")
        row = layout.row(align=True)
        row.prop(s, "write_images", toggle=True)
        row.prop(s, "write_gp", toggle=True)
        row.prop(s, "write_svg", toggle=True)
        row.prop(s, "write_usd_curves", toggle=True)
        row = layout.row()
        row.prop(s, "use_appearance")
        row.prop(s, "step")
        if jobs.is_running():
            row = layout.row()
            row.progress(factor=s.progress / 100.0, text=s.status)
            row.operator("linestyle.cancel", icon="CANCEL")
        else:
            layout.operator("linestyle.render", icon="RENDER_ANIMATION")


classes = (
    LINESTYLE_UL_keyframes,
    LINESTYLE_PT_main,
    LINESTYLE_PT_shot,
    LINESTYLE_PT_keyframes,
    LINESTYLE_PT_npr,
    LINESTYLE_PT_render,
)
