"""Principal curvatures, principal directions and curvature derivatives of triangle meshes.

The estimator is Rusinkiewicz, "Estimating Curvatures and Their Derivatives on Triangle Meshes"
(3DPVT 2004), written from the paper:

1. Vertex normals (Max 1999 weights by default).
2. Per face, the second fundamental form II = [[e, f], [f, g]] in a face frame (u_f, v_f) is the
   least-squares solution of ``II · (e·u_f, e·v_f) = (Δn·u_f, Δn·v_f)`` over the three edges e with the
   difference Δn of the normals at their ends.
3. Each face tensor is re-expressed in the frame of each of its vertices, after rotating the face frame
   onto the vertex's tangent plane (the minimal rotation taking n_f to n_v), and averaged with the mixed
   Voronoi area of that corner as weight. The 2×2 symmetric eigenproblem is solved in closed form.
4. The same least squares on the differences of the vertex curvature tensors along the edges gives the
   symmetric cubic C = (a, b, c, d) per face, which is averaged into the vertices' principal
   frames in the same way.

``estimate(..., smooth=N)`` optionally averages the tensor over 1-rings N times (moving tensors
between vertex and face frames with the same rotations) before step 4, for noisy meshes.

Sign and order conventions (DESIGN §4): with outward normals, convex is positive; ``k1`` is the
principal curvature of *larger magnitude* (ridges where k1 > 0, valleys where k1 < 0), ``d2 = n × d1``,
and ``dcurv = (a, b, c, d) = (∂k1/∂d1, ∂k1/∂d2, ∂k2/∂d1, ∂k2/∂d2)``, so that for a unit tangent
``w = u d1 + v d2``: ``C(w, w, w) = a u³ + 3 b u² v + 3 c u v² + d v³``.

Everything is vectorised over faces and corners in a structure-of-arrays layout (separate x, y, z
arrays), which is several times faster than row-wise reductions over (n, 3) arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import mesh

__all__ = ["Curvature", "estimate", "of_frame"]

CACHE_NAME = "linestyle.curvature"


@dataclass(frozen=True, eq=False)
class Curvature:
    """Per-vertex curvature of a triangle mesh (see the module docstring for conventions).

    Attributes
    ----------
    normals : (n, 3) float64
        Unit vertex normals (outward for counter-clockwise faces).
    k1, k2 : (n,) float64
        Principal curvatures, ``|k1| >= |k2|``, convex positive. Units 1 / length.
    d1, d2 : (n, 3) float64
        Unit principal directions, tangent, ``d2 = normals × d1``.
    dcurv : (n, 4) float64
        ``(a, b, c, d) = (∂k1/∂d1, ∂k1/∂d2, ∂k2/∂d1, ∂k2/∂d2)``. Units 1 / length².
    faces : (m, 3) int64
        The faces the estimate was made on (shared, not copied); view-dependent quantities use them
        to differentiate per-vertex fields.
    corner_areas : (m, 3) float64
        Mixed Voronoi area of every face corner (the averaging weights; 0 on degenerate faces).
    point_areas : (n,) float64
        Mixed Voronoi area of every vertex (0 for isolated vertices).
    edge_length : float
        Mean edge length of the mesh (the sampling scale).
    feature_size : float
        A typical radius of curvature of the shape, ``1 / median |k1|`` over vertices with area,
        clipped to [edge_length, bounding-box diagonal]: ρ for a sphere of radius ρ, r for a torus
        tube of radius r. Curvature thresholds × feature_size and derivative thresholds ×
        feature_size² become scale-invariant (the role rtsc's feature size plays in NPR line tests).
    """

    normals: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    dcurv: np.ndarray
    faces: np.ndarray
    corner_areas: np.ndarray
    point_areas: np.ndarray
    edge_length: float
    feature_size: float

    @property
    def gaussian(self) -> np.ndarray:
        """Gaussian curvature ``k1 k2``, ``(n,)``."""
        return self.k1 * self.k2

    @property
    def mean(self) -> np.ndarray:
        """Mean curvature ``(k1 + k2) / 2``, ``(n,)``."""
        return 0.5 * (self.k1 + self.k2)

    def transformed(self, matrix: np.ndarray) -> Curvature:
        """The curvature of the mesh moved by a similarity transform.

        Parameters
        ----------
        matrix : (4, 4) or (3, 3) float64
            Column-vector convention (``x' = A x + t``). ``A`` must be a rotation times a uniform scale
            s > 0, optionally with a reflection.

        Returns
        -------
        Curvature
            Directions rotated; normals rotated (and flipped for a reflection, because the faces'
            winding then points inwards); k1, k2 divided by s, dcurv by s², areas multiplied by s²
            (with the reflection sign applied to the curvatures, as a recomputation would give).
        """
        a = np.asarray(matrix, dtype=np.float64)
        if a.shape not in ((4, 4), (3, 3)):
            raise ValueError(f"matrix must be (4, 4) or (3, 3), got {a.shape}")
        a = a[:3, :3]
        det = float(np.linalg.det(a))
        if not det:
            raise ValueError("matrix is singular; curvature can only follow a similarity transform")
        scale = abs(det) ** (1.0 / 3.0)
        rot = a / scale
        if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6):
            raise ValueError("matrix is not a rotation times a uniform scale; re-estimate instead")
        sign = 1.0 if det > 0 else -1.0
        rt = rot.T
        return replace(
            self,
            normals=(sign * self.normals) @ rt,
            d1=self.d1 @ rt,
            d2=self.d2 @ rt,
            k1=self.k1 * (sign / scale) if (sign, scale) != (1.0, 1.0) else self.k1,
            k2=self.k2 * (sign / scale) if (sign, scale) != (1.0, 1.0) else self.k2,
            dcurv=self.dcurv * (sign / scale**2) if (sign, scale) != (1.0, 1.0) else self.dcurv,
            corner_areas=self.corner_areas * scale**2 if scale != 1.0 else self.corner_areas,
            point_areas=self.point_areas * scale**2 if scale != 1.0 else self.point_areas,
            edge_length=self.edge_length * scale,
            feature_size=self.feature_size * scale,
        )


# --------------------------------------------------------------------------------------------------
# Small closed-form solvers on stacks (faster than np.linalg on tiny trailing dimensions)
# --------------------------------------------------------------------------------------------------


def _solve_tridiagonal(diag: list, off, rhs: list) -> list:
    """Solve symmetric tridiagonal systems with constant off-diagonal ``off`` (Thomas algorithm).

    ``diag`` and ``rhs`` are lists of equal-shaped arrays (one system per element); the caller
    guarantees positive-definite systems (degenerate ones are replaced beforehand).
    """
    size = len(diag)
    c = [None] * size
    d = [None] * size
    inv = 1.0 / diag[0]
    c[0] = off * inv
    d[0] = rhs[0] * inv
    for i in range(1, size):
        inv = 1.0 / (diag[i] - off * c[i - 1])
        if i < size - 1:
            c[i] = off * inv
        d[i] = (rhs[i] - off * d[i - 1]) * inv
    x = [None] * size
    x[-1] = d[-1]
    for i in range(size - 2, -1, -1):
        x[i] = d[i] - c[i] * x[i + 1]
    return x


# --------------------------------------------------------------------------------------------------
# The estimator
# --------------------------------------------------------------------------------------------------


def _next(a: np.ndarray, shift: int) -> np.ndarray:
    """Corner k+shift of each (3, m) corner array, indexed by k."""
    return a[[(k + shift) % 3 for k in range(3)]]


def _cyclic_difference(a: np.ndarray, first: int, second: int) -> np.ndarray:
    """``out[k] = a[k + first] - a[k + second]`` (indices mod 3) for a (3, m) array, no copies."""
    out = np.empty_like(a)
    for k in range(3):
        np.subtract(a[(k + first) % 3], a[(k + second) % 3], out=out[k])
    return out


def estimate(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    normal_weighting: str = "max",
    smooth: int = 0,
) -> Curvature:
    """Estimate curvatures and their derivatives at the vertices of a triangle mesh.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int
        Counter-clockwise seen from outside (outward normals, convex positive).
    normal_weighting : {"max", "angle", "area"}
        How vertex normals average face normals (:func:`linestyle.mesh.vertex_normals`).
    smooth : int
        Passes of area-weighted 1-ring averaging of the curvature tensor before the principal
        frame and the derivatives are computed (0: the plain estimator). Tensors are moved between
        vertex and face frames by the estimator's own rotations, so smoothing is frame-independent
        and keeps a sphere exactly umbilic. It trades resolution for noise on irregular or scanned
        meshes; derivatives, which amplify noise, benefit most.

    Returns
    -------
    Curvature

    Notes
    -----
    Robust input handling: degenerate (zero-area or collinear) faces get zero weight; boundary
    vertices use the faces they have; vertices without a usable face get the normal (0, 0, 1), zero
    curvature and zero derivatives. Output is always finite for finite input.
    """
    vertices, faces = mesh._check(vertices, faces)
    n = len(vertices)
    m = len(faces)
    if m == 0:
        return _empty(n, faces)
    ft = np.ascontiguousarray(faces.T)  # (3, m) corner-major
    index = ft.ravel()

    def scatter(values: np.ndarray) -> np.ndarray:
        return np.bincount(index, weights=values.ravel(), minlength=n)

    def gather(per_vertex: np.ndarray) -> np.ndarray:
        return per_vertex[ft]

    # -- per-corner positions and per-face edges (edge k opposite corner k) --
    px, py, pz = (gather(np.ascontiguousarray(vertices[:, c])) for c in range(3))
    ex, ey, ez = (_cyclic_difference(p, 2, 1) for p in (px, py, pz))
    # face normal from edges 1 and 2 (length 2A)
    fx = ey[1] * ez[2] - ez[1] * ey[2]
    fy = ez[1] * ex[2] - ex[1] * ez[2]
    fz = ex[1] * ey[2] - ey[1] * ex[2]
    twice_area = np.sqrt(fx * fx + fy * fy + fz * fz)
    l2 = ex * ex + ey * ey + ez * ez  # (3, m)
    l2_sum = l2[0] + l2[1] + l2[2]
    # usable: area not negligible against the edge lengths (rejects zero-area and needle slivers
    # whose normal is pure round-off)
    valid = twice_area > 1e-12 * l2_sum
    safe_area = np.where(valid, twice_area, 1.0)
    inv_area = np.where(valid, 1.0 / safe_area, 0.0)
    nfx, nfy, nfz = fx * inv_area, fy * inv_area, fz * inv_area

    # -- corner weights (mixed Voronoi areas) --
    wc = np.stack(mesh._mixed_corner_areas_soa(l2, np.where(valid, twice_area, 0.0)))
    wc *= valid
    wsum = scatter(wc)
    has_weight = wsum > 0
    inv_wsum = np.where(has_weight, 1.0 / np.where(has_weight, wsum, 1.0), 0.0)
    edge_length = float(np.sqrt(l2).mean())

    # -- vertex normals --
    if normal_weighting == "max":
        den = _next(l2, 1) * _next(l2, 2)
        wn = np.where(den > 0, 1.0 / np.where(den > 0, den, 1.0), 0.0) * valid
    elif normal_weighting == "area":
        wn = np.broadcast_to(valid.astype(np.float64), (3, m))
    elif normal_weighting == "angle":
        dots = -(
            _next(ex, 2) * _next(ex, 1) + _next(ey, 2) * _next(ey, 1) + _next(ez, 2) * _next(ez, 1)
        )
        wn = np.arctan2(twice_area, dots) * inv_area
    else:
        raise ValueError(
            f"unknown normal weighting {normal_weighting!r}; use 'max', 'angle', 'area'"
        )
    nx, ny, nz = scatter(wn * fx), scatter(wn * fy), scatter(wn * fz)
    length = np.sqrt(nx * nx + ny * ny + nz * nz)
    lonely = ~(length > 1e-300)
    inv_len = 1.0 / np.where(lonely, 1.0, length)
    nx, ny, nz = nx * inv_len, ny * inv_len, nz * inv_len
    nz[lonely] = 1.0

    # -- vertex tangent frames (u_v, w_v), u_v × w_v = n --
    ux, uy, uz, wx, wy, wz = _tangent_frame(nx, ny, nz)

    # -- face frames: u_f along edge 0 (edge 0 is never the zero vector on a valid face) --
    inv_l0 = np.where(valid, 1.0 / np.sqrt(np.where(valid, l2[0], 1.0)), 0.0)
    ufx, ufy, ufz = ex[0] * inv_l0, ey[0] * inv_l0, ez[0] * inv_l0
    vfx = nfy * ufz - nfz * ufy
    vfy = nfz * ufx - nfx * ufz
    vfz = nfx * ufy - nfy * ufx

    # edge coordinates in the face frame, (3, m)
    eu = ex * ufx + ey * ufy + ez * ufz
    ev = ex * vfx + ey * vfy + ez * vfz
    p = (eu * eu).sum(0)
    q = (eu * ev).sum(0)
    r = (ev * ev).sum(0)
    # degenerate faces: replace by an identity system (their weight is 0 anyway)
    p = np.where(valid, p, 1.0)
    r = np.where(valid, r, 1.0)
    q = np.where(valid, q, 0.0)
    s = p + r

    # Every right-hand side below is sum_k e_k · (t_{k+2} - t_{k+1}) over the edges k of a face
    # for some per-corner quantity t; re-indexed, it is sum_j t_j (e_{j+1} - e_{j+2}), so the
    # differences along edges are never formed.
    eu_d = _cyclic_difference(eu, 1, 2)
    ev_d = _cyclic_difference(ev, 1, 2)

    # -- per-face second fundamental form from normal differences (step 2) --
    cnx, cny, cnz = gather(nx), gather(ny), gather(nz)
    nuf = cnx * ufx + cny * ufy + cnz * ufz  # vertex normals in the face frame, (3, m)
    nvf = cnx * vfx + cny * vfy + cnz * vfz
    rhs = [(eu_d * nuf).sum(0), (ev_d * nuf + eu_d * nvf).sum(0), (ev_d * nvf).sum(0)]
    rhs = [np.where(valid, b, 0.0) for b in rhs]
    fe, ff, fg = _solve_tridiagonal([p, s, r], q, rhs)

    # -- rotate each face frame onto each corner's vertex tangent plane --
    # For x tangent at the vertex, the minimal rotation taking n_v to n_f maps x to
    # x - (x·n_f)/(1 + n_v·n_f) (n_v + n_f); its coordinates in (u_f, v_f) are
    # x·y - (x·n_f)(n_v·y)/(1 + n_v·n_f) for y in (u_f, v_f). The rotated (u_v, w_v) stay an
    # orthonormal right-handed pair in the face plane, so the whole change of frame is one
    # planar rotation: rotated u_v = (cos β, sin β), rotated w_v = (-sin β, cos β).
    cux, cuy, cuz = gather(ux), gather(uy), gather(uz)
    cos_nf = cnx * nfx + cny * nfy + cnz * nfz
    inv_1c = 1.0 / np.maximum(1.0 + cos_nf, 1e-12)
    un = (cux * nfx + cuy * nfy + cuz * nfz) * inv_1c
    cb = cux * ufx + cuy * ufy + cuz * ufz - un * nuf
    sb = cux * vfx + cuy * vfy + cuz * vfz - un * nvf
    # renormalise against round-off (and the clamp at n_v = -n_f); degenerate faces give 0
    norm = np.sqrt(cb * cb + sb * sb)
    inv_norm = np.where(norm > 0, 1.0 / np.where(norm > 0, norm, 1.0), 0.0)
    cb *= inv_norm
    sb *= inv_norm

    # II in the vertex frame: R(β) II_f R(β)ᵀ, weighted by the corner areas
    cc_b, ss_b, cs_b = cb * cb, sb * sb, cb * sb
    fe_w, ff_w, fg_w = fe * wc, ff * wc, fg * wc  # (3, m) by broadcasting
    two_f_cs = 2.0 * ff_w * cs_b
    ve = scatter(fe_w * cc_b + two_f_cs + fg_w * ss_b) * inv_wsum
    vf = scatter((fg_w - fe_w) * cs_b + ff_w * (cc_b - ss_b)) * inv_wsum
    vg = scatter(fe_w * ss_b - two_f_cs + fg_w * cc_b) * inv_wsum
    if smooth:
        ve, vf, vg = _smooth_tensor(
            ve, vf, vg, cc_b - ss_b, 2.0 * cs_b, ft, wc, inv_wsum, int(smooth)
        )

    # -- closed-form 2x2 symmetric eigen decomposition --
    half_sum = 0.5 * (ve + vg)
    half_diff = 0.5 * (ve - vg)
    disc = np.sqrt(half_diff * half_diff + vf * vf)
    tiny = disc <= 1e-300
    inv_disc = 1.0 / np.where(tiny, 1.0, disc)
    cos2 = np.where(tiny, 1.0, half_diff * inv_disc)
    sin2 = np.where(tiny, 0.0, vf * inv_disc)
    cphi = np.sqrt(np.maximum(0.5 * (1.0 + cos2), 0.0))
    sphi = np.copysign(np.sqrt(np.maximum(0.5 * (1.0 - cos2), 0.0)), sin2)
    lam_hi = half_sum + disc
    lam_lo = half_sum - disc
    swap = np.abs(lam_lo) > np.abs(lam_hi)
    k1 = np.where(swap, lam_lo, lam_hi)
    k2 = np.where(swap, lam_hi, lam_lo)
    # d1 = c1 u + s1 w; the eigenvector of lam_lo is the one of lam_hi turned by +90°
    c1 = np.where(swap, -sphi, cphi)
    s1 = np.where(swap, cphi, sphi)
    d1 = np.stack([c1 * ux + s1 * wx, c1 * uy + s1 * wy, c1 * uz + s1 * wz], axis=1)
    d2 = np.stack([c1 * wx - s1 * ux, c1 * wy - s1 * uy, c1 * wz - s1 * uz], axis=1)

    # -- derivatives: vertex tensors in face frames, then least squares on their differences --
    # rotated d1 = (cos α, sin α), rotated d2 = (-sin α, cos α) in (u_f, v_f), α = φ + β
    cc1, cs1 = gather(c1), gather(s1)
    ca_ = cc1 * cb - cs1 * sb
    sa_ = cc1 * sb + cs1 * cb
    cc_a, ss_a, cs_a = ca_ * ca_, sa_ * sa_, ca_ * sa_
    ck1, ck2 = gather(k1), gather(k2)
    te = ck1 * cc_a + ck2 * ss_a
    tf = (ck1 - ck2) * cs_a
    tg = ck1 * ss_a + ck2 * cc_a
    rhs = [
        (eu_d * te).sum(0),
        (ev_d * te + eu_d * tf).sum(0),
        (ev_d * tf + eu_d * tg).sum(0),
        (ev_d * tg).sum(0),
    ]
    rhs = [np.where(valid, b, 0.0) for b in rhs]
    fa, fb, fc, fd = _solve_tridiagonal([p, s, s, r], q, rhs)
    # Re-express the face cubic in each corner's rotated principal frame x = (cos α, sin α),
    # y = (-sin α, cos α). Along the unit vector at angle t a symmetric cubic is
    # C(t) = Re(conj(P1) e^{it}) + Re(conj(P3) e^{3it}) with P1 = 3/4 (a + c, b + d) and
    # P3 = 1/4 (a - 3c, 3b - d); turning the frame by α multiplies P1 by e^{-iα} and P3 by
    # e^{-3iα}. The weighted sums are linear, so P1, P3 are averaged and converted per vertex.
    r1, i1 = 0.75 * (fa + fc), 0.75 * (fb + fd)
    r3, i3 = 0.25 * (fa - 3.0 * fc), 0.25 * (3.0 * fb - fd)
    wca, wsa = wc * ca_, wc * sa_
    wc3 = wca * (cc_a - 3.0 * ss_a)  # weight · cos 3α
    ws3 = wsa * (3.0 * cc_a - ss_a)  # weight · sin 3α
    p1r = scatter(r1 * wca + i1 * wsa)
    p1i = scatter(i1 * wca - r1 * wsa)
    p3r = scatter(r3 * wc3 + i3 * ws3)
    p3i = scatter(i3 * wc3 - r3 * ws3)
    dcurv = np.stack(
        [p1r + p3r, p1i * (1.0 / 3.0) + p3i, p1r * (1.0 / 3.0) - p3r, p1i - p3i], axis=1
    )
    dcurv *= inv_wsum[:, None]

    return Curvature(
        normals=np.stack([nx, ny, nz], axis=1),
        k1=k1,
        k2=k2,
        d1=d1,
        d2=d2,
        dcurv=dcurv,
        faces=faces,
        corner_areas=np.ascontiguousarray(wc.T),
        point_areas=wsum,
        edge_length=edge_length,
        feature_size=_feature_size(k1, wsum, vertices, edge_length),
    )


def _feature_size(k1, point_areas, vertices, edge_length) -> float:
    used = point_areas > 0
    if not used.any():
        return float(edge_length)
    p = vertices[used]
    diag = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    k = np.abs(k1[used])
    typical = float(np.median(k)) if k.size else 0.0
    size = 1.0 / typical if typical > 0 else diag
    return float(min(max(size, edge_length), max(diag, edge_length)))


def _smooth_tensor(ve, vf, vg, cos2b, sin2b, ft, wc, inv_wsum, passes):
    """Area-weighted 1-ring averaging of per-vertex tangent tensors [[e, f], [f, g]].

    A tensor is its mean curvature H = (e + g) / 2 (frame-free) plus the frequency-2 part
    Q = (e - g) / 2 + i f, which turns by e^{2iβ} when moved into a face frame along the same
    minimal rotation as the estimator uses (β per corner). Each pass averages the three corner
    tensors of every face in the face frame and takes the corner-area-weighted mean of those
    face tensors back in every vertex frame, so there is no shrinkage from projecting tilted
    tensors (a sphere stays exactly umbilic).
    """
    n = len(ve)
    index = ft.ravel()
    h = 0.5 * (ve + vg)
    qr = 0.5 * (ve - vg)
    qi = vf
    wcos, wsin = wc * cos2b, wc * sin2b
    for _ in range(passes):
        cqr, cqi = qr[ft], qi[ft]
        # to face frames (multiply by e^{2iβ}) and average the three corners
        fqr = (cqr * cos2b - cqi * sin2b).sum(axis=0) * (1.0 / 3.0)
        fqi = (cqr * sin2b + cqi * cos2b).sum(axis=0) * (1.0 / 3.0)
        fh = h[ft].sum(axis=0) * (1.0 / 3.0)
        # back to vertex frames (multiply by e^{-2iβ}), weighted by corner areas
        h = np.bincount(index, weights=(wc * fh).ravel(), minlength=n) * inv_wsum
        qr = np.bincount(index, weights=(fqr * wcos + fqi * wsin).ravel(), minlength=n) * inv_wsum
        qi = np.bincount(index, weights=(fqi * wcos - fqr * wsin).ravel(), minlength=n) * inv_wsum
    return h + qr, qi, h - qr


def _tangent_frame(nx, ny, nz):
    """SoA version of :func:`linestyle.mesh.tangent_basis`: u, w with u × w = n."""
    use_y = np.abs(nx) > 0.9
    # w = n × helper, helper = e_x (or e_y where n is close to e_x)
    wx = np.where(use_y, -nz, 0.0)
    wy = np.where(use_y, 0.0, nz)
    wz = np.where(use_y, nx, -ny)
    inv = 1.0 / np.sqrt(wx * wx + wy * wy + wz * wz)
    wx, wy, wz = wx * inv, wy * inv, wz * inv
    ux = wy * nz - wz * ny
    uy = wz * nx - wx * nz
    uz = wx * ny - wy * nx
    return ux, uy, uz, wx, wy, wz


def _empty(n: int, faces: np.ndarray) -> Curvature:
    normals = np.zeros((n, 3))
    normals[:, 2] = 1.0
    d1 = np.zeros((n, 3))
    d1[:, 0] = 1.0
    d2 = np.zeros((n, 3))
    d2[:, 1] = 1.0
    return Curvature(
        normals=normals,
        k1=np.zeros(n),
        k2=np.zeros(n),
        d1=d1,
        d2=d2,
        dcurv=np.zeros((n, 4)),
        faces=faces,
        corner_areas=np.zeros((0, 3)),
        point_areas=np.zeros(n),
        edge_length=0.0,
        feature_size=0.0,
    )


def of_frame(frame, cache: dict | None = None, **options) -> Curvature:
    """Curvature of a :class:`linestyle.stage.Frame`, reusing rest-pose results for rigid motion.

    When ``frame.rigid`` is set (turntables, xform-only animation), the curvature is estimated once
    on ``frame.rigid.rest_vertices`` — stored in ``cache`` under
    ``("linestyle.curvature", frame.rigid.key, options)`` — and only transformed with
    ``frame.rigid.matrix``; otherwise it is estimated on ``frame.vertices``.

    Parameters
    ----------
    frame : Frame
        Anything with ``vertices``, ``faces`` and ``rigid`` (None or with ``key``,
        ``rest_vertices``, ``matrix``).
    cache : dict, optional
        A per-sequence dict (e.g. ``seq.cache``) to keep rest-pose results in.
    **options
        Passed to :func:`estimate`.
    """
    rigid = getattr(frame, "rigid", None)
    if rigid is None:
        # a deformed frame: kept for the last few frames, since the geometry maps and the line
        # selection's NPR pass (linestyle.selection) both need it for the same frame
        time = getattr(frame, "time", None)
        if cache is None or time is None:
            return estimate(frame.vertices, frame.faces, **options)
        from collections import OrderedDict

        recent = cache.setdefault((CACHE_NAME, "deformed"), OrderedDict())
        fkey = (float(time), getattr(frame, "topology_key", None), len(frame.vertices),
                tuple(sorted(options.items())))  # fmt: skip
        hit = recent.get(fkey)
        if (
            hit is None
            or hit[0] is not frame.vertices
            and not np.array_equal(hit[0], frame.vertices)
        ):
            hit = recent[fkey] = (frame.vertices, estimate(frame.vertices, frame.faces, **options))
            while len(recent) > 16:
                recent.popitem(last=False)
        return hit[1]
    key = (CACHE_NAME, rigid.key, tuple(sorted(options.items())))
    rest = cache.get(key) if cache is not None else None
    if rest is None:
        rest = estimate(rigid.rest_vertices, frame.faces, **options)
        if cache is not None:
            cache[key] = rest
    return rest.transformed(rigid.matrix)
