"""USD side of linestyle: the ``LineStyleAPI`` schema attributes and the sidecar keyframe layer.

``import linestyle`` registers the schema plugin (``usd_plugin/``) when pxr has not built its schema
registry yet; everything here works the same when it could not (a DCC that initialised pxr first),
because the ``lineStyle:*`` attributes are read and written directly (:mod:`.schema`).

>>> import linestyle.usd as lsu                                # doctest: +SKIP
>>> keys = lsu.load_keyframes("shot.usdc")                     # doctest: +SKIP
>>> keys.add(30, z30); lsu.save_keyframes("shot.usdc", keys)   # doctest: +SKIP
"""

from __future__ import annotations

from .layers import layer_lock, save_layer
from .schema import API_NAME, SCHEMA_VERSION, StyleSettings, has_api, plugin_registered
from .sidecar import (
    SIDECAR_SUFFIX,
    LineStyle,
    find_sidecar,
    is_sidecar,
    load_keyframes,
    load_style,
    save_keyframes,
    shot_of,
    sidecar_lock,
    sidecar_path,
)

__all__ = [
    "API_NAME",
    "SCHEMA_VERSION",
    "SIDECAR_SUFFIX",
    "LineStyle",
    "StyleSettings",
    "find_sidecar",
    "has_api",
    "is_sidecar",
    "layer_lock",
    "load_keyframes",
    "load_style",
    "plugin_registered",
    "save_keyframes",
    "save_layer",
    "shot_of",
    "sidecar_lock",
    "sidecar_path",
]
