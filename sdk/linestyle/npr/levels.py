"""The four named levels of every line family, fixed once per sequence.

A level is a threshold on a family's strength plus a minimum on the connected run it belongs to
(:func:`linestyle.npr.curves.assign_levels`). Both are dimensionless, measured in the sequence's own
scales, so the same level means the same lines on every frame and at any model scale:

- the **curvature scale** ``κ`` = the area-weighted 90th percentile of ``|k1|`` over the vertices of a
  few frames of the sequence (DESIGN §4 normalises the curvature maps the same way), but at least the
  curvature ``1 / R`` of the model's bounding sphere (so a mostly flat, hard-surface model does not get
  a near-zero scale that lets numerical noise through); ``1 / κ`` is the *feature size*;
- ridges / valleys: strength ``(±k1 − |k2|) / κ`` (the anisotropy ``|k1| − |k2|`` keeps umbilic regions,
  where d1 and ∂k1/∂d1 are noise, free of lines); run weight ``∫ strength · κ ds`` — Ohtake et al.'s
  ridge strength ``∫ k1 ds`` made dimensionless;
- suggestive contours: strength ``(Dw kr / n·v) / κ²`` (DeCarlo et al. 2003 §4's derivative test,
  scaled by the feature size squared as in their implementation);
- apparent ridges: strength ``|q1| / κ`` (Judd et al. 2007 §4); run weight ``∫ strength · κ ds``;
- creases: strength = dihedral angle in degrees.

Every run must also be long enough: a fraction of the bounding radius *of the mesh it lies on* per
level (the scale-free length below which a line is speckle, whatever the curvature scale of a noisy
scan) — so a small prop beside a large ground keeps its creases.

Level 0 has the most lines, level 3 the fewest.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["DEFAULT_LEVELS", "Levels", "curvature_scale", "for_sequence"]

CACHE_KEY = ("linestyle.npr", "levels")

#: Per family, for levels 0..3: strength thresholds, run minima (the family's run weight) and minimum
#: run lengths as a fraction of the model's bounding radius.
DEFAULT_LEVELS: dict[str, tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = {
    "ridges": ((0.6, 0.9, 1.3, 2.0), (0.8, 1.2, 1.8, 2.6), (0.06, 0.09, 0.12, 0.16)),
    "valleys": ((0.6, 0.9, 1.3, 2.0), (0.8, 1.2, 1.8, 2.6), (0.06, 0.09, 0.12, 0.16)),
    "suggestive": ((0.2, 0.5, 1.0, 2.0), (0.0, 0.0, 0.0, 0.0), (0.06, 0.09, 0.12, 0.16)),
    "apparent": ((0.6, 1.0, 1.5, 2.5), (0.8, 1.2, 1.8, 2.6), (0.06, 0.09, 0.12, 0.16)),
    "creases": ((40.0, 55.0, 70.0, 85.0), (0.0, 0.0, 0.0, 0.0), (0.06, 0.09, 0.12, 0.16)),
}


@dataclass(frozen=True)
class Levels:
    """Per-sequence scales and the level table.

    Attributes
    ----------
    kappa : curvature scale (1 / length)
    edge_length : mean edge length of the mesh (length)
    radius : half the diagonal of the model's bounding box (length)
    table : family -> (thresholds (4,), run minima (4,), minimum run lengths / radius (4,))
    """

    kappa: float
    edge_length: float
    radius: float = 1.0
    table: dict = field(default_factory=lambda: dict(DEFAULT_LEVELS))
    #: mesh prim path -> half its bounding-box diagonal (the run-length minima scale with it)
    mesh_radii: dict = field(default_factory=dict)

    @property
    def feature_size(self) -> float:
        return 1.0 / self.kappa

    def thresholds(self, family: str) -> np.ndarray:
        return np.asarray(self.table[family][0], np.float64)

    def run_minimum(self, family: str) -> np.ndarray:
        return np.asarray(self.table[family][1], np.float64)

    def length_minimum(self, family: str) -> np.ndarray:
        """Minimum run length per level, world units, for the whole model's radius."""
        return np.asarray(self.table[family][2], np.float64) * self.radius

    def face_radii(self, frame) -> np.ndarray:
        """Per face of ``frame``, the bounding radius of the mesh it belongs to (``(m,)``); the whole
        model's for meshes the levels were not measured on (and levels stored before this existed)."""
        out = np.full(len(frame.faces), self.radius, np.float64)
        for r in getattr(frame, "meshes", ()):
            radius = self.mesh_radii.get(r.path)
            if radius is not None and radius > 0:
                out[r.face_start : r.face_stop] = radius
        return out

    def segment_length_minimum(self, family: str, frame, segment_faces) -> np.ndarray:
        """Minimum run length per segment and level ``(k, 4)``: the family's fractions of the
        radius of the segment's own mesh."""
        fractions = np.asarray(self.table[family][2], np.float64)
        radii = self.face_radii(frame)[np.asarray(segment_faces, np.int64)]
        return radii[:, None] * fractions[None, :]


