"""#25 authored normals and per-mesh thresholds: a flat-shaded box (uniform normals) and cylinder
(faceVarying normals, smooth side, flat caps) draw their hard edges and silhouettes and nothing across
their faces; N·V comes from the authored normals; a small prop beside a large ground keeps its creases."""

from __future__ import annotations

import linestyle as ls
import numpy as np
import pytest
from _usdref import add_camera, cube_polys, gf_camera, iou, new_stage, project, reference_mask
from linestyle.raster import Rasterizer
from scipy import ndimage


def _mesh(
    stage, path, pts, counts, idx, normals=None, interpolation=None, translate=None, rotate=None
):
    from pxr import Gf, UsdGeom, Vt

    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in pts]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([int(c) for c in counts]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for i in idx]))
    mesh.CreateSubdivisionSchemeAttr("none")
    if normals is not None:
        mesh.CreateNormalsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, n)) for n in normals]))
        mesh.SetNormalsInterpolation(interpolation)
    if translate is not None:
        mesh.AddTranslateOp().Set(Gf.Vec3d(*translate))
    if rotate is not None:
        mesh.AddRotateXYZOp().Set(Gf.Vec3f(*rotate))
    return mesh


def box(size=1.0):
    """A cube with per-face (uniform) normals and its 12 hard edges."""
    pts, counts, idx = cube_polys(size)
    quads = np.array(idx).reshape(6, 4)
    normals = []
    for q in quads:
        n = np.cross(pts[q[1]] - pts[q[0]], pts[q[2]] - pts[q[0]])
        normals.append(n / np.linalg.norm(n))
    edges = {tuple(sorted((q[i], q[(i + 1) % 4]))) for q in quads for i in range(4)}
    return pts, counts, idx, np.array(normals), sorted(edges)


