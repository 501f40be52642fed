"""Image files, sizes and atomic writes: the one place where ink is inverted on read and write.

In memory a drawing is a float32 array with ink = 1.0 and paper = 0.0 (so the sparsity loss counts ink);
on disk it is black ink on white (DESIGN §4). Every file is written to a temporary name in the target
folder and renamed, so an interrupted run never leaves a half-written output.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .errors import DrawingError, OutputError

__all__ = [
    "atomic_write",
    "colormap",
    "commit_temp",
    "discard_temp",
    "file_lock",
    "output_error",
    "temp_beside",
    "write_bytes",
    "conform",
    "parse_size",
    "read_drawing",
    "to_uint8",
    "write_drawing",
    "write_png",
]


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # read once at import: os.umask is process-wide and not thread-safe


def output_error(path: str | os.PathLike, exc: OSError) -> OutputError:
    """The one-line :class:`OutputError` for an ``OSError`` met while writing ``path``."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
        advice = "free some space or choose another output folder"
        what = "disk full while writing"
    elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        advice = "check the folder's permissions or choose another output folder"
        what = "cannot write here"
    else:
        advice = "choose another output"
        what = "cannot write"
    return OutputError(f"{path}: {what} ({reason}); {advice}")


# Indirections the fault-injection tests replace (tests/hardening): every byte an output gets goes
# through a handle from _fdopen, every temp file is made durable by _fsync.
_fdopen = os.fdopen
_fsync = os.fsync


def temp_beside(path: str | os.PathLike, suffix: str = ".tmp") -> str:
    """Create an empty temporary file in ``path``'s folder (hidden, named after it) and return its
    name; the folder is created if needed. ``OSError`` becomes :class:`OutputError`."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise output_error(path, exc) from None
    return tmp


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # a platform without directory handles: the rename is still atomic
        return
    try:
        _fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(fd)


def commit_temp(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Make a finished temporary file durable and rename it over ``path``: fsync the file, give it
    the permissions a plain ``open()`` would, rename, fsync the folder (so the rename itself survives
    a power cut). On failure the temporary file is removed, ``path`` is untouched and the
    ``OSError`` becomes a one-line :class:`OutputError`."""
    path = Path(path)
    try:
        fd = os.open(tmp, os.O_RDONLY)
        try:
            _fsync(fd)
        finally:
            os.close(fd)
        # mkstemp creates 0600 files; give the output the permissions a plain open() would.
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except OSError as exc:
        discard_temp(tmp)
        raise output_error(path, exc) from None
    except BaseException:
        discard_temp(tmp)
        raise
    try:
        _fsync_dir(path.parent)
    except OSError as exc:  # the new file is in place; only its durability is in doubt
        raise output_error(path, exc) from None


def discard_temp(tmp: str | os.PathLike) -> None:
    """Remove a temporary file if it is still there (never raises)."""
    with contextlib.suppress(OSError):
        os.unlink(tmp)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb", suffix: str = ".tmp") -> Iterator:
    """Open a temporary file beside ``path``; on success fsync it, rename it to ``path`` and fsync
    the folder.

    Every ``OSError`` (disk full, read-only folder, permission) becomes a one-line
    :class:`~linestyle.errors.OutputError` naming ``path``; on any failure the temporary file is
    removed and ``path`` is left exactly as it was (byte-identical, or absent). ``suffix`` names the
    temporary file's extension (``".usda"`` where a writer picks the format by extension).
    """
    path = Path(path)
    tmp = temp_beside(path, suffix)
    try:
        encoding = None if "b" in mode else "utf-8"
        with _fdopen(os.open(tmp, os.O_WRONLY | os.O_TRUNC), mode, encoding=encoding) as handle:
            yield handle
            handle.flush()
    except OSError as exc:
        discard_temp(tmp)
        raise output_error(path, exc) from None
    except BaseException:
        discard_temp(tmp)
        raise
    commit_temp(tmp, path)


