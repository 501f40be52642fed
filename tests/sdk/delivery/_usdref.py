"""Independent references for the delivery tests: stages written here, silhouettes projected with
``Gf.Camera``/``Gf.Frustum`` (film fit done here) and filled with Pillow polygons — no linestyle code."""

from __future__ import annotations

import numpy as np


def torus_polys(R=1.0, r=0.35, n_u=48, n_v=24):
    """A torus in the XY plane as quads: (points (n,3), counts, indices)."""
    u = np.linspace(0, 2 * np.pi, n_u, endpoint=False)
    v = np.linspace(0, 2 * np.pi, n_v, endpoint=False)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    pts = np.stack(
        [(R + r * np.cos(vv)) * np.cos(uu), (R + r * np.cos(vv)) * np.sin(uu), r * np.sin(vv)], -1
    ).reshape(-1, 3)
    idx = []
    for i in range(n_u):
        for j in range(n_v):
            a, b = i * n_v + j, ((i + 1) % n_u) * n_v + j
            c, d = ((i + 1) % n_u) * n_v + (j + 1) % n_v, i * n_v + (j + 1) % n_v
            idx += [a, b, c, d]
    return pts, [4] * (n_u * n_v), idx


def cube_polys(size=1.0, centre=(0.0, 0.0, 0.0)):
    h = size / 2.0
    pts = np.array(
        [
            [-h, -h, -h],
            [h, -h, -h],
            [h, h, -h],
            [-h, h, -h],
            [-h, -h, h],
            [h, -h, h],
            [h, h, h],
            [-h, h, h],
        ]
    ) + np.asarray(centre, float)
    quads = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [0, 4, 7, 3]]
    return pts, [4] * 6, [i for q in quads for i in q]


def define_mesh(stage, path, points, counts, indices, scheme="none"):
    from pxr import Gf, UsdGeom, Vt

    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in points]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([int(c) for c in counts]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for i in indices]))
    mesh.CreateSubdivisionSchemeAttr(scheme)
    return mesh


def new_stage(path, meters_per_unit=1.0, start=0, end=0):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    stage.SetStartTimeCode(start)
    stage.SetEndTimeCode(end)
    stage.SetFramesPerSecond(24)
    stage.SetTimeCodesPerSecond(24)
    return stage


def add_camera(stage, path, translate, clipping=(0.1, 100.0), focal=50.0, aperture=(36.0, 24.0)):
    from pxr import Gf, UsdGeom

    cam = UsdGeom.Camera.Define(stage, path)
    cam.CreateFocalLengthAttr(focal)
    cam.CreateHorizontalApertureAttr(aperture[0])
    cam.CreateVerticalApertureAttr(aperture[1])
    cam.CreateClippingRangeAttr(Gf.Vec2f(*clipping))
    cam.AddTranslateOp().Set(Gf.Vec3d(*translate))
    return cam


def world_polygons(stage, t=0.0):
    """Every visible render mesh's polygons in world space (list of (k,3) arrays)."""
    from pxr import Usd, UsdGeom

    cache = UsdGeom.XformCache(t)
    out = []
    for p in stage.Traverse(Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)):
        if not p.IsA(UsdGeom.Mesh):
            continue
        if UsdGeom.Imageable(p).ComputeVisibility(t) == UsdGeom.Tokens.invisible:
            continue
        mesh = UsdGeom.Mesh(p)
        pts = np.array(mesh.GetPointsAttr().Get(t), float)
        m = np.array(cache.GetLocalToWorldTransform(p))
        world = np.c_[pts, np.ones(len(pts))] @ m
        out += split_polygons(world[:, :3], mesh, t)
    return out


def split_polygons(points, mesh, t=0.0):
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get(t))
    idx = np.array(mesh.GetFaceVertexIndicesAttr().Get(t))
    out, k = [], 0
    for c in counts:
        out.append(points[idx[k : k + c]])
        k += c
    return out


def gf_camera(stage, camera, size, t=0.0):
    """The Gf.Camera of ``camera`` with USD's film fit (the smaller aperture grows) to ``size``."""
    from pxr import UsdGeom

    gfc = UsdGeom.Camera(stage.GetPrimAtPath(camera)).GetCamera(t)
    width, height = size
    hap, vap = gfc.horizontalAperture, gfc.verticalAperture
    if hap / vap > width / height:
        vap = hap * height / width
    else:
        hap = vap * width / height
    gfc.horizontalAperture, gfc.verticalAperture = hap, vap
    return gfc


def project(gfc, points, size):
    """Pixel coordinates (x right, y down) and NDC depth of world points through a Gf.Camera."""
    fr = gfc.frustum
    m = np.array(fr.ComputeViewMatrix() * fr.ComputeProjectionMatrix())
    h = np.c_[points, np.ones(len(points))] @ m
    ndc = h[:, :3] / h[:, 3:4]
    width, height = size
    return (
        np.stack([(ndc[:, 0] + 1) / 2 * width, (1 - ndc[:, 1]) / 2 * height], 1),
        ndc[:, 2],
        h[:, 3],
    )


def fill_mask(polygons_xy, size, ss=None):
    """Pixel-centre coverage of filled polygons (supersampled ``ss``× then majority per pixel; Pillow
    fills the pixels its edges touch, an outward bias of about half a supersample)."""
    from PIL import Image, ImageDraw

    width, height = size
    ss = ss or max(2, min(8, 4096 // max(width, height)))
    img = Image.new("L", (width * ss, height * ss), 0)
    draw = ImageDraw.Draw(img)
    for xy in polygons_xy:
        draw.polygon([(float(x) * ss, float(y) * ss) for x, y in xy], fill=1)
    a = np.asarray(img, np.float32).reshape(height, ss, width, ss).mean(axis=(1, 3))
    return a >= 0.5


def reference_mask(stage, camera, size, t=0.0, polygons=None):
    """Silhouette of the stage's meshes (or ``polygons``) through ``camera`` at ``size``."""
    gfc = gf_camera(stage, camera, size, t)
    near, far = gfc.clippingRange.min, gfc.clippingRange.max
    polys = world_polygons(stage, t) if polygons is None else polygons
    xy_list = []
    for poly in polys:
        xy, z, w = project(gfc, poly, size)
        if (w <= 0).any() or (np.abs(z) > 1).all():
            continue  # behind the eye / wholly outside the clipping range
        xy_list.append(xy)
    _ = near, far
    return fill_mask(xy_list, size)


def iou(a, b):
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / union if union else 1.0