def cylinder(radius=0.6, height=1.4, n=32):
    """Side quads with smooth (radial) normals, n-gon caps with flat normals: faceVarying."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([radius * np.cos(a), np.zeros(n), radius * np.sin(a)], 1)
    bottom, top = ring + [0, -height / 2, 0], ring + [0, height / 2, 0]
    pts = np.concatenate([bottom, top])
    counts, idx, normals = [], [], []
    for i in range(n):
        j = (i + 1) % n
        quad = [i, n + i, n + j, j]  # outward (ccw seen from outside)
        counts.append(4)
        idx += quad
        for v in quad:
            normals.append(ring[v % n] / radius)
    counts.append(n)
    idx += list(range(n))  # bottom cap seen from below: ccw is increasing angle about -y
    normals += [[0, -1, 0]] * n
    counts.append(n)
    idx += [n + i for i in reversed(range(n))]
    normals += [[0, 1, 0]] * n
    rims = [(bottom[i], bottom[(i + 1) % n]) for i in range(n)] + [
        (top[i], top[(i + 1) % n]) for i in range(n)
    ]
    return pts, counts, idx, np.array(normals), rims


def write_hard_surface(path, with_normals=True):
    from pxr import UsdGeom

    stage = new_stage(path)
    UsdGeom.Xform.Define(stage, "/World")
    bp, bc, bi, bn, bedges = box(1.0)
    _mesh(
        stage,
        "/World/Box",
        bp,
        bc,
        bi,
        bn if with_normals else None,
        "uniform",
        translate=(-0.8, 0.0, 0.0),
        rotate=(25.0, 35.0, 0.0),
    )
    cp, cc, ci, cn, rims = cylinder()
    _mesh(
        stage,
        "/World/Cylinder",
        cp,
        cc,
        ci,
        cn if with_normals else None,
        "faceVarying",
        translate=(0.9, 0.0, 0.0),
        rotate=(30.0, 0.0, 10.0),
    )
    cam = add_camera(stage, "/World/Camera", (0.0, 0.3, 5.0))
    _ = cam
    stage.GetRootLayer().Save()
    return path


def _world(stage, prim_path, local):
    from pxr import UsdGeom

    m = np.array(UsdGeom.XformCache(0).GetLocalToWorldTransform(stage.GetPrimAtPath(prim_path)))
    return np.c_[local, np.ones(len(local))] @ m


def hard_edge_image(path, size):
    """Every hard edge of the box and the cylinder rims, projected with Gf and drawn with Pillow,
    plus the outline of the Gf silhouette mask."""
    from PIL import Image, ImageDraw
    from pxr import Usd

    stage = Usd.Stage.Open(str(path))
    gfc = gf_camera(stage, "/World/Camera", size)
    img = Image.new("L", size, 0)
    draw = ImageDraw.Draw(img)
    bp, _, _, _, bedges = box(1.0)
    wb = _world(stage, "/World/Box", bp)[:, :3]
    segments = [(wb[a], wb[b]) for a, b in bedges]
    cp, _, _, _, rims = cylinder()
    for a, b in rims:
        w = _world(stage, "/World/Cylinder", np.array([a, b]))[:, :3]
        segments.append((w[0], w[1]))
    for a, b in segments:
        xy, _, _ = project(gfc, np.array([a, b]), size)
        draw.line([tuple(xy[0]), tuple(xy[1])], fill=1, width=1)
    lines = np.asarray(img, bool)
    mask = reference_mask(stage, "/World/Camera", size)
    outline = mask & ~ndimage.binary_erosion(mask, border_value=1)
    return lines | outline, mask


@pytest.mark.parametrize("with_normals", [True, False])
def test_flat_shaded_box_and_cylinder_draw_hard_edges_and_silhouettes_only(tmp_path, with_normals):
    path = write_hard_surface(tmp_path / "hard.usda", with_normals)
    size = (384, 256)
    seq = ls.open_stage(path)
    lines = ls.npr.extract(seq, 0, size).select(
        {f: 0 for f in ("contours", "boundaries", "suggestive", "ridges", "valleys", "apparent")}
    )
    ink = ls.npr.draw(lines, width=1.0) > 0.3
    reference, mask = hard_edge_image(path, size)
    near = ndimage.distance_transform_edt(~reference) <= 2.0
    on_edges = np.count_nonzero(ink & near) / max(np.count_nonzero(ink), 1)
    if with_normals:
        assert on_edges >= 0.99
        # and the whole silhouette (the outline of the Gf mask) is drawn
        drawn = ndimage.distance_transform_edt(~ink) <= 2.0
        outline = mask & ~ndimage.binary_erosion(mask, border_value=1)
        assert np.count_nonzero(drawn & outline) / np.count_nonzero(outline) >= 0.97
    else:  # the same shapes without normals read as smooth: lines cross the faces
        assert on_edges < 0.99


def test_authored_normals_shade_the_maps(tmp_path):
    from linestyle import mesh

    size = (384, 256)
    results = {}
    for with_normals in (True, False):
        path = write_hard_surface(tmp_path / f"hard{with_normals}.usda", with_normals)
        seq = ls.open_stage(path)
        frame = seq.frame(0)
        maps = ls.geometry_maps(seq, 0, size=size)
        vbuf = maps.visibility
        # N·V of the flat face each pixel sees, along the pixel's own ray (the box only)
        box_range = next(r for r in frame.meshes if r.path == "/World/Box")
        fid = vbuf.face_id
        on_box = (fid >= box_range.face_start) & (fid < box_range.face_stop)
        fn = mesh.face_normals(frame.vertices, frame.faces)[fid[on_box]]
        origins, dirs = frame.camera.rays(size)
        d = dirs.reshape(size[1], size[0], 3)[on_box]
        exact = np.abs(np.einsum("ij,ij->i", fn, -d))
        results[with_normals] = np.abs(maps["ndotv"][on_box] - exact)
        from pxr import Usd

        reference = reference_mask(Usd.Stage.Open(str(path)), "/World/Camera", size)
        assert iou(maps.mask, reference) >= 0.99  # splitting at hard edges leaves no crack
        if with_normals:
            assert frame.weld is not None and frame.normals is not None
            assert len(np.unique(frame.weld[box_range.vertex_start : box_range.vertex_stop])) == 8
            assert box_range.vertex_stop - box_range.vertex_start == 24  # 8 corners × 3 faces
    assert np.percentile(results[True], 99) < 2e-3
    assert np.percentile(results[False], 90) > 0.05  # without normals the box is shaded smooth


def write_prop_on_ground(path):
    """A 40-unit ground slab and a 0.3-unit crate on it (no authored normals)."""
    from pxr import UsdGeom

    stage = new_stage(path)
    UsdGeom.Xform.Define(stage, "/World")
    gp, gc, gi = cube_polys(1.0)
    _mesh(stage, "/World/Ground", gp * [40.0, 0.5, 40.0], gc, gi, translate=(0.0, -0.25, 0.0))
    bp, bc, bi, _, _ = box(0.3)
    _mesh(stage, "/World/Crate", bp, bc, bi, translate=(0.0, 0.15, 0.0), rotate=(0.0, 30.0, 0.0))
    from pxr import Gf

    cam = add_camera(stage, "/World/Camera", (0.0, 0.0, 0.0), clipping=(0.05, 200.0))
    cam.AddRotateXOp().Set(-35.0)
    cam.AddTranslateOp(opSuffix="dolly").Set(Gf.Vec3d(0.0, 0.0, 1.6))
    stage.GetRootLayer().Save()
    return path


def test_small_prop_beside_a_large_ground_keeps_its_creases(tmp_path):
    from pxr import Usd

    path = write_prop_on_ground(tmp_path / "prop.usda")
    size = (384, 256)
    seq = ls.open_stage(path)
    lines = ls.npr.extract(seq, 0, size, lines=["creases"]).select({"creases": 0})
    ink = ls.npr.draw(lines, width=1.0) > 0.3
    near_ink = ndimage.distance_transform_edt(~ink) <= 2.0
    stage = Usd.Stage.Open(str(path))
    gfc = gf_camera(stage, "/World/Camera", size)
    bp, _, bi, bn, bedges = box(0.3)
    world = _world(stage, "/World/Crate", bp)[:, :3]
    m = np.array(stage.GetPrimAtPath("/World/Crate").GetAttribute("xformOp:rotateXYZ").Get())
    _ = m
    eye = np.array(gfc.frustum.position)
    quads = np.array(bi).reshape(6, 4)
    centre = world.mean(axis=0)
    facing = []
    for q in quads:
        c = world[q].mean(axis=0)
        n = c - centre
        facing.append(np.dot(n, eye - c) > 0)
    checked = 0
    for a, b in bedges:
        faces_on = [i for i, q in enumerate(quads) if a in q and b in q]
        if not any(facing[i] for i in faces_on):
            continue  # a hidden edge
        if min(world[a][1], world[b][1]) < 1e-6 and max(world[a][1], world[b][1]) < 1e-6:
            continue  # on the ground: the crate's bottom edges touch the slab
        xy, _, _ = project(gfc, np.array([world[a], world[b]]), size)
        if np.linalg.norm(xy[1] - xy[0]) < 10:
            continue
        s = np.linspace(0.1, 0.9, 20)
        samples = xy[0] + s[:, None] * (xy[1] - xy[0])
        hit = near_ink[samples[:, 1].astype(int), samples[:, 0].astype(int)]
        assert hit.mean() >= 0.9, (a, b, hit.mean())
        checked += 1
    assert checked >= 6
    # the crate's silhouette (the ground reaches behind the camera: the Pillow reference has no
    # clipping, so the ground is left out of it)
    frame = seq.frame(0)
    crate = next(r for r in frame.meshes if r.path == "/World/Crate")
    with Rasterizer(size) as raster:
        fid = raster.render(frame).face_id
    ours = (fid >= crate.face_start) & (fid < crate.face_stop)
    polys = [world[q] for q in quads]
    assert iou(ours, reference_mask(stage, "/World/Camera", size, polygons=polys)) >= 0.99
    levels = ls.npr.levels.for_sequence(seq)
    assert levels.mesh_radii["/World/Crate"] < 0.02 * levels.radius  # the prop is tiny in the shot
