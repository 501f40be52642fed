"""Visibility buffers: GL and embree agree, barycentrics and depth are exact, buffers are reused
correctly across frames, and motion vectors follow the surface."""

from __future__ import annotations

import logging
import os
import time

import linestyle as ls
import numpy as np
import pytest
from linestyle import raster
from linestyle.raster.barycentric import barycentrics, barycentrics_reference
from linestyle.stage import Frame
from linestyle.testing.frames import look_at, mesh_frame
from linestyle.testing.shapes import icosphere


def _rasterizer(size, renderer):
    try:
        return raster.Rasterizer(size, renderer)
    except raster.RasterError as exc:  # no OpenGL on this machine
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def teapot(shots):
    return ls.open_stage(shots / "teapot_turntable.usdc")


@pytest.fixture(scope="module")
def sphere_frame():
    shape = icosphere(1.0, 4)
    camera = look_at((0.4, 0.5, 3.2), aperture=(24.0, 24.0), clipping_range=(0.5, 10.0))
    return mesh_frame(shape.vertices, shape.faces, camera)


def _close_enough_faces(faces, a, b):
    """Faces a[i] and b[i] share at least one vertex (an edge or a corner)."""
    fa, fb = faces[a], faces[b]
    return (fa[:, :, None] == fb[:, None, :]).any(axis=(1, 2))


def test_backends_agree_at_512(teapot):
    frame = teapot.frame(5)
    gl = _rasterizer((512, 512), "gl").render(frame)
    em = _rasterizer((512, 512), "embree").render(frame)
    assert gl.backend == "gl" and em.backend == "embree"
    covered = gl.mask | em.mask
    assert covered.sum() > 20000
    agree = (gl.face_id == em.face_id)[covered].mean()
    assert agree >= 0.999, agree
    both = gl.mask & em.mask & (gl.face_id != em.face_id)
    # Where both see the mesh but disagree, the two faces are neighbours (a shared edge/corner).
    assert _close_enough_faces(frame.faces, gl.face_id[both], em.face_id[both]).all()
    # Depth agrees wherever the ids do.
    same = gl.mask & em.mask & (gl.face_id == em.face_id)
    np.testing.assert_allclose(gl.depth[same], em.depth[same], rtol=1e-6)


@pytest.mark.parametrize("renderer", ["gl", "embree"])
def test_barycentrics_reproduce_hit_points(teapot, renderer):
    frame = teapot.frame(11)
    size = (256, 192)
    vbuf = _rasterizer(size, renderer).render(frame)
    origins, directions = frame.camera.rays(size)
    pixels, _, t = barycentrics_reference(
        vbuf.face_id, frame.vertices, frame.faces, frame.camera, size
    )
    hit = origins[pixels] + t[:, None] * directions[pixels]
    # The public float32 barycentrics, applied to the face's corners.
    ij = np.unravel_index(pixels, vbuf.shape)
    corners = frame.vertices[frame.faces[vbuf.face_id[ij]]]
    point = np.einsum("kj,kjc->kc", vbuf.barycentric[ij].astype(np.float64), corners)
    assert np.abs(point - hit).max() <= 1e-4
    np.testing.assert_allclose(vbuf.position()[ij], hit, atol=1e-9)
    depth = (hit - frame.camera.position) @ frame.camera.forward
    np.testing.assert_allclose(vbuf.depth[ij], depth, rtol=1e-6)
    assert np.all(vbuf.depth[~vbuf.mask] == 0) and np.all(vbuf.barycentric[~vbuf.mask] == 0)
    np.testing.assert_allclose(vbuf.barycentric[vbuf.mask].sum(axis=1), 1.0, atol=1e-6)
    # A barycentric ray hit lies inside its face (up to rounding).
    assert vbuf.barycentric[vbuf.mask].min() >= 0.0


