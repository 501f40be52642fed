"""Image files, sizes and atomic writes: the one place where ink is inverted on read and write.

In memory a drawing is a float32 array with ink = 1.0 and paper = 0.0 (so the sparsity loss counts ink);
on disk it is black ink on white (DESIGN §4). Every file is written to a temporary name in the target
folder and renamed, so an interrupted run never leaves a half-written output.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .errors import DrawingError, OutputError

__all__ = [
    "atomic_write",
    "colormap",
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


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb") -> Iterator:
    """Open a temporary file beside ``path``; on success fsync it and rename it to ``path``.

    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OutputError(
            f"{path}: cannot write here ({exc.strerror}); choose another output"
        ) from None
    try:
        with os.fdopen(fd, mode) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        # mkstemp creates 0600 files; give the output the permissions a plain open() would.
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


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


def read_drawing(path: str | os.PathLike, size: tuple[int, int] | None = None) -> np.ndarray:
    """Read a drawing file as (H,W) float32 with ink = 1.0, paper = 0.0.

    Grayscale and RGB files: dark pixels are ink. RGBA files with any transparency: ink is opaque
    dark paint (or the alpha itself for light strokes on a transparent sheet). ``size`` = (width,
    height) conforms the drawing to that frame with :func:`conform` (fit, never stretch).
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise DrawingError(f"{path}: drawing not found; give the path of a PNG or JPEG file")
    try:
        with Image.open(path) as img:
            img.load()
            if img.mode in ("RGBA", "LA") or (img.mode == "P" and "transparency" in img.info):
                rgba = np.asarray(img.convert("RGBA"), dtype=np.float32) / 255.0
                alpha = rgba[..., 3]
                if alpha.min() < 1.0:
                    darkness = 1.0 - rgba[..., :3].mean(axis=-1)
                    ink = alpha * np.maximum(darkness, 0.0)
                    # A transparent sheet with white strokes would read as empty: fall back to alpha.
                    if ink.max() < 0.05 and alpha.max() > 0.5:
                        ink = alpha
                    ink = np.clip(ink, 0.0, 1.0).astype(np.float32)
                    return conform(ink, size) if size is not None else ink
            gray = np.asarray(img.convert("L"), dtype=np.float32) / 255.0
    except (UnidentifiedImageError, OSError) as exc:
        raise DrawingError(
            f"{path}: not a readable image ({exc}); save it as PNG or JPEG"
        ) from None
    if gray.size == 0:
        raise DrawingError(f"{path}: the image is empty (0 pixels)")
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
