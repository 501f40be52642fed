"""Farm determinism of ``linestyle render`` (issue 26 item 3): chunks equal one run with stroke
styles, SVGs and USD curves; DISPLAY does not change the frames; the settings manifest refuses a
``--resume`` with changed settings; GL and embree agree on the maps; farm-log progress lines."""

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


def _cli(*args, env=None, check=True, quiet=True):
    full_env = dict(os.environ)
    full_env.pop("DISPLAY", None)
    full_env.update(env or {})
    out = subprocess.run(
        [sys.executable, "-m", "linestyle", *(["-q"] if quiet else []), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        env=full_env,
    )
    if check:
        assert out.returncode == 0, out.stderr[-3000:]
    return out


def _digests(folder: Path, pattern="frame.*") -> dict[str, str]:
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.glob(pattern))
    }


def test_chunks_equal_one_run_with_stroke_style_svg_and_usd_curves(tmp_path):
    common = ["--model", TINY, "--stroke-style", "brushy", "--svg"]
    full, chunks = tmp_path / "full", tmp_path / "chunks"
    _cli("render", SHOT, "-o", full, "--frames", "1:24", *common, "--usd-curves", full / "l.usda")
    _cli(
        "render", SHOT, "-o", chunks, "--frames", "1:12", *common, "--usd-curves", chunks / "l.usda"
    )
    res = _cli(
        "render",
        SHOT,
        "-o",
        chunks,
        "--frames",
        "13:24",
        *common,
        "--usd-curves",
        chunks / "l.usda",
        "--json",
    )
    # The second chunk replayed the frames from its tracking segment's anchor (frame 0).
    assert json.loads(res.stdout)["replayed"] == 13
    a, b = _digests(full), _digests(chunks)
    assert len(a) == 48 and a == b  # 24 PNGs + 24 SVGs, byte for byte
    assert (full / "l.usda").read_bytes() == (chunks / "l.usda").read_bytes()
    # Stroke ids are unique within a frame and carried across the chunk boundary.
    import xml.etree.ElementTree as ET

    def ids(t):
        root = ET.parse(full / f"frame.{t:04d}.svg").getroot()
        return {e.get("data-id") for e in root.iter() if e.get("data-id")}

    assert ids(12) & ids(13)


def test_display_does_not_change_the_frames_and_backend_is_recorded(tmp_path):
    headless, display = tmp_path / "headless", tmp_path / "display"
    _cli("render", SHOT, "-o", headless, "--model", TINY, "--frames", "0:3")
    _cli("render", SHOT, "-o", display, "--model", TINY, "--frames", "0:3", env={"DISPLAY": ":99"})
    assert _digests(headless) == _digests(display) and len(_digests(headless)) == 4
    for folder in (headless, display):
        manifest = json.loads((folder / "linestyle-render.json").read_text())
        assert manifest["settings"]["renderer"] == "gl"


@pytest.mark.parametrize(
    "changed, name",
    [(["--style", "canny1"], "keyframes"), (["--step", "2"], "step")],
)
def test_resume_with_a_changed_setting_is_refused_naming_it(tmp_path, changed, name):
    out = tmp_path / "o"
    _cli("render", SHOT, "-o", out, "--model", TINY, "--frames", "0:1", "--style", "canny0")
    before = _digests(out)
    style = [] if "--style" in changed else ["--style", "canny0"]
    args = ["--model", TINY, "--frames", "0:3", *style, *changed, "--resume"]
    res = _cli("render", SHOT, "-o", out, *args, check=False)
    assert res.returncode == 2
    lines = [x for x in res.stderr.splitlines() if x.startswith("error:")]
    assert len(lines) == 1 and f"changed setting: {name}" in lines[0], res.stderr
    assert _digests(out) == before  # nothing written
    # The same settings resume.
    _cli(
        "render",
        SHOT,
        "-o",
        out,
        "--model",
        TINY,
        "--frames",
        "0:3",
        "--style",
        "canny0",
        "--resume",
    )
    assert len(_digests(out)) == 4


def test_farm_log_progress_lines_on_stderr_results_on_stdout(tmp_path):
    res = _cli(
        "render", SHOT, "-o", tmp_path / "o", "--model", TINY, "--frames", "0:2", quiet=False
    )
    assert [x for x in res.stderr.splitlines() if x.startswith("rendering:")] == [
        "rendering: 1/3",
        "rendering: 2/3",
        "rendering: 3/3",
    ]
    assert res.stdout.startswith("wrote 3 frames to")


def test_gl_and_embree_agree_on_the_maps():
    import linestyle as ls

    for shot in ("spot_turntable.usdc", "robot_dance_skel.usdc"):
        seq = ls.open_stage(ROOT / "examples" / "shots" / shot)
        for t in seq.time_codes[:: max(len(seq) // 3, 1)][:3]:
            a = ls.geometry_maps(seq, t, size=(256, 256), renderer="gl")
            b = ls.geometry_maps(seq, t, size=(256, 256), renderer="embree")
            same = (np.abs(a.data - b.data) <= 1e-3).all(axis=0) & (a.mask == b.mask)
            assert same.mean() >= 0.999, (shot, t, same.mean())