def test_fast_barycentrics_equal_moller_trumbore(sphere_frame):
    size = (160, 128)
    vbuf = _rasterizer(size, "embree").render(sphere_frame)
    f = sphere_frame
    px, fid, w, depth, front = barycentrics(vbuf.face_id, f.vertices, f.faces, f.camera, size)
    px_ref, w_ref, t_ref = barycentrics_reference(vbuf.face_id, f.vertices, f.faces, f.camera, size)
    np.testing.assert_array_equal(px, px_ref)
    np.testing.assert_allclose(
        w, np.clip(w_ref, 0, 1) / np.clip(w_ref, 0, 1).sum(1, keepdims=True), atol=1e-9
    )
    assert front.all()  # a closed sphere seen from outside shows only its outer side


def test_orthographic_camera(sphere_frame):
    camera = look_at(
        (0.0, 0.0, 5.0), aperture=(30.0, 30.0), clipping_range=(1.0, 10.0), orthographic=True
    )  # 3 × 3 scene units
    frame = mesh_frame(sphere_frame.vertices, sphere_frame.faces, camera)
    vbuf = _rasterizer((128, 128), "embree").render(frame)
    xs = (np.arange(128) + 0.5) / 128 * 3.0 - 1.5
    gx, gy = np.meshgrid(xs, -xs)
    inside = gx**2 + gy**2 < 0.9
    assert vbuf.mask[inside].all()
    # Orthographic depth of a unit sphere centred 5 in front: 5 − sqrt(1 − x² − y²) (polyhedral).
    expected = 5.0 - np.sqrt(np.clip(1.0 - gx**2 - gy**2, 0, None))
    assert np.abs(vbuf.depth[inside] - expected[inside]).max() < 5e-3
    gl = _rasterizer((128, 128), "gl").render(frame)
    assert (gl.face_id == vbuf.face_id)[gl.mask | vbuf.mask].mean() >= 0.999


def test_interpolate_shapes_and_fill(sphere_frame):
    vbuf = _rasterizer((96, 64), "embree").render(sphere_frame)
    n = len(sphere_frame.vertices)
    ones = vbuf.interpolate(np.ones(n, np.float32), fill=-1.0)
    assert ones.shape == (64, 96) and ones.dtype == np.float32
    np.testing.assert_allclose(ones[vbuf.mask], 1.0, atol=1e-6)
    assert np.all(ones[~vbuf.mask] == -1.0)
    xyz = vbuf.interpolate(sphere_frame.vertices)
    assert xyz.shape == (64, 96, 3) and xyz.dtype == np.float64
    np.testing.assert_allclose(xyz[vbuf.mask], vbuf.position()[vbuf.mask])
    assert np.isnan(vbuf.position()[~vbuf.mask]).all()
    tensor = vbuf.interpolate(np.zeros((n, 2, 2), np.float32))
    assert tensor.shape == (64, 96, 2, 2)
    with pytest.raises(ValueError, match="vertices"):
        vbuf.interpolate(np.ones(n + 1))


def test_gl_buffers_follow_frames(teapot, sphere_frame):
    """One GL rasterizer over changing topology, deforming and rigid frames equals fresh ones."""
    size = (128, 96)
    reused = _rasterizer(size, "gl")
    squashed = mesh_frame(
        sphere_frame.vertices * [1.0, 0.6, 1.0], sphere_frame.faces, sphere_frame.camera
    )
    frames = [sphere_frame, squashed, teapot.frame(0), teapot.frame(7), sphere_frame]
    for frame in frames:
        fresh = _rasterizer(size, "gl")
        np.testing.assert_array_equal(reused.render(frame).face_id, fresh.render(frame).face_id)
        fresh.close()


