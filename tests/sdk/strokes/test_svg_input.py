"""SVG input through svgelements (issue 26 item 6): an Illustrator-style export with <style> classes,
SVGO-packed arc flags, basic shapes, <use> and mm units reads with known geometry; entity
declarations (XXE, billion laughs) are refused with one line."""

from __future__ import annotations

import math

import numpy as np
import pytest
from linestyle.errors import StrokeError
from linestyle.strokes.svgio import read_svg_strokes, svg_size

MM = 96.0 / 25.4  # px per mm at 96 dpi

ILLUSTRATOR = """<?xml version="1.0" encoding="utf-8"?>
<!-- Generator: Adobe Illustrator 27.0.0, SVG Export Plug-In . SVG Version: 6.00 Build 0)  -->
<svg version="1.1" id="Layer_1" xmlns="http://www.w3.org/2000/svg"
  xmlns:xlink="http://www.w3.org/1999/xlink" x="0px" y="0px" width="100mm" height="50mm"
  viewBox="0 0 100 50" style="enable-background:new 0 0 100 50;" xml:space="preserve">
<style type="text/css">
  .st0{fill:none;stroke:#000000;stroke-width:0.5;stroke-miterlimit:10;}
  .st1{fill:#FF0000;}
</style>
<defs><path id="tick" class="st0" d="M0 0h5"/></defs>
<circle id="c" class="st0" cx="20" cy="25" r="10"/>
<rect id="r" x="40" y="10" class="st0" width="20" height="10"/>
<ellipse id="e" class="st0" cx="80" cy="25" rx="8" ry="4"/>
<path id="arc" class="st0" d="M10 45a5 5 0 105 5"/>
<path id="filled" class="st1" d="M0 0h3v3z"/>
<g transform="translate(50 40)"><use id="u" xlink:href="#tick"/></g>
</svg>
"""


def _length(stroke) -> float:
    return float(np.linalg.norm(np.diff(stroke.points, axis=0), axis=1).sum())


@pytest.fixture()
def strokes(tmp_path):
    path = tmp_path / "ai.svg"
    path.write_text(ILLUSTRATOR)
    return path, read_svg_strokes(path)


def test_illustrator_classes_shapes_arcs_use_and_mm(strokes):
    path, got = strokes
    by_id = {s.id: s for s in got}
    # The filled-only shape has no centreline; the <defs> original is not drawn, its <use> is.
    assert "filled" not in by_id and len(got) == 5
    assert svg_size(path) == (math.ceil(100 * MM), math.ceil(50 * MM))
    for s in got:
        np.testing.assert_allclose(s.thickness, 0.5 * MM, rtol=1e-5)  # 0.5 mm = 1.89 px
    assert 0.5 * MM == pytest.approx(1.89, abs=0.005)
    circle = by_id["c"]
    assert _length(circle) == pytest.approx(2 * math.pi * 10 * MM, rel=0.01)
    np.testing.assert_allclose(
        np.linalg.norm(circle.points - np.array([20, 25]) * MM, axis=1), 10 * MM, rtol=1e-3
    )
    assert _length(by_id["r"]) == pytest.approx(60 * MM, rel=1e-6)
    a, b = 8.0, 4.0
    ramanujan = math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))
    assert _length(by_id["e"]) == pytest.approx(ramanujan * MM, rel=0.01)
    # Packed flags "105 5": large-arc 1, sweep 0, end (15, 50) relative: three quarters of a circle.
    arc = by_id["arc"]
    np.testing.assert_allclose(arc.points[0], np.array([10, 45]) * MM, rtol=1e-5)
    np.testing.assert_allclose(arc.points[-1], np.array([15, 50]) * MM, rtol=1e-4)
    assert _length(arc) == pytest.approx(0.75 * 2 * math.pi * 5 * MM, rel=0.01)
    tick = [s for s in got if s.id not in ("c", "r", "e", "arc")][0]
    np.testing.assert_allclose(tick.points[[0, -1]], np.array([[50, 40], [55, 40]]) * MM, rtol=1e-5)


def test_user_units_keep_the_viewbox(strokes):
    path, _ = strokes
    circle = {s.id: s for s in read_svg_strokes(path, units="user")}["c"]
    assert _length(circle) == pytest.approx(2 * math.pi * 10, rel=0.01)
    np.testing.assert_allclose(circle.thickness, 0.5, rtol=1e-6)


XXE = """<?xml version="1.0"?>
<!DOCTYPE svg [<!ENTITY secret SYSTEM "file:///etc/passwd">]>
<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10"><title>&secret;</title>
<path d="M0 0L5 5" stroke="black"/></svg>
"""
LAUGHS = (
    '<?xml version="1.0"?>\n<!DOCTYPE svg [\n<!ENTITY lol "lol">\n'
    + "".join(
        f'<!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">\n'
        for i in range(1, 10)
    )
    + ']>\n<svg xmlns="http://www.w3.org/2000/svg"><title>&lol9;</title></svg>\n'
)


@pytest.mark.parametrize("text", [XXE, LAUGHS], ids=["xxe", "billion-laughs"])
def test_entity_declarations_are_refused(tmp_path, text):
    path = tmp_path / "evil.svg"
    path.write_text(text)
    with pytest.raises(StrokeError, match="declares XML entities") as err:
        read_svg_strokes(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_not_an_svg_and_broken_xml_are_one_line_errors(tmp_path):
    (tmp_path / "a.svg").write_text("<html/>")
    with pytest.raises(StrokeError, match="root element is <html>"):
        read_svg_strokes(tmp_path / "a.svg")
    (tmp_path / "b.svg").write_text("<svg")
    with pytest.raises(StrokeError, match="not a readable SVG/XML"):
        read_svg_strokes(tmp_path / "b.svg")
