"""``render --resume`` trusts nothing it did not finish; input checks that a corpus case cannot
show on its own (the one-line warning of an inverted sheet, lazy time codes, USD's reason)."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from click.testing import CliRunner
from corpus import TINY, lines_image, png_bytes, stage_text
from linestyle.cli import main


def test_resume_rerenders_damaged_frames_and_removes_temp_files(tmp_path):
    shot = tmp_path / "shot.usda"
    shot.write_text(stage_text())
    out = tmp_path / "out"
    args = ["render", str(shot), "-o", str(out), "--model", str(TINY)]
    assert CliRunner().invoke(main, args).exit_code == 0
    frames = sorted(out.glob("frame.*.png"))
    assert len(frames) == 4
    good = {p.name: p.read_bytes() for p in frames}
    frames[1].write_bytes(b"")  # a 0-byte frame (killed before the write began)
    frames[2].write_bytes(good[frames[2].name][:100])  # a truncated frame
    stale = out / f".{frames[3].name}.abc123.tmp"  # an interrupted atomic write
    stale.write_bytes(b"half")
    kept = frames[0].stat().st_mtime_ns
    result = CliRunner().invoke(main, args + ["--resume"])
    assert result.exit_code == 0, result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.startswith("resume:")]
    assert len(lines) == 1, result.stderr
    line = lines[0]
    assert "2 of 4 frames already written" in line
    assert "re-rendering 2 unreadable or truncated" in line and frames[1].name in line
    assert "removed 1 stale temporary file" in line
    assert not stale.exists()
    for p in frames:
        assert p.read_bytes() == good[p.name], p.name  # re-rendered to the same bytes
    assert frames[0].stat().st_mtime_ns == kept  # the intact frame was not rewritten


def test_inverted_sheet_is_flipped_with_one_warning(tmp_path, caplog):
    from linestyle.imaging import read_drawing

    normal, inverted = tmp_path / "n.png", tmp_path / "i.png"
    normal.write_bytes(png_bytes(lines_image(64)))
    inverted.write_bytes(png_bytes(lines_image(64, ink=255, paper=0)))
    with caplog.at_level(logging.WARNING):
        a = read_drawing(normal)
        assert not caplog.records
        b = read_drawing(inverted)
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "\n" not in warnings[0].getMessage()
    assert "i.png" in warnings[0].getMessage() and "inverted" in warnings[0].getMessage()
    assert np.allclose(a, b)


def test_sixteen_bit_grey_reads_by_value(tmp_path):
    from linestyle.imaging import read_drawing
    from PIL import Image

    arr = np.full((16, 16), 65535, np.uint16)
    arr[8, :] = 0  # black
    arr[4, :] = 32768  # mid grey: clipped to white by convert("L")
    path = tmp_path / "g16.png"
    Image.fromarray(arr).save(path)
    ink = read_drawing(path)
    assert ink[8].min() > 0.99 and abs(float(ink[4].mean()) - 0.5) < 0.01 and ink[0].max() < 0.01


def test_time_codes_are_lazy_and_capped(tmp_path):
    import linestyle as ls
    from linestyle.errors import StageError
    from linestyle.stage import MAX_TIME_CODES, TimeCodes

    path = tmp_path / "long.usda"
    path.write_text(stage_text(f"startTimeCode = 1\n    endTimeCode = {MAX_TIME_CODES}"))
    seq = ls.open_stage(path)
    assert isinstance(seq.time_codes, TimeCodes) and len(seq) == MAX_TIME_CODES
    assert seq.check_time(500_000) == 500_000.0
    assert seq.select("10:12") == [10.0, 11.0, 12.0]
    assert seq.time_codes[-1] == float(MAX_TIME_CODES) and 7.0 in seq.time_codes
    path.write_text(stage_text(f"startTimeCode = 0\n    endTimeCode = {MAX_TIME_CODES}"))
    with pytest.raises(StageError, match="over the"):
        ls.open_stage(path)


def test_range_inferred_from_transform_samples(tmp_path):
    import linestyle as ls

    text = stage_text("framesPerSecond = 24").replace(
        'uniform token subdivisionScheme = "none"',
        'uniform token subdivisionScheme = "none"\n'
        "        double3 xformOp:translate.timeSamples = {2: (0, 0, 0), 9: (1, 0, 0)}\n"
        '        uniform token[] xformOpOrder = ["xformOp:translate"]',
    )
    path = tmp_path / "xf.usda"
    path.write_text(text)
    seq = ls.open_stage(path)
    assert list(seq.time_codes) == [float(t) for t in range(2, 10)]


def test_usd_reason_drops_the_cpp_location(tmp_path):
    import linestyle as ls
    from linestyle.errors import StageError

    path = tmp_path / "broken.usdc"
    path.write_bytes(b"PXR-USDC" + b"\0" * 40)
    with pytest.raises(StageError) as exc:
        ls.open_stage(path)
    message = str(exc.value)
    assert "Error in '" not in message and " at line " not in message and ".cpp" not in message
    assert "File too small" in message and str(path) in message


def test_negative_focal_length_is_refused_not_rotated(tmp_path):
    import linestyle as ls
    from linestyle.errors import StageError

    path = tmp_path / "neg.usda"
    path.write_text(stage_text(focal="-50"))
    seq = ls.open_stage(path)  # opening works (info, time range); drawing a frame refuses
    with pytest.raises(StageError, match=r"camera /Root/Camera at frame 0: focalLength is -50"):
        seq.frame(0)


def test_studio_upload_bomb_is_413_not_500(tmp_path):
    pytest.importorskip("starlette")
    from corpus import png_header_only
    from linestyle.studio.security import SecurityConfig, StudioHTTPError, decode_image

    with pytest.raises(StudioHTTPError) as exc:
        decode_image(png_header_only(100_000, 100_000), SecurityConfig(token="t", port=1))
    assert exc.value.status == 413
