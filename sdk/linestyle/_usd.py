"""USD plumbing shared by the reader and the keyframe store: plugin registration.

The codeless ``LineStyleAPI`` schema (``usd_plugin/``) must be registered before pxr builds its schema
registry, i.e. before the first stage is opened in the process. ``import linestyle`` calls
:func:`ensure_plugins`; inside a DCC that initialised pxr earlier registration is impossible, and the SDK
then reads and writes the ``lineStyle:*`` attributes directly (see ``linestyle.usd``).
"""

from __future__ import annotations

import logging
from pathlib import Path

log = logging.getLogger(__name__)

PLUGIN_DIR = Path(__file__).resolve().parent / "usd_plugin"
_registered: bool | None = None


def ensure_plugins() -> bool:
    """Register the linestyle USD plugin once; return whether it is registered."""
    global _registered
    if _registered is not None:
        return _registered
    _registered = False
    if not (PLUGIN_DIR / "plugInfo.json").is_file():
        return False
    try:
        from pxr import Plug, Usd

        Plug.Registry().RegisterPlugins(str(PLUGIN_DIR))
        # Registration succeeds even after pxr built its schema registry, but the schema then stays
        # unknown (a DCC that initialised pxr first): ask the registry, not the plug-in system.
        _registered = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("LineStyleAPI") is not None
    except Exception as exc:  # a host with its own pxr may refuse; the SDK works without it
        log.debug("linestyle USD plugin not registered: %s", exc)
        _registered = False
    return _registered
