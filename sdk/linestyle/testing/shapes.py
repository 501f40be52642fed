"""Analytic triangle meshes with closed-form normals and curvatures, for tests and benchmarks.

Every generator returns a :class:`Shape`: ``vertices (n, 3) float64``, ``faces (m, 3) int64`` wound
counter-clockwise seen from outside (outward normals), and ``params`` with the surface parameters of
every vertex (e.g. ``theta``, ``phi``) so tests can evaluate closed forms at the vertices. Generators
are deterministic (jitter takes a seed).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Shape",
    "grid_faces",
    "icosphere",
    "superellipsoid",
    "torus",
    "torus_curvature",
    "uv_sphere",
]


@dataclass(frozen=True, eq=False)
class Shape:
    """A triangle mesh plus the surface parameters of its vertices."""

    vertices: np.ndarray  # (n, 3) float64
    faces: np.ndarray  # (m, 3) int64, counter-clockwise from outside
    params: dict = field(default_factory=dict)  # name -> (n,) float64


def grid_faces(
    n_u: int, n_v: int, wrap_u: bool = True, wrap_v: bool = True, diagonal: str = "same"
) -> np.ndarray:
    """Triangles of an ``n_u × n_v`` vertex grid (vertex ``i * n_v + j``), two per quad.

    Counter-clockwise in the (u, v) parameter plane, i.e. outward when ∂u × ∂v points out.
    ``diagonal="same"`` splits every quad along the same diagonal (valence 6 everywhere, a
    translation-invariant grid); ``"alternate"`` alternates like a chequerboard (valence 4 and 8).
    """
    if diagonal not in ("same", "alternate"):
        raise ValueError(f"diagonal must be 'same' or 'alternate', got {diagonal!r}")
    iu = np.arange(n_u if wrap_u else n_u - 1)
    iv = np.arange(n_v if wrap_v else n_v - 1)
    i, j = np.meshgrid(iu, iv, indexing="ij")
    i, j = i.ravel(), j.ravel()
    i1, j1 = (i + 1) % n_u, (j + 1) % n_v
    a, b, c, d = i * n_v + j, i1 * n_v + j, i1 * n_v + j1, i * n_v + j1
    flip = ((i + j) % 2).astype(bool) if diagonal == "alternate" else np.zeros(len(i), bool)
    t1 = np.where(flip[:, None], np.stack([a, b, d], 1), np.stack([a, b, c], 1))
    t2 = np.where(flip[:, None], np.stack([b, c, d], 1), np.stack([a, c, d], 1))
    return np.concatenate([t1, t2]).astype(np.int64)


def torus(
    R: float = 1.0,
    r: float = 0.3,
    n_major: int = 200,
    n_minor: int = 100,
    jitter: float = 0.0,
    seed: int = 0,
    diagonal: str = "same",
) -> Shape:
    """Torus around the z axis: ``((R + r cos θ) cos φ, (R + r cos θ) sin φ, r sin θ)``.

    Parameters
    ----------
    R, r : float
        Major and minor radius.
    n_major, n_minor : int
        Grid size along φ (around the z axis) and θ (around the tube).
    jitter : float
        Move every vertex *within the surface* by up to ``jitter`` grid steps in φ and in θ
        (uniform), e.g. 0.1 for 10 % of the grid spacing.
    seed : int
        Seed of the jitter.
    diagonal : {"same", "alternate"}
        Quad split, see :func:`grid_faces`.

    Returns
    -------
    Shape with ``params["theta"]``, ``params["phi"]`` (n,) in radians.
    """
    phi = np.repeat(np.arange(n_major) * (2 * np.pi / n_major), n_minor)
    theta = np.tile(np.arange(n_minor) * (2 * np.pi / n_minor), n_major)
    if jitter:
        rng = np.random.default_rng(seed)
        phi = phi + rng.uniform(-jitter, jitter, phi.shape) * (2 * np.pi / n_major)
        theta = theta + rng.uniform(-jitter, jitter, theta.shape) * (2 * np.pi / n_minor)
    rho = R + r * np.cos(theta)
    vertices = np.stack([rho * np.cos(phi), rho * np.sin(phi), r * np.sin(theta)], axis=1)
    # ∂φ × ∂θ points outward
    faces = grid_faces(n_major, n_minor, diagonal=diagonal)
    return Shape(vertices, faces, {"theta": theta, "phi": phi})


def torus_curvature(theta: np.ndarray, phi: np.ndarray, R: float = 1.0, r: float = 0.3) -> dict:
    """Closed-form differential geometry of :func:`torus` at parameters ``(θ, φ)``.

    Returns a dict of arrays: ``normal (n,3)``, ``k1 = 1/r`` (meridian; the larger magnitude when
    r < R / 2), ``k2 = cos θ / (R + r cos θ)`` (parallel), ``d1`` meridian unit
    tangent ∂/∂θ, ``d2`` parallel unit tangent, and ``c = ∂k2/∂d1 = -R sin θ / (r (R + r cos θ)²)``
    along ``d1``; ``a = b = d = 0`` by rotational symmetry.
    """
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
    rho = R + r * ct
    normal = np.stack([ct * cp, ct * sp, st], axis=1)
    d1 = np.stack([-st * cp, -st * sp, ct], axis=1)
    d2 = np.stack([-sp, cp, np.zeros_like(sp)], axis=1)
    return {
        "normal": normal,
        "k1": np.full_like(theta, 1.0 / r),
        "k2": ct / rho,
        "d1": d1,
        "d2": d2,
        "c": -R * st / (r * rho**2),
    }


def _pole_grid(n_lat: int, n_lon: int) -> tuple[np.ndarray, np.ndarray]:
    """Faces for a latitude/longitude grid with one vertex at each pole.

    Vertex 0 is the north pole, then ``n_lat - 1`` rings of ``n_lon`` vertices from north to south,
    then the south pole. Longitude increases counter-clockwise seen from the north (outward normals).
    """
    rings = n_lat - 1
    north, south = 0, 1 + rings * n_lon
    ring = lambda i: 1 + i * n_lon + np.arange(n_lon)  # noqa: E731
    nxt = lambda i: 1 + i * n_lon + (np.arange(n_lon) + 1) % n_lon  # noqa: E731
    tris = [np.stack([np.full(n_lon, north), ring(0), nxt(0)], 1)]
    for i in range(rings - 1):
        a, b, c, d = ring(i), ring(i + 1), nxt(i + 1), nxt(i)
        tris += [np.stack([a, b, c], 1), np.stack([a, c, d], 1)]
    tris.append(np.stack([np.full(n_lon, south), nxt(rings - 1), ring(rings - 1)], 1))
    return np.concatenate(tris).astype(np.int64), np.array([north, south])


def _pole_params(n_lat: int, n_lon: int) -> tuple[np.ndarray, np.ndarray]:
    """Polar angle (0 at the north pole, z up) and longitude of every vertex of :func:`_pole_grid`."""
    polar = np.arange(1, n_lat) * (np.pi / n_lat)
    lon = np.arange(n_lon) * (2 * np.pi / n_lon)
    p, lo = np.meshgrid(polar, lon, indexing="ij")
    polar = np.concatenate([[0.0], p.ravel(), [np.pi]])
    lon = np.concatenate([[0.0], lo.ravel(), [0.0]])
    return polar, lon


def uv_sphere(radius: float = 1.0, n_lat: int = 64, n_lon: int = 128) -> Shape:
    """Latitude/longitude sphere (poles on ±z). ``params``: ``polar`` (from +z), ``lon``."""
    faces, _ = _pole_grid(n_lat, n_lon)
    polar, lon = _pole_params(n_lat, n_lon)
    sp = np.sin(polar)
    vertices = radius * np.stack([sp * np.cos(lon), sp * np.sin(lon), np.cos(polar)], axis=1)
    return Shape(vertices, faces, {"polar": polar, "lon": lon})


def icosphere(radius: float = 1.0, subdivisions: int = 4) -> Shape:
    """Subdivided icosahedron projected to a sphere: near-uniform, nearly equilateral triangles.

    ``subdivisions`` s gives ``10 · 4^s + 2`` vertices. ``params``: ``polar``, ``lon``.
    """
    t = (1 + 5**0.5) / 2
    v = np.array(
        [
            [-1, t, 0],
            [1, t, 0],
            [-1, -t, 0],
            [1, -t, 0],
            [0, -1, t],
            [0, 1, t],
            [0, -1, -t],
            [0, 1, -t],
            [t, 0, -1],
            [t, 0, 1],
            [-t, 0, -1],
            [-t, 0, 1],
        ],
        dtype=float,
    )
    f = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ],
        dtype=np.int64,
    )
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(subdivisions):
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inverse = np.unique(e, axis=0, return_inverse=True)
        inverse = inverse.ravel()
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = len(f)
        ab, bc, ca = (inverse[:m] + len(v), inverse[m : 2 * m] + len(v), inverse[2 * m :] + len(v))
        v = np.concatenate([v, mid])
        f = np.concatenate(
            [
                np.stack([f[:, 0], ab, ca], 1),
                np.stack([f[:, 1], bc, ab], 1),
                np.stack([f[:, 2], ca, bc], 1),
                np.stack([ab, bc, ca], 1),
            ]
        )
    polar = np.arccos(np.clip(v[:, 2], -1, 1))
    lon = np.arctan2(v[:, 1], v[:, 0])
    return Shape(radius * v, f, {"polar": polar, "lon": lon})


def _spow(x: np.ndarray, e: float) -> np.ndarray:
    return np.sign(x) * np.abs(x) ** e


def superellipsoid(
    radii: tuple[float, float, float] = (1.0, 0.8, 0.6),
    e1: float = 0.5,
    e2: float = 0.5,
    n_lat: int = 48,
    n_lon: int = 96,
) -> Shape:
    """Superellipsoid ``(|x/a|^(2/e2) + |y/b|^(2/e2))^(e2/e1) + |z/c|^(2/e1) = 1`` (poles on ±z).

    ``e1 = e2 = 1`` is an ellipsoid; small exponents give a rounded box with flat faces, rounded
    edges and high-curvature corners — a generic test shape for ridges, valleys and creases.
    ``params``: ``polar``, ``lon`` (the parameters before the signed-power map).
    """
    faces, _ = _pole_grid(n_lat, n_lon)
    polar, lon = _pole_params(n_lat, n_lon)
    a, b, c = radii
    lat = np.pi / 2 - polar
    cl, sl = _spow(np.cos(lat), e1), _spow(np.sin(lat), e1)
    vertices = np.stack(
        [a * cl * _spow(np.cos(lon), e2), b * cl * _spow(np.sin(lon), e2), c * sl], axis=1
    )
    return Shape(vertices, faces, {"polar": polar, "lon": lon})
