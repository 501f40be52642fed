"""The torch-free dataset reader: labels, the composition rule, frame files, manifests, shards."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import linestyle.dataset as lsd
import numpy as np
import pytest
from linestyle.errors import DatasetError

ROOT = Path(__file__).resolve().parents[2]


def test_labels_are_the_64_npr_combinations_and_4_canny():
    assert len(lsd.LABELS) == 68 and len(set(lsd.LABELS)) == 68
    assert lsd.LABELS[0] == "sc0-rv0-ar0" and lsd.LABELS[1] == "sc0-rv0-ar1"
    assert lsd.LABELS[63] == "sc3-rv3-ar3"
    assert lsd.LABELS[64:] == ("canny0", "canny1", "canny2", "canny3")
    style = lsd.parse_label("sc2-rv0-ar3")
    assert (style.kind, style.sc, style.rv, style.ar) == ("npr", 2, 0, 3)
    assert style.layers == ("contours", "sc2", "rv0", "ar3")
    assert lsd.parse_label("canny1").canny == 1
    for bad in ("sc4-rv0-ar0", "canny", "rv0-sc0-ar0"):
        with pytest.raises(DatasetError, match="unknown style label"):
            lsd.parse_label(bad)


def _random_layers(rng, shape=(12, 10)):
    return {name: rng.random(shape).astype(np.float32) for name in lsd.LAYER_NAMES}


def test_compose_is_the_max_of_contours_and_the_three_levels():
    layers = _random_layers(np.random.default_rng(0))
    got = lsd.compose(layers, "sc1-rv3-ar0")
    want = np.max(np.stack([layers[n] for n in ("contours", "sc1", "rv3", "ar0")]), axis=0)
    np.testing.assert_array_equal(got, want)
    with pytest.raises(DatasetError, match="Canny"):
        lsd.compose(layers, "canny0")
    with pytest.raises(DatasetError, match="missing"):
        lsd.compose({"contours": layers["contours"]}, "sc0-rv0-ar0")


def test_compose_all_equals_compose_label_by_label():
    rng = np.random.default_rng(1)
    layers = {k: (v * 255).astype(np.uint8) for k, v in _random_layers(rng).items()}
    every = lsd.compose_all(layers)
    assert every.shape == (64, 12, 10) and every.dtype == np.uint8
    for i, label in enumerate(lsd.NPR_LABELS):
        np.testing.assert_array_equal(every[i], lsd.compose(layers, label))


def test_time_file_names_sort_and_are_unique():
    assert lsd.format_time(12) == "0012" and lsd.format_time(12.5) == "0012.5"
    assert lsd.format_time(-3) == "m0003"
    assert lsd.frame_filename("walk", 7.25) == "frames/walk/0007.25.npz"


def _write_dataset(folder: Path, times, shard=None, size=(10, 12), config_extra=None):
    """A tiny dataset written by hand (the format, not the generator)."""
    rng = np.random.default_rng(0)
    width, height = size
    entries = []
    for t in times:
        rel = lsd.frame_filename("shot", t)
        maps = rng.normal(size=(6, height, width)).astype(np.float32)
        mask = rng.random((height, width)) > 0.5
        drawings = np.zeros((68, height, width), np.float32)
        drawings[:, 2, :] = np.arange(68)[:, None] / 67.0  # label i has ink i/67 on row 2
        drawings[:, 3, int(t) % width] = 1.0
        nbytes = lsd.write_frame_file(folder / rel, maps, mask, drawings)
        np.save(folder / f"expected_{t}.npy", maps)
        entries.append({"shot": "shot", "time": float(t), "file": rel, "bytes": nbytes})
    manifest = {
        "format": lsd.FORMAT,
        "format_version": lsd.FORMAT_VERSION,
        "config": {"size": list(size), **(config_extra or {})},
        "labels": list(lsd.LABELS),
        "shots": {"shot": {"time_codes": [float(t) for t in range(6)], "normalisation": {"x": 1}}},
        "shard": shard,
        "frames": entries,
    }
    (folder / "manifest.json").write_text(json.dumps(manifest))
    return folder


def test_reader_frames_labels_maps_and_drawings(tmp_path):
    data = lsd.open(_write_dataset(tmp_path / "d", [0, 1, 2]))
    assert data.frames == [("shot", 0.0), ("shot", 1.0), ("shot", 2.0)]
    assert data.labels == list(lsd.LABELS) and data.size == (10, 12)
    maps, mask = data.maps(1)
    assert maps.shape == (6, 12, 10) and maps.dtype == np.float32 and mask.dtype == bool
    # maps are stored as float16
    want = np.load(tmp_path / "d" / "expected_1.npy").astype(np.float16).astype(np.float32)
    np.testing.assert_array_equal(maps, want)
    ink = data.drawing(2, "sc0-rv1-ar1")
    assert ink.shape == (12, 10) and ink.dtype == np.float32
    assert ink[3, 2] == 1.0 and ink[0, 0] == 0.0
    np.testing.assert_allclose(ink[2], np.round(5 / 67 * 255) / 255, atol=1e-6)
    assert data.drawing_uint8(2, "sc0-rv1-ar1")[3, 2] == 255
    assert data.drawings(0).shape == (68, 12, 10)
    got = data.read(0, ["canny3", "sc0-rv0-ar0"])
    assert set(got) == {"maps", "mask", "canny3", "sc0-rv0-ar0"}
    assert data.normalisation("shot") == {"x": 1}
    with pytest.raises(DatasetError, match="unknown style label"):
        data.drawing(0, "sc9")


def test_reader_accepts_several_shards_and_refuses_strangers(tmp_path):
    a = _write_dataset(tmp_path / "a", [0, 2, 4], shard={"index": 0, "count": 2})
    b = _write_dataset(tmp_path / "b", [1, 3, 5], shard={"index": 1, "count": 2})
    data = lsd.open([b, a])
    assert [t for _, t in data.frames] == [0, 1, 2, 3, 4, 5]
    assert data.drawing(3, "sc0-rv0-ar0")[3, 3] == 1.0  # frame 3 read from shard b
    other = _write_dataset(tmp_path / "c", [1], config_extra={"renderer": "gl"})
    with pytest.raises(DatasetError, match="not a shard of the same dataset"):
        lsd.open([a, other])


def test_not_a_dataset_is_a_one_line_error(tmp_path):
    with pytest.raises(DatasetError, match="no such dataset folder"):
        lsd.open(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="no manifest.json"):
        lsd.open(tmp_path / "empty")
    d = _write_dataset(tmp_path / "old", [0])
    m = json.loads((d / "manifest.json").read_text())
    m["format_version"] = 99
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match="format version 99") as info:
        lsd.open(d)
    assert "\n" not in str(info.value)


def test_missing_frame_file_says_how_to_finish(tmp_path):
    d = _write_dataset(tmp_path / "d", [0, 1])
    (d / lsd.frame_filename("shot", 1)).unlink()
    data = lsd.open(d)
    with pytest.raises(DatasetError, match="rerun `linestyle-train dataset`"):
        data.maps(1)


def test_reader_imports_no_torch(tmp_path):
    d = _write_dataset(tmp_path / "d", [0, 1])
    code = (
        "import sys, linestyle.dataset as lsd\n"
        f"data = lsd.open({str(d)!r})\n"
        "data.maps(0); data.drawing(1, 'canny0')\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
        "print('ok')\n"
    )
    env_path = f"{ROOT / 'sdk'}"
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_frame_files_crop_losslessly_to_the_content(tmp_path):
    maps = np.zeros((6, 40, 50), np.float32)
    maps[:, 10:20, 5:15] = 0.5
    mask = maps[0] > 0
    drawings = np.zeros((68, 40, 50), np.uint8)
    drawings[3, 25, 30] = 200  # ink outside the mask widens the box
    small = lsd.write_frame_file(tmp_path / "a.npz", maps, mask, drawings)
    got = lsd.read_frame_file(tmp_path / "a.npz")
    assert set(got) == {"maps", "mask"} | {f"drawing/{label}" for label in lsd.LABELS}
    np.testing.assert_array_equal(got["maps"], maps)
    np.testing.assert_array_equal(got["mask"], mask)
    np.testing.assert_array_equal(got[f"drawing/{lsd.LABELS[3]}"], drawings[3])
    box = np.load(tmp_path / "a.npz")["box"]
    assert box.tolist() == [10, 26, 5, 31, 40, 50]
    # an empty frame (nothing visible) round-trips too
    lsd.write_frame_file(tmp_path / "e.npz", 0 * maps, 0 * mask, 0 * drawings)
    empty = lsd.read_frame_file(tmp_path / "e.npz", ["maps", "drawing/canny0"])
    assert empty["maps"].shape == (6, 40, 50) and not empty["maps"].any()
    assert empty["drawing/canny0"].shape == (40, 50)
    assert small < 40 * 50 * 68 // 5  # zip + npy headers are ~200 bytes per member
