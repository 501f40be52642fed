"""``linestyle npr``: PNG + SVG per frame, levels, and one-line errors with exit status 2."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from click.testing import CliRunner
from linestyle.cli import main
from linestyle.imaging import read_drawing
from linestyle.testing import stages


@pytest.fixture(scope="module")
def turntable(tmp_path_factory):
    return stages.write_turntable(tmp_path_factory.mktemp("npr") / "cube.usda", frames=4)


def _run(*args):
    return CliRunner().invoke(main, ["npr", *map(str, args)], catch_exceptions=False)


def test_writes_png_and_svg_per_frame(turntable, tmp_path):
    out = tmp_path / "out"
    result = _run(
        turntable,
        "-o",
        out,
        "--frames",
        "1:2",
        "--svg",
        "--size",
        "96x64",
        "--lines",
        "contours,creases",
        "--level",
        "creases=1",
    )
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == [
        "npr_0001.png",
        "npr_0001.svg",
        "npr_0002.png",
        "npr_0002.svg",
    ]
    ink = read_drawing(out / "npr_0001.png")
    assert ink.shape == (64, 96) and ink.max() > 0.9 and ink.mean() < 0.2
    root = ET.fromstring((out / "npr_0001.svg").read_text())
    groups = [g.get("id") for g in root.iter("{http://www.w3.org/2000/svg}g") if g.get("id")]
    assert set(groups) <= {"contours", "boundaries", "creases"} and "creases" in groups


def test_same_frame_is_deterministic(turntable, tmp_path):
    for name in ("a", "b"):
        assert (
            _run(turntable, "-o", tmp_path / name, "--frames", "1", "--size", "64").exit_code == 0
        )
    a = read_drawing(tmp_path / "a" / "npr_0001.png")
    b = read_drawing(tmp_path / "b" / "npr_0001.png")
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--lines", "contours,edges"), "unknown line family 'edges'"),
        (("--level", "ridges=5"), "unknown level '5' for ridges"),
        (("--level", "ridges"), "is not FAMILY=LEVEL"),
        (("--level", "sparkles=1"), "unknown line family 'sparkles'"),
        (("--lines", "contours", "--level", "ridges=1"), "ridges is not in --lines"),
        (("--frames", "100:200"), "holds no frame of the shot"),
    ],
)
def test_user_errors_are_one_line_with_status_2(turntable, tmp_path, args, message):
    result = CliRunner().invoke(main, ["npr", str(turntable), "-o", str(tmp_path / "o"), *args])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]


def test_frame_with_nothing_visible_gives_empty_drawing_and_log(tmp_path):
    from pxr import Gf

    path = tmp_path / "away.usda"
    stage = stages._new_stage(path, end=1)
    pts, counts, idx = stages._cube()
    stages._define_mesh(stage, "/Root/Cube", pts, counts, idx)
    cam = stages._add_camera(stage)
    turn = cam.AddRotateYOp()  # look away from the cube at frame 0 (it is seen at frame 1)
    turn.Set(180.0, 0)
    turn.Set(0.0, 1)
    _ = Gf
    stage.GetRootLayer().Save()
    out = tmp_path / "out"
    result = _run(path, "-o", out, "--frames", "0", "--size", "48")
    assert result.exit_code == 0, result.output
    ink = read_drawing(out / "npr_0000.png")
    assert ink.shape == (48, 48) and not ink.any()
    assert "frame 0: no visible line; writing an empty drawing" in result.output
