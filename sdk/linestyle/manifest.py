"""The settings manifest of a rendered folder (``linestyle-render.json``).

Every ``linestyle render`` writes what decides the pixels of its frames — model fingerprint,
keyframes, style, stroke style, size, step, camera, visibility backend, package versions — into the
output folder. A farm chunk or a ``--resume`` into a folder rendered with other settings would
leave stale frames beside new ones, so it is refused with one line naming the first setting that
differs (:func:`check_manifest`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from .errors import OutputError

__all__ = ["MANIFEST_NAME", "check_manifest", "keyframes_digest", "read_manifest", "write_manifest"]

MANIFEST_NAME = "linestyle-render.json"
FORMAT = 1


def keyframes_digest(keys) -> str:
    """sha256 of what the frames depend on in a :class:`linestyle.Keyframes`: times, codes (bit for
    bit), interpolation and extrapolation — not the drawings' paths."""
    h = hashlib.sha256()
    h.update(json.dumps([keys.times, keys.extrapolate, bool(keys.ease)]).encode())
    h.update(np.ascontiguousarray(keys.codes, np.float32).tobytes())
    return h.hexdigest()


def versions() -> dict:
    """Versions of the packages whose arithmetic reaches the frames."""
    from importlib import metadata

    from . import __version__

    out = {"linestyle": __version__, "numpy": np.__version__}
    for name in ("onnxruntime", "scipy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def read_manifest(folder: str | Path) -> dict | None:
    path = Path(folder) / MANIFEST_NAME
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        raise OutputError(
            f"{path}: unreadable render manifest; delete it to re-render the folder"
        ) from None
    return data if isinstance(data, dict) else None


def differences(old: dict, new: dict) -> list[str]:
    """Names of the settings whose values differ between two manifests' ``settings``."""
    a, b = old.get("settings", {}), new.get("settings", {})
    return [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


def check_manifest(folder: str | Path, settings: dict, resume: bool) -> list[str]:
    """Compare ``settings`` with the folder's manifest.

    With ``resume``, a difference raises OutputError naming the setting (exit 2). Without it the
    folder is being re-rendered: the names of the changed settings are returned (the caller warns
    and rewrites the manifest).
    """
    old = read_manifest(folder)
    if old is None:
        return []
    changed = differences(old, {"settings": settings})
    if changed and resume:
        name = changed[0]
        was = old.get("settings", {}).get(name)
        now = settings.get(name)
        more = f" (and {len(changed) - 1} more)" if len(changed) > 1 else ""
        raise OutputError(
            f"{Path(folder) / MANIFEST_NAME}: --resume with a changed setting: {name} was "
            f"{was!r}, now {now!r}{more}; render into a new folder, or drop --resume to "
            "re-render every frame"
        )
    return changed


def write_manifest(folder: str | Path, settings: dict) -> Path:
    from .imaging import atomic_write

    path = Path(folder) / MANIFEST_NAME
    text = json.dumps({"format": FORMAT, "settings": settings}, indent=2, sort_keys=True)
    with atomic_write(path, "w") as f:
        f.write(text + "\n")
    return path
