"""Variable-width stroke rendering: SVG outlines and anti-aliased rasters."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from linestyle.imaging import read_drawing
from linestyle.strokes import (
    Stroke,
    load_style_set,
    outline,
    rasterise,
    render_png,
    render_svg,
    translate,
)


def _shoelace(poly):
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_svg_parses_and_has_one_outline_per_stroke():
    """Acceptance: the SVG parses (xml.etree)."""
    ss = load_style_set()
    strokes = translate(list(ss.style("generic")[:8]), "generic", "brushy", style_set=ss)
    strokes = [s.replace(points=s.points + 128) for s in strokes]
    text = render_svg(strokes, (320, 256))
    root = ET.fromstring(text.encode())
    ns = "{http://www.w3.org/2000/svg}"
    assert root.tag == f"{ns}svg"
    assert root.get("viewBox") == "0 0 320 256" and root.get("width") == "320"
    paths = root.findall(f".//{ns}path")
    assert len(paths) == 8
    assert [p.get("data-id") for p in paths] == [s.id for s in strokes]
    d = paths[0].get("d")
    assert d.startswith("M") and d.endswith("Z")
    nums = np.array(d[1:-1].replace("L", " ").split(), dtype=float).reshape(-1, 2)
    np.testing.assert_allclose(nums, outline(strokes[0]), atol=0.006)
    assert root.find(f"{ns}rect").get("fill") == "white"


def test_outline_area_matches_a_capsule():
    s = Stroke([[10, 10], [60, 10]], 6.0)
    area = _shoelace(outline(s, cap_points=64))
    assert area == pytest.approx(50 * 6 + np.pi * 9, rel=0.01)


def test_raster_coverage_is_antialiased_and_width_accurate():
    s = Stroke([[10.0, 20.3], [90.0, 20.3]], 4.0)
    img = rasterise([s], (100, 40))
    assert img.shape == (40, 100) and img.dtype == np.float32
    assert img.max() == pytest.approx(1.0) and img.min() == 0.0
    columns = img[:, 30:70].sum(axis=0)
    np.testing.assert_allclose(columns, 4.0, atol=0.05)
    assert 0.05 < img[18, 50] < 0.95 or 0.05 < img[22, 50] < 0.95  # soft edge
    # Round caps: ink reaches about r = 2 px past the end points, not more.
    row = img[20]
    assert row[8] > 0.5 and row[6] == 0.0 and row[91] > 0.5 and row[93] == 0.0


def test_raster_variable_and_thin_widths():
    s = Stroke([[10.0, 20.0], [90.0, 20.0]], [2.0, 8.0])
    img = rasterise([s], (100, 40))
    w = img.sum(axis=0)
    assert w[20] == pytest.approx(2.0 + 6.0 * 10 / 80, abs=0.1)
    assert w[80] == pytest.approx(2.0 + 6.0 * 70 / 80, abs=0.1)
    thin = rasterise([Stroke([[10.0, 20.5], [90.0, 20.5]], 0.5)], (100, 40))
    np.testing.assert_allclose(thin[:, 30:70].sum(axis=0), 0.5, atol=0.05)


def test_raster_clips_to_the_image_and_handles_empty_input():
    img = rasterise([Stroke([[-50.0, 5.0], [150.0, 5.0]], 3.0)], (64, 16))
    assert img[:, 0].sum() == pytest.approx(3.0, abs=0.1) and img[:, -1].sum() == pytest.approx(
        3.0, abs=0.1
    )
    assert rasterise([], (8, 8)).sum() == 0.0


def test_png_is_black_ink_on_white(tmp_path):
    s = Stroke([[4.0, 8.0], [28.0, 8.0]], 3.0)
    path = render_png([s], tmp_path / "s.png", (32, 16))
    ink = read_drawing(path)
    np.testing.assert_allclose(ink, rasterise([s], (32, 16)), atol=1 / 255 + 1e-6)


def test_bezier_path_data_round_trips_through_the_svg_reader(tmp_path):
    from linestyle.strokes import bezier_path_data, evaluate_bspline, fit_bspline
    from linestyle.strokes.svgio import read_svg_strokes

    t = np.linspace(0, 1, 200)
    line = Stroke(np.column_stack([20 + 100 * t, 60 + 30 * np.sin(5 * t)]), 2.0)
    control = fit_bspline([line])
    (d,) = bezier_path_data(control, precision=4)
    assert d.startswith("M") and d.count("C") == 17
    (tmp_path / "c.svg").write_text(
        f'<svg xmlns="http://www.w3.org/2000/svg"><path d="{d}" stroke="black" fill="none"/></svg>'
    )
    (back,) = read_svg_strokes(tmp_path / "c.svg")
    curve = evaluate_bspline(control[0], 4000)[:, :2]
    dist = np.linalg.norm(back.points[:, None] - curve[None], axis=-1).min(axis=1)
    assert dist.max() < 0.05


def test_raster_ink_level():
    from linestyle.strokes.render import grey, rasterise

    s = Stroke([[10.0, 20.0], [90.0, 20.0]], 3.0)
    assert rasterise([s], (100, 40), ink=0.5).max() == pytest.approx(0.5)
    assert grey(1.0) == "#000000" and grey(0.0) == "#ffffff"
