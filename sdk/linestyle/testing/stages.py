"""Small synthetic USD stages for tests: quads/n-gons, leftHanded, Z-up, instancing, animated cameras,
guide and invisible prims, NaN points, turntables. Each writer returns the path it wrote."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _cube(size: float = 1.0, centre=(0.0, 0.0, 0.0)):
    """An axis-aligned cube as 6 quads, counter-clockwise seen from outside (rightHanded)."""
    h = size / 2.0
    c = np.asarray(centre, dtype=np.float64)
    pts = (
        np.array(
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
        )
        + c
    )
    quads = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [0, 4, 7, 3]]
    return pts, [4] * 6, [i for q in quads for i in q]


def _define_mesh(stage, path, points, counts, indices, left_handed=False, scheme="none"):
    from pxr import Gf, UsdGeom, Vt

    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in points]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([int(c) for c in counts]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for i in indices]))
    mesh.CreateSubdivisionSchemeAttr(scheme)
    if left_handed:
        mesh.CreateOrientationAttr(UsdGeom.Tokens.leftHanded)
    return mesh


def _new_stage(path: Path, up: str = "Y", start: float = 0, end: float = 3):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up == "Z" else UsdGeom.Tokens.y)
    stage.SetStartTimeCode(start)
    stage.SetEndTimeCode(end)
    stage.SetFramesPerSecond(24)
    stage.SetTimeCodesPerSecond(24)
    UsdGeom.Xform.Define(stage, "/Root")
    stage.SetDefaultPrim(stage.GetPrimAtPath("/Root"))
    return stage


def _add_camera(stage, path="/Root/Camera", eye=(0.0, 0.0, 6.0), animated=False):
    from pxr import Gf, UsdGeom

    cam = UsdGeom.Camera.Define(stage, path)
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(24.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100.0))
    op = cam.AddTranslateOp()
    if animated:
        for t in range(4):
            op.Set(Gf.Vec3d(eye[0] + 0.25 * t, eye[1], eye[2]), t)
    else:
        op.Set(Gf.Vec3d(*eye))
    return cam


def write_polygons(path: Path, left_handed: bool = False, up: str = "Y") -> Path:
    """A cube of quads, a pentagon prism (n-gons) and a camera; optionally leftHanded / Z-up."""
    stage = _new_stage(path, up=up)
    pts, counts, idx = _cube()
    if left_handed:
        # Same geometry, clockwise lists: with orientation=leftHanded the normals still point out.
        idx = [i for q in np.asarray(idx).reshape(-1, 4) for i in q[::-1]]
    _define_mesh(stage, "/Root/Cube", pts, counts, idx, left_handed=left_handed)
    ang = np.linspace(0, 2 * np.pi, 6)[:-1]
    ring = np.stack([np.cos(ang), np.sin(ang), np.zeros(5)], 1) * 0.5 + [2.0, 0, 0]
    prism = np.concatenate([ring, ring + [0, 0, 0.5]])
    counts_p = [5, 5] + [4] * 5
    idx_p = [4, 3, 2, 1, 0, 5, 6, 7, 8, 9]
    for i in range(5):
        j = (i + 1) % 5
        idx_p += [i, j, j + 5, i + 5]
    _define_mesh(stage, "/Root/Prism", prism, counts_p, idx_p, left_handed=False)
    eye = (0.0, -8.0, 0.0) if up == "Z" else (0.0, 0.0, 8.0)
    cam = _add_camera(stage, eye=eye)
    if up == "Z":
        from pxr import Gf

        cam.AddRotateXOp().Set(90.0)  # look along +Y with Z up
        _ = Gf
    stage.GetRootLayer().Save()
    return path


def write_scene_features(path: Path) -> Path:
    """Instancing (two instances of one prototype), a guide-purpose prim, an invisible prim, an
    animated camera, and a subdivision cage flagged catmullClark."""
    from pxr import Gf, Sdf, UsdGeom

    stage = _new_stage(path)
    pts, counts, idx = _cube(0.5)
    proto = UsdGeom.Xform.Define(stage, "/Prototypes/Box")
    _define_mesh(stage, "/Prototypes/Box/Mesh", pts, counts, idx)
    stage.GetPrimAtPath("/Prototypes").SetSpecifier(Sdf.SpecifierClass)
    for i, x in enumerate((-1.0, 1.0)):
        inst = UsdGeom.Xform.Define(stage, f"/Root/Inst{i}")
        inst.AddTranslateOp().Set(Gf.Vec3d(x, 0, 0))
        inst.GetPrim().GetReferences().AddInternalReference("/Prototypes/Box")
        inst.GetPrim().SetInstanceable(True)
    guide = _define_mesh(stage, "/Root/Guide", pts + 3.0, counts, idx)
    guide.CreatePurposeAttr(UsdGeom.Tokens.guide)
    hidden = _define_mesh(stage, "/Root/Hidden", pts - 3.0, counts, idx)
    hidden.CreateVisibilityAttr(UsdGeom.Tokens.invisible)
    _define_mesh(stage, "/Root/Cage", pts + [0, 2.0, 0], counts, idx, scheme="catmullClark")
    _add_camera(stage, animated=True)
    _ = proto
    stage.GetRootLayer().Save()
    return path


def write_turntable(path: Path, frames: int = 8, with_nan_at: int | None = None) -> Path:
    """A cube on a rotateY turntable (rigid motion); optionally NaN points at one frame."""
    from pxr import Gf, UsdGeom, Vt

    stage = _new_stage(path, end=frames - 1)
    xf = UsdGeom.Xform.Define(stage, "/Root/Turntable")
    op = xf.AddRotateYOp()
    for t in range(frames):
        op.Set(360.0 * t / frames, t)
    pts, counts, idx = _cube()
    mesh = _define_mesh(stage, "/Root/Turntable/Cube", pts, counts, idx)
    if with_nan_at is not None:
        bad = pts.copy()
        bad[0] = np.nan
        attr = mesh.GetPointsAttr()
        for t in range(frames):
            arr = bad if t == with_nan_at else pts
            attr.Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in arr]), t)
    _add_camera(stage)
    stage.GetRootLayer().Save()
    return path


def write_empty(path: Path, start: float = 0, end: float = 3, camera_only: bool = False) -> Path:
    """A stage with no mesh (only a camera or an Xform), for error tests."""
    stage = _new_stage(path, start=start, end=end)
    if camera_only:
        _add_camera(stage)
    stage.GetRootLayer().Save()
    return path
