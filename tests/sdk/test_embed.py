"""Keyframe embedding on the CPU with the exported gradient (tiny trained bundle, Spot at 64²)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import linestyle as ls
import numpy as np
import pytest
from linestyle.dataset import compose
from linestyle.embed import prepare_drawing, stroke_width
from linestyle.errors import DrawingError
from linestyle.gaussian import pyramid_loss
from linestyle.imaging import conform, read_drawing
from linestyle.testing.edits import edit_drawing, edit_lines, label_lines
from PIL import Image

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"
LABEL = "sc1-rv1-ar1"
pytestmark = pytest.mark.skipif(not (TINY / "manifest.json").is_file(), reason="no tiny bundle")


@pytest.fixture(scope="module")
def model():
    return ls.load_model(TINY, threads=2)


@pytest.fixture(scope="module")
def seq():
    return ls.open_stage(SHOT)


def _npr(seq, t, size, label=LABEL):
    return compose(ls.npr.layers(seq, t, size), label)


def _pyramid(model, a, b):
    """The bundle's embedding loss computed in numpy (supp. eq. 1) — an independent check."""
    return pyramid_loss(a, b, model.manifest["embedding"]["pyramid_kernels"])


def test_gradient_embedding_beats_stylenet_on_edited_unseen_frames(seq, model):
    size = model.size
    t = 40.0  # frames 32-47 were not in the tiny model's training set
    # "NPR with edits": 20 % of the label's polylines erased and as many strokes added
    lines = edit_lines(label_lines(ls.npr.extract(seq, t, size), LABEL), remove=0.2, seed=1)
    target = edit_drawing(ls.npr.draw(lines, size), remove=0.0, add=0.2, seed=1)
    maps = ls.geometry_maps(seq, t, size=size)
    z, report = model.embed(target, maps, steps=40)
    assert report.method == "gradient" and report.evaluations > 1
    assert report.final_loss <= report.z0_loss * 0.75, report  # ≥ 25 % lower than StyleNet's z0
    assert len(report.losses) == len(report.times) and report.losses[-1] == report.final_loss
    # evaluations counted per iteration (what bench_embed's evaluations-to-1 % reads)
    counts = report.evaluations_at
    assert len(counts) == len(report.losses) and counts[0] == 1
    assert all(b >= a for a, b in zip(counts, counts[1:])) and counts[-1] == report.evaluations
    # the code carries the style to nearby frames better than z0 does
    z0 = model.encode_style(prepare_drawing(target, 1.0), maps.data)
    better = 0
    for tb in (t - 5, t + 5):
        mb = ls.geometry_maps(seq, tb, size=size)
        g = model.encode_geometry(mb)
        ref = _npr(seq, tb, size)
        err_star = _pyramid(model, model.generate(g, z, mb.data), ref)
        err_zero = _pyramid(model, model.generate(g, z0, mb.data), ref)
        better += err_star < err_zero
    assert better == 2


def test_gradient_free_fallback_improves_on_z0(seq, model):
    t = 36.0
    target = _npr(seq, t, model.size, "sc3-rv0-ar2")
    maps = ls.geometry_maps(seq, t, size=model.size)
    z, report = model.embed(target, maps, method="gradient-free", steps=8, seed=0)
    assert report.method == "gradient-free"
    assert report.final_loss < report.z0_loss and z.shape == (model.z_dim,)
    assert len(report.evaluations_at) == len(report.losses)
    assert report.evaluations_at[-1] == report.evaluations
    _, grad_report = model.embed(target, maps, steps=8)
    print(
        f"gradient-free {report.final_loss:.4f} ({report.evaluations} evals) vs "
        f"L-BFGS {grad_report.final_loss:.4f} ({grad_report.evaluations} evals)"
    )


def test_drawings_of_any_format_and_size(tmp_path):
    ink = np.zeros((40, 60), np.float32)
    ink[18:21, 5:55] = 1.0  # a horizontal bar in a 3:2 drawing
    gray = Image.fromarray(((1 - ink) * 255).astype(np.uint8), "L")
    gray.save(tmp_path / "g.png")
    gray.convert("RGB").save(tmp_path / "c.jpg", quality=95)
    rgba = np.zeros((40, 60, 4), np.uint8)
    rgba[..., 3] = (ink * 255).astype(np.uint8)  # black ink on a transparent sheet
    Image.fromarray(rgba, "RGBA").save(tmp_path / "a.png")
    for name in ("g.png", "c.jpg", "a.png"):
        d = read_drawing(tmp_path / name, size=(64, 64))
        assert d.shape == (64, 64)
        rows = np.flatnonzero(d.max(1) > 0.5)
        # fit, never stretch: the 3:2 drawing fills the width and sits centred vertically
        assert 28 <= rows.min() and rows.max() <= 35, (name, rows)
        cols = np.flatnonzero(d.max(0) > 0.5)
        assert cols.min() <= 6 and cols.max() >= 57
    assert conform(np.ones((10, 10), np.float32), (20, 10)).sum() == pytest.approx(100.0)


def test_stroke_width_is_matched():
    thick = np.zeros((64, 64), np.float32)
    thick[20:27, 8:56] = 1.0  # a 7 px stroke
    assert stroke_width(thick) == pytest.approx(7.0, rel=0.2)
    thin = prepare_drawing(thick, 1.0)
    assert stroke_width(thin) < 3.0 and thin.max() > 0.5
    assert np.all(np.round(thin * 255) == thin * 255)  # 8-bit like the training drawings
    with pytest.raises(DrawingError, match="empty"):
        prepare_drawing(np.zeros((8, 8)), 1.0)


def test_cli_embed_and_errors(tmp_path, seq):
    size = (64, 64)
    from linestyle.imaging import write_drawing

    write_drawing(tmp_path / "key.png", _npr(seq, 40, size))
    exe = [sys.executable, "-m", "linestyle", "embed", str(SHOT), "--model", str(TINY)]
    ok = subprocess.run(
        exe
        + [
            "--frame",
            "40",
            "--drawing",
            str(tmp_path / "key.png"),
            "-o",
            str(tmp_path / "z.npy"),
            "--steps",
            "5",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert ok.returncode == 0, ok.stderr
    assert np.load(tmp_path / "z.npy").shape == (32,)
    assert (tmp_path / "z.recon.png").is_file() and "loss" in ok.stdout
    blank = tmp_path / "blank.png"
    Image.fromarray(np.full((64, 64), 255, np.uint8)).save(blank)
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"nope")
    for args, pattern in [
        (["--frame", "40", "--drawing", str(blank)], "empty"),
        (["--frame", "40", "--drawing", str(junk)], "not a readable image"),
        (["--frame", "99", "--drawing", str(tmp_path / "key.png")], "outside the shot"),
    ]:
        bad = subprocess.run(
            exe + args + ["-o", str(tmp_path / "x.npy")],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert bad.returncode == 2 and pattern in bad.stderr, bad.stderr
        assert len(bad.stderr.strip().splitlines()) == 1
