"""Geometry maps: closed forms on a sphere, finite values on the bundled shots, the sequence
normalisation (90th percentile ≈ 1, floors, caching, explicit scales), orientation-independence
(leftHanded, Z-up) and the .npz / preview outputs."""

from __future__ import annotations

import json

import linestyle as ls
import numpy as np
import pytest
from linestyle import maps as lm
from linestyle.testing import stages
from linestyle.testing.frames import FrameSequence, look_at, mesh_frame
from linestyle.testing.shapes import icosphere


@pytest.fixture(scope="module")
def sphere_seq():
    """A unit sphere at the origin moving towards the camera over 4 frames."""
    shape = icosphere(1.0, 4)
    camera = look_at((0.0, 0.3, 4.0), aperture=(24.0, 24.0), clipping_range=(0.5, 20.0))
    frames = [
        mesh_frame(shape.vertices + [0.0, 0.0, 0.2 * t], shape.faces, camera, time=t)
        for t in range(4)
    ]
    return FrameSequence(frames, path="<sphere>")


def _sphere_ndotv(m, camera, centre):
    hits = m.visibility.position()[m.mask]
    normal = (hits - centre) / np.linalg.norm(hits - centre, axis=1, keepdims=True)
    view = camera.position - hits
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    return np.einsum("ij,ij->i", normal, view)


def test_sphere_ndotv_matches_closed_form(sphere_seq):
    m = lm.geometry_maps(sphere_seq, 2, size=(160, 160))
    assert m.data.shape == (6, 160, 160) and m.data.dtype == np.float32
    assert m.channels == ("ndotv", "depth", "dwkr", "k1_pos", "k1_neg", "q1")
    exact = _sphere_ndotv(m, sphere_seq.frame(2).camera, np.array([0.0, 0.0, 0.4]))
    err = np.abs(m["ndotv"][m.mask] - np.clip(exact, 0, 1))
    assert err.mean() < 2e-3 and err.max() < 0.03, (err.mean(), err.max())
    assert m["ndotv"].max() > 0.99  # the point facing the eye


def test_sphere_curvature_channels(sphere_seq):
    m = lm.geometry_maps(sphere_seq, 0, size=(128, 128))
    inside = m.mask
    # Constant k1 = 1/r: normalised by its own percentile it is ≈ 1 everywhere.
    np.testing.assert_allclose(m["k1_pos"][inside], 1.0, atol=0.05)
    # k1_neg and dwkr are empty on a sphere: the floor keeps their noise at ≈ 0, not full scale.
    assert np.abs(m["k1_neg"][inside]).max() < 0.05
    assert np.abs(m["dwkr"][inside]).max() < 0.25
    norm = m.normalisation
    assert norm.scales["k1_neg"] == pytest.approx(norm.floors["k1_neg"])
    # Convex: q1 > 0, growing towards the silhouette (foreshortening, sec θ).
    q1, nd = m["q1"][inside], m["ndotv"][inside]
    assert q1.min() > 0.2
    assert q1[nd < 0.3].mean() > 2 * q1[nd > 0.9].mean()
    # Depth: 1 at the nearest point of the sequence, 0.1 at its farthest, background 0.
    depths = [lm.geometry_maps(sphere_seq, t, size=(128, 128)) for t in sphere_seq.time_codes]
    assert max(d["depth"].max() for d in depths) == pytest.approx(1.0)
    assert min(d["depth"][d.mask].min() for d in depths) == pytest.approx(0.1)
    assert all(np.all(d.data[:, ~d.mask] == 0) for d in depths)
    # Moving closer makes the nearest point nearer (depth rises).
    assert depths[3]["depth"].max() > depths[0]["depth"].max()


