"""The training loop: learning, exact resume, checkpoints, torchrun, fine-tuning and its errors."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from linestyle.errors import ConfigError, OutputError
from linestyle_training.configs import get_config
from linestyle_training.fit import FitOptions, SyntheticSource, find_latest_checkpoint, fit

ROOT = Path(__file__).resolve().parents[2]


class FixedSource:
    """The same synthetic batch every step: a model must be able to fit it."""

    def __init__(self, resolution=64, batch_size=2):
        self.inner = SyntheticSource(resolution, seed=3, train_size=8)
        self.fixed = self.inner.batch(batch_size, np.random.default_rng(0), "cpu")

    def batch(self, batch_size, rng, device):
        return {k: v.clone() for k, v in self.fixed.items()}

    def validation_batch(self, batch_size, device):
        return self.batch(batch_size, None, device)

    def provenance(self):
        return {"data": "fixed synthetic batch"}


def _config(**kw):
    base = {"batch_size": 2, "w_percep": 0.0, "adv_start": 0, "sparsity_start": 0}
    base.update(kw)
    return get_config("tiny", {k: str(v) for k, v in base.items()})


def _opts(steps, **kw):
    return FitOptions(
        steps=steps,
        quiet=True,
        log_every=1,
        sample_every=1000,
        checkpoint_every=kw.pop("checkpoint_every", steps),
        threads=2,
        **kw,
    )


def test_few_steps_reduce_loss_and_draw_ink(tmp_path):
    source = FixedSource()
    config = _config()
    result = fit(source, config, tmp_path / "run", _opts(12))
    import csv

    with open(tmp_path / "run" / "log.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12
    first, last = float(rows[0]["recon"]), float(rows[-1]["recon"])
    assert last < 0.8 * first, (first, last)  # the reconstruction term of the fixed batch fell
    from linestyle_export.checkpoint import load_checkpoint

    _, nets = load_checkpoint(result.checkpoint)
    with torch.no_grad():
        z = nets.stylenet(source.fixed["drawing_b"], source.fixed["maps_b"])
        pred = nets.generate(
            nets.geometry(source.fixed["maps_a"]), z, source.fixed["maps_a"], noise_mode="off"
        )
    ink = float((pred > 0.5).float().mean())
    assert ink > 0.002, "a trained tiny model must draw ink, not a blank page"
    assert (tmp_path / "run" / "samples" / "step-000012.png").is_file()
    assert (tmp_path / "run" / "config.json").is_file()


def test_resume_is_bit_identical(tmp_path):
    source = SyntheticSource(64, seed=1, train_size=8)
    config = _config()
    straight = fit(source, config, tmp_path / "a", _opts(4, checkpoint_every=2))
    fit(source, config, tmp_path / "b", _opts(2, checkpoint_every=2))  # "killed" after step 2
    resumed = fit(source, config, tmp_path / "b", _opts(4, checkpoint_every=2), resume=True)
    a = torch.load(straight.checkpoint, weights_only=False)
    b = torch.load(resumed.checkpoint, weights_only=False)
    assert a["step"] == b["step"] == 4
    for net in ("geonet", "stylenet", "generator", "discriminator"):
        for k, v in a["state_dict"][net].items():
            assert torch.equal(v, b["state_dict"][net][k]), (net, k)
    # the last K checkpoints are kept
    assert find_latest_checkpoint(tmp_path / "b").name == "step-000004.pt"


def test_resume_with_another_config_is_refused(tmp_path):
    source = SyntheticSource(64, seed=1, train_size=4)
    fit(source, _config(), tmp_path / "run", _opts(1))
    with pytest.raises(ConfigError, match="checkpoint from another config"):
        fit(source, _config(lr=0.001), tmp_path / "run", _opts(2), resume=True)


def test_disk_full_keeps_previous_checkpoint(tmp_path, monkeypatch):
    source = SyntheticSource(64, seed=1, train_size=4)
    config = _config()
    first = fit(source, config, tmp_path / "run", _opts(1))
    good = first.checkpoint.read_bytes()

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(torch, "save", full)
    with pytest.raises(OutputError, match="previous checkpoint"):
        fit(source, config, tmp_path / "run", _opts(2), resume=True)
    assert first.checkpoint.read_bytes() == good
    assert not [p for p in (tmp_path / "run" / "checkpoints").iterdir() if p.suffix == ".tmp"]


def test_torchrun_two_processes_gloo(tmp_path):
    run = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node",
        "2",
        "--master_port",
        "29533",
        "-m",
        "linestyle_training.fit",
        "synthetic",
        "--config",
        "tiny",
        "-o",
        str(run),
        "--steps",
        "2",
        "--checkpoint-every",
        "2",
        "--set",
        "batch_size=2",
        "--set",
        "w_percep=0",
        "--device",
        "cpu",
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    ckpts = sorted((run / "checkpoints").glob("*.pt"))
    assert [p.name for p in ckpts if p.name.startswith("step-")] == ["step-000002.pt"]
    assert len((run / "log.csv").read_text().splitlines()) == 2  # header + rank 0's one line


def test_cli_fit_and_finetune(tmp_path):
    exe = [sys.executable, "-m", "linestyle_training.cli"]
    base = [
        "--config",
        "tiny",
        "--set",
        "batch_size=2",
        "--set",
        "w_percep=0",
        "--steps",
        "1",
        "--threads",
        "2",
    ]
    fit_run = subprocess.run(
        exe + ["-q", "fit", "synthetic", "-o", str(tmp_path / "a")] + base,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert fit_run.returncode == 0, fit_run.stderr[-2000:]
    ft = subprocess.run(
        exe
        + [
            "-q",
            "finetune",
            str(tmp_path / "a"),
            "synthetic",
            "-o",
            str(tmp_path / "b"),
            "--steps",
            "1",
            "--threads",
            "2",
            "--set",
            "w_percep=0",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert ft.returncode == 0, ft.stderr[-2000:]
    ckpt = torch.load(find_latest_checkpoint(tmp_path / "b"), weights_only=False)
    assert ckpt["provenance"]["init"].endswith(".pt")
    bad = subprocess.run(
        exe + ["fit", "synthetic", "-o", str(tmp_path / "c"), "--config", "nope"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    bad = subprocess.run(
        exe + ["fit", "synthetic", "-o", str(tmp_path / "c"), "--set", "nope=1"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert bad.returncode == 2 and "unknown field 'nope'" in bad.stderr


def test_adapt_end_to_end_on_a_tiny_shot(tmp_path):
    from linestyle.testing import stages

    shot = stages.write_turntable(tmp_path / "shot.usda", frames=4)
    base = fit(SyntheticSource(64, seed=1, train_size=4), _config(), tmp_path / "base", _opts(1))
    exe = [
        sys.executable,
        "-m",
        "linestyle_training.cli",
        "-q",
        "adapt",
        str(shot),
        "--from",
        str(base.checkpoint),
        "-o",
        str(tmp_path / "adapted"),
        "--steps",
        "2",
        "--threads",
        "2",
    ]
    out = subprocess.run(exe, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    summary = __import__("json").loads((tmp_path / "adapted" / "adapt.json").read_text())
    assert summary["steps"] == 2
    import linestyle as ls

    model = ls.load_model(tmp_path / "adapted" / "bundle")
    assert model.size == (64, 64) and {"sc0-rv0-ar0", "canny3"} <= set(model.presets)
    missing = subprocess.run(
        exe[:7] + [str(tmp_path / "nope.pt"), "-o", str(tmp_path / "x")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert missing.returncode == 2 and "checkpoint not found" in missing.stderr
