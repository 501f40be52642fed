"""USD plumbing shared by the reader and the keyframe store: finding ``pxr``, plugin registration.

``pxr`` is imported lazily, at the first thing that needs USD (:func:`require_usd`), and taken from
wherever the host has it — usd-core from ``pip install 'linestyle[usd]'``, or a DCC's own USD
(Blender, Houdini, Maya: linestyle never installs a second ``pxr`` over it). Its version is checked
against the floor once. Without any ``pxr``, commands that need USD raise
:class:`~linestyle.errors.MissingDependencyError` with the install line (exit 2), while
``import linestyle`` and the stage-free commands (``restyle``, ``strokes``) work.

The codeless ``LineStyleAPI`` schema (``usd_plugin/``) must be registered before pxr builds its schema
registry. :func:`ensure_plugins` registers it at first use; inside a host that built its registry
earlier, registration cannot take effect: the SDK then reads and writes the ``lineStyle:*``
attributes and ``apiSchemas`` metadata directly (see ``linestyle.usd``, the layers are the same) and
logs once how to make the schema known to the host (``PXR_PLUGINPATH_NAME``).
"""

from __future__ import annotations

import logging
from pathlib import Path

log = logging.getLogger(__name__)

PLUGIN_DIR = Path(__file__).resolve().parent / "usd_plugin"
USD_FLOOR = (0, 24, 3)  # usd-core 24.3, the floor in pyproject.toml's [usd] extra
_registered: bool | None = None
_checked = False


def require_usd(what: str = "this command"):
    """Import ``pxr`` (the host's, or usd-core), check its version once, register the plugin;
    return the ``pxr`` package. MissingDependencyError (one line, the install line) without it."""
    global _checked
    from .errors import INSTALL_USD, MissingDependencyError

    try:
        import pxr
        from pxr import Usd
    except ImportError as exc:
        raise MissingDependencyError(
            f"{what} needs USD (the pxr module: {exc}); install it with {INSTALL_USD}, or run "
            "inside a DCC whose Python provides pxr"
        ) from None
    if not _checked:
        version = tuple(int(v) for v in Usd.GetVersion())
        if version < USD_FLOOR:
            found = ".".join(str(v) for v in version[1:])
            raise MissingDependencyError(
                f"{what}: the pxr at {Path(pxr.__file__).parent} is USD {found}, older than "
                f"24.3; upgrade it ({INSTALL_USD}) or use a host with a newer USD"
            )
        _checked = True
    ensure_plugins()
    return pxr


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
        if not _registered:
            log.warning(
                "pxr built its schema registry before linestyle registered LineStyleAPI; sidecars "
                "are still read and written, but for the host's own prim.HasAPI/ApplyAPI set "
                "PXR_PLUGINPATH_NAME=%s before the host starts",
                PLUGIN_DIR,
            )
    except Exception as exc:  # a host with its own pxr may refuse; the SDK works without it
        log.debug("linestyle USD plugin not registered: %s", exc)
        _registered = False
    return _registered
