"""Per-frame geometry shared by the line families: topology, curvature, view quantities, scales.

Everything expensive is computed lazily and once per frame; what only depends on the topology (edge
incidence) or on the rest pose (curvature of a rigid shot) is cached in ``seq.cache``.
"""

from __future__ import annotations

import functools

import numpy as np

from .. import mesh
from .levels import Levels

__all__ = ["FrameContext"]

CACHE_NAME = "linestyle.npr"


class FrameContext:
    """Lazy per-frame inputs of the families.

    Parameters
    ----------
    frame : linestyle.stage.Frame
    levels : Levels of the sequence
    cache : the sequence's cache dict (topology and curvature reuse)
    """

    def __init__(self, frame, levels: Levels, cache: dict | None = None, smooth: int = 0):
        self.frame = frame
        self.smooth = int(smooth)
        self.levels = levels
        self.cache = cache if cache is not None else {}
        self.vertices = np.asarray(frame.vertices, dtype=np.float64)
        self.faces = np.asarray(frame.faces, dtype=np.int64)

    @functools.cached_property
    def topology(self) -> mesh.EdgeTopology:
        key = (CACHE_NAME, "topology", self.frame.topology_key)
        topo = self.cache.get(key)
        if topo is None:
            topo = mesh.edge_topology(self.faces)
            self.cache[key] = topo
        return topo

    @functools.cached_property
    def curvature(self):
        from .. import curvature

        if self.smooth:
            return curvature.of_frame(self.frame, self.cache, smooth=self.smooth)
        return curvature.of_frame(self.frame, self.cache)

    @functools.cached_property
    def view(self):
        from .. import view

        return view.quantities(self.frame, self.curvature)

    @functools.cached_property
    def ndotv(self) -> np.ndarray:
        """n·v per vertex (from the curvature's vertex normals, as the view quantities)."""
        if "view" in self.__dict__:
            return self.view.ndotv
        normals = self.curvature.normals
        return np.einsum("ij,ij->i", normals, self.view_vectors)

    @functools.cached_property
    def view_vectors(self) -> np.ndarray:
        """Unit vectors from the vertices towards the eye, ``(n, 3)``."""
        if "view" in self.__dict__:
            return self.view.view
        return self.frame.camera.view_vectors(self.vertices)

    @functools.cached_property
    def d1_signs(self) -> np.ndarray:
        """Per-corner orientation of d1 (:func:`orient_corners`); a rigid motion keeps it."""
        from .zero_crossings import orient_corners

        rigid = getattr(self.frame, "rigid", None)
        if rigid is None:
            return orient_corners(self.curvature.d1, self.faces)
        key = (CACHE_NAME, "d1_signs", rigid.key, self.frame.topology_key)
        signs = self.cache.get(key)
        if signs is None:
            signs = orient_corners(self.curvature.d1, self.faces)
            self.cache[key] = signs
        return signs

    @functools.cached_property
    def ndotv_corners(self) -> np.ndarray:
        """``view.ndotv`` per face corner, ``(m, 3)``."""
        return self.view.ndotv[self.faces]

    @functools.cached_property
    def seams(self):
        """Authored hard edges (the reader split the mesh there, ``frame.weld``): ``(edges (k, 2),
        f (k,), g (k,), signed dihedral (k,) radians)``, or None when nothing was split."""
        weld = getattr(self.frame, "weld", None)
        if weld is None:
            return None
        key = (CACHE_NAME, "seams", self.frame.topology_key)
        topo = self.cache.get(key)
        if topo is None:
            topo = mesh.seams(self.faces, weld)
            self.cache[key] = topo
        edges, f, g = topo
        if not len(edges):
            return None
        angle = mesh.signed_angles(self.vertices, self.faces, edges, f, g)
        return edges, f, g, angle

    @functools.cached_property
    def dihedral(self) -> np.ndarray:
        """Signed dihedral angle per edge, radians (NaN on boundary / non-manifold edges)."""
        rigid = getattr(self.frame, "rigid", None)
        if rigid is None:
            return mesh.dihedral_angles(self.vertices, self.faces, self.topology)
        # rigid motion keeps every angle: compute once per rest pose
        key = (CACHE_NAME, "dihedral", rigid.key, self.frame.topology_key)
        angles = self.cache.get(key)
        if angles is None:
            angles = mesh.dihedral_angles(rigid.rest_vertices, self.faces, self.topology)
            self.cache[key] = angles
        return angles
