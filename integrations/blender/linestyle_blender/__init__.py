"""linestyle for Blender: style keyframes drawn with Grease Pencil, the whole shot drawn by the SDK.

Properties → Render → linestyle: *Shot* (the scene exported with Blender's USD exporter, cached),
*Keyframes* (draw over the camera view with Grease Pencil, Add Keyframe embeds it), *NPR Preview*
(the project's NPR lines as a starting drawing), *Render* (every frame in a background thread, as an
image sequence and a Grease Pencil object, optionally SVG and USD curves). See docs/blender.md.
"""

from __future__ import annotations

import bpy

from . import ops, prefs, props, ui

_classes = (*prefs.classes, *props.classes, *ops.classes, *ui.classes)


def register() -> None:
    for cls in _classes:
        bpy.utils.register_class(cls)
    props.register()


def unregister() -> None:
    from . import jobs, workers
    from .shot import SESSION

    job = jobs.current()
    if job is not None:
        job.cancel()
    props.unregister()
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)
    SESSION.close()
    workers.close()
