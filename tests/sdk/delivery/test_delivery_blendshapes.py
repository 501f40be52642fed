"""#25 UsdSkel blend shapes with inbetweens, applied before skinning: the reader's points against
UsdSkel's own BlendShapeQuery + SkinningQuery, a closed-form check at an inbetween's weight, and the
silhouette against a Pillow mask of UsdSkel's points."""

from __future__ import annotations

import linestyle as ls
import numpy as np
import pytest
from _usdref import add_camera, iou, new_stage, reference_mask, split_polygons, torus_polys
from linestyle.raster import Rasterizer

FRAMES = 6
# mesh order: Bulge (inbetweens at -0.4, 0.5), Twist; the animation lists them the other way round
BULGE = [0.0, 0.5, 1.0, 0.25, 1.3, -0.6]
TWIST = [0.0, 0.0, 0.7, 1.0, 0.2, 0.5]


def write_blendshape_stage(path):
    from pxr import Gf, Sdf, UsdGeom, UsdSkel, Vt

    stage = new_stage(path, start=0, end=FRAMES - 1)
    UsdGeom.Xform.Define(stage, "/World")
    root = UsdSkel.Root.Define(stage, "/World/Blob")
    root.AddTranslateOp().Set(Gf.Vec3d(0.2, -0.1, 0.0))
    pts, counts, idx = torus_polys(1.0, 0.4, 40, 20)
    mesh = UsdGeom.Mesh.Define(stage, "/World/Blob/Mesh")
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in pts]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(idx))
    mesh.CreateSubdivisionSchemeAttr("none")

    skel = UsdSkel.Skeleton.Define(stage, "/World/Blob/Skel")
    joints = ["root", "root/arm"]
    skel.CreateJointsAttr(joints)
    rest = Vt.Matrix4dArray([Gf.Matrix4d(1), Gf.Matrix4d().SetTranslate(Gf.Vec3d(1.0, 0, 0))])
    skel.CreateBindTransformsAttr(
        Vt.Matrix4dArray([Gf.Matrix4d(1), Gf.Matrix4d().SetTranslate(Gf.Vec3d(1.0, 0, 0))])
    )
    skel.CreateRestTransformsAttr(rest)

    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    w_arm = np.clip((pts[:, 0] - 0.2) / 1.0, 0.0, 1.0)
    ji = np.stack([np.zeros(len(pts)), np.ones(len(pts))], 1).astype(int).ravel()
    jw = np.stack([1 - w_arm, w_arm], 1).ravel()
    binding.CreateJointIndicesPrimvar(False, 2).Set(Vt.IntArray([int(i) for i in ji]))
    binding.CreateJointWeightsPrimvar(False, 2).Set(Vt.FloatArray([float(w) for w in jw]))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1))

    # Bulge: the outer half pushed outwards, sparse; inbetweens at 0.5 (more) and -0.4 (inwards)
    outer = np.flatnonzero(np.hypot(pts[:, 0], pts[:, 1]) > 1.0)
    radial = pts[outer] * np.array([1.0, 1.0, 0.0])
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    bulge = UsdSkel.BlendShape.Define(stage, "/World/Blob/Mesh/Bulge")
    bulge.CreatePointIndicesAttr(Vt.IntArray([int(i) for i in outer]))
    bulge.CreateOffsetsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, 0.5 * r)) for r in radial]))
    mid = bulge.CreateInbetween("mid")
    mid.SetWeight(0.5)
    mid.SetOffsets(Vt.Vec3fArray([Gf.Vec3f(*map(float, 0.45 * r + [0, 0, 0.1])) for r in radial]))
    neg = bulge.CreateInbetween("pinch")
    neg.SetWeight(-0.4)
    neg.SetOffsets(Vt.Vec3fArray([Gf.Vec3f(*map(float, -0.2 * r)) for r in radial]))
    # Twist: every point, dense
    twist = UsdSkel.BlendShape.Define(stage, "/World/Blob/Mesh/Twist")
    tw = np.stack([-pts[:, 1] * pts[:, 2], pts[:, 0] * pts[:, 2], 0.3 * pts[:, 0]], 1)
    twist.CreateOffsetsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, o)) for o in tw]))
    binding.CreateBlendShapesAttr(["Bulge", "Twist"])
    binding.CreateBlendShapeTargetsRel().SetTargets(
        [Sdf.Path("/World/Blob/Mesh/Bulge"), Sdf.Path("/World/Blob/Mesh/Twist")]
    )

    anim = UsdSkel.Animation.Define(stage, "/World/Blob/Skel/Anim")
    anim.CreateJointsAttr(joints)
    anim.CreateBlendShapesAttr(["Twist", "Bulge"])
    for t in range(FRAMES):
        angle = 12.0 * t
        rot = Gf.Rotation(Gf.Vec3d(0, 0, 1), angle).GetQuat()
        anim.CreateTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0), Gf.Vec3f(1, 0, 0)]), t)
        anim.CreateRotationsAttr().Set(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0), Gf.Quatf(rot)]), t)
        anim.CreateScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * 2), t)
        anim.CreateBlendShapeWeightsAttr().Set(Vt.FloatArray([TWIST[t], BULGE[t]]), t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    add_camera(stage, "/World/Camera", (0.3, 0.0, 7.0))
    stage.GetRootLayer().Save()
    return path, pts


def usdskel_points(path, t):
    """World points as UsdSkel computes them: BlendShapeQuery, then SkinningQuery, then the
    skeleton's local-to-world."""
    from pxr import Usd, UsdGeom, UsdSkel

    stage = Usd.Stage.Open(str(path))
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/World/Blob"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    (binding,) = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    skel_query = cache.GetSkelQuery(binding.GetSkeleton())
    (query,) = binding.GetSkinningTargets()
    points = UsdGeom.Mesh(query.GetPrim()).GetPointsAttr().Get(t)
    blend = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(query.GetPrim()))
    weights = query.GetBlendShapeMapper().Remap(
        skel_query.GetAnimQuery().ComputeBlendShapeWeights(t)
    )
    sub = blend.ComputeSubShapeWeights(weights)
    assert blend.ComputeDeformedPoints(
        sub[0],
        sub[1],
        sub[2],
        blend.ComputeBlendShapePointIndices(),
        blend.ComputeSubShapePointOffsets(),
        points,
    )
    assert query.ComputeSkinnedPoints(skel_query.ComputeSkinningTransforms(t), points, t)
    m = np.array(UsdGeom.XformCache(t).GetLocalToWorldTransform(binding.GetSkeleton().GetPrim()))
    p = np.array(points, float)
    return p @ m[:3, :3] + m[3, :3], stage, UsdGeom.Mesh(query.GetPrim())


