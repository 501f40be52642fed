"""Per-vertex view-dependent curvature quantities for contours, suggestive contours, apparent ridges.

With ``v`` the unit vector from a vertex towards the eye, ``n`` its normal, θ the angle between them,
``w = v - (n·v) n`` the projection of ``v`` onto the tangent plane (``|w| = sin θ``) and
``ŵ = w / |w| = u d1 + v d2`` in the principal frame:

- ``ndotv = cos θ`` (contours are its zero set);
- radial curvature ``kr = k1 u² + k2 v²`` (DeCarlo et al. 2003; suggestive contours: kr = 0);
- ``dwkr = sin θ · C(ŵ, ŵ, ŵ) − 2 cos θ · τr²`` with the geodesic torsion ``τr = (k2 − k1) u v``
  (DeCarlo et al. 2004, the directional derivative of kr along w); suggestive contours are drawn where
  ``kr = 0`` and ``dwkr / ndotv`` exceeds a threshold;
- the view-dependent curvature of Judd, Durand, Adelson (2007, §3): the operator
  ``Q = S · P⁻¹ = S · (I + (sec θ − 1) ŵ ŵᵀ)`` maps a screen-plane displacement to the change of the
  normal. ``q1`` is its largest singular value (the largest rate of normal change per unit of screen
  distance), signed by the normal curvature of the surface direction that projects onto that screen
  direction (positive = convex, as k1); ``t1`` is that surface direction and ``dt1q1`` the derivative of
  q1 along it per unit of screen distance (apparent ridges: ``dt1q1 = 0``, decreasing across, with
  large ``|q1|``; valleys where q1 < 0).

The screen plane here is the plane orthogonal to ``v`` at the vertex, so distances are those of the
tangent plane's orthographic image along ``v`` (local, per vertex; no perspective scale).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import mesh
from .curvature import Curvature

__all__ = ["ViewQuantities", "quantities", "quantities_from", "view_vectors_from_eye"]

DEFAULT_MAX_SECANT = 10.0


@dataclass(frozen=True, eq=False)
class ViewQuantities:
    """View-dependent per-vertex quantities (see the module docstring for definitions).

    Attributes
    ----------
    view : (n, 3) float64
        Unit vectors from the vertices towards the eye.
    ndotv : (n,) float64
        ``cos θ = n · view``; negative on back-facing vertices.
    w : (n, 3) float64
        The view vector projected onto the tangent plane, ``|w| = sin θ``.
    u, v : (n,) float64
        Components of ``ŵ = w / |w|`` along ``d1`` and ``d2`` (``u² + v² = 1``); ``(1, 0)`` where the
        view is along the normal (``|w| < 1e-12``), where ŵ is undefined.
    kr : (n,) float64
        Radial curvature, 1 / length.
    dwkr : (n,) float64
        Derivative of kr along w, ``sin θ C(ŵ,ŵ,ŵ) − 2 cos θ τr²``, 1 / length².
    q1 : (n,) float64
        Signed maximum view-dependent curvature, 1 / length; finite because sec θ is clamped.
    t1 : (n, 3) float64
        Unit *3D tangent vector* (in the vertex's tangent plane, world space) whose image on the
        screen is the direction of maximum view-dependent curvature. Its sign is arbitrary; flip it
        together with ``dt1q1``.
    dt1q1 : (n,) float64
        Derivative of q1 along t1 per unit of screen distance (``∇q1 · P⁻¹ s1`` for the unit screen
        direction s1), 1 / length², from the Voronoi-weighted average of the per-face gradients of
        the piecewise-linear ``|q1|``, times the vertex's sign of q1 (so a sign change of q1
        between neighbours does not read as a huge derivative). Apparent ridges: zero crossings
        of dt1q1 where q1 > 0 is a maximum along t1; apparent valleys: q1 < 0 a minimum.
    max_secant : float
        The clamp used: ``sec θ = 1 / max(|cos θ|, 1 / max_secant)``.
    """

    view: np.ndarray
    ndotv: np.ndarray
    w: np.ndarray
    u: np.ndarray
    v: np.ndarray
    kr: np.ndarray
    dwkr: np.ndarray
    q1: np.ndarray
    t1: np.ndarray
    dt1q1: np.ndarray
    max_secant: float

    @property
    def screen_t1(self) -> np.ndarray:
        """t1 as a screen direction: ``P t1`` (t1 projected along ``view``) normalised, ``(n, 3)``.

        Lies in the plane orthogonal to ``view``; project it with the camera for image space.
        Zero where t1 is (numerically) along the view, i.e. on the contour.
        """
        t = self.t1 - np.sum(self.t1 * self.view, axis=1, keepdims=True) * self.view
        length = np.linalg.norm(t, axis=1, keepdims=True)
        ok = length > 1e-6
        return np.where(ok, t / np.where(ok, length, 1.0), 0.0)

    @property
    def sin_theta(self) -> np.ndarray:
        """``|w| = sin θ``, ``(n,)``."""
        w = self.w
        return np.sqrt(w[:, 0] ** 2 + w[:, 1] ** 2 + w[:, 2] ** 2)


def view_vectors_from_eye(vertices: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """Unit vectors ``(n, 3)`` from every vertex towards a perspective eye point ``(3,)``."""
    d = np.asarray(eye, dtype=np.float64).reshape(1, 3) - np.asarray(vertices, dtype=np.float64)
    length = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + d[:, 2] ** 2)
    return d / np.maximum(length, 1e-300)[:, None]


def quantities(
    frame, curvature: Curvature, *, max_secant: float = DEFAULT_MAX_SECANT
) -> ViewQuantities:
    """View-dependent quantities of a :class:`linestyle.stage.Frame` seen by its camera.

    Parameters
    ----------
    frame : Frame
        Uses ``frame.vertices`` and ``frame.camera.view_vectors`` (perspective: towards the eye;
        orthographic: the constant direction to the camera).
    curvature : Curvature
        The frame's curvature (``linestyle.curvature.of_frame(frame)``), in world space.
    max_secant : float
        Clamp of sec θ, see :func:`quantities_from`.
    """
    vertices = np.asarray(frame.vertices, dtype=np.float64)
    return quantities_from(
        vertices, curvature, frame.camera.view_vectors(vertices), max_secant=max_secant
    )


def quantities_from(
    vertices: np.ndarray,
    curvature: Curvature,
    view_vectors: np.ndarray | None = None,
    *,
    eye: np.ndarray | None = None,
    max_secant: float = DEFAULT_MAX_SECANT,
) -> ViewQuantities:
    """View-dependent quantities from explicit view vectors (or an eye point).

    Parameters
    ----------
    vertices : (n, 3) float64
        The positions the curvature belongs to (world space).
    curvature : Curvature
        From :func:`linestyle.curvature.estimate` / ``of_frame`` on the same mesh.
    view_vectors : (n, 3) float64, optional
        Unit vectors towards the eye (normalised here anyway). Give this or ``eye``.
    eye : (3,) float64, optional
        Perspective eye position; view vectors point from each vertex to it.
    max_secant : float
        sec θ enters q1 (foreshortening) and is unbounded at contours; it is clamped to
        ``1 / max(|cos θ|, 1 / max_secant)``, i.e. θ is treated as at most
        ``arccos(1 / max_secant)`` (84.3° for the default 10). |cos θ| makes back-facing vertices
        finite and symmetric.

    Returns
    -------
    ViewQuantities
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    n_vertices = len(vertices)
    if view_vectors is None:
        if eye is None:
            raise ValueError("pass view_vectors (n, 3) or an eye position (3,)")
        view_vectors = view_vectors_from_eye(vertices, eye)
    view = np.asarray(view_vectors, dtype=np.float64)
    if view.shape != (n_vertices, 3):
        raise ValueError(f"view_vectors must be ({n_vertices}, 3), got {view.shape}")
    if len(curvature.k1) != n_vertices:
        raise ValueError(
            f"curvature has {len(curvature.k1)} vertices but the mesh has {n_vertices}"
        )
    if not max_secant >= 1.0:
        raise ValueError(f"max_secant must be >= 1, got {max_secant}")

    vx, vy, vz = (np.ascontiguousarray(view[:, c]) for c in range(3))
    inv = 1.0 / np.maximum(np.sqrt(vx * vx + vy * vy + vz * vz), 1e-300)
    vx, vy, vz = vx * inv, vy * inv, vz * inv
    nx, ny, nz = (curvature.normals[:, c] for c in range(3))
    ndotv = nx * vx + ny * vy + nz * vz
    wx, wy, wz = vx - ndotv * nx, vy - ndotv * ny, vz - ndotv * nz
    d1, d2 = curvature.d1, curvature.d2
    wu = wx * d1[:, 0] + wy * d1[:, 1] + wz * d1[:, 2]
    wv = wx * d2[:, 0] + wy * d2[:, 1] + wz * d2[:, 2]
    sin_theta = np.sqrt(wu * wu + wv * wv)
    along_normal = sin_theta < 1e-12
    inv_sin = 1.0 / np.where(along_normal, 1.0, sin_theta)
    u = np.where(along_normal, 1.0, wu * inv_sin)
    v = np.where(along_normal, 0.0, wv * inv_sin)

    k1, k2 = curvature.k1, curvature.k2
    a, b, c, d = (curvature.dcurv[:, i] for i in range(4))
    uu, uv, vv = u * u, u * v, v * v
    kr = k1 * uu + k2 * vv
    c_www = u * uu * a + 3.0 * uu * v * b + 3.0 * u * vv * c + v * vv * d
    tau_r = (k2 - k1) * uv
    dwkr = sin_theta * c_www - 2.0 * ndotv * tau_r * tau_r

    # -- Judd et al. 2007 §3: Q = S (I + (sec θ - 1) ŵŵᵀ) in the principal frame --
    sec_minus_1 = 1.0 / np.maximum(np.abs(ndotv), 1.0 / max_secant) - 1.0
    q11 = k1 * (1.0 + sec_minus_1 * uu)
    q12 = k1 * (sec_minus_1 * uv)
    q21 = k2 * (sec_minus_1 * uv)
    q22 = k2 * (1.0 + sec_minus_1 * vv)
    # largest eigenpair of the symmetric QᵀQ in closed form
    m11 = q11 * q11 + q21 * q21
    m12 = q11 * q12 + q21 * q22
    m22 = q12 * q12 + q22 * q22
    half_diff = 0.5 * (m11 - m22)
    disc = np.sqrt(half_diff * half_diff + m12 * m12)
    sigma_sq = 0.5 * (m11 + m22) + disc
    tiny = disc <= 1e-300
    inv_disc = 1.0 / np.where(tiny, 1.0, disc)
    cos2 = np.where(tiny, 1.0, half_diff * inv_disc)
    sin2 = np.where(tiny, 0.0, m12 * inv_disc)
    s_1 = np.sqrt(np.maximum(0.5 * (1.0 + cos2), 0.0))  # unit screen direction (s_1, s_2)
    s_2 = np.copysign(np.sqrt(np.maximum(0.5 * (1.0 - cos2), 0.0)), sin2)
    # the surface direction that projects onto it: P⁻¹ s
    proj = sec_minus_1 * (u * s_1 + v * s_2)
    t_1 = s_1 + proj * u
    t_2 = s_2 + proj * v
    t_len = np.sqrt(t_1 * t_1 + t_2 * t_2)  # >= 1 (P⁻¹ only stretches)
    normal_curv = k1 * t_1 * t_1 + k2 * t_2 * t_2
    q1_sign = np.where(normal_curv < 0, -1.0, 1.0)
    q1_size = np.sqrt(np.maximum(sigma_sq, 0.0))
    q1 = q1_sign * q1_size
    t1 = (t_1 / t_len)[:, None] * d1 + (t_2 / t_len)[:, None] * d2

    # Differentiate the magnitude (continuous where the sign of q1 flips between neighbours) and
    # apply the vertex's sign: equal to D_t1 q1 wherever the sign is locally constant.
    grad = _vertex_gradient(vertices, curvature, q1_size)
    dt1q1 = (grad[0] * t1[:, 0] + grad[1] * t1[:, 1] + grad[2] * t1[:, 2]) * (t_len * q1_sign)

    return ViewQuantities(
        view=np.stack([vx, vy, vz], axis=1),
        ndotv=ndotv,
        w=np.stack([wx, wy, wz], axis=1),
        u=u,
        v=v,
        kr=kr,
        dwkr=dwkr,
        q1=q1,
        t1=t1,
        dt1q1=dt1q1,
        max_secant=float(max_secant),
    )


def _vertex_gradient(vertices: np.ndarray, curvature: Curvature, field: np.ndarray):
    """Voronoi-weighted vertex gradient of a per-vertex field as three (n,) arrays (x, y, z)."""
    return mesh._vertex_gradient_soa(
        vertices, curvature.faces, field, curvature.corner_areas.T, curvature.point_areas
    )
