"""The host side of the SDK inside Blender: Blender's own ``pxr`` and the ``linestyle`` package.

Blender links its own USD and ships its Python bindings beside its Python modules
(``<blender>/<version>/python/lib/pythonX.Y/site-packages/pxr``). Inside the Blender application that
folder is on ``sys.path``; the ``bpy`` module from PyPI (headless Blender) keeps it out, so
:func:`ensure_pxr` adds it. ``usd-core`` must never be loaded next to Blender's USD (two copies of the
same C++ libraries in one process): :func:`ensure_pxr` refuses a ``pxr`` that is not Blender's.

The SDK comes from the extension's wheels (Blender installs them into the extension's site-packages)
or, for development, from a source checkout given in the add-on preferences (``sdk_path``).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import bpy

__all__ = ["HostError", "blender_pxr_dir", "ensure_pxr", "ensure_sdk", "sdk"]


class HostError(RuntimeError):
    """The SDK or Blender's pxr cannot be used; the message says what to do."""


def blender_pxr_dir() -> Path | None:
    """The folder holding Blender's bundled ``pxr`` package, or None."""
    local = Path(bpy.utils.resource_path("LOCAL"))
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    for candidate in (
        local / "python" / "lib" / version / "site-packages",
        local / "python" / "lib" / "site-packages",  # Windows layout
    ):
        if (candidate / "pxr" / "__init__.py").is_file():
            return candidate
    return None


def _is_inside(path: str | os.PathLike, folder: Path) -> bool:
    try:
        Path(path).resolve().relative_to(folder.resolve())
        return True
    except ValueError:
        return False


def ensure_pxr():
    """Import Blender's own ``pxr`` (adding its folder to ``sys.path`` when needed) and return it."""
    folder = blender_pxr_dir()
    loaded = sys.modules.get("pxr")
    if loaded is None:
        if folder is not None and str(folder) not in sys.path:
            sys.path.append(str(folder))
        try:
            import pxr as loaded  # noqa: F811
        except ImportError:
            raise HostError(
                "this Blender build has no USD Python module (pxr); use an official Blender 5.3+ build"
            ) from None
    if folder is not None and not _is_inside(loaded.__file__, folder):
        raise HostError(
            f"pxr is loaded from {Path(loaded.__file__).parent}, not from Blender; uninstall "
            "usd-core from Blender's Python (two USD libraries cannot share one process)"
        )
    return loaded


def ensure_sdk(sdk_path: str = ""):
    """Import ``linestyle`` (Blender's pxr first); ``sdk_path`` = a source checkout's ``sdk`` folder."""
    ensure_pxr()
    if sdk_path:
        folder = Path(bpy.path.abspath(sdk_path))
        if not (folder / "linestyle" / "__init__.py").is_file():
            raise HostError(
                f"{folder}: no linestyle package here; set the SDK folder in the add-on preferences "
                "to the 'sdk' folder of a linestyle checkout, or clear it to use the bundled wheels"
            )
        if str(folder) not in sys.path:
            sys.path.insert(0, str(folder))
    try:
        import linestyle
    except ImportError as exc:
        raise HostError(
            f"the linestyle SDK cannot be imported ({exc}); install the extension zip with its "
            "wheels, or set the SDK folder in the add-on preferences"
        ) from None
    return linestyle


def sdk():
    """The imported SDK, importing it with the preferences' SDK folder when needed."""
    if "linestyle" in sys.modules:
        return sys.modules["linestyle"]
    from . import prefs

    return ensure_sdk(prefs.get().sdk_path)
