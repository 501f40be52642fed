"""`linestyle render` and `linestyle.render`: frames, resume, farm chunks, atomic writes, keyframes,
coherence and errors — with the small trained bundle in tests/data/tiny_model (64², Spot)."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import linestyle as ls
import numpy as np
import pytest
from linestyle.imaging import read_drawing, write_drawing
from linestyle.render import frame_filename

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"
pytestmark = pytest.mark.skipif(
    not (TINY / "manifest.json").is_file(),
    reason="tests/data/tiny_model missing: run tests/data/make_tiny_model.py",
)


def _cli(*args, check=True):
    out = subprocess.run(
        [sys.executable, "-m", "linestyle", "-q", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    if check:
        assert out.returncode == 0, out.stderr[-3000:]
    return out


def _digests(folder: Path) -> dict[str, str]:
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.glob("*.png"))
    }


@pytest.fixture(scope="module")
def model():
    return ls.load_model(TINY, threads=2)


@pytest.fixture(scope="module")
def seq():
    return ls.open_stage(SHOT)


def test_render_api_yields_every_frame_deterministically(seq, model):
    times = seq.time_codes[:6]
    seen = []
    frames = list(
        ls.render(seq, model, size=model.size, times=times, on_frame=lambda t, d, s: seen.append(t))
    )
    assert [t for t, _ in frames] == times == seen
    for _, d in frames:
        assert d.shape == (model.size[1], model.size[0]) and d.dtype == np.float32
        assert 0.0 <= d.min() and d.max() <= 1.0
    again = list(ls.render(seq, model, size=model.size, times=times))
    for (_, a), (_, b) in zip(frames, again, strict=True):
        np.testing.assert_array_equal(a, b)  # no random noise at inference
    # rendering on twos holds each drawing for two frames
    twos = list(ls.render(seq, model, times=times, step=2))
    np.testing.assert_array_equal(twos[0][1], twos[1][1])
    np.testing.assert_array_equal(twos[2][1], twos[3][1])
    np.testing.assert_array_equal(twos[1][1], frames[0][1])


def test_keyframes_change_the_style_and_are_interpolated(seq, model):
    names = sorted(model.presets)
    za, zb = model.presets[names[0]], model.presets[names[-1]]
    keys = ls.Keyframes({0: za, 10: zb})
    out = dict(ls.render(seq, model, keys, times=[0, 5, 10]))
    g = model.encode_geometry(ls.geometry_maps(seq, 5, size=model.size))
    mid = model.generate(g, 0.5 * (za + zb), ls.geometry_maps(seq, 5, size=model.size).data)
    np.testing.assert_allclose(out[5], mid, atol=1e-5)


def test_cli_writes_frames_resumes_and_chunks_equal_one_run(tmp_path):
    full, chunks = tmp_path / "full", tmp_path / "chunks"
    _cli(
        "render",
        SHOT,
        "-o",
        full,
        "--model",
        TINY,
        "--frames",
        "0:7",
        "--step",
        "2",
        "--preview",
        tmp_path / "p.gif",
    )
    names = sorted(p.name for p in full.glob("*.png"))
    assert names == [frame_filename(t) for t in range(8)]
    assert (tmp_path / "p.gif").stat().st_size > 0
    _cli("render", SHOT, "-o", chunks, "--model", TINY, "--frames", "0:4", "--step", "2")
    _cli("render", SHOT, "-o", chunks, "--model", TINY, "--frames", "5:7", "--step", "2")
    # on twos the hold grid is anchored on the shot, so chunks hold the same drawings
    assert _digests(full) == _digests(chunks)
    first = _digests(full)
    (full / frame_filename(3)).unlink()
    stamp = (full / frame_filename(0)).stat().st_mtime_ns
    res = _cli(
        "render", SHOT, "-o", full, "--model", TINY, "--frames", "0:7", "--step", "2", "--resume"
    )
    assert (full / frame_filename(0)).stat().st_mtime_ns == stamp  # finished frames skipped
    assert _digests(full) == first
    assert res.returncode == 0


def test_chunks_on_ones_are_byte_identical(tmp_path):
    full, chunks = tmp_path / "full", tmp_path / "chunks"
    _cli("render", SHOT, "-o", full, "--model", TINY, "--frames", "10:17")
    _cli("render", SHOT, "-o", chunks, "--model", TINY, "--frames", "10:13")
    _cli("render", SHOT, "-o", chunks, "--model", TINY, "--frames", "14:17")
    assert _digests(full) == _digests(chunks) and len(_digests(full)) == 8


def test_interrupted_run_leaves_no_partial_png(tmp_path, monkeypatch, seq, model):
    from PIL import Image

    calls = {"n": 0}
    original = Image.Image.save

    def dying_save(self, fp, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            fp.write(b"\x89PNG partial")
            raise KeyboardInterrupt
        return original(self, fp, *args, **kwargs)

    monkeypatch.setattr(Image.Image, "save", dying_save)
    out = tmp_path / "frames"
    with pytest.raises(KeyboardInterrupt):
        for t, d in ls.render(seq, model, times=seq.time_codes[:5]):
            write_drawing(out / frame_filename(t), d)
    files = sorted(p.name for p in out.iterdir())
    assert files == [frame_filename(0), frame_filename(1)]  # no temp file, no partial PNG
    monkeypatch.undo()
    for name in files:
        read_drawing(out / name)


def test_flicker_below_per_frame_npr(seq, model):
    from linestyle.metrics import flicker_sequence
    from linestyle.raster import Rasterizer, motion_vectors

    times = seq.time_codes[30:38]
    drawings = [d for _, d in ls.render(seq, model, times=times)]
    size = model.size
    rast = Rasterizer(size)
    motions = []
    for a, b in zip(times[:-1], times[1:], strict=True):
        vb = rast.render(seq.frame(b))
        motions.append(motion_vectors(vb, seq.frame(b), seq.frame(a), size))
    npr = [ls.npr.draw(ls.npr.extract(seq, t, size), size) for t in times]
    ours, theirs = flicker_sequence(drawings, motions), flicker_sequence(npr, motions)
    print(f"flicker per unit ink: model {ours:.3f}, per-frame NPR {theirs:.3f}")
    assert np.isfinite(ours) and ours < theirs


@pytest.mark.parametrize(
    "args, pattern",
    [
        (["--keyframe", "400=nope.png"], "outside the shot"),
        (["--keyframe", "3=MISSING"], "not found"),
        (["--keyframe", "3=JUNK"], "not a readable image"),
        (["-o", "/proc/linestyle-out"], "cannot write"),
    ],
)
def test_cli_errors_are_one_line(tmp_path, args, pattern):
    junk = tmp_path / "junk.png"
    junk.write_text("not an image")
    args = [
        a.replace("MISSING", str(tmp_path / "missing.png")).replace("JUNK", str(junk)) for a in args
    ]
    base = ["render", SHOT, "--model", TINY, "--frames", "0:2"]
    if "-o" not in args:
        base += ["-o", tmp_path / "out"]
    out = _cli(*base, *args, check=False)
    assert out.returncode == 2, out.stderr
    assert pattern in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_stage_without_camera_uses_the_automatic_camera(tmp_path, model):
    from linestyle.testing import stages

    path = stages.write_turntable(tmp_path / "tt.usda")
    from pxr import Usd

    st = Usd.Stage.Open(str(path))
    st.RemovePrim("/Root/Camera")
    st.GetRootLayer().Save()
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "linestyle",
            "render",
            str(path),
            "-o",
            str(tmp_path / "o"),
            "--model",
            str(TINY),
            "--frames",
            "0:1",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr
    assert "automatic camera" in out.stderr
    assert len(list((tmp_path / "o").glob("*.png"))) == 2


def test_keyframe_drawings_are_reproduced_at_their_keyframes(tmp_path, seq, model):
    from linestyle.cli.render import embed_keyframe_drawings
    from linestyle.dataset import compose
    from linestyle.gaussian import pyramid_loss

    def pyramid(a, b):
        return pyramid_loss(a, b, model.manifest["embedding"]["pyramid_kernels"])

    drawings = {}
    for t, label in ((34.0, "sc0-rv0-ar0"), (44.0, "sc3-rv3-ar3")):
        drawings[t] = compose(ls.npr.layers(seq, t, model.size), label)
        write_drawing(tmp_path / f"key{t:g}.png", drawings[t])
    pairs = [(t, tmp_path / f"key{t:g}.png") for t in drawings]
    keys = embed_keyframe_drawings(seq, model, pairs, model.size, "auto", tmp_path / "cache")
    assert len(list((tmp_path / "cache").glob("*.npy"))) == 2  # embedded once, cached by content
    out = dict(ls.render(seq, model, keys, times=list(drawings)))
    preset = dict(ls.render(seq, model, times=list(drawings)))  # the bundle's default style
    for t, target in drawings.items():
        ours, theirs = pyramid(out[t], target), pyramid(preset[t], target)
        assert ours < 0.8 * theirs, (t, ours, theirs)
    again = embed_keyframe_drawings(seq, model, pairs, model.size, "auto", tmp_path / "cache")
    np.testing.assert_array_equal(again.codes, keys.codes)
