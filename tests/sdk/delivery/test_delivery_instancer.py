"""#25 PointInstancer: prototypes (with their own transforms), time-sampled positions / orientations /
scales, invisibleIds, a nested instancer — instance matrices composed here from the attributes
(scale · rotate · translate, prototype transform first, as the UsdGeom schema defines them)."""

from __future__ import annotations

import linestyle as ls
import numpy as np
from _usdref import (
    add_camera,
    cube_polys,
    iou,
    new_stage,
    reference_mask,
    torus_polys,
)
from linestyle.raster import Rasterizer

POS = {
    0: [
        (-2.0, -1.0, 0.0),
        (0.0, -1.0, 0.0),
        (2.0, -1.0, 0.0),
        (-2.0, 1.0, 0.0),
        (0.0, 1.0, 0.0),
        (2.0, 1.0, 0.0),
    ],
    1: [
        (-2.2, -1.1, 0.3),
        (0.0, -0.8, 0.0),
        (2.1, -1.0, -0.4),
        (-2.0, 1.3, 0.0),
        (0.4, 1.0, 0.2),
        (2.0, 0.7, 0.0),
    ],
}
SCALE = [
    (0.7, 0.7, 0.7),
    (0.5, 0.9, 0.5),
    (0.6, 0.6, 0.6),
    (0.8, 0.4, 0.8),
    (0.5, 0.5, 0.5),
    (0.4, 0.4, 0.4),
]
PROTO = [0, 1, 0, 1, 2, 0]
IDS = [10, 11, 12, 13, 14, 15]
ANGLE = {0: [0, 20, 45, 70, 10, 30], 1: [15, 40, 60, 90, 25, 5]}


def _quat(deg, axis=(0.3, 1.0, 0.2)):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    h = np.radians(deg) / 2
    return np.cos(h), *(np.sin(h) * axis)


def write_scatter(path):
    from _usdref import define_mesh
    from pxr import Gf, Sdf, UsdGeom, Vt

    stage = new_stage(path, start=0, end=1)
    UsdGeom.Xform.Define(stage, "/World").AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, -1.0))
    inst = UsdGeom.PointInstancer.Define(stage, "/World/Scatter")
    inst.AddRotateZOp().Set(10.0)
    protos = UsdGeom.Scope.Define(stage, "/World/Scatter/Protos")
    box = UsdGeom.Xform.Define(stage, "/World/Scatter/Protos/Box")
    box.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.3, 0.0))  # the prototype's own transform
    define_mesh(stage, "/World/Scatter/Protos/Box/Mesh", *cube_polys(1.0))
    define_mesh(stage, "/World/Scatter/Protos/Ring", *torus_polys(0.6, 0.2, 24, 12))
    # prototype 2: a nested instancer of three small cubes in a row
    cluster = UsdGeom.Xform.Define(stage, "/World/Scatter/Protos/Cluster")
    inner = UsdGeom.PointInstancer.Define(stage, "/World/Scatter/Protos/Cluster/Row")
    define_mesh(stage, "/World/Scatter/Protos/Cluster/Row/Cube", *cube_polys(0.5))
    inner.CreatePrototypesRel().SetTargets([Sdf.Path("/World/Scatter/Protos/Cluster/Row/Cube")])
    inner.CreateProtoIndicesAttr(Vt.IntArray([0, 0, 0]))
    inner.CreatePositionsAttr(Vt.Vec3fArray([Gf.Vec3f(x, 0, 0) for x in (-0.7, 0.0, 0.7)]))
    _ = protos, cluster
    inst.CreatePrototypesRel().SetTargets(
        [
            Sdf.Path(p)
            for p in (
                "/World/Scatter/Protos/Box",
                "/World/Scatter/Protos/Ring",
                "/World/Scatter/Protos/Cluster",
            )
        ]
    )
    inst.CreateProtoIndicesAttr(Vt.IntArray(PROTO))
    inst.CreateIdsAttr(Vt.Int64Array(IDS))
    inst.CreateScalesAttr(Vt.Vec3fArray([Gf.Vec3f(*s) for s in SCALE]))
    for t in (0, 1):
        inst.CreatePositionsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*p) for p in POS[t]]), t)
        inst.CreateOrientationsAttr().Set(
            Vt.QuathArray([Gf.Quath(*map(float, _quat(a))) for a in ANGLE[t]]), t
        )
    inst.CreateInvisibleIdsAttr().Set(Vt.Int64Array([13]), 0)  # id 13 hidden at frame 0 only
    inst.CreateInvisibleIdsAttr().Set(Vt.Int64Array([]), 1)
    add_camera(stage, "/World/Camera", (0.0, 0.0, 9.0))
    stage.GetRootLayer().Save()
    return path


def _rot(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def expected_polygons(t):
    """World polygons of every visible instance, composed from the authored attributes (column
    vectors here): world = instancer · T(pos) · R(q) · S(scale) · prototype · mesh."""
    from pxr import Gf

    def affine(rot=np.eye(3), tr=(0, 0, 0), scale=(1, 1, 1)):
        m = np.eye(4)
        m[:3, :3] = rot @ np.diag(scale)
        m[:3, 3] = tr
        return m

    world = affine(tr=(0, 0, -1.0)) @ affine(rot=_rotz(10.0))
    box_pts, box_c, box_i = cube_polys(1.0)
    ring = torus_polys(0.6, 0.2, 24, 12)
    small = cube_polys(0.5)
    out, count = [], 0
    for i, k in enumerate(PROTO):
        if t == 0 and IDS[i] == 13:
            continue
        q = _quat(ANGLE[t][i])
        q = np.array(
            [float(Gf.Quath(*map(float, q)).GetReal())]
            + list(Gf.Quath(*map(float, q)).GetImaginary())
        )
        inst = world @ affine(_rot(q / np.linalg.norm(q)), POS[t][i], SCALE[i])
        if k == 0:
            parts = [(inst @ affine(tr=(0, 0.3, 0)), (box_pts, box_c, box_i))]
        elif k == 1:
            parts = [(inst, ring)]
        else:
            parts = [(inst @ affine(tr=(x, 0, 0)), small) for x in (-0.7, 0.0, 0.7)]
        for m, (pts, counts, idx) in parts:
            w = pts @ m[:3, :3].T + m[:3, 3]
            k0 = 0
            for c in counts:
                out.append(w[idx[k0 : k0 + c]])
                k0 += c
            count += 1
    return out, count


def _rotz(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def test_point_instancer_scatter_draws_every_visible_instance(tmp_path):
    from pxr import Usd

    path = write_scatter(tmp_path / "scatter.usda")
    seq = ls.open_stage(path)
    stage = Usd.Stage.Open(str(path))
    size = (384, 256)
    with Rasterizer(size) as raster:
        for t in (0, 1):
            frame = seq.frame(t)
            polys, count = expected_polygons(t)
            assert len(frame.meshes) == count  # one range per drawn instance (nested: 3 cubes)
            names = [r.path for r in frame.meshes]
            assert ("[13]" in " ".join(names)) == (t == 1)  # invisibleIds at frame 0 only
            assert len(set(names)) == len(names)
            reference = reference_mask(stage, "/World/Camera", size, t, polys)
            assert reference.sum() > 0.03 * reference.size
            assert iou(raster.render(frame).mask, reference) >= 0.99
    # positions are time-sampled: the instances move
    assert not np.allclose(seq.frame(0).vertices[:8], seq.frame(1).vertices[:8])
    # the prototypes' own subtree is not drawn as well
    assert not any(r.path == "/World/Scatter/Protos/Box/Mesh" for r in seq.frame(0).meshes)
