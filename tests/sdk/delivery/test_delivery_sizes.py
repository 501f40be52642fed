"""#25 any W×H: maps / npr at any aspect are the camera's film-fit frame; render at 1920×1080 (16:9
shot) and 384×256 (3:2 shot) with the default model — frames drawn at that size from the vectorised
strokes, 1–2 px lines on the silhouette projected here with Gf."""

from __future__ import annotations

import linestyle as ls
import numpy as np
import pytest
from _usdref import add_camera, cube_polys, define_mesh, iou, new_stage, reference_mask, torus_polys
from click.testing import CliRunner
from PIL import Image
from scipy import ndimage


def write_shot(path, aperture):
    from pxr import UsdGeom

    stage = new_stage(path, start=1, end=2)
    UsdGeom.Xform.Define(stage, "/World")
    torus = define_mesh(stage, "/World/Torus", *torus_polys(1.0, 0.4, 64, 32))
    torus.AddRotateXOp().Set(-60.0)
    define_mesh(stage, "/World/Box", *cube_polys(0.9, (2.0, -0.3, 0.0)))
    add_camera(stage, "/World/Camera", (0.6, 0.0, 7.0), aperture=aperture)
    stage.GetRootLayer().Save()
    return path


def medial_widths(ink):
    """Line width at every skeleton pixel: twice the distance to the paper."""
    from linestyle.strokes.vectorise import thin

    skel = thin(ink)
    return 2.0 * ndimage.distance_transform_edt(ink)[skel]


def check_frame(png, path, size):
    from pxr import Usd

    image = np.asarray(Image.open(png).convert("L"), np.float32) / 255.0
    assert image.shape == (size[1], size[0])
    ink = image < 0.5
    assert ink.sum() > 200
    widths = medial_widths(ink)
    assert 1.0 <= float(np.median(widths)) <= 2.0
    reference = reference_mask(Usd.Stage.Open(str(path)), "/World/Camera", size, t=1.0)
    outline = reference & ~ndimage.binary_erosion(reference, border_value=1)
    to_outline = ndimage.distance_transform_edt(~outline)
    contour = ink & (to_outline <= 6.0) & ~ndimage.binary_erosion(reference, iterations=8)
    # the drawn contour lies on the silhouette, and the silhouette is drawn
    assert np.count_nonzero(contour & (to_outline <= 1.5)) / np.count_nonzero(contour) >= 0.95
    near_ink = ndimage.distance_transform_edt(~ink) <= 1.5
    assert np.count_nonzero(outline & near_ink) / np.count_nonzero(outline) >= 0.8
    return image


@pytest.mark.parametrize(
    "aperture, size", [((36.0, 20.25), (1920, 1080)), ((36.0, 24.0), (384, 256))]
)
def test_render_at_delivery_size_with_the_default_model(tmp_path, aperture, size):
    from linestyle.cli import main

    path = write_shot(tmp_path / "shot.usda", aperture)
    out = tmp_path / "out"
    args = ["render", str(path), "-o", str(out), "--size", f"{size[0]}x{size[1]}", "--frames", "1"]
    result = CliRunner().invoke(main, [*args, "--stroke-style", "as-generated"])
    assert result.exit_code == 0, result.output
    check_frame(out / "frame.0001.png", path, size)


def test_maps_and_npr_at_any_aspect_are_the_film_fit_frame(tmp_path):
    from pxr import Usd

    path = write_shot(tmp_path / "shot.usda", (36.0, 20.25))
    seq = ls.open_stage(path)
    stage = Usd.Stage.Open(str(path))
    for size in [(1920, 1080), (300, 500), (1024, 256)]:
        maps = ls.geometry_maps(seq, 1, size=size)
        assert maps.data.shape == (6, size[1], size[0])
        assert iou(maps.mask, reference_mask(stage, "/World/Camera", size, t=1.0)) >= 0.99
    lines = ls.npr.extract(seq, 1, (1920, 1080))
    drawing = ls.npr.draw(lines.select({f: 0 for f in lines.families}))
    assert drawing.shape == (1080, 1920) and drawing.max() > 0.5


def test_sizes_beyond_4096_are_one_line(tmp_path):
    path = write_shot(tmp_path / "shot.usda", (36.0, 20.25))
    seq = ls.open_stage(path)
    model = ls.load_model()
    with pytest.raises(ls.LineStyleError) as info:
        next(iter(ls.render(seq, model, size=(5000, 2000))))
    assert "4096" in str(info.value) and "\n" not in str(info.value)


def test_tiles_cover_the_working_frame_and_cross_fade_to_one():
    from linestyle.delivery import tile_origins, tile_weights, working_size
    from linestyle.stage import Camera

    cam = Camera(np.eye(4), 50.0, 36.0, 24.0)  # a 3:2 back: training frames fit 36 mm into 256 px
    assert working_size((256, 256), (256, 256), cam) == (256, 256)  # the model's own frame
    assert working_size((1920, 1080), (256, 256), cam) == (256, 144)  # 303x171 shrunk to one tile
    assert working_size((2560, 1080), (256, 256), cam) == (405, 171)  # beyond the slack: 2 tiles
    assert working_size((384, 256), (256, 256), cam) == (256, 171)
    assert working_size((256, 1024), (256, 256), cam) == (256, 1024)
    wide = Camera(np.eye(4), 50.0, 36.0, 20.25)
    assert working_size((1920, 1080), (256, 256), wide) == (256, 144)
    for work in [(455, 256), (384, 256), (256, 1024), (1000, 700), (303, 256)]:
        origins = tile_origins(work, 256)
        cover = np.zeros(work[::-1])
        for (x, y), w in zip(origins, tile_weights(origins, work, 256), strict=True):
            assert x + 256 <= work[0] and y + 256 <= work[1]
            cover[y : y + 256, x : x + 256] += w
        assert np.allclose(cover, 1.0, atol=1e-5)
