"""Old keyframes meet a new model (issue 22 item 5): sidecars record the model fingerprint of every
code (schema version 2, migrated from version 1); with another model the stored drawings are
re-embedded with one notice, or the render stops naming the keyframe whose drawing is gone."""

from __future__ import annotations

import logging
import shutil
import subprocess
import sys
from pathlib import Path

import linestyle as ls
import numpy as np
import pytest
from linestyle.errors import KeyframeError
from linestyle.imaging import write_drawing
from linestyle.keyframes import Keyframes
from linestyle.render import model_fingerprint, resolve_keyframes
from linestyle.usd import load_keyframes, save_keyframes
from linestyle.usd import schema as lss

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"
OTHER = "0" * 64  # the fingerprint of "another model"


@pytest.fixture(scope="module")
def model():
    return ls.load_model(TINY, threads=2)


@pytest.fixture
def shot(tmp_path):
    path = tmp_path / "spot.usdc"
    shutil.copy(SHOT, path)
    return path


def _keyframe_drawing(model, seq, t, folder: Path) -> Path:
    from linestyle.dataset import compose

    path = folder / f"key{t:g}.png"
    write_drawing(path, compose(ls.npr.layers(seq, t, model.size), "sc0-rv0-ar0"))
    return path


def test_fingerprint_is_stable_and_changes_with_the_weights(model):
    import copy
    from types import SimpleNamespace

    fp = model_fingerprint(model)
    assert len(fp) == 64 and fp == model_fingerprint(ls.load_model(TINY))
    manifest = copy.deepcopy(model.manifest)
    manifest["files"]["weights.bin"] = "f" * 64  # as if the weights changed
    assert model_fingerprint(SimpleNamespace(manifest=manifest)) != fp
    manifest = copy.deepcopy(model.manifest)
    manifest["training_checkpoint"] = {"path": "x.pt", "sha256": "1" * 64}  # not the weights
    assert model_fingerprint(SimpleNamespace(manifest=manifest)) == fp


def test_sidecar_v2_round_trips_fingerprints_and_v1_migrates(shot):
    keys = Keyframes(z_dim=4)
    keys.add(2, np.arange(4, dtype=np.float32), model_fingerprint="a" * 64)
    keys.add(9, np.ones(4, np.float32))  # unknown model
    side = save_keyframes(shot, keys)
    back = load_keyframes(shot)
    assert back == keys
    assert [k.model_fingerprint for k in back] == ["a" * 64, None]
    from pxr import Sdf

    layer = Sdf.Layer.FindOrOpen(str(side))
    assert layer.GetAttributeAtPath("/Root.lineStyle:schemaVersion").default == 2
    # make it a version-1 layer: no fingerprints attribute, version 1
    layer.GetAttributeAtPath("/Root.lineStyle:schemaVersion").default = 1
    prim = layer.GetPrimAtPath("/Root")
    prim.RemoveProperty(layer.GetPropertyAtPath("/Root.lineStyle:keyframes:modelFingerprints"))
    layer.Save()
    old = load_keyframes(shot)  # v1 loads: codes as stored, the v1-era default model's fingerprint
    np.testing.assert_array_equal(old.codes, keys.codes)
    assert [k.model_fingerprint for k in old] == [lss.LEGACY_DEFAULT_FINGERPRINT] * 2
    save_keyframes(shot, old)  # saving writes version 2
    layer = Sdf.Layer.FindOrOpen(str(side))
    layer.Reload()
    assert layer.GetAttributeAtPath("/Root.lineStyle:schemaVersion").default == 2
    assert (
        list(layer.GetAttributeAtPath("/Root.lineStyle:keyframes:modelFingerprints").default)
        == [lss.LEGACY_DEFAULT_FINGERPRINT] * 2
    )


def test_codes_of_another_model_are_reembedded_with_one_notice(model, shot, tmp_path, caplog):
    seq = ls.open_stage(shot)
    drawing = _keyframe_drawing(model, seq, 30.0, tmp_path)
    stale = np.full(model.z_dim, 3.0, np.float32)  # nonsense to this model
    keys = Keyframes(z_dim=model.z_dim)
    keys.add(30.0, stale, drawing, model_fingerprint=OTHER)
    save_keyframes(shot, keys)
    caplog.set_level(logging.WARNING, logger="linestyle")
    got = resolve_keyframes(ls.open_stage(shot), model)
    notices = [r for r in caplog.records if "embedded with another model" in r.getMessage()]
    assert len(notices) == 1 and "\n" not in notices[0].getMessage()
    (key,) = list(got)
    assert key.model_fingerprint == model_fingerprint(model)
    want, _ = model.embed(
        ls.imaging.read_drawing(drawing, size=model.size), ls.geometry_maps(seq, 30.0, model.size)
    )
    np.testing.assert_allclose(key.code, want, rtol=1e-5, atol=1e-6)
    assert not np.allclose(key.code, stale)
    # a code of this model is used as stored, without a notice
    caplog.clear()
    keys = Keyframes(z_dim=model.z_dim)
    keys.add(30.0, stale, drawing, model_fingerprint=model_fingerprint(model))
    save_keyframes(shot, keys)
    same = resolve_keyframes(ls.open_stage(shot), model)
    np.testing.assert_array_equal(same.codes[0], stale)
    assert not [r for r in caplog.records if "another model" in r.getMessage()]


def test_a_gone_drawing_of_another_model_is_a_one_line_error(model, shot, tmp_path):
    seq = ls.open_stage(shot)
    drawing = _keyframe_drawing(model, seq, 12.0, tmp_path)
    keys = Keyframes(z_dim=model.z_dim)
    keys.add(12.0, np.zeros(model.z_dim, np.float32), drawing, model_fingerprint=OTHER)
    save_keyframes(shot, keys)
    drawing.unlink()
    with pytest.raises(KeyframeError, match="frame 12 was embedded with another model") as info:
        resolve_keyframes(ls.open_stage(shot), model)
    assert str(drawing) in str(info.value)
    out = subprocess.run(
        [sys.executable, "-m", "linestyle", "-q", "render", str(shot), "-o", str(tmp_path / "o")]
        + ["--model", str(TINY), "--frames", "0:1"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert out.returncode == 2, out.stderr[-2000:]
    line = out.stderr.strip().splitlines()[-1]
    assert line.startswith("error:") and "frame 12" in line and str(drawing) in line
    assert not list((tmp_path / "o").glob("*.png")) if (tmp_path / "o").exists() else True
