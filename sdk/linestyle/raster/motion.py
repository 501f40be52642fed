"""Screen-space motion vectors from a visibility buffer.

On a mesh whose topology does not change, the surface point seen through a pixel is the same face and
the same barycentrics at the next frame: carry it there, project it with the next frame's camera and
the difference of pixel positions is the motion. Used to measure flicker and keep strokes coherent.
"""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["motion_vectors"]


def motion_vectors(vbuf, frame, next_frame, size: tuple[int, int] | None = None) -> np.ndarray:
    """Pixel displacement of each visible surface point from ``frame`` to ``next_frame``.

    Parameters
    ----------
    vbuf : the :class:`~linestyle.raster.VisibilityBuffer` of ``frame``.
    frame, next_frame : :class:`~linestyle.stage.Frame` s with the same topology.
    size : (width, height); default ``vbuf.size`` (it must match).

    Returns
    -------
    (H, W, 2) float32 ``(dx, dy)`` in pixels, x right, y down; NaN where undefined — background,
    a point that moves behind the next camera, or a change of topology (then every pixel is NaN;
    ``np.isfinite(mv[..., 0])`` is the validity mask).
    """
    size = tuple(vbuf.size) if size is None else (int(size[0]), int(size[1]))
    if size != tuple(vbuf.size):
        raise ValueError(f"size {size} differs from the visibility buffer's {tuple(vbuf.size)}")
    width, height = size
    out = np.full((height * width, 2), np.nan, np.float32)
    if next_frame.topology_key != frame.topology_key or len(next_frame.vertices) != len(
        frame.vertices
    ):
        log.debug("motion vectors undefined at %s: the topology changes", next_frame.time)
        return out.reshape(height, width, 2)
    if vbuf.pixels.size == 0:
        return out.reshape(height, width, 2)
    now = np.einsum("kj,kjc->kc", vbuf.weights, np.asarray(frame.vertices)[vbuf.corners])
    then = np.einsum("kj,kjc->kc", vbuf.weights, np.asarray(next_frame.vertices)[vbuf.corners])
    xy_now, _ = frame.camera.project(now, size)
    xy_then, depth_then = next_frame.camera.project(then, size)
    delta = xy_then - xy_now
    delta[depth_then <= 0] = np.nan
    out[vbuf.pixels] = delta
    return out.reshape(height, width, 2)
