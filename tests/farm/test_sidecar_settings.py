"""The sidecar is the shot's settings (issue 26 item 4): render, embed and studio read model, size and
stroke style from it, with flag > sidecar > default; a sidecar naming a missing model exits 2."""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"
pytestmark = pytest.mark.skipif(
    not (TINY / "manifest.json").is_file(), reason="tests/data/tiny_model missing"
)


def _cli(*args, check=True):
    res = subprocess.run(
        [sys.executable, "-m", "linestyle", "-q", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    if check:
        assert res.returncode == 0, res.stderr[-3000:]
    return res


def _digests(folder: Path) -> dict[str, str]:
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.glob("frame.*"))
    }


@pytest.fixture()
def shot_with_sidecar(tmp_path):
    import linestyle as ls
    from linestyle.keyframes import Keyframes
    from linestyle.render import preset_code
    from linestyle.usd import save_keyframes

    shot = tmp_path / "shot" / SHOT.name
    shot.parent.mkdir()
    shutil.copy(SHOT, shot)
    model = ls.load_model(TINY)
    keys = Keyframes({0.0: preset_code(model)})  # what render uses without keyframes

    def write(model_path):
        save_keyframes(shot, keys, model=model_path, size=(64, 64), stroke_style="brushy")
        return shot

    return write


def test_sidecar_settings_render_as_the_explicit_flags(tmp_path, shot_with_sidecar):
    shot = shot_with_sidecar(TINY)
    from_sidecar, from_flags = tmp_path / "sidecar", tmp_path / "flags"
    _cli("render", shot, "-o", from_sidecar, "--frames", "0:2", "--svg")
    _cli(
        "render",
        SHOT,
        "-o",
        from_flags,
        "--frames",
        "0:2",
        "--svg",
        "--model",
        TINY,
        "--size",
        "64",
        "--stroke-style",
        "brushy",
    )
    a, b = _digests(from_sidecar), _digests(from_flags)
    assert len(a) == 6 and a == b  # 3 PNGs + 3 SVGs (the stroke style ran), byte for byte
    import json

    settings = json.loads((from_sidecar / "linestyle-render.json").read_text())["settings"]
    assert settings["stroke_style"] == "brushy" and settings["size"] == [64, 64]
    # flag > sidecar: an explicit --stroke-style wins over the sidecar's.
    _cli("render", shot, "-o", tmp_path / "j", "--frames", "0:0", "--stroke-style", "jaggy")
    settings = json.loads((tmp_path / "j" / "linestyle-render.json").read_text())["settings"]
    assert settings["stroke_style"] == "jaggy"


def test_sidecar_naming_a_missing_model_exits_2(tmp_path, shot_with_sidecar):
    shot = shot_with_sidecar(tmp_path / "gone" / "bundle")
    for args in (
        ["render", shot, "-o", tmp_path / "o", "--frames", "0:1"],
        [
            "embed",
            shot,
            "--frame",
            "0",
            "--drawing",
            ROOT / "examples" / "keyframes" / "cesiumman_walk_skel_7.png",
            "-o",
            tmp_path / "z.npy",
        ],
    ):
        res = _cli(*args, check=False)
        assert res.returncode == 2, res.stderr
        (line,) = res.stderr.strip().splitlines()
        assert "lineStyle:model" in line and "gone" in line and "--model" in line
    assert not (tmp_path / "o").exists() and not (tmp_path / "z.npy").exists()
    # --model overrides the stale sidecar setting.
    _cli("render", shot, "-o", tmp_path / "o", "--frames", "0:0", "--model", TINY)
