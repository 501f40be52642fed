"""Run by ``make test-min`` against the wheel installed at the declared floors
(.ci/constraints-min.txt): the versions are the floors, and the test shot renders — frames, stroke
style, SVG, USD curves — through the installed package, not the checkout."""

from __future__ import annotations

import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"
TINY = ROOT / "tests" / "data" / "tiny_model"
CONSTRAINTS = ROOT / ".ci" / "constraints-min.txt"
pytestmark = pytest.mark.skipif(
    os.environ.get("LINESTYLE_TEST_MIN") != "1", reason="run by make test-min (the floors venv)"
)


def _pins() -> dict[str, str]:
    pins = {}
    for line in CONSTRAINTS.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, version = line.split("==")
            pins[name.strip()] = version.strip()
    return pins


def test_installed_versions_are_the_floors():
    for name, version in _pins().items():
        assert metadata.version(name) == version, name


def test_the_installed_package_is_used():
    import linestyle

    assert ROOT / "sdk" not in Path(linestyle.__file__).parents
    assert (Path(linestyle.__file__).parent / "usd_plugin" / "plugInfo.json").is_file()
    assert (Path(linestyle.__file__).parent / "py.typed").is_file()


def test_renders_the_test_shot_at_the_floors(tmp_path):
    out = tmp_path / "frames"
    args = [sys.executable, "-m", "linestyle", "render", str(SHOT), "-o", str(out)]
    args += ["--model", str(TINY), "--frames", "0:2", "--stroke-style", "brushy", "--svg"]
    args += ["--usd-curves", str(tmp_path / "lines.usda")]
    res = subprocess.run(args, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert len(list(out.glob("frame.*.png"))) == 3 and len(list(out.glob("frame.*.svg"))) == 3
    assert (tmp_path / "lines.usda").stat().st_size > 0
    from pxr import Usd

    stage = Usd.Stage.Open(str(tmp_path / "lines.usda"))
    assert stage.GetPrimAtPath("/LineStyle/Strokes").IsValid()
    info = subprocess.run(
        [sys.executable, "-m", "linestyle", "info", str(SHOT)], capture_output=True, text=True
    )
    assert info.returncode == 0 and "frames" in info.stdout
