"""The wheel in Blender's Python (issue 26 acceptance, slow): ``bpy`` from PyPI on Python 3.13, whose
USD (``pxr``, no pip metadata) lives inside the bpy package. Installing linestyle pulls no usd-core,
leaves ``pip check`` as clean as it was and Blender's ``pxr`` where it was, and renders a shot that
Blender itself exported (``bpy.ops.wm.usd_export``), in the same process as bpy.

The Python with bpy: ``$LINESTYLE_BPY_PYTHON``, else ``/work/bpy313/bin/python``, else
``python3.13`` on PATH; skipped when none can ``import bpy``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"
pytestmark = pytest.mark.slow
SKIP = (
    "pip",
    "setuptools",
    "pkg_resources",
    "_distutils_hack",
    "__pycache__",
    "distutils-precedence",
)
# A dev tool someone installed beside bpy is not Blender: its pins would confuse pip check.
NOT_BLENDER = ("pyrender", "trimesh", "OpenGL", "pyopengl", "PyOpenGL", "pyglet", "linestyle")

EXPORT = """
import sys
import bpy
bpy.ops.wm.read_factory_settings(use_empty=False)
scene = bpy.context.scene
scene.frame_start, scene.frame_end = 1, 4
cube = bpy.data.objects["Cube"]
for f, angle in ((1, 0.0), (4, 1.2)):
    cube.rotation_euler[2] = angle
    cube.keyframe_insert("rotation_euler", frame=f)
bpy.ops.mesh.primitive_monkey_add(location=(0, 0, 2.2))
bpy.ops.wm.usd_export(filepath=sys.argv[1], export_animation=True)
"""

RENDER = """
import os, sys
import bpy  # Blender first, as in the application
import pxr
before = os.path.realpath(pxr.__file__)
import linestyle
from linestyle.cli import main
try:
    main(["-q", "render", sys.argv[1], "-o", sys.argv[2], "--model", sys.argv[3]])
except SystemExit as exc:
    assert not exc.code, exc.code
print(before)
print(os.path.realpath(sys.modules["pxr"].__file__))
print(linestyle.__file__)
"""


def _bpy_python() -> str | None:
    for candidate in (
        os.environ.get("LINESTYLE_BPY_PYTHON"),
        "/work/bpy313/bin/python",
        shutil.which("python3.13"),
    ):
        if candidate and Path(candidate).exists():
            ok = subprocess.run([candidate, "-c", "import bpy"], capture_output=True, timeout=300)
            if ok.returncode == 0:
                return candidate
    return None


def _run(cmd, **kw):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run(
        [str(c) for c in cmd], capture_output=True, text=True, timeout=1200, env=env, **kw
    )
    assert res.returncode == 0, (cmd, res.stdout[-2000:], res.stderr[-3000:])
    return res


def test_wheel_in_blenders_python_keeps_blenders_pxr_and_renders_its_export(tmp_path):
    bpy_python = _bpy_python()
    if bpy_python is None:
        pytest.skip("no Python 3.13 with bpy (set LINESTYLE_BPY_PYTHON)")
    info = json.loads(
        _run(
            [
                bpy_python,
                "-c",
                "import json, sys, sysconfig, bpy; print(json.dumps([sys._base_executable, "
                "sysconfig.get_paths()['purelib'], bpy.utils.resource_path('LOCAL')]))",
            ]
        )
        .stdout.strip()
        .splitlines()[-1]
    )
    base, purelib, local = info
    blender_site = next(Path(local, "python", "lib").glob("python3.*/site-packages"))
    assert (blender_site / "pxr").is_dir() and not list(blender_site.glob("usd_core*"))
    # Blender's Python: bpy and what it depends on, and Blender's own site-packages with its pxr.
    host = tmp_path / "blender-site"
    host.mkdir()
    for entry in Path(purelib).iterdir():
        if not entry.name.startswith(SKIP) and not entry.name.startswith(NOT_BLENDER):
            (host / entry.name).symlink_to(entry)
    env_dir = tmp_path / "blender-python"
    _run([base, "-m", "venv", env_dir])
    py = env_dir / "bin" / "python"
    site = _run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"])
    Path(site.stdout.strip(), "blender.pth").write_text(f"{host}\n{blender_site}\n")
    check_before = subprocess.run([py, "-m", "pip", "check"], capture_output=True, text=True)

    wheel_dir = tmp_path / "wheel"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", wheel_dir, ROOT])
    (wheel,) = wheel_dir.glob("linestyle-*.whl")
    report = tmp_path / "report.json"
    _run([py, "-m", "pip", "install", "-q", "--dry-run", "--report", report, wheel])
    planned = [i["metadata"]["name"].lower() for i in json.loads(report.read_text())["install"]]
    assert "linestyle" in planned and "usd-core" not in planned, planned
    _run([py, "-m", "pip", "install", "-q", wheel])
    check_after = subprocess.run([py, "-m", "pip", "check"], capture_output=True, text=True)
    assert check_after.returncode == 0 or check_after.stdout == check_before.stdout
    assert check_after.returncode == check_before.returncode, check_after.stdout

    shot = tmp_path / "blender_export.usdc"
    _run([py, "-c", EXPORT, shot], cwd=tmp_path)
    out = tmp_path / "frames"
    before, after, package = (
        _run([py, "-c", RENDER, shot, out, TINY], cwd=tmp_path).stdout.strip().splitlines()[-3:]
    )
    assert before == after and Path(after).is_relative_to(blender_site)
    assert Path(package).is_relative_to(env_dir)  # the installed wheel, not the checkout
    frames = sorted(out.glob("frame.*.png"))
    assert [p.name for p in frames] == [f"frame.{t:04d}.png" for t in range(1, 5)]
    from linestyle.imaging import read_drawing

    assert all(read_drawing(p).sum() > 5 for p in frames)  # ink on every frame
