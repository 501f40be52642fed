"""#25 cameras: scale in the camera's world transform handled as Gf.Camera/Gf.Frustum do, metersPerUnit,
clipping, lens shift, orthographic, film fit at any aspect — silhouettes against masks projected here
with Gf and filled with Pillow; and the camera-choice precedence."""

from __future__ import annotations

import linestyle as ls
import numpy as np
import pytest
from _usdref import (
    add_camera,
    cube_polys,
    define_mesh,
    iou,
    new_stage,
    reference_mask,
    torus_polys,
)
from click.testing import CliRunner
from linestyle.raster import Rasterizer

EYE = np.array([0.4, 0.25, 6.0])


def _scene(stage, root="/World", scale=1.0):
    from pxr import Gf, UsdGeom

    xf = UsdGeom.Xform.Define(stage, root)
    if scale != 1.0:
        xf.AddScaleOp().Set(Gf.Vec3f(scale, scale, scale))
    define_mesh(stage, f"{root}/Geo/Torus", *torus_polys())
    define_mesh(stage, f"{root}/Geo/Box", *cube_polys(0.8, (1.4, -0.6, 0.3)))
    return xf


def write_metres(path, **camera):
    stage = new_stage(path)
    _scene(stage)
    add_camera(stage, "/World/Camera", EYE, **camera)
    stage.GetRootLayer().Save()
    return path


def write_centimetres(path):
    """What Blender writes with convert_scene_units=CENTIMETERS: metersPerUnit 0.01, the root scaled
    100, the camera under it with its clipping range in world units (cm)."""
    stage = new_stage(path, meters_per_unit=0.01)
    _scene(stage, scale=100.0)
    add_camera(stage, "/World/Camera", EYE, clipping=(10.0, 10000.0))
    stage.GetRootLayer().Save()
    return path


def write_scaled_parent(path, scale, rotate=None):
    """The camera under a (possibly non-uniformly) scaled rig, placed at the same world eye."""
    from pxr import Gf, UsdGeom

    stage = new_stage(path)
    _scene(stage)
    rig = UsdGeom.Xform.Define(stage, "/World/Rig")
    if rotate is not None:
        rig.AddRotateYOp().Set(rotate)
    rig.AddScaleOp().Set(Gf.Vec3f(*scale))
    add_camera(stage, "/World/Rig/Camera", EYE / np.asarray(scale, float))
    stage.GetRootLayer().Save()
    return path


def silhouette(path, size, camera=None, renderer="auto"):
    seq = ls.open_stage(path, camera=camera)
    with Rasterizer(size, renderer) as raster:
        return raster.render(seq.frame(seq.time_codes[0])).mask, seq


def ref(path, camera, size):
    from pxr import Usd

    return reference_mask(Usd.Stage.Open(str(path)), camera, size)


SIZES = [(256, 256), (384, 256), (256, 384)]


@pytest.mark.parametrize("size", SIZES)
def test_metre_stage_matches_gf_reference_at_any_aspect(tmp_path, size):
    path = write_metres(tmp_path / "m.usda")
    mask, _ = silhouette(path, size)
    reference = ref(path, "/World/Camera", size)
    assert reference.sum() > 0.05 * reference.size
    assert iou(mask, reference) >= 0.99


def test_centimetre_stage_draws_what_the_metre_stage_draws(tmp_path):
    metres = write_metres(tmp_path / "m.usda")
    centimetres = write_centimetres(tmp_path / "cm.usda")
    size = (384, 256)
    m_mask, _ = silhouette(metres, size)
    cm_mask, seq = silhouette(centimetres, size)
    assert seq.meters_per_unit == pytest.approx(0.01)
    assert iou(cm_mask, ref(centimetres, "/World/Camera", size)) >= 0.99
    assert iou(cm_mask, m_mask) >= 0.99
    # and the maps / lines made from it are the metre stage's (scale-free downstream)
    a = ls.geometry_maps(ls.open_stage(metres), 0, size=size)
    b = ls.geometry_maps(ls.open_stage(centimetres), 0, size=size)
    both = a.mask & b.mask
    assert np.abs(a["ndotv"][both] - b["ndotv"][both]).mean() < 1e-3
    assert np.abs(a["depth"][both] - b["depth"][both]).mean() < 1e-3


