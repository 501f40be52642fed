"""User-facing errors.

Every mistake a user can make (a missing file, a prim that is not a camera, a frame outside the shot)
raises a subclass of :class:`LineStyleError` whose message is one line that names the file, the prim
or the frame and says what to do. The CLI prints the message and exits with status 2; it never shows
a traceback for these.
"""

from __future__ import annotations


class LineStyleError(Exception):
    """Base class of every error caused by user input."""

    exit_code = 2


class StageError(LineStyleError):
    """A USD stage cannot be read as a shot (missing, not USD, no mesh, bad camera, bad points)."""


class ConfigError(LineStyleError):
    """An unknown config name, an override of a field that does not exist, a bad value."""


class BundleError(LineStyleError):
    """A model bundle is missing, corrupt, of another format version or fails its checksums."""


class DrawingError(LineStyleError):
    """A drawing cannot be read or is empty."""


class KeyframeError(LineStyleError):
    """A keyframe is outside the shot, has a code of the wrong size, or a sidecar is unreadable."""


class DatasetError(LineStyleError):
    """A dataset folder is not a dataset, or holds a different dataset than the one requested."""


class StrokeError(LineStyleError):
    """Stroke input is empty, a style is unknown, or a style-set file is malformed."""


class OutputError(LineStyleError):
    """An output path cannot be written."""
