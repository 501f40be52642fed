"""Saving USD layers without ever losing the old file: the one helper every USD write goes through.

``Sdf.Layer.Save()`` writes in place (USD renames its own temporary file over the old layer even
after a failed write, so a full disk leaves a 0-byte sidecar). :func:`save_layer` instead exports
the layer to a temporary file *with the same extension* beside the target (``.usdc`` stays crate,
``.usda`` stays text), fsyncs it, renames it over the target and fsyncs the folder; on any failure
the target is byte-identical and the error is one line (:class:`~linestyle.errors.OutputError`).

>>> from linestyle.usd import save_layer, layer_lock          # doctest: +SKIP
>>> with layer_lock("shot.linestyle.usda"):                   # doctest: +SKIP
...     layer = Sdf.Layer.FindOrOpen("shot.linestyle.usda"); edit(layer); save_layer(layer)
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from ..errors import OutputError, usd_reason
from ..imaging import atomic_write, commit_temp, discard_temp, file_lock, temp_beside

__all__ = ["layer_lock", "save_layer"]


def save_layer(layer, path: str | os.PathLike | None = None) -> Path:
    """Write ``layer`` to ``path`` (default: the layer's own file) atomically.

    Text layers (``.usda``) are serialised in memory and written through
    :func:`linestyle.imaging.atomic_write`; other formats are exported by USD to a temporary file
    of the same extension, then renamed. When ``path`` is the layer's own file, the in-memory layer
    is reloaded from the new file afterwards, so it is clean and equal to what is on disk.

    Returns the path written. Raises OutputError (disk full, read-only folder, USD refusing to
    write) with the old file untouched.
    """
    from pxr import Tf

    own = Path(layer.realPath) if layer.realPath else None
    target = Path(os.fspath(path)) if path is not None else own
    if target is None:
        raise OutputError(f"{layer.identifier}: an anonymous layer needs a path to be saved to")
    suffix = target.suffix or ".usda"
    if suffix == ".usda":
        try:
            text = layer.ExportToString()
        except Tf.ErrorException as exc:
            raise OutputError(
                f"{target}: USD cannot serialise the layer ({usd_reason(exc)})"
            ) from None
        with atomic_write(target, "w", suffix=suffix) as handle:
            handle.write(text)
    else:
        tmp = temp_beside(target, suffix)
        try:
            ok = layer.Export(tmp)
        except Tf.ErrorException as exc:
            discard_temp(tmp)
            raise OutputError(
                f"{target}: USD could not write the layer ({usd_reason(exc)}); "
                "free some space or choose another output folder"
            ) from None
        except BaseException:
            discard_temp(tmp)
            raise
        if not ok:
            discard_temp(tmp)
            raise OutputError(
                f"{target}: USD could not write the layer; free some space or "
                "choose another output folder"
            )
        commit_temp(tmp, target)
    if own is not None and _same(own, target):
        with contextlib.suppress(Tf.ErrorException):
            layer.Reload(force=True)  # clean, and equal to the file just written
    return target


def _same(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


@contextlib.contextmanager
def layer_lock(path: str | os.PathLike) -> Iterator[None]:
    """Serialise writers of the layer at ``path``: threads of this process (two studio requests)
    and other processes (the CLI and a studio) that take this lock run one at a time.

    Hold it around the whole read-modify-write (read the stored keyframes, change them, save).
    The lock is advisory: a program that does not take it is not stopped.
    """
    with file_lock(path):
        yield
