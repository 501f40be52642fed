"""`linestyle render` with the keyframe's stroke appearance (issue 24): the default stroke style,
chunked renders equal one run byte for byte, SVG and USD curves carry taper and dashes."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"
pytestmark = pytest.mark.skipif(
    not (TINY / "manifest.json").is_file(), reason="tests/data/tiny_model missing"
)


def _cli(*args, check=True):
    env = dict(os.environ)
    env.pop("DISPLAY", None)
    out = subprocess.run(
        [sys.executable, "-m", "linestyle", "-q", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
        env=env,
    )
    if check:
        assert out.returncode == 0, out.stderr[-3000:]
    return out


def _digests(folder: Path, pattern="frame.*") -> dict[str, str]:
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.glob(pattern))
    }


@pytest.fixture(scope="module")
def dashed_keyframe(tmp_path_factory) -> Path:
    """A dashed, 2-px keyframe drawing of the shot's contours at frame 0 (64², the tiny model)."""
    import linestyle as ls
    from linestyle.imaging import write_drawing
    from linestyle.npr import extract
    from linestyle.strokes.appearance import dash_stroke
    from linestyle.strokes.pipeline import strokes_from_lines
    from linestyle.strokes.render import rasterise

    seq = ls.open_stage(SHOT)
    lines = strokes_from_lines(extract(seq, 0.0, (64, 64), lines=("contours",)), 1.5)
    dashes = sum((dash_stroke(s, 5.0, 3.0) for s in lines if s.length > 6), [])
    path = tmp_path_factory.mktemp("key") / "key0.png"
    write_drawing(path, rasterise(dashes, (64, 64)))
    return path


def test_keyframe_style_is_the_default_and_chunks_equal_one_run(tmp_path, dashed_keyframe):
    common = ["--model", TINY, "--keyframe", f"0={dashed_keyframe}", "--svg"]
    full, chunks, plain = tmp_path / "full", tmp_path / "chunks", tmp_path / "plain"
    _cli("render", SHOT, "-o", full, "--frames", "0:9", *common, "--usd-curves", full / "l.usda")
    _cli(
        "render", SHOT, "-o", chunks, "--frames", "0:4", *common, "--usd-curves", chunks / "l.usda"
    )
    res = _cli(
        "render", SHOT, "-o", chunks, "--frames", "5:9", *common,
        "--usd-curves", chunks / "l.usda", "--json",
    )  # fmt: skip
    assert json.loads(res.stdout)["replayed"] >= 5  # tracked from the keyframe's anchor
    a, b = _digests(full), _digests(chunks)
    assert len(a) == 20 and a == b  # 10 PNGs + 10 SVGs, byte for byte
    assert (full / "l.usda").read_bytes() == (chunks / "l.usda").read_bytes()
    # The keyframe's appearance was learned and stored beside its code (render's cache).
    cached = list((full / ".linestyle-cache").glob("*.appearance.json"))
    assert (
        len(cached) == 1 and json.loads(cached[0].read_text())["format"] == "linestyle.appearance"
    )
    # as-generated turns it off: the frames are the model's drawings, not redrawn strokes.
    _cli(
        "render",
        SHOT,
        "-o",
        plain,
        "--frames",
        "0:9",
        *common[:4],
        "--stroke-style",
        "as-generated",
    )
    assert _digests(plain, "*.png") != _digests(full, "*.png")


def test_svg_and_usd_carry_dashes_and_taper(tmp_path):
    import xml.etree.ElementTree as ET

    import linestyle as ls
    from linestyle.strokes.appearance import AppearanceStyler, dash_stroke, learn_appearance
    from linestyle.strokes.bspline import Stroke
    from linestyle.strokes.render import rasterise, render_svg
    from linestyle.strokes.vectorise import vectorise
    from linestyle.usd.curves import write_curves
    from pxr import Usd, UsdGeom

    size = (256, 256)
    u = np.linspace(0, 1, 100)
    lines = [np.column_stack([30 + 200 * u, y + 10 * np.sin(6 * u)]) for y in (60, 120, 180)]
    generic = rasterise([Stroke(p, 1.0) for p in lines], size)
    taper = np.minimum(1.0, np.minimum(u, 1 - u) / 0.2)
    dashed = sum((dash_stroke(Stroke(p, 3.0 * taper + 0.05), 8.0, 5.0) for p in lines), [])
    app = learn_appearance(rasterise(dashed, size), generic)
    assert app.dashed
    strokes = AppearanceStyler({0.0: app}, size).style(0.0, vectorise(generic))
    svg = render_svg(strokes, size)
    root = ET.fromstring(svg)
    paths = [e for e in root.iter() if e.tag.endswith("path")]
    assert len(paths) == len(strokes) > 3 * len(lines)  # one sub-path per dash
    assert all(".d" in p.get("data-id") for p in paths) and "stroke-dasharray" not in svg
    seq = ls.open_stage(SHOT)
    usd = write_curves(tmp_path / "l.usda", [(0.0, strokes)], size, seq.frame(0.0).camera)
    stage = Usd.Stage.Open(str(usd))
    curves = [UsdGeom.BasisCurves(p) for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)]
    n_curves = sum(len(c.GetCurveVertexCountsAttr().Get(0.0)) for c in curves)
    assert n_curves == len(strokes)  # one curve per dash
    widths = np.concatenate([np.asarray(c.GetWidthsAttr().Get(0.0)) for c in curves])
    assert widths.min() < 0.5 * widths.max()  # the taper is in the per-vertex widths
