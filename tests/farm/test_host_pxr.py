"""A host that brings its own pxr (issue 26 acceptance): the wheel installs next to a pxr with no pip
metadata (usd-core's ``pxr/`` and its libraries on a ``.pth`` path, as a DCC's Python has it) without
pulling usd-core, ``pip check`` stays clean, ``pxr.__file__`` is unchanged, and ``linestyle render``
works. Slow: it builds the wheel and installs the runtime into a fresh venv from the package index."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"
TINY = ROOT / "tests" / "data" / "tiny_model"
pytestmark = pytest.mark.slow


def _run(cmd, **kw):
    res = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=1200, **kw)
    assert res.returncode == 0, (cmd, res.stdout[-2000:], res.stderr[-3000:])
    return res


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", out, ROOT])
    (found,) = out.glob("linestyle-*.whl")
    return found


def test_wheel_installs_beside_a_metadata_less_pxr_and_renders(tmp_path, wheel):
    import pxr

    pytest.importorskip("pxr")
    site = Path(pxr.__file__).resolve().parents[1]
    host = tmp_path / "host-usd"  # what a DCC ships: the package and its libraries, no dist-info
    host.mkdir()
    for name in ("pxr", "usd_core.libs"):
        if (site / name).exists():
            (host / name).symlink_to(site / name)
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    purelib = _run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"])
    Path(purelib.stdout.strip(), "host-usd.pth").write_text(str(host) + "\n")
    where = "import pxr, os; print(os.path.realpath(pxr.__file__))"
    before = _run([py, "-c", where]).stdout.strip()

    report = tmp_path / "report.json"
    _run([py, "-m", "pip", "install", "-q", "--dry-run", "--report", report, wheel])
    planned = [
        item["metadata"]["name"].lower() for item in json.loads(report.read_text())["install"]
    ]
    assert "linestyle" in planned and "usd-core" not in planned, planned

    _run([py, "-m", "pip", "install", "-q", wheel])
    check = subprocess.run([py, "-m", "pip", "check"], capture_output=True, text=True)
    assert check.returncode == 0, check.stdout + check.stderr
    assert _run([py, "-c", where]).stdout.strip() == before
    out = tmp_path / "frames"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    _run(
        [
            py,
            "-m",
            "linestyle",
            "-q",
            "render",
            SHOT,
            "-o",
            out,
            "--model",
            TINY,
            "--frames",
            "0:1",
        ],
        cwd=tmp_path,
        env=env,
    )
    assert len(list(out.glob("frame.*.png"))) == 2
    assert _run([py, "-c", where], env=env).stdout.strip() == before
