"""Embree face-id backend (embreex ``scene.run``): the no-OpenGL fallback.

One ray per pixel centre, from the near clipping plane to the far one (so it sees what the GL backend
sees). The scene is built once per topology and vertex set; a rigidly moving frame keeps the scene of
its rest pose and moves the rays into the rest frame instead.
"""

from __future__ import annotations

import numpy as np

from ..errors import LineStyleError

__all__ = ["EmbreeBackend", "EmbreeUnavailable"]


class EmbreeUnavailable(LineStyleError):
    """embreex is not installed or cannot build a scene."""


class EmbreeBackend:
    """Face ids per pixel with Embree. ``size = (width, height)``."""

    name = "embree"

    def __init__(self, size: tuple[int, int]):
        self.size = (int(size[0]), int(size[1]))
        try:
            from embreex import rtcore_scene  # noqa: F401
            from embreex.mesh_construction import TriangleMesh  # noqa: F401
        except ImportError as exc:
            import platform

            machine = platform.machine().lower()
            hint = (
                "pip install 'linestyle[embree]'"
                if machine in ("x86_64", "amd64")
                else f"embreex has no wheels for {machine}; use the OpenGL backend (EGL or "
                "PYOPENGL_PLATFORM=osmesa, Mesa's llvmpipe works without a GPU)"
            )
            raise EmbreeUnavailable(f"embreex is not installed ({exc}); {hint}") from None
        self._scene = None
        self._scene_key = None
        self._centre = np.zeros(3)
        self._rays_key = None
        self._rays = None

    def _build(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        vertices = np.asarray(vertices, dtype=np.float64)
        self._centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
        scene = rtcore_scene.EmbreeScene()
        TriangleMesh(
            scene,
            np.ascontiguousarray(vertices - self._centre, dtype=np.float32),
            np.ascontiguousarray(faces, dtype=np.int32),
        )
        self._scene = scene

    def _camera_rays(self, camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World rays starting on the near plane, unit directions, and their length to the far plane."""
        key = (
            camera.camera_to_world.tobytes(),
            camera.focal_length,
            camera.horizontal_aperture,
            camera.vertical_aperture,
            camera.horizontal_aperture_offset,
            camera.vertical_aperture_offset,
            tuple(camera.clipping_range),
            camera.orthographic,
        )
        if key != self._rays_key:
            origins, directions = camera.rays(self.size)
            near, far = camera.clipping_range
            cos = directions @ camera.forward
            origins = origins + directions * (near / cos)[:, None]
            self._rays = (origins, directions, (far - near) / cos)
            self._rays_key = key
        return self._rays

    def face_ids(self, frame) -> np.ndarray:
        """(H, W) int64 index of the face seen through each pixel centre, −1 on background."""
        width, height = self.size
        if len(frame.faces) == 0:
            return np.full((height, width), -1, np.int64)
        origins, directions, lengths = self._camera_rays(frame.camera)
        rigid = frame.rigid
        if rigid is not None:
            key = ("rigid", rigid.key, frame.topology_key)
            if key != self._scene_key:
                self._build(rigid.rest_vertices, frame.faces)
                self._scene_key = key
            # Rays into the rest frame: x_rest = Rᵀ (x − t).
            rot, shift = rigid.matrix[:3, :3], rigid.matrix[:3, 3]
            origins = _times(origins - shift, rot)
            directions = _times(directions, rot)
        else:
            self._build(frame.vertices, frame.faces)
            self._scene_key = None
        ids = self._scene.run(
            np.ascontiguousarray(origins - self._centre, dtype=np.float32),
            np.ascontiguousarray(directions, dtype=np.float32),
            dists=np.ascontiguousarray(lengths, dtype=np.float32),
        )
        return np.asarray(ids, dtype=np.int64).reshape(height, width)

    def close(self) -> None:
        self._scene = None
        self._scene_key = None


def _times(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``points @ matrix`` for (k, 3) × (3, 3), component-wise (BLAS is slower here and threads)."""
    out = np.empty_like(points)
    for j in range(3):
        out[:, j] = (
            points[:, 0] * matrix[0, j] + points[:, 1] * matrix[1, j] + points[:, 2] * matrix[2, j]
        )
    return out
