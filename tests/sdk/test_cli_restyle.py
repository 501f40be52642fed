"""``linestyle restyle`` and the stroke options of ``linestyle render``."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from click.testing import CliRunner
from linestyle.cli import main
from linestyle.imaging import read_drawing, write_drawing
from linestyle.npr.draw import stamp

SIZE = (128, 128)


def drawing(shift=0.0):
    t = np.linspace(0, 1, 40)
    lines = [
        np.column_stack([20 + 80 * t + shift, 30 + 10 * np.sin(6 * t)]),
        np.column_stack([64 + 30 * np.cos(5 * t) + shift, 80 + 30 * np.sin(5 * t)]),
    ]
    a = np.concatenate([p[:-1] for p in lines])
    b = np.concatenate([p[1:] for p in lines])
    return stamp(a, b, SIZE, 2.0).render()


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def one_line_error(res, *words):
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.startswith("error:")]
    assert len(lines) == 1, res.output
    for w in words:
        assert w in lines[0]


def test_restyle_png_to_svg_and_png(tmp_path):
    src = write_drawing(tmp_path / "in.png", drawing())
    res = run("restyle", src, "--to", "brushy", "-o", tmp_path / "out.svg")
    assert res.exit_code == 0, res.output
    root = ET.parse(tmp_path / "out.svg").getroot()
    paths = [el for el in root.iter() if el.tag.endswith("path")]
    assert len(paths) == 2
    res = run("restyle", src, "--to", "jaggy", "-k", "3", "-o", tmp_path / "out.png")
    assert res.exit_code == 0, res.output
    ink = read_drawing(tmp_path / "out.png")
    assert ink.shape == (SIZE[1], SIZE[0]) and ink.sum() > 50


def test_restyle_svg_input(tmp_path):
    from linestyle.strokes import Stroke
    from linestyle.strokes.svgio import read_svg_strokes

    svg = tmp_path / "lines.svg"
    svg.write_text(
        '<svg xmlns="http://www.w3.org/2000/svg" width="128" height="128" viewBox="0 0 128 128">'
        '<path d="M 10 20 C 40 0, 80 60, 110 30" stroke="black" stroke-width="2" fill="none"/>'
        '<polyline points="20,100 60,90 100,110" stroke="black" stroke-width="1.5" fill="none"/>'
        "</svg>"
    )
    assert all(isinstance(s, Stroke) for s in read_svg_strokes(svg))
    res = run("restyle", svg, "--to", "brushy", "--mode", "nearest", "-o", tmp_path / "o.png")
    assert res.exit_code == 0, res.output
    assert read_drawing(tmp_path / "o.png").shape == (128, 128)


def test_restyle_frames_folder(tmp_path):
    frames = tmp_path / "frames"
    for i in range(3):
        write_drawing(frames / f"frame.{i:04d}.png", drawing(shift=0.7 * i))
    out = tmp_path / "out"
    res = run("restyle", frames, "--to", "jaggy", "-o", out, "--preview", tmp_path / "p.gif")
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in out.iterdir())
    assert names == [f"frame.{i:04d}.{e}" for i in range(3) for e in ("png", "svg")]
    # Stroke identities (the SVG path ids) persist over the frames.
    ids = [
        sorted(
            el.get("data-id")
            for el in ET.parse(out / f"frame.{i:04d}.svg").getroot().iter()
            if el.tag.endswith("path")
        )
        for i in range(3)
    ]
    assert ids[0] == ids[1] == ids[2] and len(ids[0]) == 2
    assert (tmp_path / "p.gif").stat().st_size > 0


def test_restyle_errors_are_one_line(tmp_path):
    empty = write_drawing(tmp_path / "empty.png", np.zeros((64, 64), np.float32))
    one_line_error(run("restyle", empty, "--to", "brushy", "-o", tmp_path / "o.svg"), "no ink")
    src = write_drawing(tmp_path / "in.png", drawing())
    one_line_error(
        run("restyle", src, "--to", "nope", "-o", tmp_path / "o.svg"), "unknown style 'nope'"
    )
    one_line_error(
        run("restyle", src, "--to", "brushy", "--from", "wobbly", "-o", tmp_path / "o.svg"),
        "wobbly",
    )
    (tmp_path / "none").mkdir()
    one_line_error(
        run("restyle", tmp_path / "none", "--to", "brushy", "-o", tmp_path / "o"),
        "no frame images",
    )
    one_line_error(run("restyle", src, "--to", "brushy", "-o", tmp_path / "o.jpg"), ".svg or .png")
    one_line_error(
        run("restyle", tmp_path / "missing.png", "--to", "brushy", "-o", tmp_path / "o.svg"),
        "not found",
    )


class FakeModel:
    size = SIZE
    presets = {"plain": np.zeros(4, np.float32)}
    default_preset = "plain"
    manifest = {"files": {"fake": "0"}}
    path = "fake-model"


@pytest.fixture()
def fake_render(monkeypatch, shots):
    """`linestyle render` without a trained bundle: NPR contours stand in for generated frames."""
    import importlib

    from linestyle.npr import draw, extract

    model_module = importlib.import_module("linestyle.model")
    render_module = importlib.import_module("linestyle.render")  # the attribute is the function

    def render(seq, model, keys, size, times, **kwargs):
        for t in times:
            yield t, draw(extract(seq, t, size, lines=("contours",)))

    monkeypatch.setattr(model_module, "load_model", lambda *a, **k: FakeModel())
    monkeypatch.setattr(render_module, "render", render)
    return shots / "spot_turntable.usdc"


def test_render_stroke_style_svg_and_usd_curves(tmp_path, fake_render):
    from pxr import Usd, UsdGeom

    out = tmp_path / "frames"
    usd = tmp_path / "lines.usda"
    res = run(
        "render",
        fake_render,
        "-o",
        out,
        "--frames",
        "0:2",
        "--stroke-style",
        "brushy",
        "--svg",
        "--usd-curves",
        usd,
    )
    assert res.exit_code == 0, res.output
    pngs = sorted(p.name for p in out.glob("*.png"))
    svgs = sorted(p.name for p in out.glob("*.svg"))
    assert len(pngs) == len(svgs) == 3
    stage = Usd.Stage.Open(str(usd))
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/LineStyle/Strokes"))
    assert curves.GetPointsAttr().GetTimeSamples() == [0.0, 1.0, 2.0]
    for t in (0.0, 1.0, 2.0):
        assert (np.array(curves.GetWidthsAttr().Get(t)) > 0).all()
    # The written frames are the restyled strokes, not the generated drawings.
    import linestyle as ls
    from linestyle.npr import draw, extract

    seq = ls.open_stage(fake_render)
    generated = draw(extract(seq, 0.0, SIZE, lines=("contours",)))
    written = read_drawing(out / pngs[0])
    assert np.abs(written - generated).mean() > 0.005


def test_render_unknown_stroke_style_is_one_line(tmp_path, fake_render):
    res = run(
        "render", fake_render, "-o", tmp_path / "f", "--frames", "0:1", "--stroke-style", "nope"
    )
    one_line_error(res, "unknown style 'nope'")


def test_restyle_frames_with_the_shot_motion(tmp_path, shots):
    import linestyle as ls
    from linestyle.npr import draw, extract

    seq = ls.open_stage(shots / "spot_turntable.usdc")
    frames = tmp_path / "frames"
    for t in seq.time_codes[:3]:
        write_drawing(frames / f"frame.{int(t):04d}.png", draw(extract(seq, t, SIZE)))
    out = tmp_path / "out"
    stage = shots / "spot_turntable.usdc"
    res = run("restyle", frames, "--to", "brushy", "-o", out, "--stage", stage, "--format", "svg")
    assert res.exit_code == 0, res.output
    assert sorted(p.suffix for p in out.iterdir()) == [".svg"] * 3
    (frames / "frame.0999.png").write_bytes((frames / "frame.0000.png").read_bytes())
    one_line_error(run("restyle", frames, "--to", "brushy", "-o", out, "--stage", stage), "999")
