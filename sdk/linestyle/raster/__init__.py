"""Visibility buffers: per pixel, which face is seen, where on it, and at what depth.

>>> import linestyle as ls
>>> seq = ls.open_stage("examples/shots/teapot_turntable.usdc")          # doctest: +SKIP
>>> raster = ls.raster.Rasterizer((512, 512))                            # doctest: +SKIP
>>> vbuf = raster.render(seq.frame(0))                                   # doctest: +SKIP
>>> normals = vbuf.interpolate(vertex_normals)            # (H, W, 3)    # doctest: +SKIP

A backend finds the face id per pixel centre — OpenGL through EGL (:mod:`.gl`) or Embree ray casting
(:mod:`.embree`) — and :mod:`.barycentric` solves the exact barycentrics and depth on that face, the
same way for both. :func:`motion_vectors` carries each pixel's surface point to the next frame.
Conventions (DESIGN §4): ``size = (width, height)``; arrays are ``(H, W)``, row 0 at the top.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, LineStyleError
from .barycentric import barycentrics
from .motion import motion_vectors

log = logging.getLogger(__name__)

__all__ = [
    "RENDERERS",
    "RasterError",
    "Rasterizer",
    "VisibilityBuffer",
    "motion_vectors",
    "visibility",
]

RENDERERS = ("auto", "gl", "embree")


class RasterError(LineStyleError):
    """A visibility backend is unavailable or was asked for something it cannot do."""


@dataclass(frozen=True, eq=False)
class VisibilityBuffer:
    """What each pixel centre sees.

    Attributes
    ----------
    face_id : (H, W) int64 index into ``faces`` of the visible face, −1 on background.
    barycentric : (H, W, 3) float32 weights of the face's corners (sum 1; 0 on background).
    depth : (H, W) float32 positive distance along the camera's viewing axis, 0 on background.
    mask : (H, W) bool, ``face_id >= 0``.
    front_facing : (H, W) bool, the visible face shows its counter-clockwise (outer) side; False on
        background and where the inside of an open mesh is seen.
    size : (width, height) pixels.
    backend : "gl" or "embree".
    time : the frame's time code.
    vertices, faces, camera : the frame's mesh and camera (for interpolation and hit points).
    """

    face_id: np.ndarray
    barycentric: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    front_facing: np.ndarray
    size: tuple[int, int]
    backend: str
    time: float = 0.0
    vertices: np.ndarray = field(default=None, repr=False)
    faces: np.ndarray = field(default=None, repr=False)
    camera: object = field(default=None, repr=False)
    # Compact covered-pixel form (row-major flat index, corner vertex ids, float64 weights).
    pixels: np.ndarray = field(default=None, repr=False)
    corners: np.ndarray = field(default=None, repr=False)
    weights: np.ndarray = field(default=None, repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.face_id.shape

    @property
    def coverage(self) -> float:
        """Fraction of pixels that see the mesh."""
        return float(self.mask.mean())

    def interpolate(self, vertex_values: np.ndarray, fill: float = 0.0) -> np.ndarray:
        """Interpolate per-vertex values over the image with the barycentrics.

        ``vertex_values (n,)`` → ``(H, W)``; ``(n, k)`` → ``(H, W, k)``; float32 unless the input is
        float64 (kept). Background pixels get ``fill``.
        """
        values = np.asarray(vertex_values)
        if values.shape[0] != len(self.vertices):
            raise ValueError(
                f"vertex_values has {values.shape[0]} rows but the mesh has {len(self.vertices)} "
                "vertices"
            )
        scalar = values.ndim == 1
        if scalar:
            values = values[:, None]
        values = values.reshape(len(values), -1)
        dtype = np.float64 if values.dtype == np.float64 else np.float32
        height, width = self.shape
        out = np.full((height * width, values.shape[1]), fill, dtype=dtype)
        if self.pixels.size:
            w = self.weights.astype(dtype, copy=False)
            gathered = values[self.corners].astype(dtype, copy=False)  # (k, 3, c)
            out[self.pixels] = np.einsum("kj,kjc->kc", w, gathered)
        out = out.reshape(height, width, -1)
        if scalar:
            return out[..., 0]
        return out.reshape((height, width) + np.asarray(vertex_values).shape[1:])

    def position(self, fill: float = np.nan) -> np.ndarray:
        """(H, W, 3) float64 world-space hit points (``fill`` on background)."""
        return self.interpolate(np.asarray(self.vertices, dtype=np.float64), fill=fill)

    @functools.cached_property
    def covered_positions(self) -> np.ndarray:
        """(k, 3) float64 world hit points of the covered pixels, in ``pixels`` order."""
        v = np.asarray(self.vertices, dtype=np.float64)
        return np.einsum("kj,kjc->kc", self.weights, v[self.corners])


def _make_backend(renderer: str, size: tuple[int, int]):
    if renderer not in RENDERERS:
        raise ConfigError(f"renderer {renderer!r} is not one of {', '.join(RENDERERS)}")
    if renderer in ("auto", "gl"):
        try:
            from .gl import GLBackend

            return GLBackend(size)
        except Exception as exc:
            if renderer == "gl":
                raise RasterError(
                    f"OpenGL renderer unavailable: {exc}; use --renderer embree"
                ) from None
            _log_fallback(str(exc))
    from .embree import EmbreeBackend

    return EmbreeBackend(size)


@functools.lru_cache(maxsize=1)
def _log_fallback_once(reason: str) -> None:
    log.warning("OpenGL visibility unavailable (%s); using embree", reason)


def _log_fallback(reason: str) -> None:
    _log_fallback_once(reason)
    log.debug("falling back to embree: %s", reason)


class Rasterizer:
    """A reusable visibility renderer for one image size.

    Parameters
    ----------
    size : (width, height) pixels, or N, or "WxH".
    renderer : "auto" (OpenGL if a context can be made, else embree, with a logged reason),
        "gl" or "embree".

    The GL context (or embree scene) is created once and reused: frames with the same topology only
    update vertices, rigid frames only a matrix. Use as a context manager or call :meth:`close`.
    """

    def __init__(self, size=(256, 256), renderer: str = "auto"):
        from ..imaging import parse_size

        try:
            self.size = parse_size(size)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        self.requested = renderer
        self._backend = _make_backend(renderer, self.size)
        self._adjacency: tuple | None = None

    def _neighbours(self, frame) -> np.ndarray | None:
        """Face adjacency of the frame's topology (cached while the topology stays the same)."""
        if len(frame.faces) == 0:
            return None
        if self._adjacency is None or self._adjacency[0] != frame.topology_key:
            from .barycentric import face_neighbours

            self._adjacency = (frame.topology_key, face_neighbours(frame.faces))
        return self._adjacency[1]

    @property
    def backend(self) -> str:
        """The backend in use: "gl" or "embree"."""
        return self._backend.name

    def face_ids(self, frame) -> np.ndarray:
        """(H, W) int64 face id per pixel centre, −1 on background."""
        try:
            return self._backend.face_ids(frame)
        except LineStyleError:
            raise
        except Exception as exc:
            if self.requested != "auto" or self._backend.name != "gl":
                raise
            # A driver failing mid-shot: keep going on embree rather than stopping the render.
            _log_fallback(f"GL render failed: {type(exc).__name__}: {exc}")
            self._backend.close()
            from .embree import EmbreeBackend

            self._backend = EmbreeBackend(self.size)
            return self._backend.face_ids(frame)

    def render(self, frame) -> VisibilityBuffer:
        """The :class:`VisibilityBuffer` of one :class:`~linestyle.stage.Frame`."""
        width, height = self.size
        face_id = self.face_ids(frame)
        faces = np.asarray(frame.faces)
        pixels, fid, weights, depth, front = barycentrics(
            face_id, frame.vertices, faces, frame.camera, self.size, self._neighbours(frame)
        )
        face_id = face_id.reshape(-1).copy()
        face_id[pixels] = fid
        face_id = face_id.reshape(height, width)
        bary = np.zeros((height * width, 3), np.float32)
        bary[pixels] = weights
        depth_image = np.zeros(height * width, np.float32)
        depth_image[pixels] = depth
        front_facing = np.zeros(height * width, bool)
        front_facing[pixels] = front
        return VisibilityBuffer(
            face_id=face_id,
            barycentric=bary.reshape(height, width, 3),
            depth=depth_image.reshape(height, width),
            mask=face_id >= 0,
            front_facing=front_facing.reshape(height, width),
            size=self.size,
            backend=self.backend,
            time=float(frame.time),
            vertices=frame.vertices,
            faces=faces,
            camera=frame.camera,
            pixels=pixels,
            corners=faces[fid],
            weights=weights,
        )

    __call__ = render

    def close(self) -> None:
        self._backend.close()

    def __enter__(self) -> Rasterizer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Rasterizer(size={self.size}, backend={self.backend!r})"


def visibility(frame, size=(256, 256), renderer: str = "auto") -> VisibilityBuffer:
    """One frame's :class:`VisibilityBuffer` (makes a throw-away :class:`Rasterizer`; reuse one for
    many frames)."""
    with Rasterizer(size, renderer) as raster:
        return raster.render(frame)
