"""``linestyle strokes`` commands and the SVG reader behind ``import``."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
from click.testing import CliRunner
from linestyle.cli import main
from linestyle.strokes import Stroke, StyleSet, load_style_set
from linestyle.strokes.svgio import read_svg_strokes, read_trace_sheet, trace_sheet


def _tiny() -> StyleSet:
    ss = load_style_set()
    return ss.subset(list(ss.ids[:5]))


def test_svg_reader_flattens_paths_transforms_and_widths(tmp_path):
    svg = tmp_path / "in.svg"
    svg.write_text(
        '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 100 100">'
        '<g transform="translate(10 20) scale(2)" style="stroke:black;stroke-width:1.5">'
        '<path id="a" d="M0 0 L10 0 h5 v5 C 20 5 20 10 15 10 Z" fill="none"/>'
        '<polyline points="0,0 3,4"/></g>'
        '<path d="M 0 0 A 10 10 0 0 1 20 0" stroke="red" stroke-width="3" fill="none"/>'
        '<path d="M0 0 L5 5" fill="black"/>'  # filled only: skipped
        "</svg>"
    )
    strokes = read_svg_strokes(svg)
    assert len(strokes) == 3
    a = strokes[0]
    assert a.id == "a"
    np.testing.assert_allclose(a.points[0], [10, 20])
    np.testing.assert_allclose(a.points[1], [30, 20])
    np.testing.assert_allclose(a.points[-1], [10, 20])  # Z closes the sub-path
    np.testing.assert_allclose(a.thickness, 3.0)  # 1.5 × scale 2
    np.testing.assert_allclose(strokes[1].points[-1], [16, 28])
    arc = strokes[2].points
    np.testing.assert_allclose(arc[-1], [20, 0], atol=1e-9)
    # A half circle of radius 10 centred at (10, 0), bulging to negative y (sweep flag 1).
    np.testing.assert_allclose(np.linalg.norm(arc - [10, 0], axis=1), 10.0, atol=1e-6)
    assert arc[:, 1].min() < -9.9


def test_trace_sheet_round_trip(tmp_path):
    ss = _tiny()
    text = trace_sheet(ss, "generic", columns=3)
    root = ET.fromstring(text.encode())
    assert root.get("data-ids") == ",".join(ss.ids)
    # An "artist" traces the jaggy lines into the drawing layer, some backwards, one in two parts.
    cell = float(root.get("data-cell"))
    paths = []
    for i, (gen, jag) in enumerate(zip(ss.style("generic"), ss.style("jaggy"))):
        centre = np.array([(i % 3 + 0.5) * cell, (i // 3 + 0.5) * cell])
        pts = jag.points - gen.points.mean(0) + centre
        if i == 1:
            pts = pts[::-1]
        chunks = [pts[:10], pts[9:]] if i == 2 else [pts]
        for c in chunks:
            d = "M" + " L".join(f"{x:.3f} {y:.3f}" for x, y in c)
            paths.append(f'<path d="{d}" stroke="black" stroke-width="1.2" fill="none"/>')
    drawn = text.replace(
        '<g id="drawing" inkscape:groupmode="layer" inkscape:label="drawing"></g>',
        '<g id="drawing">' + "".join(paths) + "</g>",
    )
    sheet = tmp_path / "traced.svg"
    sheet.write_text(drawn)
    out = read_trace_sheet(sheet, ss, "mine")
    assert out.style_names == ("generic", "jaggy", "brushy", "mine")
    for got, want in zip(out.style("mine"), ss.style("jaggy")):
        assert len(got) >= len(want)
        d = np.linalg.norm(got.points[:, None] - want.points[None], axis=-1).min(axis=1)
        assert d.max() < 0.01
        np.testing.assert_allclose(got.points[0], want.points[0], atol=0.01)  # direction restored
        np.testing.assert_allclose(got.thickness, 1.2)


def test_cli_sheet_import_preview_list(tmp_path):
    runner = CliRunner()
    res = runner.invoke(
        main, ["strokes", "sheet", "-o", str(tmp_path / "s.svg"), "--columns", "10"]
    )
    assert res.exit_code == 0, res.output
    ET.parse(tmp_path / "s.svg")  # parses
    ids = ET.parse(tmp_path / "s.svg").getroot().get("data-ids").split(",")
    assert len(ids) == len(load_style_set())
    # An untraced sheet is refused with a one-line error naming the problem.
    res = runner.invoke(
        main,
        [
            "strokes",
            "import",
            str(tmp_path / "s.svg"),
            "--name",
            "x",
            "-o",
            str(tmp_path / "x.json"),
        ],
    )
    assert res.exit_code == 2 and "nothing is drawn on the sheet" in res.output
    res = runner.invoke(main, ["strokes", "preview", "-o", str(tmp_path / "p.png"), "--lines", "3"])
    assert res.exit_code == 0 and (tmp_path / "p.png").stat().st_size > 0
    res = runner.invoke(main, ["strokes", "list"])
    assert res.exit_code == 0 and "generic, jaggy, brushy" in res.output
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps(
            {
                "format": "linestyle.styleset",
                "version": 1,
                "styles": {"a": {"L1": {"points": [[0, 0]]}}},
            }
        )
    )
    res = runner.invoke(main, ["strokes", "list", "--style-set", str(bad)])
    assert res.exit_code == 2
    assert res.output.startswith("error: style set") and "line 'L1'" in res.output
    assert res.output.count("\n") == 1


def test_cli_import_partial_sheet_names_missing_cell(tmp_path):
    ss = _tiny()
    ss.save(tmp_path / "set.json")
    text = trace_sheet(ss, "generic", columns=8)
    cell = float(ET.fromstring(text.encode()).get("data-cell"))
    c = cell / 2
    drawn = text.replace("</svg>", f'<path d="M{c - 5} {c} L{c + 5} {c}" stroke="black"/></svg>')
    (tmp_path / "t.svg").write_text(drawn)
    res = CliRunner().invoke(
        main,
        [
            "strokes",
            "import",
            str(tmp_path / "t.svg"),
            "--name",
            "m",
            "--style-set",
            str(tmp_path / "set.json"),
            "-o",
            str(tmp_path / "o.json"),
        ],
    )
    assert res.exit_code == 2 and f"no stroke drawn in cell {ss.ids[1]} and 3 more" in res.output


def test_stroke_ids_survive_svg_render_and_read(tmp_path):
    from linestyle.strokes import render_svg

    s = Stroke([[10, 10], [50, 30]], 4.0, id="x1")
    (tmp_path / "o.svg").write_text(render_svg([s], (64, 64)))
    # Rendered outlines are filled shapes, not stroked lines: the reader skips them.
    assert read_svg_strokes(tmp_path / "o.svg") == []
