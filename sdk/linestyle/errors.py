"""User-facing errors.

Every mistake a user can make (a missing file, a prim that is not a camera, a frame outside the shot)
raises a subclass of :class:`LineStyleError` whose message is one line that names the file, the prim
or the frame and says what to do. The CLI prints the message and exits with status 2; it never shows
a traceback for these.
"""

from __future__ import annotations

import re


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


class MissingDependencyError(LineStyleError):
    """An optional part of linestyle is not installed (USD's ``pxr``, the training toolkit); the
    message is the install line."""


INSTALL_USD = "pip install 'linestyle[usd]'"
INSTALL_TRAIN = "pip install 'linestyle[train]'"


_USD_ERROR = re.compile(r"Error in '[^']*' at line \d+ in file [^:]+ : '(.*?)'\s*$", re.S)
_GENERIC_REASONS = ("Failed to open layer", "Cannot open layer", "Could not open")


def _error_text(exc: BaseException | str) -> str:
    """``str(exc)``, or what can be read of a Tf error whose text is not valid UTF-8 (its
    commentary then fails to decode: the file itself holds bytes that are not text)."""
    try:
        return str(exc)
    except Exception:
        pass
    parts = []
    for error in getattr(exc, "args", ()):
        try:
            parts.append(str(error.commentary))
        except Exception:
            parts.append("the file holds bytes that are not UTF-8 text")
    return "\n".join(f"Error in '' at line 0 in file x : '{p}'" for p in parts) or "unreadable"


def usd_reason(exc: BaseException | str, limit: int = 200) -> str:
    """USD's own reason for an error, as one line: the text of its last specific diagnostic, without
    the C++ location prefix (``Error in '…UsdStage::Open' at line 1287 in file …``).

    ``"crate file corrupt, possibly truncated"``, ``"3:20: Error parsing simple value …"``: the most
    specific reason USD gave (the first one that is not a generic "Failed to open layer"), with the
    file's own path removed from its front (the caller names the file).
    """
    text = _error_text(exc)
    reasons = []
    for block in re.split(r"\n\s*(?=Error in ')", "\n" + text.strip()):
        block = block.strip()
        if not block:
            continue
        match = _USD_ERROR.match(block)
        reasons.append(match.group(1) if match else block)
    reasons = [" ".join(r.split()) for r in reasons if r.strip()]
    specific = [r for r in reasons if not r.startswith(_GENERIC_REASONS)]
    located = [r for r in specific if re.search(r":\d+:\d+: ", r)]  # the parser's line:column
    reason = (located or specific or reasons or ["unreadable"])[0]
    # "/path/shot.usda:3:20: Error parsing …" → "3:20: Error parsing …"
    reason = re.sub(r"^(?:/|[A-Za-z]:\\)\S*?(?=:\d+:\d+:)", "", reason).lstrip(":").strip()
    if len(reason) > limit:
        reason = reason[: limit - 1] + "…"
    return reason