@pytest.mark.parametrize(
    "scale, rotate",
    [
        ((3.0, 3.0, 3.0), None),
        ((1.0, 2.0, 0.5), None),
        ((2.5, 1.0, 0.4), None),
        ((1.5, 0.7, 2.0), 20.0),
    ],
)
def test_scaled_camera_parent_is_normalised_like_gf(tmp_path, scale, rotate):
    path = write_scaled_parent(tmp_path / "scaled.usda", scale, rotate)
    size = (384, 256)
    mask, seq = silhouette(path, size)
    reference = ref(path, "/World/Rig/Camera", size)
    assert reference.sum() > 0.02 * reference.size
    assert iou(mask, reference) >= 0.99
    cam = seq.frame(0).camera
    rot = cam.camera_to_world[:3, :3]
    assert np.allclose(rot.T @ rot, np.eye(3), atol=1e-9)  # rigid, as Gf.Frustum
    if rotate is None:  # an axis-aligned scale keeps the metre stage's frame
        m_mask, _ = silhouette(write_metres(tmp_path / "m.usda"), size)
        assert iou(mask, m_mask) >= 0.99


def test_lens_shift_and_orthographic(tmp_path):
    from pxr import Usd, UsdGeom

    path = write_metres(tmp_path / "shift.usda")
    stage = Usd.Stage.Open(str(path))
    cam = UsdGeom.Camera(stage.GetPrimAtPath("/World/Camera"))
    cam.CreateHorizontalApertureOffsetAttr(5.0)
    cam.CreateVerticalApertureOffsetAttr(-3.0)
    stage.GetRootLayer().Save()
    size = (384, 256)
    mask, _ = silhouette(path, size)
    reference = ref(path, "/World/Camera", size)
    unshifted, _ = silhouette(write_metres(tmp_path / "m.usda"), size)
    assert iou(mask, reference) >= 0.99
    assert iou(mask, unshifted) < 0.9  # the shift moved the picture

    cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    cam.CreateHorizontalApertureAttr(60.0)  # 6 scene units wide
    cam.CreateVerticalApertureAttr(40.0)
    stage.GetRootLayer().Save()
    for size in [(384, 256), (256, 384)]:
        mask, _ = silhouette(path, size)
        reference = ref(path, "/World/Camera", size)
        assert reference.sum() > 0.05 * reference.size
        assert iou(mask, reference) >= 0.99


def test_clipping_range_drops_what_lies_outside_it(tmp_path):
    size = (256, 256)
    near_far = write_metres(tmp_path / "far.usda", clipping=(0.1, 5.0))  # everything is ~6 away
    seq = ls.open_stage(near_far)
    with Rasterizer(size) as raster:
        assert not raster.render(seq.frame(0)).mask.any()
    with pytest.raises(ls.LineStyleError) as info:
        ls.geometry_maps(seq, 0, size=size)
    message = str(info.value)
    assert "covers no pixel" in message and "/World/Camera" in message and "clipping" in message
    assert "\n" not in message


# -- camera choice -----------------------------------------------------------------------------


def write_two_cameras(path, order, render_settings=None, metadata=True):
    """Cameras /World/CamA (front) and /World/CamB (side) defined in ``order``."""
    from pxr import Sdf, UsdGeom, UsdRender

    stage = new_stage(path)
    _scene(stage)
    eyes = {"CamA": EYE, "CamB": np.array([-2.0, 0.5, 5.0])}
    extras = {"CamC": np.array([1.0, -0.5, 7.0])}
    for name in order:
        add_camera(stage, f"/World/{name}", {**eyes, **extras}[name])
    if render_settings:
        settings = UsdRender.Settings.Define(stage, "/Render/Settings")
        settings.CreateCameraRel().SetTargets([Sdf.Path(render_settings)])
        if metadata:
            stage.SetMetadata("renderSettingsPrimPath", "/Render/Settings")
    _ = UsdGeom
    stage.GetRootLayer().Save()
    return path


ORDERS = [
    list(np.random.default_rng(seed).permutation(["CamA", "CamB", "CamC"])) for seed in range(10)
]


