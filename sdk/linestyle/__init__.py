"""linestyle — line-drawing animation of USD shots in an artist's own style.

The runtime SDK: read a shot, compute geometry maps and NPR lines, run the learned style space through
ONNX Runtime, interpolate keyframes and render every frame — on a CPU, with no PyTorch.

>>> import linestyle as ls
>>> seq = ls.open_stage("shot.usd")                       # doctest: +SKIP
>>> maps = ls.geometry_maps(seq, seq.time_codes[0], size=(256, 256))   # doctest: +SKIP

Public names are imported lazily so that ``import linestyle`` stays fast and light.
"""

from __future__ import annotations

import importlib
import importlib.util

__version__ = "0.1.0"

# Nothing process-wide happens here (no environment variables, no logging configuration): the
# OpenGL platform is chosen only when the SDK makes its own context (raster/gl.py).
from . import _usd  # noqa: E402
from .errors import (  # noqa: E402
    BundleError,
    ConfigError,
    DatasetError,
    DrawingError,
    KeyframeError,
    LineStyleError,
    OutputError,
    StageError,
    StrokeError,
)

# The schema plugin must be registered before pxr builds its schema registry (DESIGN §6), so it is
# registered now when a pxr is importable (the host's own, or usd-core); without one, import still
# works and commands that need USD say how to install it (_usd.require_usd, which also checks the
# version at first use).
if importlib.util.find_spec("pxr") is not None:
    _usd.ensure_plugins()
# ``linestyle.render`` is both a module and the function integrators call: bind the function now,
# after the submodule import, so a later ``import linestyle.render`` cannot shadow it.
from .render import render  # noqa: E402

_LAZY = {
    "open_stage": ("stage", "open_stage"),
    "Sequence": ("stage", "Sequence"),
    "Frame": ("stage", "Frame"),
    "Camera": ("stage", "Camera"),
    "geometry_maps": ("maps", "geometry_maps"),
    "GeometryMaps": ("maps", "GeometryMaps"),
    "load_model": ("model", "load_model"),
    "Model": ("model", "Model"),
    "Keyframes": ("keyframes", "Keyframes"),
    "LineSets": ("linesets", "LineSets"),
    "render_line_sets": ("linesets", "render_line_sets"),
}
_SUBMODULES = {
    "curvature",
    "view",
    "mesh",
    "raster",
    "maps",
    "npr",
    "model",
    "bundle",
    "embed",
    "keyframes",
    "linesets",
    "render",
    "strokes",
    "usd",
    "dataset",
    "imaging",
    "stage",
    "gaussian",
    "studio",
    "testing",
}

__all__ = sorted(
    list(_LAZY)
    + [
        "render",
        "BundleError",
        "ConfigError",
        "DatasetError",
        "DrawingError",
        "KeyframeError",
        "LineStyleError",
        "OutputError",
        "StageError",
        "StrokeError",
        "__version__",
    ]
)


def __getattr__(name: str):
    if name in _LAZY:
        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(f".{module}", __name__), attr)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        module = importlib.import_module(f".{name}", __name__)
        globals()[name] = module
        return module
    raise AttributeError(f"module 'linestyle' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY) | _SUBMODULES)
