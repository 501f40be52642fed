"""``linestyle maps``: the files it writes, their contents, and the one-line refusals."""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner
from linestyle.cli import main
from linestyle.cli.maps import frame_stem
from linestyle.maps import load_maps
from linestyle.testing import stages
from PIL import Image


def _run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_maps_writes_npz_previews_sheet_and_normalisation(tmp_path):
    stage = stages.write_turntable(tmp_path / "turn.usda", frames=4)
    out = tmp_path / "maps"
    result = _run("maps", stage, "-o", out, "--frames", "1:3", "--size", "96x64", "--visibility")
    assert result.exit_code == 0, result.output
    assert "wrote 3 frame(s)" in result.output
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "contact_sheet.png",
        "maps_0001.npz",
        "maps_0002.npz",
        "maps_0003.npz",
        "normalisation.json",
        "preview_0001.png",
        "preview_0002.png",
        "preview_0003.png",
    ]
    m = load_maps(out / "maps_0002.npz")
    assert m.data.shape == (6, 64, 96) and m.data.dtype == np.float32
    assert np.isfinite(m.data).all() and m.mask.any()
    assert m.channels == ("ndotv", "depth", "dwkr", "k1_pos", "k1_neg", "q1")
    with np.load(out / "maps_0002.npz") as z:
        assert z["face_id"].shape == (64, 96) and z["motion"].shape == (64, 96, 2)
    with np.load(out / "maps_0003.npz") as z:
        assert "motion" not in z.files  # the last frame has no next frame
    norm = json.loads((out / "normalisation.json").read_text())
    assert norm["scales"] == m.normalisation.to_dict()["scales"]
    with Image.open(out / "preview_0001.png") as img:
        assert img.size == (3 * 96, 2 * 64)
    with Image.open(out / "contact_sheet.png") as img:
        assert img.size == (6 * 96, 3 * 64)

    # The stored normalisation reproduces the maps exactly.
    again = tmp_path / "again"
    result = _run(
        "-q",
        "maps",
        stage,
        "-o",
        again,
        "--frames",
        "2",
        "--size",
        "96x64",
        "--normalisation",
        out / "normalisation.json",
        "--no-preview",
        "--renderer",
        "embree",
    )
    assert result.exit_code == 0, result.output
    assert result.output == ""
    np.testing.assert_allclose(load_maps(again / "maps_0002.npz").data, m.data, atol=1e-5)
    assert not (again / "preview_0002.png").exists()


def _assert_one_line_error(result, *words):
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.output
    for w in words:
        assert w in lines[0], lines[0]


def test_missing_stage_is_refused(tmp_path):
    out = tmp_path / "out"
    result = _run("maps", tmp_path / "nope.usd", "-o", out)
    _assert_one_line_error(result, "nope.usd", "not found")
    assert not out.exists()


def test_nan_frame_is_refused_before_anything_is_written(tmp_path):
    stage = stages.write_turntable(tmp_path / "nan.usda", frames=4, with_nan_at=2)
    out = tmp_path / "out"
    result = _run("maps", stage, "-o", out, "--size", "64")
    _assert_one_line_error(result, "NaN", "frame 2")
    assert not out.exists() or not any(out.iterdir())  # no partial file, no temporary file


def test_bad_arguments_are_refused(tmp_path):
    stage = stages.write_turntable(tmp_path / "turn.usda", frames=2)
    result = _run("maps", stage, "-o", tmp_path / "o", "--frames", "7:9")
    _assert_one_line_error(result, "frame range", "7:9")
    result = _run("maps", stage, "-o", tmp_path / "o", "--size", "12x")
    assert result.exit_code == 2 and "--size" in result.stderr
    afile = tmp_path / "afile"
    afile.write_text("x")
    result = _run("maps", stage, "-o", afile)
    _assert_one_line_error(result, "not a folder")
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    result = _run("maps", stage, "-o", tmp_path / "o", "--normalisation", bad)
    _assert_one_line_error(result, "bad.json")


def test_frame_stems_sort():
    assert frame_stem(1.0) == "0001" and frame_stem(12.5) == "0012.5" and frame_stem(480) == "0480"