def write_bytes(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` (bytes, or text as UTF-8) to ``path`` atomically (:func:`atomic_write`)."""
    path = Path(path)
    if isinstance(data, str):
        data = data.encode("utf-8")
    with atomic_write(path) as handle:
        handle.write(data)
    return path


@contextlib.contextmanager
def file_lock(path: str | os.PathLike) -> Iterator[None]:
    """Hold an advisory lock for writing ``path``: other threads of this process and other
    processes (the CLI, a studio) that lock the same path wait until it is released.

    The lock file is ``.<name>.lock`` beside ``path``; it stays (removing it would race a waiter).
    Re-entrant within one thread.
    """
    key = os.path.abspath(path)
    with _LOCKS_GUARD:
        lock = _LOCKS.setdefault(key, threading.RLock())
    with lock:
        depth = _LOCK_DEPTH.get(key, 0)
        _LOCK_DEPTH[key] = depth + 1
        try:
            if depth:  # this thread already holds the file lock
                yield
                return
            target = Path(key)
            lock_path = target.with_name(f".{target.name}.lock")
            if not target.parent.is_dir():  # nothing can be written there yet: the caller says so
                yield
                return
            try:
                fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o666 & ~_UMASK)
            except OSError as exc:
                raise output_error(target, exc) from None
            try:
                try:
                    import fcntl
                except ImportError:  # Windows: the in-process lock alone
                    fcntl = None
                if fcntl is not None:
                    fcntl.flock(fd, fcntl.LOCK_EX)
                try:
                    yield
                finally:
                    if fcntl is not None:
                        fcntl.flock(fd, fcntl.LOCK_UN)
            finally:
                os.close(fd)
        finally:
            _LOCK_DEPTH[key] = depth


_LOCKS: dict[str, threading.RLock] = {}  # one re-entrant lock per absolute path written
_LOCKS_GUARD = threading.Lock()
_LOCK_DEPTH: dict[str, int] = {}  # only touched by the thread holding that path's RLock


def parse_size(text: str | int | tuple[int, int]) -> tuple[int, int]:
    """Parse ``"256"`` or ``"320x240"`` (or an int / pair) into ``(width, height)`` pixels."""
    if isinstance(text, tuple):
        width, height = text
    elif isinstance(text, int):
        width = height = text
    else:
        match = re.fullmatch(r"\s*(\d+)\s*(?:[xX]\s*(\d+))?\s*", str(text))
        if not match:
            raise ValueError(f"size {text!r} is not N or WxH (e.g. 256 or 384x256)")
        width = int(match.group(1))
        height = int(match.group(2) or match.group(1))
    if not (8 <= width <= 8192 and 8 <= height <= 8192):
        raise ValueError(f"size {width}x{height} is outside 8..8192 pixels")
    return int(width), int(height)


def to_uint8(values: np.ndarray) -> np.ndarray:
    """Map [0, 1] floats to uint8 with rounding and clipping."""
    return np.clip(np.rint(np.asarray(values, dtype=np.float32) * 255.0), 0, 255).astype(np.uint8)


def write_png(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write a uint8 (H,W), (H,W,3) or (H,W,4) array as PNG, atomically."""
    from PIL import Image

    image = np.asarray(image)
    if image.dtype != np.uint8:
        image = to_uint8(image)
    path = Path(path)
    with atomic_write(path) as handle:
        Image.fromarray(image).save(handle, format="PNG")
    return path


def write_drawing(path: str | os.PathLike, ink: np.ndarray, transparent: bool = False) -> Path:
    """Write a drawing (H,W) float32 with ink = 1 as black ink on white (or on transparent)."""
    ink = np.clip(np.asarray(ink, dtype=np.float32), 0.0, 1.0)
    if ink.ndim != 2:
        raise ValueError(f"a drawing is (H, W); got shape {ink.shape}")
    if transparent:
        rgba = np.zeros(ink.shape + (4,), np.uint8)
        rgba[..., 3] = to_uint8(ink)
        return write_png(path, rgba)
    return write_png(path, to_uint8(1.0 - ink))


def conform(ink: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Fit a drawing (H,W, ink = 1) into ``size = (width, height)`` the way the camera's window is
    conformed (CameraUtil fit): scaled uniformly until it fills one axis, centred, padded with paper —
    never stretched. A drawing made over the camera's 3:2 view lands where that view lies in a square
    model frame."""
    from PIL import Image

    ink = np.asarray(ink, dtype=np.float32)
    h, w = ink.shape
    width, height = size
    if (w, h) == (width, height):
        return ink
    scale = min(width / w, height / h)
    nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
    img = Image.fromarray(ink, mode="F")
    resample = Image.BOX if scale < 1 else Image.BILINEAR
    scaled = np.asarray(img.resize((nw, nh), resample), dtype=np.float32)
    out = np.zeros((height, width), np.float32)
    top, left = (height - nh) // 2, (width - nw) // 2
    out[top : top + nh, left : left + nw] = scaled
    return np.clip(out, 0.0, 1.0)


#: the most pixels a drawing file may have (16k x 16k would be 1 GB of float32); checked from the
#: header before decoding
MAX_DRAWING_PIXELS = 64 * 1024 * 1024


def _gray_by_value(img) -> np.ndarray:
    """(H,W) float32 in [0, 1] from any opaque mode, by value: 16- and 32-bit grey are scaled by
    their range (``convert("L")`` would clip them), palettes are looked up, colour is averaged."""
    mode = img.mode
    if mode.startswith("I;16"):
        return np.asarray(img, dtype=np.float32) / 65535.0
    if mode == "I":  # 32-bit container; 16-bit PNGs load as this
        values = np.asarray(img, dtype=np.float64)
        top = 65535.0 if values.max(initial=0) > 255 else 255.0
        return np.clip(values / top, 0.0, 1.0).astype(np.float32)
    if mode == "F":
        values = np.asarray(img, dtype=np.float32)
        top = 1.0 if values.max(initial=0) <= 1.0 else 255.0
        return np.clip(values / top, 0.0, 1.0)
    if mode in ("1", "L"):
        return np.asarray(img.convert("L"), dtype=np.float32) / 255.0
    rgb = np.asarray(img.convert("RGB"), dtype=np.float32) / 255.0  # P, CMYK, YCbCr, LAB, HSV
    return rgb.mean(axis=-1)


def _looks_inverted(gray: np.ndarray) -> bool:
    """White lines on a black sheet: the paper (most of the sheet and its border) is dark."""
    if gray.size < 16:
        return False
    border = np.concatenate([gray[0], gray[-1], gray[:, 0], gray[:, -1]])
    return bool(np.median(gray) < 0.35 and np.median(border) < 0.35 and gray.max() > 0.5)


def read_drawing(path: str | os.PathLike, size: tuple[int, int] | None = None) -> np.ndarray:
    """Read a drawing file as (H,W) float32 with ink = 1.0, paper = 0.0.

    Grayscale and RGB files: dark pixels are ink; 16-bit grey and palette images are read by value.
    RGBA files with any transparency: ink is opaque dark paint (or the alpha itself for light
    strokes on a transparent sheet). A sheet of light lines on dark paper is flipped, with a
    one-line warning. ``size`` = (width, height) conforms the drawing to that frame with
    :func:`conform` (fit, never stretch). Files over :data:`MAX_DRAWING_PIXELS` (from the header),
    decompression bombs, oversized text chunks and truncated files raise :class:`DrawingError`.
    """
    import logging
    import warnings

    from PIL import Image

    path = Path(path)
    if not path.is_file():
        raise DrawingError(f"{path}: drawing not found; give the path of a PNG or JPEG file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as img:
                width, height = img.size
                if width * height > MAX_DRAWING_PIXELS:
                    raise DrawingError(
                        f"{path}: {width}x{height} pixels is over the {MAX_DRAWING_PIXELS}-pixel "
                        "limit of a drawing; scale it down"
                    )
                img.load()
                if img.mode in ("RGBA", "LA", "PA") or (
                    img.mode == "P" and "transparency" in img.info
                ):
                    rgba = np.asarray(img.convert("RGBA"), dtype=np.float32) / 255.0
                    alpha = rgba[..., 3]
                    if alpha.min() < 1.0:
                        darkness = 1.0 - rgba[..., :3].mean(axis=-1)
                        ink = alpha * np.maximum(darkness, 0.0)
                        # A transparent sheet with white strokes would read as empty: use alpha.
                        if ink.max() < 0.05 and alpha.max() > 0.5:
                            ink = alpha
                        ink = np.clip(ink, 0.0, 1.0).astype(np.float32)
                        return conform(ink, size) if size is not None else ink
                gray = _gray_by_value(img)
    except DrawingError:
        raise
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise DrawingError(
            f"{path}: too many pixels to decode safely (a decompression bomb?); scale it down"
        ) from None
    except MemoryError:
        raise DrawingError(f"{path}: too large to decode in memory; scale it down") from None
    except Exception as exc:  # Pillow raises OSError, ValueError (text chunks), SyntaxError, ...
        reason = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise DrawingError(
            f"{path}: not a readable image ({reason}); save it as PNG or JPEG"
        ) from None
    if gray.size == 0:
        raise DrawingError(f"{path}: the image is empty (0 pixels)")
    if _looks_inverted(gray):
        logging.getLogger(__name__).warning(
            "%s: light lines on a dark sheet; reading it inverted (ink = the light lines)", path
        )
        gray = 1.0 - gray
    ink = (1.0 - gray).astype(np.float32)
    return conform(ink, size) if size is not None else ink


def colormap(
    values: np.ndarray,
    lo: float | None = None,
    hi: float | None = None,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """Colour-map a scalar field blue (low) → white → red (high), like the paper's supp. Fig. 2.

    Returns (H,W,3) uint8; pixels outside ``mask`` are white.
    """
    values = np.asarray(values, dtype=np.float32)
    finite = values[mask] if mask is not None else values
    finite = finite[np.isfinite(finite)]
    if lo is None:
        lo = float(finite.min()) if finite.size else 0.0
    if hi is None:
        hi = float(finite.max()) if finite.size else 1.0
    t = np.clip((values - lo) / max(hi - lo, 1e-12), 0.0, 1.0)
    # A diverging ramp through a light middle: blue (0.23,0.30,0.75) → (0.87,0.87,0.87) → red.
    stops = np.array(
        [
            [0.23, 0.30, 0.75],
            [0.55, 0.69, 0.99],
            [0.87, 0.87, 0.87],
            [0.96, 0.60, 0.48],
            [0.71, 0.02, 0.15],
        ],
        dtype=np.float32,
    )
    pos = t * (len(stops) - 1)
    i0 = np.clip(np.floor(pos).astype(np.int64), 0, len(stops) - 2)
    frac = (pos - i0)[..., None]
    rgb = stops[i0] * (1.0 - frac) + stops[i0 + 1] * frac
    out = to_uint8(rgb)
    if mask is not None:
        out[~mask] = 255
    return out
