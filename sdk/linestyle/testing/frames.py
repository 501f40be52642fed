"""Build :class:`linestyle.stage.Frame` objects directly from a mesh and a look-at camera.

For tests and examples that need a frame of an analytic mesh (sphere, torus, superellipsoid) without
writing a USD stage. ``FrameSequence`` wraps frames in the small part of the :class:`Sequence`
interface that the per-frame stages use (``frame(t)``, ``time_codes``, ``cache``).
"""

from __future__ import annotations

import numpy as np

from ..stage import Camera, Frame, MeshRange

__all__ = ["FrameSequence", "look_at", "mesh_frame"]


def look_at(
    eye,
    target=(0.0, 0.0, 0.0),
    up=(0.0, 1.0, 0.0),
    focal_length: float = 50.0,
    aperture: tuple[float, float] = (36.0, 36.0),
    clipping_range: tuple[float, float] = (0.01, 1000.0),
    orthographic: bool = False,
) -> Camera:
    """A camera at ``eye`` looking at ``target`` (−Z forward, +Y up in camera space)."""
    eye = np.asarray(eye, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    up = np.asarray(up, dtype=np.float64)
    z_axis = eye - target
    z_axis /= np.linalg.norm(z_axis)
    x_axis = np.cross(up, z_axis)
    if np.linalg.norm(x_axis) < 1e-9:  # looking along up: pick another up
        x_axis = np.cross(
            np.array([0.0, 0.0, 1.0]) if abs(z_axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0]), z_axis
        )
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x_axis, y_axis, z_axis, eye
    return Camera(
        camera_to_world=m,
        focal_length=float(focal_length),
        horizontal_aperture=float(aperture[0]),
        vertical_aperture=float(aperture[1]),
        clipping_range=tuple(float(c) for c in clipping_range),
        orthographic=bool(orthographic),
    )


def mesh_frame(
    vertices: np.ndarray,
    faces: np.ndarray,
    camera: Camera,
    time: float = 0.0,
    path: str = "/mesh",
    ranges: list[tuple[str, int, int, int, int]] | None = None,
) -> Frame:
    """A frame holding one mesh (or several, given ``ranges`` of (path, f0, f1, v0, v1))."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if ranges is None:
        meshes = (MeshRange(path, 0, len(faces), 0, len(vertices)),)
    else:
        meshes = tuple(MeshRange(*r) for r in ranges)
    key = ("testing", id(faces), faces.shape, int(faces.sum()) if faces.size else 0)
    return Frame(
        time=float(time),
        vertices=vertices,
        faces=faces,
        camera=camera,
        meshes=meshes,
        topology_key=key,
    )


class FrameSequence:
    """A list of frames posing as a :class:`linestyle.stage.Sequence` (``frame``, ``cache``…)."""

    def __init__(self, frames: list[Frame], path: str = "<frames>"):
        self._frames = {float(f.time): f for f in frames}
        self.time_codes = sorted(self._frames)
        self.cache: dict = {}
        self.path = path
        self.fps = 24.0

    def __len__(self) -> int:
        return len(self.time_codes)

    def __iter__(self):
        for t in self.time_codes:
            yield self._frames[t]

    def frame(self, t: float) -> Frame:
        return self._frames[float(t)]

    __getitem__ = frame

    def select(self, frames: str | None = None, step: int = 1) -> list[float]:
        return self.time_codes[:: max(1, int(step))]
