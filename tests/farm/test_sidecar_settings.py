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


# -- the studio --------------------------------------------------------------------------------
def _studio(shot, tmp_path, model=None, **kw):
    pytest.importorskip("starlette")
    from linestyle.studio.app import create_app

    return create_app(shot, model, tmp_path / "studio-out", token="t", warm=False, **kw)


def _shot_api(app) -> dict:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from starlette.testclient import TestClient

    with TestClient(app, base_url="http://127.0.0.1") as client:
        r = client.get("/api/shot", headers={"X-LineStyle-Token": "t"})
        assert r.status_code == 200, r.text
        frame = client.get("/api/frame/0/drawing.png", headers={"X-LineStyle-Token": "t"})
        assert frame.status_code == 200, frame.text
    import io

    from PIL import Image

    return {**r.json(), "drawing_size": Image.open(io.BytesIO(frame.content)).size}


@pytest.fixture()
def studio_shot(tmp_path):
    """A copy of the shot whose sidecar names every setting the studio reads."""
    import linestyle as ls
    from linestyle.keyframes import Keyframes
    from linestyle.render import preset_code
    from linestyle.usd import save_keyframes

    shot = tmp_path / "shot" / SHOT.name
    shot.parent.mkdir()
    shutil.copy(SHOT, shot)
    code = preset_code(ls.load_model(TINY))
    keys = Keyframes({0.0: code, 10.0: code}, extrapolate="linear", ease=True)

    def write(model_path=TINY):
        save_keyframes(shot, keys, model=model_path, size=(48, 32), stroke_style="brushy")
        return shot

    return write


def test_studio_reads_the_shots_settings_from_the_sidecar(tmp_path, studio_shot):
    shot = studio_shot()
    app = _studio(shot, tmp_path)  # no model, size or stroke style given: all from the sidecar
    try:
        s = app.state.session
        assert Path(s.model.path).resolve() == TINY.resolve()
        # drawn and embedded at the model's resolution; exported and saved at the shot's
        assert s.size == (64, 64) and s.delivery_size == (48, 32) and s.stroke_style == "brushy"
        keys = s.keyframes()
        assert keys.times == [0.0, 10.0] and keys.ease is True and keys.extrapolate == "linear"
        api = _shot_api(app)
        assert api["delivery_resolution"] == [48, 32] and api["drawing_size"] == (64, 64)
        assert api["stroke_style"] == "brushy"
        assert api["interpolation"] == "ease" and api["extrapolation"] == "linear"
        # saving from the studio keeps the sidecar's interpolation and extrapolation
        s.save()
        from linestyle.usd import load_style

        stored = load_style(shot)
        assert stored.keyframes.ease is True and stored.keyframes.extrapolate == "linear"
        assert tuple(stored.settings.size) == (48, 32)
    finally:
        app.state.session.close()


def test_studio_arguments_win_over_the_sidecar(tmp_path, studio_shot):
    shot = studio_shot()
    app = _studio(shot, tmp_path, model=TINY, size=(40, 24), stroke_style="jaggy")
    try:
        s = app.state.session
        assert s.delivery_size == (40, 24) and s.stroke_style == "jaggy"
        assert _shot_api(app)["delivery_resolution"] == [40, 24]
    finally:
        app.state.session.close()
    # no sidecar: the model's resolution, raw drawings, linear interpolation, hold extrapolation
    app = _studio(SHOT, tmp_path, model=TINY)
    try:
        s = app.state.session
        import linestyle as ls

        assert s.delivery_size == s.size == tuple(ls.load_model(TINY).size)
        assert s.stroke_style is None
        assert s.ease is False and s.extrapolate == "hold"
    finally:
        app.state.session.close()


def test_studio_sidecar_naming_a_missing_model_exits_2(tmp_path, studio_shot):
    from linestyle.errors import BundleError

    shot = studio_shot(tmp_path / "gone" / "bundle")
    with pytest.raises(BundleError, match="lineStyle:model"):
        _studio(shot, tmp_path)
    res = _cli("studio", shot, "--no-browser", "--port", "0", check=False)
    assert res.returncode == 2, res.stderr
    (line,) = res.stderr.strip().splitlines()
    assert "lineStyle:model" in line and "gone" in line and "--model" in line


@pytest.mark.slow  # every frame through the stroke pipeline twice: ~1 min on a shared 2-core box
def test_studio_export_is_what_render_draws_from_the_same_sidecar(tmp_path, studio_shot):
    """An export with no stroke style named takes the sidecar's style and resolution, and its
    frames are render's frames for the same sidecar, byte for byte."""
    import time

    from linestyle.cli.render import render_command
    from linestyle.strokes.coherence import DEFAULT_STROKE_RESET

    (reset,) = (p.default for p in render_command.params if p.name == "stroke_reset")
    assert reset == DEFAULT_STROKE_RESET  # the studio's strokes restart where render's do
    shot = studio_shot()
    app = _studio(shot, tmp_path)
    try:
        job = app.state.session.export("png")
        end = time.monotonic() + 120
        while job.state not in ("done", "failed", "cancelled") and time.monotonic() < end:
            time.sleep(0.05)
        assert job.state == "done", job.error
        assert job.result["stroke_style"] == "brushy"
        exported = tmp_path / "studio-out" / Path(job.result["files"][0]).parent
    finally:
        app.state.session.close()
    rendered = tmp_path / "rendered"
    _cli("render", shot, "-o", rendered, "--frames", "0:15")  # chunk-safe: replays from 0
    a, b = _digests(exported), _digests(rendered)
    assert len(a) == len(app.state.session.times) and len(b) == 16
    assert {k: a[k] for k in b} == b
    from PIL import Image

    assert Image.open(next(exported.glob("frame.*"))).size == (48, 32)
