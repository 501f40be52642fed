"""SIGTERM / SIGUSR1 on a cluster (issue 26 item 5): the run writes a last checkpoint, exits 0, and
``--resume`` finishes with weights equal (torch.equal) to an uninterrupted run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from linestyle_training.fit import find_latest_checkpoint

ROOT = Path(__file__).resolve().parents[2]
BASE = ["--config", "tiny", "--set", "batch_size=2", "--set", "w_percep=0", "--threads", "1"]
BASE += ["--checkpoint-every", "100"]

# Runs `linestyle-train fit` in this process and sends itself the signal while step 3 draws its batch.
_KILL_AT_STEP_3 = """
import os, signal, sys
from linestyle_training import fit as fit_module
inner = fit_module.SyntheticSource.batch
calls = {"n": 0}
def batch(self, *args, **kwargs):
    calls["n"] += 1
    if calls["n"] == 3:
        os.kill(os.getpid(), getattr(signal, sys.argv[1]))
    return inner(self, *args, **kwargs)
fit_module.SyntheticSource.batch = batch
from linestyle_training.cli import main
main(sys.argv[2:])
"""


def _fit(*args, kill: str | None = None):
    if kill:
        cmd = [sys.executable, "-c", _KILL_AT_STEP_3, kill]
    else:
        cmd = [sys.executable, "-m", "linestyle_training.cli"]
    return subprocess.run(
        cmd + ["-q", "fit", "synthetic", *map(str, args), *BASE],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )


def _weights(run: Path) -> dict:
    return torch.load(find_latest_checkpoint(run), weights_only=False)


@pytest.mark.parametrize("sig", ["SIGTERM", pytest.param("SIGUSR1", marks=pytest.mark.slow)])
def test_signal_writes_a_last_checkpoint_and_resume_equals_an_uninterrupted_run(tmp_path, sig):
    straight = _fit("-o", tmp_path / "straight", "--steps", "5")
    assert straight.returncode == 0, straight.stderr[-2000:]
    cut = _fit("-o", tmp_path / "cut", "--steps", "5", kill=sig)
    assert cut.returncode == 0, cut.stderr[-2000:]  # a clean exit, not a kill
    assert find_latest_checkpoint(tmp_path / "cut").name == "step-000003.pt"
    result = json.loads((tmp_path / "cut" / "result.json").read_text())
    assert result["step"] == 3 and result["stopped_by"] == sig
    resumed = _fit("-o", tmp_path / "cut", "--steps", "5", "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    a, b = _weights(tmp_path / "straight"), _weights(tmp_path / "cut")
    assert a["step"] == b["step"] == 5
    for net in ("geonet", "stylenet", "generator", "discriminator"):
        for k, v in a["state_dict"][net].items():
            assert torch.equal(v, b["state_dict"][net][k]), (net, k)


def test_handlers_are_restored_after_fit(tmp_path):
    import signal

    from linestyle_training.configs import get_config
    from linestyle_training.fit import FitOptions, SyntheticSource, fit

    def mine(signum, frame):
        pass

    previous = signal.signal(signal.SIGUSR1, mine)
    try:
        config = get_config("tiny", {"batch_size": "2", "w_percep": "0"})
        fit(
            SyntheticSource(64, seed=1, train_size=4),
            config,
            tmp_path / "r",
            FitOptions(steps=1, quiet=True, threads=1),
        )
        assert signal.getsignal(signal.SIGUSR1) is mine
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    finally:
        signal.signal(signal.SIGUSR1, previous)


@pytest.mark.slow
def test_farm_logs_get_one_line_per_logged_step(tmp_path):
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "linestyle_training.cli",
            "fit",
            "synthetic",
            "-o",
            str(tmp_path / "r"),
        ]
        + ["--steps", "2", "--log-every", "1", *BASE],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    lines = [x.split()[:2] for x in res.stderr.splitlines() if x.startswith("training:")]
    assert lines == [["training:", "1/2"], ["training:", "2/2"]]
    assert "\r" not in res.stderr  # no redrawn bar in a log file
