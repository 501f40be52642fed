"""`linestyle-train eval --style-accuracy` (issue 22 item 1): the metrics, and a small run of the
whole protocol on the tiny bundle and the procedural shot (the full run is bench/bench_style_accuracy.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from linestyle_training.eval.style_accuracy import (
    STYLES,
    chamfer,
    f1_at,
    lines_not_bands,
    summarise,
)

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"


def _hline(row, h=40, w=40, value=1.0):
    d = np.zeros((h, w), np.float32)
    d[row, 5:35] = value
    return d


def test_chamfer_and_f1_measure_line_distance():
    a, b = _hline(10), _hline(13)
    assert chamfer(a, a) == 0.0 and chamfer(a, b) == pytest.approx(3.0)
    assert chamfer(a, b) == chamfer(b, a)
    assert chamfer(a, _hline(10, value=0.4)) == pytest.approx(np.hypot(40, 40))  # below ink 0.5
    assert f1_at(a, b, tol=2) == 0.0 and f1_at(a, b, tol=3) == 1.0
    both = np.maximum(a, _hline(30))
    assert f1_at(a, both, tol=1) == pytest.approx(2 * 1 * 0.5 / 1.5)  # precision 1, recall 0.5


def test_lines_not_bands_share():
    mask = np.zeros((40, 40), bool)
    mask[2:38, 2:38] = True
    crisp = _hline(20)
    band = np.zeros((40, 40), np.float32)
    band[18:23, 5:35] = 0.3
    band[20, 5:35] = 0.6
    assert lines_not_bands(crisp, mask) == 1.0
    assert lines_not_bands(band, mask) == pytest.approx(0.2)
    assert np.isnan(lines_not_bands(np.zeros((40, 40), np.float32), mask))


def test_summary_counts_and_ratios():
    n = len(STYLES)
    records = []
    for i in range(n):
        for d in (0, 3):
            ch = [5.0] * n
            ch[i] = 1.0
            ch_bad = [5.0] * n
            ch_bad[0] = 1.0  # always "contours"
            records.append(
                dict(t0=0.0, style=i, delta=d, method="oracle", chamfer=ch, f1=[0] * n, bands=1.0)
            )
            records.append(
                dict(
                    t0=0.0, style=i, delta=d, method="model", chamfer=ch_bad, f1=[0] * n, bands=0.5
                )
            )
    s = summarise(records, (0, 3))["methods"]
    assert s["oracle"]["accuracy"] == {"0": 1.0, "3": 1.0} and s["oracle"]["diag_off_ratio"] == 0.2
    assert s["model"]["accuracy_pooled"] == pytest.approx(1 / n)
    conf = np.array(s["model"]["confusion_chamfer"])
    assert conf.sum() == n and (conf[:, 0] == 1).all()


@pytest.mark.skipif(not (TINY / "manifest.json").is_file(), reason="no tiny bundle")
def test_style_accuracy_cli_on_the_procedural_shot(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "linestyle_training.cli",
            "-q",
            "eval",
            "--style-accuracy",
            str(TINY),
        ]
        + ["-o", str(tmp_path), "--no-procedural", "--t0", "0", "--deltas", "0,3", "--steps", "2"]
        + ["--stage", str(_procedural(tmp_path))],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads((tmp_path / "style_accuracy.json").read_text())
    (shot,) = res["shots"].values()
    m = shot["methods"]
    assert m["oracle"]["accuracy"] == {"0": 1.0, "3": 1.0} and m["copy"]["accuracy"]["0"] == 1.0
    conf = np.array(m["model"]["confusion_chamfer"])
    assert conf.shape == (5, 5) and conf.sum() == 5  # one Δ > 0, one t0, five styles
    assert 0.0 <= m["model"]["accuracy_pooled"] <= 1.0 and m["model"]["diag_off_ratio"] > 0
    assert len(shot["npr_bands"]) == 5
    assert (tmp_path / "style_accuracy_sheet.png").stat().st_size > 1000
    assert "Model confusion" in (tmp_path / "style_accuracy.md").read_text()


def _procedural(folder: Path) -> Path:
    from linestyle.testing.procedural import write_folded_blob

    return write_folded_blob(folder / "blob.usdc", frames=8, subdivisions=4)