@pytest.mark.parametrize("shot", ["teapot_turntable", "cesiumman_walk_skel", "robot_dance_skel"])
def test_maps_of_bundled_shots_are_finite(shots, shot):
    seq = ls.open_stage(shots / f"{shot}.usdc")
    times = seq.time_codes[:: max(1, len(seq) // 3)][:3]
    for m in lm.geometry_maps_batch(seq, times, size=(128, 128)):
        assert np.isfinite(m.data).all()
        assert m.mask.mean() > 0.02
        assert np.all(m.data[:, ~m.mask] == 0)
        lo, hi = m.clip
        curv = m.data[2:]
        assert curv.min() >= lo and curv.max() <= hi
        assert 0 <= m["ndotv"].min() and m["ndotv"].max() <= 1
        assert m["depth"][m.mask].min() >= 0.1 and m["depth"].max() <= 1
        # No speckle: on continuous surface hardly any pixel is a spike against all 8 neighbours.
        # The derivative channels inherit a few outlier vertices from the curvature-derivative
        # estimate (0.1-0.2 % of the vertices of smooth meshes), visible as single pixels only
        # where faces are smaller than pixels.
        depth = m.visibility.depth
        for c, limit in enumerate([1e-3, 1e-3, 6e-3, 3e-3, 3e-3, 6e-3]):
            assert _spikes(m.data[c], m.mask, depth) < limit, (shot, m.time, m.channels[c])


def _neighbours(a):
    """The 8 neighbours of every interior pixel, (8, H-2, W-2)."""
    h, w = a.shape
    return np.stack(
        [
            a[1 + di : h - 1 + di, 1 + dj : w - 1 + dj]
            for di in (-1, 0, 1)
            for dj in (-1, 0, 1)
            if di or dj
        ]
    )


def _spikes(image, mask, depth, jump=0.2, step=0.005):
    """Salt-and-pepper rate: the fraction of covered pixels on continuous surface (8 covered
    neighbours with depth within ``step`` relative) that differ from *all* 8 neighbours by more
    than ``jump`` in the same direction. A thin line or band is not a spike: it has neighbours
    along itself."""
    d = depth[1:-1, 1:-1]
    continuous = np.all(np.abs(_neighbours(depth) - d) < step * d, axis=0)
    core = mask[1:-1, 1:-1] & np.all(_neighbours(mask), axis=0) & continuous
    v = image[1:-1, 1:-1]
    nb = _neighbours(image)
    up = np.all(v - nb > jump, axis=0)
    down = np.all(nb - v > jump, axis=0)
    return float(((up | down) & core).sum() / max(core.sum(), 1))


def test_whole_sequence_percentile_is_about_one(shots):
    seq = ls.open_stage(shots / "cesiumman_walk_skel.usdc")
    all_maps = list(lm.geometry_maps_batch(seq, size=(128, 128)))
    assert len(all_maps) == 48
    norm = all_maps[0].normalisation
    assert len(norm.frames) == lm.DEFAULT_MAX_FRAMES  # measured on a subsample
    for i, channel in enumerate(lm.CHANNELS):
        if channel not in lm.CURVATURE_CHANNELS:
            continue
        values = np.concatenate([m.data[i][m.mask] for m in all_maps])
        p90 = np.percentile(values[values > 0], 90)
        assert 0.85 < p90 < 1.15, (channel, p90)
        assert norm.scales[channel] > norm.floors[channel]
    # Every frame shares the one normalisation (stable in time).
    assert all(m.normalisation is norm for m in all_maps)


def test_normalisation_is_cached_and_can_be_given(sphere_seq, tmp_path):
    a = lm.MapMaker(sphere_seq, (96, 96), "embree")
    b = lm.MapMaker(sphere_seq, (96, 96), "embree")
    assert a.normalisation is b.normalisation  # measured once per sequence
    d = a.normalisation.to_dict()
    back = lm.MapNormalisation.from_dict(json.loads(json.dumps(d)))
    assert back == a.normalisation
    doubled = dict(d, scales={k: 2 * v for k, v in d["scales"].items()})
    m1 = a.maps(1)
    m2 = lm.geometry_maps(sphere_seq, 1, size=(96, 96), renderer="embree", normalisation=doubled)
    assert m2.scales["k1_pos"] == pytest.approx(2 * m1.scales["k1_pos"])
    np.testing.assert_allclose(m2["k1_pos"], m1["k1_pos"] / 2, atol=1e-6)
    np.testing.assert_array_equal(m2["ndotv"], m1["ndotv"])
    with pytest.raises(lm.MapsError, match="scales"):
        lm.MapNormalisation.from_dict({"depth_range": [1, 2]})
    with pytest.raises(lm.MapsError, match="> 0"):
        lm.MapNormalisation.from_dict(dict(d, scales=dict(d["scales"], q1=0.0)))
    a.close()
    b.close()


def test_backends_give_the_same_maps(shots):
    seq = ls.open_stage(shots / "cesiumman_walk_skel.usdc")
    try:
        gl = lm.MapMaker(seq, (128, 128), "gl")
    except ls.LineStyleError as exc:
        pytest.skip(str(exc))
    em = lm.MapMaker(seq, (128, 128), "embree", normalisation=gl.normalisation)
    a, b = gl.maps(20), em.maps(20)
    same = np.all(np.abs(a.data - b.data) < 1e-4, axis=0)
    assert same.mean() > 0.999


def _write_sphere_stage(path, up="Z", left_handed=True):
    """A sphere (leftHanded: clockwise lists) seen by a camera along the stage's horizontal axis."""
    from pxr import Gf, Usd, UsdGeom, Vt

    shape = icosphere(1.0, 3)
    faces = shape.faces[:, ::-1] if left_handed else shape.faces
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up == "Z" else UsdGeom.Tokens.y)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(1)
    UsdGeom.Xform.Define(stage, "/Root")
    mesh = UsdGeom.Mesh.Define(stage, "/Root/Ball")
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, p)) for p in shape.vertices]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(faces)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for i in faces.ravel()]))
    mesh.CreateSubdivisionSchemeAttr("none")
    if left_handed:
        mesh.CreateOrientationAttr(UsdGeom.Tokens.leftHanded)
    cam = UsdGeom.Camera.Define(stage, "/Root/Camera")
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(24.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100.0))
    if up == "Z":
        cam.AddTranslateOp().Set(Gf.Vec3d(0.0, -6.0, 0.5))
        cam.AddRotateXOp().Set(90.0)  # look along +Y, Z up
    else:
        cam.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.5, 6.0))
    stage.GetRootLayer().Save()
    return path


