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

    Attributes (the dense images are built on first access from the compact form)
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

    Compact form, over the k covered pixels in row-major order: ``pixels (k,)`` flat indices,
    ``corners (k, 3)`` vertex ids of the seen face, ``weights (k, 3)`` float64 barycentrics,
    ``depths (k,)`` float64 view depths, ``front (k,)`` bool.
    """

    face_id: np.ndarray
    size: tuple[int, int]
    backend: str
    time: float
    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    camera: object = field(repr=False)
    pixels: np.ndarray = field(repr=False)
    corners: np.ndarray = field(repr=False)
    weights: np.ndarray = field(repr=False)
    depths: np.ndarray = field(repr=False)
    front: np.ndarray = field(repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.face_id.shape

    def _dense(self, values: np.ndarray, dtype, fill=0) -> np.ndarray:
        height, width = self.shape
        out = np.full((height * width,) + values.shape[1:], fill, dtype=dtype)
        out[self.pixels] = values
        return out.reshape((height, width) + values.shape[1:])

    @functools.cached_property
    def mask(self) -> np.ndarray:
        return self.face_id >= 0

    @functools.cached_property
    def barycentric(self) -> np.ndarray:
        return self._dense(self.weights, np.float32)

    @functools.cached_property
    def depth(self) -> np.ndarray:
        return self._dense(self.depths, np.float32)

    @functools.cached_property
    def front_facing(self) -> np.ndarray:
        return self._dense(self.front, bool, False)

    @property
    def coverage(self) -> float:
        """Fraction of pixels that see the mesh."""
        return float(self.pixels.size / max(self.face_id.size, 1))

    @functools.cached_property
    def _weights32(self) -> np.ndarray:
        return np.ascontiguousarray(self.weights.T, dtype=np.float32)

    def interpolate_covered(self, vertex_values: np.ndarray) -> np.ndarray:
        """Per-vertex values ``(n,)`` or ``(n, c)`` at the covered pixels: ``(k,)`` or ``(k, c)``.

        float32 unless the input is float64 (then computed and returned in float64).
        """
        values = np.asarray(vertex_values)
        if values.shape[0] != len(self.vertices):
            raise ValueError(
                f"vertex_values has {values.shape[0]} rows but the mesh has {len(self.vertices)} "
                "vertices"
            )
        if values.dtype == np.float64:
            w = self.weights.T
        else:
            values = values.astype(np.float32, copy=False)
            w = self._weights32
        shape = (slice(None),) + (None,) * (values.ndim - 1)
        c = self.corners
        out = w[0][shape] * values[c[:, 0]]
        out += w[1][shape] * values[c[:, 1]]
        out += w[2][shape] * values[c[:, 2]]
        return out

    def interpolate(self, vertex_values: np.ndarray, fill: float = 0.0) -> np.ndarray:
        """Interpolate per-vertex values over the image with the barycentrics.

        ``vertex_values (n,)`` → ``(H, W)``; ``(n, k…)`` → ``(H, W, k…)``; float32 unless the input
        is float64 (kept). Background pixels get ``fill``.
        """
        covered = self.interpolate_covered(vertex_values)
        return self._dense(covered, covered.dtype, fill)

    def position(self, fill: float = np.nan) -> np.ndarray:
        """(H, W, 3) float64 world-space hit points (``fill`` on background)."""
        return self._dense(self.covered_positions, np.float64, fill)

    @functools.cached_property
    def covered_positions(self) -> np.ndarray:
        """(k, 3) float64 world hit points of the covered pixels, in ``pixels`` order."""
        return self.interpolate_covered(np.asarray(self.vertices, dtype=np.float64))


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
        """(H, W) int64 face id per pixel centre, −1 on background, as the backend found them.

        The cheapest answer; GL's ids can be off on sub-pixel slivers along shared edges (0.1 % of
        covered pixels on the 40k-face teapot at 512²), which :meth:`render` corrects.
        """
        from .gl import GLUnavailable

        try:
            return self._backend.face_ids(frame)
        except Exception as exc:
            if self.requested != "auto" or self._backend.name != "gl":
                if isinstance(exc, GLUnavailable):
                    raise RasterError(f"OpenGL renderer unavailable: {exc}") from None
                raise
            if isinstance(exc, LineStyleError) and not isinstance(exc, GLUnavailable):
                raise
            # A driver failing mid-shot: keep going on embree rather than stopping the render.
            _log_fallback(f"GL render failed: {type(exc).__name__}: {exc}")
            self._backend.close()
            from .embree import EmbreeBackend

            self._backend = EmbreeBackend(self.size)
            return self._backend.face_ids(frame)

    def render(self, frame) -> VisibilityBuffer:
        """The :class:`VisibilityBuffer` of one :class:`~linestyle.stage.Frame`."""
        face_id = self.face_ids(frame)
        faces = np.asarray(frame.faces)
        pixels, fid, weights, depth, front = barycentrics(
            face_id, frame.vertices, faces, frame.camera, self.size, self._neighbours(frame)
        )
        if pixels.size:
            face_id.reshape(-1)[pixels] = fid  # the backends return a fresh array
        return VisibilityBuffer(
            face_id=face_id,
            size=self.size,
            backend=self.backend,
            time=float(frame.time),
            vertices=frame.vertices,
            faces=faces,
            camera=frame.camera,
            pixels=pixels,
            corners=faces[fid],
            weights=weights,
            depths=depth,
            front=front,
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
