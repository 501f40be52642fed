"""The USD shot reader: skinning, merging, triangulation, orientation, up axis, instancing, purpose,
visibility, cameras and the error messages users see."""

from __future__ import annotations

import subprocess
import sys

import linestyle as ls
import numpy as np
import pytest
from linestyle.stage import _triangulate, loop_subdivision_matrix
from linestyle.testing import stages


def _signed_volume(vertices, faces):
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_skel_equals_baked_cesium_man(shots, tmp_path):
    baked_src = shots.parent.parent / "tests" / "data"
    skel = ls.open_stage(shots / "cesiumman_walk_skel.usdc")
    baked = ls.open_stage(shots / "cesiumman_walk_baked.usdc")
    assert skel.time_codes == baked.time_codes and len(skel) == 48
    for t in skel.time_codes:
        a, b = skel.frame(t), baked.frame(t)
        np.testing.assert_array_equal(a.faces, b.faces)
        assert np.abs(a.vertices - b.vertices).max() < 1e-5, t
    assert baked_src.exists()


def test_robot_merges_14_meshes(shots, test_data):
    seq = ls.open_stage(shots / "robot_dance_skel.usdc")
    frame = seq.frame(0)
    assert len(frame.meshes) == 14
    assert frame.vertex_count == 1820
    assert frame.face_count == 3234
    # face ranges tile the merged mesh and index their own vertices
    starts = [m.face_start for m in frame.meshes]
    assert starts[0] == 0 and frame.meshes[-1].face_stop == frame.face_count
    for m in frame.meshes:
        f = frame.faces[m.face_start : m.face_stop]
        assert f.min() >= m.vertex_start and f.max() < m.vertex_stop
    baked = ls.open_stage(test_data / "robot_dance_baked.usdc")
    for t in (0, 40, 80):
        assert np.abs(seq.frame(t).vertices - baked.frame(t).vertices).max() < 1e-4


def test_turntable_frames_differ_topology_constant(shots):
    seq = ls.open_stage(shots / "spot_turntable.usdc")
    f0, f1 = seq.frame(0), seq.frame(12)
    assert f0.topology_key == f1.topology_key
    np.testing.assert_array_equal(f0.faces, f1.faces)
    assert np.abs(f0.vertices - f1.vertices).max() > 1e-2
    # rigid motion is detected and reproduces the frame from the rest pose
    assert f1.rigid is not None and f1.rigid.key == f0.rigid.key
    rest = f1.rigid.rest_vertices @ f1.rigid.matrix[:3, :3].T + f1.rigid.matrix[:3, 3]
    np.testing.assert_allclose(rest, f1.vertices, atol=1e-9)
    # a deforming character is not rigid
    assert ls.open_stage(shots / "cesiumman_walk_skel.usdc").frame(1).rigid is None


def test_quads_and_ngons_triangulated_outward(tmp_path):
    seq = ls.open_stage(stages.write_polygons(tmp_path / "poly.usda"))
    frame = seq.frame(0)
    cube, prism = frame.meshes
    assert cube.face_stop - cube.face_start == 12  # 6 quads → 12 triangles
    assert prism.face_stop - prism.face_start == 2 * 3 + 5 * 2  # 2 pentagons + 5 quads
    for m in frame.meshes:
        f = frame.faces[m.face_start : m.face_stop]
        assert _signed_volume(frame.vertices, f) > 0  # outward normals


def test_left_handed_normals_outward(tmp_path):
    seq = ls.open_stage(stages.write_polygons(tmp_path / "lh.usda", left_handed=True))
    frame = seq.frame(0)
    cube = frame.meshes[0]
    assert _signed_volume(frame.vertices, frame.faces[cube.face_start : cube.face_stop]) > 0