@pytest.mark.parametrize("up,left_handed", [("Z", True), ("Z", False), ("Y", True)])
def test_left_handed_and_z_up_sphere_faces_the_camera(tmp_path, up, left_handed):
    seq = ls.open_stage(_write_sphere_stage(tmp_path / "ball.usda", up, left_handed))
    assert seq.up_axis == up
    m = lm.geometry_maps(seq, 0, size=(144, 96))
    vbuf = m.visibility
    assert m.mask.mean() > 0.05
    assert vbuf.front_facing[m.mask].mean() > 0.999  # outward winding seen from outside
    assert m["ndotv"][m.mask].min() >= 0.0
    exact = _sphere_ndotv(m, seq.frame(0).camera, np.zeros(3))
    assert np.abs(m["ndotv"][m.mask] - np.clip(exact, 0, 1)).mean() < 5e-3
    # The raw vertex ndotv, without the two-sided flip, is positive too.
    from linestyle import curvature, view

    frame = seq.frame(0)
    raw = vbuf.interpolate(view.quantities(frame, curvature.of_frame(frame)).ndotv)
    assert (raw[m.mask] > 0).mean() > 0.99


@pytest.mark.parametrize("up", ["Y", "Z"])
def test_left_handed_polygon_stage(tmp_path, up):
    seq = ls.open_stage(stages.write_polygons(tmp_path / "poly.usda", left_handed=True, up=up))
    m = lm.geometry_maps(seq, 0, size=(128, 128), renderer="embree")
    assert m.visibility.front_facing[m.mask].mean() > 0.99
    assert m["ndotv"][m.mask].min() >= 0 and m["ndotv"][m.mask].mean() > 0.3


def test_save_load_and_previews(sphere_seq, tmp_path):
    m = lm.geometry_maps(sphere_seq, 1, size=(96, 64))
    path = m.save(tmp_path / "m.npz", visibility=True, motion=np.zeros((64, 96, 2)))
    back = lm.load_maps(path)
    np.testing.assert_array_equal(back.data, m.data)
    np.testing.assert_array_equal(back.mask, m.mask)
    assert back.channels == m.channels and back.time == 1.0 and back.size == (96, 64)
    assert back.normalisation == m.normalisation
    with np.load(path) as z:
        assert {"face_id", "barycentric", "depth_raw", "motion"} <= set(z.files)
    assert not list(tmp_path.glob(".*.tmp"))
    with pytest.raises(lm.MapsError, match="not found"):
        lm.load_maps(tmp_path / "nope.npz")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(lm.MapsError, match="not a linestyle maps file"):
        lm.load_maps(tmp_path / "bad.npz")

    grid = lm.preview(m)
    assert grid.shape == (128, 288, 3) and grid.dtype == np.uint8
    assert np.all(grid[-1, -1] == 255)  # background is white
    # Blue low, red high: the nearest point (depth 1) is red, the silhouette (ndotv 0) blue.
    depth_tile = lm.channel_image(m, "depth")
    i, j = np.unravel_index(np.argmax(m["depth"]), m["depth"].shape)
    assert depth_tile[i, j, 0] > depth_tile[i, j, 2]
    sheet = lm.contact_sheet([m, m])
    assert sheet.shape == (128, 576, 3)
    with pytest.raises(KeyError, match="channels are"):
        m["nope"]