def test_two_cameras_without_a_choice_give_one_line_whatever_the_prim_order(tmp_path):
    from linestyle.cli import main

    lines, codes = set(), set()
    for i, order in enumerate(ORDERS):
        (tmp_path / f"o{i}").mkdir()
        path = write_two_cameras(tmp_path / f"o{i}" / "shot.usda", order)
        result = CliRunner().invoke(main, ["maps", str(path), "-o", str(tmp_path / f"o{i}" / "m")])
        codes.add(result.exit_code)
        lines.add(result.output.strip().replace(str(path), "SHOT"))
        seq = ls.open_stage(path)
        assert seq.camera_source == "ambiguous" and seq.camera_path is None
        assert "none chosen" in seq.summary()["camera"]  # `linestyle info` still works
    assert codes == {2}
    assert len(lines) == 1
    (line,) = lines
    assert (
        "\n" not in line and "/World/CamA, /World/CamB, /World/CamC" in line and "--camera" in line
    )


@pytest.mark.parametrize("metadata", [True, False])
def test_render_settings_camera_is_taken_whatever_the_prim_order(tmp_path, metadata):
    taken = set()
    for i, order in enumerate(ORDERS):
        (tmp_path / f"o{i}").mkdir()
        path = write_two_cameras(
            tmp_path / f"o{i}" / "shot.usda",
            order,
            render_settings="/World/CamB",
            metadata=metadata,
        )
        seq = ls.open_stage(path)
        taken.add((seq.camera_path, seq.camera_source))
        assert seq.frame(0).camera.path == "/World/CamB"
    assert taken == {("/World/CamB", "render settings")}


def test_precedence_flag_over_sidecar_over_render_settings_over_only_camera(tmp_path):
    from linestyle.usd import save_keyframes

    path = write_two_cameras(
        tmp_path / "shot.usda", ["CamB", "CamA"], render_settings="/World/CamB"
    )
    assert ls.open_stage(path).camera_source == "render settings"
    save_keyframes(path, ls.Keyframes(), camera="/World/CamA")  # the shot's sidecar setting
    seq = ls.open_stage(path)
    assert (seq.camera_path, seq.camera_source) == ("/World/CamA", "sidecar")
    seq = ls.open_stage(path, camera="/World/CamB")
    assert (seq.camera_path, seq.camera_source) == ("/World/CamB", "argument")
    # the drawn frame is the chosen camera's: compare with the Gf reference of each camera
    size = (256, 256)
    for cam in ("/World/CamA", "/World/CamB"):
        mask, _ = silhouette(path, size, camera=cam)
        assert iou(mask, ref(path, cam, size)) >= 0.99

    one = write_metres(tmp_path / "one.usda")
    seq = ls.open_stage(one)
    assert (seq.camera_path, seq.camera_source) == ("/World/Camera", "only camera")


def test_a_setting_that_names_no_camera_is_one_line(tmp_path):
    from linestyle.usd import save_keyframes
    from pxr import Usd

    path = write_two_cameras(tmp_path / "shot.usda", ["CamA", "CamB", "CamC"])
    save_keyframes(path, ls.Keyframes(), camera="/World/CamC")
    stage = Usd.Stage.Open(str(path))  # the shot changes after the setting was stored
    stage.RemovePrim("/World/CamC")
    stage.GetRootLayer().Save()
    with pytest.raises(ls.StageError) as info:
        ls.open_stage(path)
    message = str(info.value)
    assert "/World/CamC, which is not in the stage" in message and "\n" not in message
    assert "/World/CamA, /World/CamB; pass one with --camera" in message
    with pytest.raises(ls.StageError, match="not in the stage"):
        ls.open_stage(write_two_cameras(tmp_path / "rs.usda", ["CamA"], render_settings="/Nope"))


def test_npr_refuses_a_camera_that_sees_nothing(tmp_path):
    from linestyle.cli import main

    path = write_metres(
        tmp_path / "far.usda", clipping=(0.1, 5.0)
    )  # the scene is beyond the far plane
    out = tmp_path / "npr"
    result = CliRunner().invoke(main, ["npr", str(path), "-o", str(out), "--size", "128"])
    assert result.exit_code == 2
    assert "covers no pixel through /World/Camera" in result.output and "clipping" in result.output
    assert not out.exists() or not any(out.iterdir())
    ok = CliRunner().invoke(main, ["npr", str(write_metres(tmp_path / "m.usda")), "-o", str(out)])
    assert ok.exit_code == 0, ok.output