def test_z_up_stage(tmp_path):
    seq = ls.open_stage(stages.write_polygons(tmp_path / "zup.usda", up="Z"))
    assert seq.up_axis == "Z"
    frame = seq.frame(0)
    xy, depth = frame.camera.project(frame.vertices, (256, 256))
    assert np.all(depth > 0)
    # the camera looks along +Y with +Z up: higher z projects higher in the image (smaller row)
    top = frame.vertices[:, 2].argmax()
    bottom = frame.vertices[:, 2].argmin()
    assert xy[top, 1] < xy[bottom, 1]


def test_instances_guides_invisible_and_animated_camera(tmp_path, caplog):
    with caplog.at_level("WARNING"):
        # subdivide=0: the catmullClark cage is drawn coarse, and a warning says so
        seq = ls.open_stage(stages.write_scene_features(tmp_path / "features.usda"), subdivide=0)
    paths = seq.mesh_paths
    assert "/Root/Inst0/Mesh" in paths and "/Root/Inst1/Mesh" in paths  # instance proxies
    assert "/Root/Guide" not in paths
    frame = seq.frame(0)
    assert all(m.path != "/Root/Hidden" for m in frame.meshes)
    inst0 = next(m for m in frame.meshes if m.path == "/Root/Inst0/Mesh")
    inst1 = next(m for m in frame.meshes if m.path == "/Root/Inst1/Mesh")
    c0 = frame.vertices[inst0.vertex_start : inst0.vertex_stop].mean(0)
    c1 = frame.vertices[inst1.vertex_start : inst1.vertex_stop].mean(0)
    np.testing.assert_allclose(c0, [-1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(c1, [1, 0, 0], atol=1e-6)
    assert not np.allclose(seq.frame(0).camera.position, seq.frame(3).camera.position)
    assert any("catmullClark" in w for w in seq.warnings)


def test_subdivision_option(tmp_path):
    """subdivide=N refines the catmullClark cage (N Catmull-Clark levels) and leaves
    subdivisionScheme "none" meshes as they are, as a renderer draws them."""
    path = stages.write_scene_features(tmp_path / "features.usda")
    base = ls.open_stage(path, subdivide=0).frame(0)
    sub = ls.open_stage(path, subdivide=1).frame(0)
    assert len(sub.meshes) == len(base.meshes)
    for b, m in zip(base.meshes, sub.meshes, strict=True):
        factor = 4 if m.path == "/Root/Cage" else 1
        assert m.face_stop - m.face_start == factor * (b.face_stop - b.face_start)


def test_loop_subdivision_shrinks_cube_towards_sphere():
    pts, counts, idx = stages._cube(2.0)
    faces = _triangulate(np.array(counts), np.array(idx))
    S, new_faces = loop_subdivision_matrix(faces, len(pts))
    new = S @ pts
    assert new.shape[0] == len(pts) + 18 and new_faces.shape == (4 * len(faces), 3)
    np.testing.assert_allclose(np.asarray(S.sum(axis=1)).ravel(), 1.0)  # affine combinations
    corners = np.linalg.norm(new[: len(pts)], axis=1)
    assert np.all(corners < np.sqrt(3.0) - 0.1)  # corners are pulled in
    assert np.abs(new).max() <= 1.0 + 1e-12  # the cage bounds the limit surface


def test_auto_camera_frames_everything(tmp_path):
    path = stages.write_turntable(tmp_path / "tt.usda")
    from pxr import Usd

    stage = Usd.Stage.Open(str(path))
    stage.RemovePrim("/Root/Camera")
    stage.GetRootLayer().Save()
    seq = ls.open_stage(path)
    assert seq.camera_path is None
    for frame in seq:
        xy, depth = frame.camera.project(frame.vertices, (256, 256))
        assert np.all(depth > 0)
        assert np.all((xy > 0) & (xy < 256))


def test_projection_conforms_without_stretching(shots):
    cam = ls.open_stage(shots / "teapot_turntable.usdc").frame(0).camera
    wide, square = cam.window((384, 256)), cam.window((256, 256))
    # 3:2 aperture on a square image: the width is kept, the height grows (fit, never stretch)
    assert np.isclose(wide[1] - wide[0], square[1] - square[0])
    assert (square[3] - square[2]) > (wide[3] - wide[2])
    # GL matrix and project() agree
    p = np.array([[0.0, 0.1, 0.0]])
    xy, _ = cam.project(p, (384, 256))
    clip = cam.projection((384, 256)) @ cam.world_to_camera @ np.append(p[0], 1.0)
    ndc = clip[:3] / clip[3]
    np.testing.assert_allclose(xy[0], [(ndc[0] + 1) / 2 * 384, (1 - ndc[1]) / 2 * 256], atol=1e-6)
    # rays through pixel centres hit the projected pixel
    origins, dirs = cam.rays((384, 256))
    target = origins[0] + dirs[0] * 1.0
    txy, _ = cam.project(target[None], (384, 256))
    np.testing.assert_allclose(txy[0], [0.5, 0.5], atol=1e-6)


def test_frames_selection(shots):
    seq = ls.open_stage(shots / "cesiumman_walk_skel.usdc")
    assert seq.select("1:4") == [1.0, 2.0, 3.0, 4.0]
    assert seq.select(None, step=2)[:3] == [1.0, 3.0, 5.0]
    with pytest.raises(ls.StageError, match="holds no frame"):
        seq.select("100:200")
    with pytest.raises(ls.StageError, match="outside the shot"):
        seq.frame(0)


@pytest.mark.parametrize(
    "case, pattern",
    [
        ("missing", "file not found"),
        ("not_usd", "not a readable USD file"),
        ("no_mesh", "no visible render mesh"),
        ("bad_camera", "not a Camera"),
        ("empty_range", "empty time range"),
        ("nan", "NaN/inf points in /Root/Turntable/Cube at frame 2"),
    ],
)
def test_errors_one_line(tmp_path, case, pattern):
    if case == "missing":
        path, kwargs = tmp_path / "nope.usda", {}
    elif case == "not_usd":
        path = tmp_path / "junk.usda"
        path.write_text("this is not usd\n")
        kwargs = {}
    elif case == "no_mesh":
        path, kwargs = stages.write_empty(tmp_path / "empty.usda", camera_only=True), {}
    elif case == "bad_camera":
        path, kwargs = stages.write_turntable(tmp_path / "tt.usda"), {"camera": "/Root/Turntable"}
    elif case == "empty_range":
        path, kwargs = stages.write_turntable(tmp_path / "tt.usda"), {}
        from pxr import Usd

        st = Usd.Stage.Open(str(path))
        st.SetStartTimeCode(10)
        st.SetEndTimeCode(2)
        st.GetRootLayer().Save()
    else:
        path, kwargs = stages.write_turntable(tmp_path / "nan.usda", with_nan_at=2), {}
    with pytest.raises(ls.StageError) as info:
        seq = ls.open_stage(path, **kwargs)
        for _ in seq:
            pass
    message = str(info.value)
    assert pattern in message and "\n" not in message
    assert str(path.name) in message


def test_cli_info_and_errors(shots, tmp_path):
    exe = [sys.executable, "-m", "linestyle"]
    ok = subprocess.run(
        exe + ["info", str(shots / "robot_dance_skel.usdc")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert ok.returncode == 0, ok.stderr
    assert "14: 1820 vertices, 3234 triangles" in ok.stdout and "/Root/Camera" in ok.stdout
    bad = subprocess.run(
        exe + ["info", str(tmp_path / "missing.usd")], capture_output=True, text=True, timeout=120
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "file not found" in bad.stderr
    assert "Traceback" not in bad.stderr
    helped = subprocess.run(exe + ["info", "--help"], capture_output=True, text=True, timeout=120)
    assert "Example" in helped.stdout


def test_import_linestyle_does_not_import_torch():
    # Import every module of the runtime SDK, not only the package: none may pull torch in.
    code = (
        "import sys, pkgutil, importlib, linestyle\n"
        "for m in pkgutil.walk_packages(linestyle.__path__, 'linestyle.'):\n"
        "    if not m.name.endswith('__main__'):\n"
        "        importlib.import_module(m.name)\n"
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "False"
