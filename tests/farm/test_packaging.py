"""Installs into a DCC and a farm (issue 26 items 1-2): floors, optional pxr, runtime-only commands,
no process-wide side effects on import, the shipped files."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[2]
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
TRAIN_BLOCK = ("torch", "onnx", "onnxscript", "skimage")


def _python(code: str, *args, block=(), cwd=None):
    """Run ``code`` in a fresh interpreter where the modules in ``block`` cannot be imported (as in an
    install without them: ``sys.modules[name] = None`` makes import and find_spec fail)."""
    prelude = "import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in block)
    return subprocess.run(
        [sys.executable, "-c", prelude + code, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd or ROOT,
    )


def _floors() -> dict[str, str]:
    out = {}
    for dep in (
        PYPROJECT["project"]["dependencies"] + PYPROJECT["project"]["optional-dependencies"]["usd"]
    ):
        m = re.match(r"^([A-Za-z0-9_.-]+)(?:>=|==)([0-9.]+)", dep)
        assert m, f"{dep}: every runtime dependency needs a floor"
        out[m.group(1).lower()] = m.group(2)
    return out


def test_constraints_min_equal_the_declared_floors():
    pins = {}
    for line in (ROOT / ".ci" / "constraints-min.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, version = line.split("==")
            pins[name.strip().lower()] = version.strip()
    from packaging.version import Version

    floors = _floors()
    assert set(pins) == set(floors)
    assert {n: Version(v) for n, v in pins.items()} == {n: Version(v) for n, v in floors.items()}


def test_dependencies_are_what_the_runtime_uses():
    deps = " ".join(PYPROJECT["project"]["dependencies"]).lower()
    assert "usd-core" not in deps  # an extra: a DCC brings its own pxr
    assert "trimesh" not in deps and "pyrender" not in deps  # imported nowhere
    assert "pyopengl>=3.1.7" in deps
    assert "embreex" in deps and "platform_machine" in deps  # no aarch64 wheel
    assert _floors()["click"] == "8.2" and _floors()["onnxruntime"] == "1.18"
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert "linestyle[usd]" in extras["train"] and "linestyle[usd]" in extras["studio"]
    for name in ("trimesh", "pyrender"):
        hits = subprocess.run(
            ["grep", "-rlE", rf"^\s*(import|from) {name}\b", "sdk", "training", "export"],
            capture_output=True,
            text=True,
            cwd=ROOT,
        )
        assert hits.stdout == "", hits.stdout


def test_shipped_files():
    pkg = ROOT / "sdk" / "linestyle"
    assert (pkg / "py.typed").is_file()
    assert "Apache License" in (ROOT / "LICENSE").read_text()
    notice = (ROOT / "NOTICE.md").read_text()
    for credit in ("Cesium", "@tomkranis", "PixelMannen", "Quaternius", "CC BY 4.0"):
        assert credit in notice
    assert PYPROJECT["project"]["license-files"] == ["LICENSE", "NOTICE.md"]
    plugin = pkg / "usd_plugin"
    assert plugin.is_dir() and not plugin.is_symlink()  # a checkout without symlinks builds it


def test_build_refuses_a_missing_plugin_folder(tmp_path):
    # The build hook itself (setup() is not run): the real folder passes, a broken one fails.
    code = (
        "import sys; from pathlib import Path\n"
        "src = Path('setup.py').read_text().replace('setup(cmdclass', 'None and setup(cmdclass')\n"
        "ns = {'__file__': 'setup.py'}; exec(compile(src, 'setup.py', 'exec'), ns)\n"
        "ns['check_plugin']()\n"
        "ns['check_plugin'](Path(sys.argv[1]))\n"
    )
    broken = tmp_path / "usd_plugin"
    broken.mkdir()
    (broken / "plugInfo.json").write_text("{}")
    res = _python(code, broken)
    assert res.returncode != 0
    assert "must be a real folder" in res.stderr and "schema.usda" in res.stderr


def test_import_leaves_environment_and_logging_untouched():
    code = (
        "import json, logging, os\n"
        "def snap():\n"
        "    mgr = logging.Logger.manager.loggerDict\n"
        "    levels = {n: getattr(l, 'level', None) for n, l in mgr.items()}\n"
        "    root = logging.getLogger()\n"
        "    return dict(os.environ), levels, root.level, len(root.handlers)\n"
        "before = snap()\n"
        "import linestyle, linestyle.render, linestyle.raster\n"
        "seq = linestyle.open_stage(sys.argv[1])\n"
        "r = linestyle.raster.Rasterizer((64, 64)); r.render(seq.frame(0)); backend = r.backend\n"
        "after = snap()\n"
        "env_same = before[0] == after[0]\n"
        "changed = {n: (before[1].get(n), v) for n, v in after[1].items()\n"
        "           if n in before[1] and before[1][n] != v}\n"
        "new_levels = {n: v for n, v in after[1].items() if n not in before[1] and v}\n"
        "print(json.dumps([env_same, changed, new_levels, before[2:] == after[2:], backend]))\n"
    )
    res = _python(code, SHOT)
    assert res.returncode == 0, res.stderr
    env_same, changed, new_levels, root_same, backend = json.loads(res.stdout)
    assert env_same and changed == {} and new_levels == {} and root_same
    assert backend == "gl"  # the platform was chosen (EGL) without leaving PYOPENGL_PLATFORM set


def test_runtime_only_train_and_export_print_the_install_line_and_write_nothing(tmp_path):
    out = tmp_path / "data"
    run_train = "from linestyle_training.cli import main\nmain(sys.argv[1:])\n"
    res = _python(run_train, "dataset", SHOT, "-o", out, block=TRAIN_BLOCK)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [
        "error: linestyle-train dataset needs the training toolkit (torch, onnx, onnxscript, "
        "skimage not installed); install it with pip install 'linestyle[train]'"
    ]
    assert not out.exists() and list(tmp_path.iterdir()) == []
    res = _python(run_train, "fit", "--help", block=TRAIN_BLOCK)
    assert res.returncode == 0 and "Usage:" in res.stdout
    run_export = "from linestyle_export.cli import main\nmain(sys.argv[1:])\n"
    res = _python(run_export, tmp_path / "c.pt", "-o", tmp_path / "b", block=TRAIN_BLOCK)
    assert res.returncode == 2 and "pip install 'linestyle[train]'" in res.stderr
    assert "Traceback" not in res.stderr and list(tmp_path.iterdir()) == []
    res = _python(run_export, "--help", block=TRAIN_BLOCK)
    assert res.returncode == 0 and "Usage:" in res.stdout


def test_without_pxr_usd_commands_print_the_install_line_and_the_rest_works(tmp_path):
    run_cli = "from linestyle.cli import main\nmain(sys.argv[1:])\n"
    res = _python(run_cli, "info", SHOT, block=("pxr",))
    assert res.returncode == 2
    (line,) = res.stderr.strip().splitlines()
    assert line.startswith("error: reading a USD shot needs USD") and "linestyle[usd]" in line
    res = _python(run_cli, "render", SHOT, "-o", tmp_path / "o", block=("pxr",))
    assert res.returncode == 2 and "linestyle[usd]" in res.stderr and not (tmp_path / "o").exists()
    # import linestyle and the stage-free commands work without any pxr.
    src = tmp_path / "d.png"
    code = (
        "import numpy as np, linestyle\n"
        "from linestyle.imaging import write_drawing\n"
        "d = np.zeros((64, 64), np.float32); d[20:44, 30:33] = 1; d[30:33, 10:54] = 1\n"
        "write_drawing(sys.argv[1], d)\n"
        "assert 'pxr' not in [m for m in sys.modules if sys.modules[m] is not None]\n"
        "from linestyle.cli import main\n"
        "main(['restyle', sys.argv[1], '--to', 'brushy', '-o', sys.argv[2]])\n"
    )
    res = _python(code, src, tmp_path / "o.svg", block=("pxr",))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "o.svg").stat().st_size > 0


@pytest.mark.parametrize("prog", ["linestyle", "linestyle_training.cli", "linestyle_export.cli"])
def test_version_on_every_cli(prog):
    module = prog if prog != "linestyle" else "linestyle.cli"
    res = _python(f"from {module} import main\nmain(['--version'])\n")
    assert res.returncode == 0 and "0.1.0" in res.stdout, res.stderr


def test_make_docs_builds_the_api_reference(tmp_path):
    res = _python(
        "sys.path.insert(0, 'docs/api')\nimport build\nbuild.build(__import__('pathlib').Path(sys.argv[1]))\n",
        tmp_path,
    )
    assert res.returncode == 0, res.stderr
    index = (tmp_path / "index.md").read_text()
    assert "[`linestyle.render`](linestyle.render.md)" in index
    render_page = (tmp_path / "linestyle.render.md").read_text()
    assert "## `render(seq, model, keyframes=None" in render_page
    assert "/work/" not in "".join(p.read_text() for p in tmp_path.glob("*.md"))
    assert "docs/api/index.md" in (ROOT / "README.md").read_text()


def test_one_meaning_per_option_name_old_spellings_warn(tmp_path):
    from click.testing import CliRunner
    from linestyle.cli import main

    runner = CliRunner()
    help_maps = runner.invoke(main, ["maps", "--help"]).output
    assert "--every" in help_maps and "--step" not in help_maps  # --step means "hold" (render)
    help_restyle = runner.invoke(main, ["restyle", "--help"]).output
    assert "--style-set" in help_restyle and "--set " not in help_restyle  # --set: config fields
    args = ["maps", SHOT, "-o", tmp_path / "m", "--frames", "0:4", "--size", "32", "--no-preview"]
    res = runner.invoke(main, [str(a) for a in args] + ["--step", "2", "--json"])
    assert res.exit_code == 0, res.output
    assert "warning: --step is deprecated and will be removed; use --every" in res.stderr
    assert len(list((tmp_path / "m").glob("maps_*.npz"))) == 3  # frames 0, 2, 4
    # --json: the result alone on stdout, machine-readable
    assert json.loads(res.stdout)["frames"] == [0.0, 2.0, 4.0]