@pytest.mark.parametrize("renderer", ["gl", "embree"])
def test_rigid_frames_equal_explicit_vertices(teapot, renderer):
    frame = teapot.frame(9)
    assert frame.rigid is not None
    explicit = Frame(
        frame.time,
        frame.vertices,
        frame.faces,
        frame.camera,
        frame.meshes,
        frame.topology_key,
        rigid=None,
    )
    with _rasterizer((128, 128), renderer) as r:
        a = r.render(frame)
        b = r.render(explicit)
    assert (a.face_id == b.face_id).mean() >= 0.999
    same = a.face_id == b.face_id
    np.testing.assert_allclose(a.depth[same], b.depth[same], rtol=1e-6)


def test_turntable_motion_vectors_match_rotation(teapot):
    f0, f1 = teapot.frame(0), teapot.frame(1)
    size = (192, 128)
    vbuf = _rasterizer(size, "auto").render(f0)
    mv = raster.motion_vectors(vbuf, f0, f1)
    assert mv.shape == (128, 192, 2) and mv.dtype == np.float32
    assert np.isnan(mv[~vbuf.mask]).all() and np.isfinite(mv[vbuf.mask]).all()
    # The turntable: rotateY by 7.5° per frame about a vertical axis through the pivot.
    angle = np.radians(7.5)
    rot = np.array(
        [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
    )
    m0, m1 = f0.rigid.matrix, f1.rigid.matrix
    relative = m1 @ np.linalg.inv(m0)
    np.testing.assert_allclose(relative[:3, :3], rot, atol=1e-6)
    pivot = np.linalg.lstsq(np.eye(3) - rot, relative[:3, 3], rcond=None)[0]
    hits = vbuf.position()[vbuf.mask]
    moved = (hits - pivot) @ rot.T + pivot
    xy0, _ = f0.camera.project(hits, size)
    xy1, _ = f1.camera.project(moved, size)
    np.testing.assert_allclose(mv[vbuf.mask], xy1 - xy0, atol=1e-3)
    # Pixel centres: the current projection is the pixel centre itself (up to the rasteriser's
    # 1/256-pixel vertex snapping on silhouette pixels, where the point is pulled onto the face).
    rows, cols = np.nonzero(vbuf.mask)
    centres = np.stack([cols + 0.5, rows + 0.5], 1)
    off = np.abs(xy0 - centres).max(axis=1)
    assert off.max() < 1 / 128 and (off < 1e-6).mean() > 0.99
    assert np.nanmax(np.abs(mv)) > 1.0  # it does move


def test_motion_vectors_orthographic_spin_is_an_image_rotation(sphere_frame):
    """A shape spinning about the view axis of an orthographic camera: the image rotates."""
    camera = look_at(
        (0.0, 0.0, 5.0), aperture=(30.0, 30.0), clipping_range=(1.0, 10.0), orthographic=True
    )
    v = sphere_frame.vertices * [1.0, 0.5, 0.8]
    a = np.radians(10.0)
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    f0 = mesh_frame(v, sphere_frame.faces, camera, time=0)
    f1 = Frame(1.0, v @ rot.T, f0.faces, camera, f0.meshes, f0.topology_key)
    vbuf = _rasterizer((128, 128), "embree").render(f0)
    mv = raster.motion_vectors(vbuf, f0, f1)
    rows, cols = np.nonzero(vbuf.mask)
    x, y = cols + 0.5 - 64.0, rows + 0.5 - 64.0  # about the image centre; y down
    # Counter-clockwise in the world (y up) is clockwise in an image with y down.
    ex = np.cos(a) * x + np.sin(a) * y - x
    ey = -np.sin(a) * x + np.cos(a) * y - y
    np.testing.assert_allclose(mv[vbuf.mask], np.stack([ex, ey], 1), atol=1e-3)


def test_motion_vectors_undefined_when_topology_changes(sphere_frame):
    vbuf = _rasterizer((64, 64), "embree").render(sphere_frame)
    other = icosphere(1.0, 3)
    nxt = mesh_frame(other.vertices, other.faces, sphere_frame.camera, time=1)
    assert np.isnan(raster.motion_vectors(vbuf, sphere_frame, nxt)).all()
    with pytest.raises(ValueError, match="size"):
        raster.motion_vectors(vbuf, sphere_frame, sphere_frame, size=(32, 32))


def test_auto_falls_back_to_embree_with_a_reason(monkeypatch, caplog, sphere_frame):
    from linestyle.raster import gl

    def broken(size):
        raise gl.GLUnavailable("no EGL display (test)")

    monkeypatch.setattr(gl, "GLBackend", broken)
    raster._log_fallback_once.cache_clear()
    with caplog.at_level(logging.WARNING, logger="linestyle.raster"):
        r = raster.Rasterizer((64, 64), "auto")
    assert r.backend == "embree"
    assert any("no EGL display (test)" in rec.getMessage() for rec in caplog.records)
    with pytest.raises(raster.RasterError, match="embree"):
        raster.Rasterizer((64, 64), "gl")
    assert r.render(sphere_frame).mask.any()


def test_bad_arguments():
    with pytest.raises(ls.ConfigError, match="renderer"):
        raster.Rasterizer((64, 64), "vulkan")
    with pytest.raises(ls.ConfigError, match="size"):
        raster.Rasterizer("64x", "embree")


def test_empty_frame_and_visibility_helper(sphere_frame):
    empty = mesh_frame(np.zeros((0, 3)), np.zeros((0, 3), np.int64), sphere_frame.camera)
    for renderer in ("embree", "auto"):
        vbuf = raster.visibility(empty, (32, 24), renderer)
        assert vbuf.face_id.shape == (24, 32) and not vbuf.mask.any()
        assert vbuf.coverage == 0.0
    full = raster.visibility(sphere_frame, 64)
    assert full.size == (64, 64) and full.mask.any()
    assert full.front_facing[full.mask].all() and not full.front_facing[~full.mask].any()


def test_two_gl_rasterizers_survive_each_other(sphere_frame):
    a = _rasterizer((64, 64), "gl")
    b = _rasterizer((32, 32), "gl")
    b.close()  # closing one context must not take the others down
    assert a.render(sphere_frame).backend == "gl"
    a.close()


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_forked_child_falls_back_to_embree_without_touching_gl(sphere_frame):
    """Mesa's GL state does not survive fork: a child must not call EGL (it would hang)."""
    r = _rasterizer((48, 48), "auto")
    if r.backend != "gl":
        pytest.skip("no OpenGL here")
    parent = r.render(sphere_frame).face_id
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child reports through the pipe
        try:
            ids = r.render(sphere_frame).face_id
            ok = r.backend == "embree" and (ids == parent).mean() > 0.99
            os.write(write, b"ok" if ok else b"bad")
        finally:
            os._exit(0)
    os.close(write)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        done, _ = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        time.sleep(0.05)
    else:
        os.kill(pid, 9)
        pytest.fail("forked child hung")
    assert os.read(read, 8) == b"ok"
    assert r.backend == "gl" and (r.render(sphere_frame).face_id == parent).all()


def test_closing_one_gl_rasterizer_mid_frame_of_another_keeps_its_frame(sphere_frame):
    """A rasterizer closed by the garbage collector (``__del__``) can run while another one is
    drawing: closing must not unbind the other's context, or its frame reads back stale ids."""
    with _rasterizer((64, 64), "gl") as ref:
        want = ref.face_ids(sphere_frame).copy()
    shape = icosphere(0.5, 2)
    other = mesh_frame(shape.vertices + [0.6, 0.0, 0.0], shape.faces, sphere_frame.camera)
    a = _rasterizer((64, 64), "gl")
    stale = a.face_ids(other).copy()  # what a broken frame would read back
    assert (stale != want).sum() > 500
    b = _rasterizer((64, 64), "gl")
    original = a._backend._upload

    def upload_then_collect(frame):  # b is closed in the middle of a's frame
        original(frame)
        b.close()

    a._backend._upload = upload_then_collect
    got = a.face_ids(sphere_frame)
    a.close()
    assert (got == want).all()
