"""Training that can be continued (issue 22 item 4): a checkpoint rebuilt from a bundle's ONNX
weights re-exports to the same generator, bundles resolve to their recorded checkpoint in
``finetune`` / ``adapt``, and the shipped default model's checkpoint is outside the wheel."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "sdk" / "linestyle" / "models" / "default"
DEFAULT_CKPT = ROOT / "training" / "checkpoints" / "default.pt"


def _generator_outputs(bundle: Path, seed: int = 5) -> np.ndarray:
    import linestyle as ls

    model = ls.load_model(bundle, threads=2)
    rng = np.random.default_rng(seed)
    w, h = model.size
    maps = rng.random((2, model.map_channels, h, w), dtype=np.float32)
    g = model.encode_geometry(maps)
    # the generator's code (a bundle with line selection has 13 more values, drawn from NPR bands)
    z = rng.standard_normal((2, model.net_z_dim)).astype(np.float32)
    return np.asarray(model.generate(g, z, maps))


@pytest.fixture(scope="module")
def tiny_bundle(tmp_path_factory):
    """A bundle of the ``tiny`` config exported by this code (random, distinct weights)."""
    from linestyle_export.bundle import export_bundle
    from linestyle_export.recover import _randomise
    from linestyle_training.configs import get_config
    from linestyle_training.networks import build_networks

    config = get_config("tiny")
    nets = build_networks(config, seed=0)
    _randomise(nets, seed=11)  # trained-looking: every parameter away from its initial value
    out = tmp_path_factory.mktemp("bundle") / "tiny"
    export_bundle(config, nets, out, gradient=False, check=False, provenance={"data": "test"})
    return out


@pytest.fixture(scope="module")
def rebuilt(tiny_bundle, tmp_path_factory):
    from linestyle_export.recover import checkpoint_from_bundle

    return checkpoint_from_bundle(tiny_bundle, tmp_path_factory.mktemp("ckpt") / "rebuilt.pt")


@pytest.mark.slow  # three ONNX exports of the tiny graphs
@pytest.mark.timeout(1800)
def test_rebuilt_checkpoint_reexports_to_the_same_generator(tiny_bundle, rebuilt, tmp_path):
    from linestyle_export.bundle import export_checkpoint
    from linestyle_export.checkpoint import read_checkpoint

    ckpt = rebuilt
    data = read_checkpoint(ckpt)
    assert set(data["state_dict"]) == {"geonet", "stylenet", "generator", "discriminator"}
    assert data["provenance"]["discriminator"].startswith("fresh")
    again = export_checkpoint(ckpt, tmp_path / "again", gradient=False, check=False)
    want, got = _generator_outputs(tiny_bundle), _generator_outputs(again)
    assert np.abs(got - want).max() <= 1e-6
    assert 0.01 < want.std()  # the comparison is not between two blank images


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_finetune_accepts_a_bundle_and_checks_its_checkpoint(tiny_bundle, rebuilt, tmp_path):
    from linestyle_export.checkpoint import (
        CheckpointError,
        checkpoint_of_bundle,
        record_bundle_checkpoint,
    )

    bundle = tmp_path / "bundle"
    shutil.copytree(tiny_bundle, bundle)
    with pytest.raises(CheckpointError, match="records no training checkpoint"):
        checkpoint_of_bundle(bundle)
    ckpt = tmp_path / "ckpts" / "tiny.pt"
    ckpt.parent.mkdir()
    shutil.copy(rebuilt, ckpt)
    entry = record_bundle_checkpoint(bundle, ckpt)
    assert entry["path"] == "../ckpts/tiny.pt" and len(entry["sha256"]) == 64
    assert checkpoint_of_bundle(bundle) == ckpt.resolve()
    import linestyle as ls

    ls.load_model(bundle)  # the manifest edit keeps the bundle's checksums valid
    run = subprocess.run(
        [sys.executable, "-m", "linestyle_training.cli", "-q", "finetune", str(bundle)]
        + ["synthetic", "-o", str(tmp_path / "run"), "--steps", "2", "--checkpoint-every", "2"],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    from linestyle_export.checkpoint import read_checkpoint

    done = read_checkpoint(tmp_path / "run" / "checkpoints" / "step-000002.pt")
    assert done["provenance"]["base_checkpoint"] == str(ckpt.resolve())
    # a checkpoint that is not the recorded one is refused, in one line
    ckpt.write_bytes(ckpt.read_bytes() + b"x")
    with pytest.raises(CheckpointError, match="sha256 differs") as info:
        checkpoint_of_bundle(bundle)
    assert "\n" not in str(info.value)
    ckpt.unlink()
    with pytest.raises(CheckpointError, match="not here"):
        checkpoint_of_bundle(bundle)


def test_default_bundle_records_the_shipped_checkpoint():
    from linestyle_export.checkpoint import checkpoint_of_bundle

    manifest = json.loads((DEFAULT / "manifest.json").read_text())
    entry = manifest["training_checkpoint"]
    assert checkpoint_of_bundle(DEFAULT) == DEFAULT_CKPT.resolve()  # sha256 checked
    assert entry["bytes"] == DEFAULT_CKPT.stat().st_size <= 25 * 2**20
    assert not DEFAULT_CKPT.is_relative_to(ROOT / "sdk")  # outside every package folder


@pytest.mark.slow
def test_default_checkpoint_reexports_to_the_shipped_generator(tmp_path):
    from linestyle_export.bundle import export_checkpoint

    shipped = json.loads((DEFAULT / "manifest.json").read_text())
    again = export_checkpoint(
        DEFAULT_CKPT, tmp_path / "again", gradient=False, check=False,
        line_selection="style_code" in shipped,
    )  # fmt: skip
    assert np.abs(_generator_outputs(again) - _generator_outputs(DEFAULT)).max() <= 1e-6
    redone = json.loads((again / "manifest.json").read_text())
    assert redone.get("style_code") == shipped.get("style_code")  # codes mean the same


@pytest.mark.slow
def test_the_checkpoint_is_not_in_the_wheel(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
        + ["-w", str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    (wheel,) = tmp_path.glob("linestyle-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert any(n.startswith("linestyle/models/default/") for n in names)  # the bundle ships
    assert not [n for n in names if n.endswith(".pt") or "checkpoints" in n]
    assert wheel.stat().st_size <= 30 * 2**20


@pytest.mark.slow
def test_finetune_the_default_bundle_from_the_source_tree(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "linestyle_training.cli", "-q", "finetune", str(DEFAULT)]
        + ["synthetic", "-o", str(tmp_path / "run"), "--steps", "1", "--checkpoint-every", "1"]
        + ["--set", "w_percep=0", "--set", "w_interp=0"],
        capture_output=True,
        text=True,
        timeout=1200,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert (tmp_path / "run" / "checkpoints" / "step-000001.pt").is_file()


@pytest.mark.slow
def test_train_default_recipe_runs_with_a_tiny_step_count(tmp_path):
    """training/train_default.sh end to end on the CPU (datasets, lite + vanilla, codes, export,
    held-out evaluation) with 2 steps per model."""
    env = {**__import__("os").environ, "PY": sys.executable}
    out = subprocess.run(
        ["bash", str(ROOT / "training" / "train_default.sh"), str(tmp_path / "work"), "2"],
        capture_output=True,
        text=True,
        timeout=3600,
        cwd=ROOT,
        env=env,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    import linestyle as ls

    model = ls.load_model(tmp_path / "work" / "bundle")
    assert model.size == (256, 256) and model.has_gradient
    assert (tmp_path / "work" / "eval" / "report.md").is_file()