def curvature_scale(k1: np.ndarray, areas: np.ndarray, percentile: float = 90.0) -> float:
    """Area-weighted percentile of ``|k1|`` (falls back to the plain percentile without areas)."""
    values = np.abs(np.asarray(k1, np.float64))
    weights = np.asarray(areas, np.float64)
    ok = np.isfinite(values) & (weights > 0)
    if not ok.any():
        return float(np.percentile(values, percentile)) if len(values) else 0.0
    values, weights = values[ok], weights[ok]
    order = np.argsort(values)
    cum = np.cumsum(weights[order])
    i = int(np.searchsorted(cum, percentile / 100.0 * cum[-1]))
    return float(values[order][min(i, len(values) - 1)])


def sample_times(time_codes: list[float], count: int = 3) -> list[float]:
    """Up to ``count`` evenly spread time codes (first, middle, last)."""
    n = len(time_codes)
    if n <= count:
        return list(time_codes)
    idx = np.unique(np.round(np.linspace(0, n - 1, count)).astype(int))
    return [time_codes[i] for i in idx]


def for_sequence(seq, curvature_of=None) -> Levels:
    """The sequence's :class:`Levels`, computed once and kept in ``seq.cache``.

    The curvature scale is taken over a few frames (one when the sequence is rigid: curvature does not
    change under rigid motion), floored by the curvature of the model's bounding sphere.
    """
    cached = seq.cache.get(CACHE_KEY)
    if cached is not None:
        return cached
    from .. import curvature as curvature_module

    curvature_of = curvature_of or (lambda f: curvature_module.of_frame(f, seq.cache))
    times = sample_times(list(seq.time_codes))
    first = seq.frame(times[0])
    if first.rigid is not None:
        times = times[:1]
    kappas, edges, radii = [], [], []
    mesh_radii: dict[str, list[float]] = {}
    for t in times:
        frame = seq.frame(t)
        if len(frame.faces) == 0:
            continue
        for r in frame.meshes:
            if r.vertex_stop > r.vertex_start:
                mv = np.asarray(frame.vertices[r.vertex_start : r.vertex_stop])
                extent = np.linalg.norm(mv.max(axis=0) - mv.min(axis=0))
                mesh_radii.setdefault(r.path, []).append(0.5 * float(extent))
        curv = curvature_of(frame)
        kappas.append(curvature_scale(curv.k1, curv.point_areas))
        edges.append(float(curv.edge_length))
        v = np.asarray(frame.vertices)
        radii.append(0.5 * float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))))
    edge_length = float(np.median(edges)) if edges else 1.0
    kappa = float(np.median(kappas)) if kappas else 0.0
    radius = float(np.median(radii)) if radii else 1.0
    floor = 1.0 / max(radius, 1e-300)
    levels = Levels(
        kappa=max(kappa, floor),
        edge_length=edge_length,
        radius=radius,
        mesh_radii={p: float(np.median(v)) for p, v in mesh_radii.items()},
    )
    seq.cache[CACHE_KEY] = levels
    return levels