def test_blend_shapes_with_inbetweens_match_usdskel(tmp_path):
    path, rest = write_blendshape_stage(tmp_path / "blob.usda")
    seq = ls.open_stage(path)
    size = (384, 256)
    moved = []
    with Rasterizer(size) as raster:
        for t in seq.time_codes:
            frame = seq.frame(t)
            reference, stage, mesh = usdskel_points(path, t)
            assert np.abs(frame.vertices - reference).max() <= 1e-5
            moved.append(np.abs(frame.vertices - rest - [0.2, -0.1, 0]).max())
            polys = split_polygons(reference, mesh, t)
            mask = raster.render(frame).mask
            assert iou(mask, reference_mask(stage, "/World/Camera", size, t, polys)) >= 0.99
    assert min(moved[2:]) > 0.2  # the shapes really move the points (not just skinning at rest)


def test_inbetween_weight_gives_the_inbetween_shape_exactly(tmp_path):
    """At t=1 the Bulge weight is 0.5 (the inbetween "mid"), Twist 0 and the arm turned 12°: the
    points are rest + mid offsets, then skinned — computed here by hand."""
    from pxr import Gf

    path, rest = write_blendshape_stage(tmp_path / "blob.usda")
    frame = ls.open_stage(path).frame(1)
    outer = np.flatnonzero(np.hypot(rest[:, 0], rest[:, 1]) > 1.0)
    radial = rest[outer] * np.array([1.0, 1.0, 0.0])
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    shaped = rest.astype(np.float32).astype(float).copy()
    shaped[outer] += (0.45 * radial + [0, 0, 0.1]).astype(np.float32)
    w_arm = np.clip((rest[:, 0] - 0.2) / 1.0, 0.0, 1.0)
    r = np.array(Gf.Matrix3d(Gf.Rotation(Gf.Vec3d(0, 0, 1), 12.0))).T  # column-vector
    arm = (shaped - [1, 0, 0]) @ r.T + [1, 0, 0]
    expected = (1 - w_arm)[:, None] * shaped + w_arm[:, None] * arm + [0.2, -0.1, 0]
    assert np.abs(frame.vertices - expected).max() <= 1e-5


@pytest.mark.parametrize("t", [4, 5])
def test_weights_beyond_the_shapes_extrapolate_like_usdskel(tmp_path, t):
    path, _ = write_blendshape_stage(tmp_path / "blob.usda")
    reference, _, _ = usdskel_points(path, t)
    assert np.abs(ls.open_stage(path).frame(t).vertices - reference).max() <= 1e-5
