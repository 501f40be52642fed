"""Making the training set (labels, composition, resume, shards, errors) and the torch pairs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import linestyle.dataset as lsd
import numpy as np
import pytest
import torch
from click.testing import CliRunner
from linestyle.errors import DatasetError
from linestyle.testing.stages import write_empty, write_turntable
from linestyle_training.cli import main as train_main
from linestyle_training.data import make
from linestyle_training.data.synthetic import synthetic_layers, synthetic_maps
from linestyle_training.data.torch_dataset import Augment, DatasetSource, PairDataset

ROOT = Path(__file__).resolve().parents[2]
SIZE = (64, 64)


@pytest.fixture(scope="module")
def stage(tmp_path_factory) -> Path:
    return write_turntable(tmp_path_factory.mktemp("stage") / "turntable.usda", frames=6)


@pytest.fixture(scope="module")
def full(stage, tmp_path_factory) -> Path:
    """A complete synthetic-source dataset of the 6-frame turntable (one worker)."""
    out = tmp_path_factory.mktemp("full") / "data"
    make.generate(make.plan_dataset([stage], size=SIZE, source="synthetic"), out)
    return out


def _arrays(folder: Path) -> dict:
    data = lsd.open(folder)
    return {key: lsd.read_frame_file(data.path(i)) for i, key in enumerate(data.frames)}


def _assert_same_frames(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for key in a:
        assert a[key].keys() == b[key].keys()
        for name in a[key]:
            np.testing.assert_array_equal(a[key][name], b[key][name], err_msg=f"{key} {name}")


# -- acceptance: 68 labelled drawings, the same label from the same levels -----------------------
def test_every_frame_has_68_drawings_with_their_labels(full):
    data = lsd.open(full)
    assert len(data) == 6 and data.manifest["complete"]
    assert data.labels == list(lsd.LABELS)
    members = lsd.read_frame_file(data.path(0))
    drawings = sorted(k.split("/", 1)[1] for k in members if k.startswith("drawing/"))
    assert drawings == sorted(lsd.LABELS)
    assert members["maps"].dtype == np.float16 and members["maps"].shape == (6, 64, 64)
    assert all(members[f"drawing/{label}"].dtype == np.uint8 for label in lsd.LABELS)
    manifest = data.manifest
    assert manifest["code_version"]["linestyle"]
    assert manifest["shots"]["turntable"]["normalisation"]["source"] == "synthetic"
    assert "npr_thresholds" in manifest["shots"]["turntable"]
    assert manifest["bytes_per_frame"] > 0


def test_the_same_label_at_two_frames_is_built_from_the_same_levels(full):
    data = lsd.open(full)
    for label in ("sc1-rv2-ar3", "sc0-rv0-ar0", "sc3-rv1-ar2"):
        style = lsd.parse_label(label)
        for i, (_, t) in enumerate(data.frames):
            layers = {
                k: np.rint(v * 255).astype(np.uint8) for k, v in synthetic_layers(SIZE, t).items()
            }
            np.testing.assert_array_equal(
                data.drawing_uint8(i, label), lsd.compose(layers, label), err_msg=f"{label} @ {t}"
            )
            ink = data.drawing(i, label)
            # The synthetic levels are separate lines: the label's own are inked, the others not.
            for level in range(4):
                row = int((0.15 + 0.05 * level) * SIZE[1])
                col = int((0.15 + 0.05 * level) * SIZE[0])
                assert (ink[row, 40:60].mean() > 0.5) == (level == style.sc)
                assert (ink[40:60, col].mean() > 0.5) == (level == style.rv)


def test_canny_levels_go_from_many_edges_to_few(full):
    data = lsd.open(full)
    ink = [data.drawing(0, f"canny{c}").sum() for c in range(4)]
    assert ink[0] > 0
    assert all(a >= b for a, b in zip(ink, ink[1:]))
    # the levels are nested, and the shaded disc's edges are its silhouette
    for c in range(3):
        assert (data.drawing(0, f"canny{c}") >= data.drawing(0, f"canny{c + 1}")).all()
    from scipy import ndimage

    _, mask = synthetic_maps(SIZE, 0.0)
    near = ndimage.binary_dilation(mask ^ ndimage.binary_erosion(mask), iterations=2)
    canny = data.drawing(0, "canny0")
    assert canny[near].sum() > 0.9 * canny.sum()


def test_two_workers_equal_one(full, stage, tmp_path):
    out = tmp_path / "w2"
    make.generate(make.plan_dataset([stage], size=SIZE, source="synthetic"), out, workers=2)
    _assert_same_frames(_arrays(full), _arrays(out))


# -- acceptance: resume after a kill -------------------------------------------------------------
def _cli(args, env_extra=None):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(str(ROOT / p) for p in ("sdk", "training", "export"))
    env.update(env_extra or {})
    code = "import sys; from linestyle_training.cli import main; sys.exit(main())"
    return [sys.executable, "-c", code, *args], env


def test_resume_after_a_kill_leaves_a_correct_duplicate_free_set(full, stage, tmp_path):
    out = tmp_path / "killed"
    args = ["-q", "dataset", str(stage), "-o", str(out), "--size", "64", "--source", "synthetic"]
    cmd, env = _cli(args, {"LINESTYLE_SYNTHETIC_DELAY": "0.6"})
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    manifest = out / "manifest.json"
    deadline = time.monotonic() + 60
    recorded = 0
    while time.monotonic() < deadline and proc.poll() is None:
        if manifest.is_file():
            try:
                recorded = len(json.loads(manifest.read_text())["frames"])
            except (ValueError, KeyError):
                recorded = 0
            if recorded >= 2:
                break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    partial = json.loads(manifest.read_text())
    assert 2 <= len(partial["frames"]) < 6 and not partial["complete"]

    cmd, env = _cli(args)
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    final = json.loads(manifest.read_text())
    keys = [(e["shot"], e["time"]) for e in final["frames"]]
    assert final["complete"] and len(keys) == 6 and len(set(keys)) == 6
    on_disk = sorted(p.relative_to(out).as_posix() for p in (out / "frames").rglob("*"))
    assert on_disk == sorted({"frames/turntable"} | {e["file"] for e in final["frames"]})
    _assert_same_frames(_arrays(full), _arrays(out))


def test_a_frame_written_but_not_recorded_is_redone_once(full, stage, tmp_path):
    """A kill between a frame's rename and its record leaves an unrecorded file (and maybe a
    temporary): the next run rewrites that frame, removes the temporary, records each frame once."""
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(full, out)
    manifest = json.loads((out / "manifest.json").read_text())
    dropped = manifest["frames"].pop(3)
    manifest["complete"] = False
    (out / "manifest.json").write_text(json.dumps(manifest))
    (out / "frames" / "turntable" / ".0004.npz.abc.tmp").write_bytes(b"half a frame")
    calls = []
    final = make.generate(
        make.plan_dataset([stage], size=SIZE, source="synthetic"), out, progress=calls.append
    )
    assert len(calls) == 1 and final["complete"]
    assert [e["file"] for e in final["frames"]].count(dropped["file"]) == 1
    assert not list((out / "frames").rglob("*.tmp"))
    _assert_same_frames(_arrays(full), _arrays(out))


def test_a_second_concurrent_run_is_refused(full, stage):
    import fcntl

    with open(full / ".lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(DatasetError, match="another `linestyle-train dataset` is writing"):
            make.generate(make.plan_dataset([stage], size=SIZE, source="synthetic"), full)


# -- acceptance: shards merged equal one full run ------------------------------------------------
def test_two_shards_merged_equal_one_full_run(full, stage, tmp_path):
    plan = make.plan_dataset([stage], size=SIZE, source="synthetic")
    parts = []
    for i in range(2):
        part = tmp_path / f"part{i}"
        m = make.generate(plan, part, shard=f"{i}/2")
        assert m["complete"] and m["shard"] == {"index": i, "count": 2}
        assert len(m["frames"]) == 3
        parts.append(part)
    assert not {
        e["time"] for e in json.loads((parts[0] / "manifest.json").read_text())["frames"]
    } & {e["time"] for e in json.loads((parts[1] / "manifest.json").read_text())["frames"]}
    merged = make.merge(parts, tmp_path / "merged")
    assert merged["complete"] and merged["shard"] is None
    _assert_same_frames(_arrays(full), _arrays(tmp_path / "merged"))
    # the reader takes the shard folders directly, too
    both = lsd.open(parts)
    assert both.frames == lsd.open(full).frames
    # merging a shard of another dataset is refused
    other = tmp_path / "other"
    make.generate(make.plan_dataset([stage], size=(32, 32), source="synthetic"), other, shard="0/2")
    with pytest.raises(DatasetError, match="not a shard of the same dataset"):
        make.merge([parts[0], other], tmp_path / "merged2")


# -- errors ---------------------------------------------------------------------------------------
def _run(args):
    result = CliRunner().invoke(train_main, args)
    return result.exit_code, (result.stderr if hasattr(result, "stderr") else result.output)


def test_config_mismatch_is_refused_in_one_line(full, stage):
    code, err = _run(
        ["dataset", str(stage), "-o", str(full), "--size", "32", "--source", "synthetic"]
    )
    assert code == 2
    line = err.strip().splitlines()[-1]
    assert line.startswith("error: ") and "holds a different dataset" in line and "size" in line
    assert len(err.strip().splitlines()) == 1
    # the same command resumes (nothing to do) instead
    code, _ = _run(
        ["-q", "dataset", str(stage), "-o", str(full), "--size", "64", "--source", "synthetic"]
    )
    assert code == 0


def test_stage_without_mesh_and_bad_shard_are_one_line_errors(stage, tmp_path):
    empty = write_empty(tmp_path / "empty.usda", camera_only=True)
    code, err = _run(["dataset", str(empty), "-o", str(tmp_path / "d"), "--source", "synthetic"])
    assert code == 2 and "no visible render mesh" in err and len(err.strip().splitlines()) == 1
    for spec, words in (("2/2", "0..n-1"), ("a/b", "not i/n"), ("1/0", "0..n-1")):
        code, err = _run(["dataset", str(stage), "-o", str(tmp_path / "d"), "--shard", spec])
        assert code == 2 and words in err and len(err.strip().splitlines()) == 1
    code, err = _run(["dataset", str(tmp_path / "nope.usda"), "-o", str(tmp_path / "d")])
    assert code == 2 and "stage not found" in err
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("mine")
    code, err = _run(["dataset", str(stage), "-o", str(tmp_path / "junk"), "--source", "synthetic"])
    assert code == 2 and "not empty" in err


# -- acceptance: augmentations keep maps and drawings aligned ------------------------------------
def test_augmentations_keep_strokes_on_their_geometry(full):
    """The synthetic maps' last channel is the union of all stroke layers (the geometry the strokes
    lie on): after a random affine + flip + crop, every inked pixel of an NPR drawing still sits on
    it — a shift of one pixel would put 1-px strokes off it."""
    pairs = PairDataset(
        full, crop=48, augment=Augment(rotate=30, scale=(0.8, 1.25), hflip=0.5, vflip=0.5), seed=3
    )
    checked = 0
    for index in range(0, len(pairs), 5):
        item = pairs[index]
        for drawing, maps, label in (
            ("drawing_a", "maps_a", "label_x"),
            ("drawing_a2", "maps_a", "label_y"),
            ("drawing_b", "maps_b", "label_x"),
        ):
            if item[label] >= 64:  # Canny edges are not on the stroke geometry
                continue
            ink, geometry = item[drawing][0], item[maps][5]
            on = ink > 0.3
            checked += int(on.sum())
            assert (geometry[on] >= ink[on] - 0.01).all(), (index, drawing)
        assert set(torch.unique(item["mask_a"]).tolist()) <= {0.0, 1.0}
        assert item["maps_a"].shape == (6, 48, 48) and item["drawing_b"].shape == (1, 48, 48)
    assert checked > 1000
    # crops centred on covered pixels mostly see the shape
    assert np.mean([pairs[i]["mask_a"].mean().item() for i in range(0, 60, 3)]) > 0.3


def test_pairs_are_what_the_losses_need(full):
    from linestyle_training.losses import BATCH_KEYS

    pairs = PairDataset(full, augment=None)
    item = pairs[70]  # frame 1, label 2
    assert set(BATCH_KEYS) <= set(item)
    assert item["frame_a"] == 1 and item["frame_b"] != 1 and item["label_x"] == 2
    assert item["label_y"] != item["label_x"]
    data = lsd.open(full)
    # without augmentation the items are the stored arrays
    np.testing.assert_allclose(
        item["drawing_a"][0].numpy(), data.drawing(1, lsd.LABELS[2]), atol=1e-6
    )
    np.testing.assert_allclose(
        item["drawing_b"][0].numpy(), data.drawing(int(item["frame_b"]), lsd.LABELS[2]), atol=1e-6
    )
    np.testing.assert_allclose(item["maps_a"].numpy(), data.maps(1).data, atol=1e-6)
    # deterministic per (seed, epoch, index)
    aug = PairDataset(full, crop=32, seed=5)
    torch.testing.assert_close(aug[11], aug[11])
    aug.set_epoch(1)
    assert not torch.equal(aug[11]["maps_a"], PairDataset(full, crop=32, seed=5)[11]["maps_a"])


def test_training_source_batches(full):
    from linestyle_training.configs import get_config

    config = get_config("tiny", ["resolution=64", "crop_size=32"])
    source = DatasetSource([full], config)
    batch = source.batch(3, np.random.default_rng(0), "cpu")
    again = source.batch(3, np.random.default_rng(0), "cpu")
    assert batch["maps_a"].shape == (3, 6, 32, 32) and batch["drawing_a2"].shape == (3, 1, 32, 32)
    for key in batch:
        torch.testing.assert_close(batch[key], again[key])
    val = source.validation_batch(2, "cpu")
    torch.testing.assert_close(val["maps_a"], source.validation_batch(2, "cpu")["maps_a"])
    assert source.provenance()["frames"] == 6


# -- the real frame source (maps + NPR layers) ----------------------------------------------------
def test_real_npr_frames_are_composed_from_the_frame_layers(tmp_path):
    import linestyle as ls
    from linestyle import npr
    from linestyle.maps import MapMaker

    stage = ROOT / "tests" / "data" / "robot_dance_baked.usdc"
    out = tmp_path / "robot"
    manifest = make.generate(make.plan_dataset([stage], size=SIZE, frames="0:1"), out)
    assert manifest["complete"] and len(manifest["frames"]) == 2
    shot = manifest["shots"]["robot_dance_baked"]
    assert set(shot["sequence_keys"]) == {"normalisation", "npr_thresholds"}
    assert shot["normalisation"]["scales"]["dwkr"] > 0 and shot["npr_thresholds"]["kappa"] > 0
    data = lsd.open(out)
    # the stored constants round-trip through JSON into a new source (what workers and shards get)
    info = {k: shot[k] for k in shot["sequence_keys"]}
    source = make.NPRSource(ls.open_stage(stage), SIZE, info=json.loads(json.dumps(info)))
    fresh = ls.open_stage(stage)
    assert source.seq.cache[npr.levels.CACHE_KEY] == npr.levels.for_sequence(fresh)
    assert source.maker.normalisation == MapMaker(fresh, SIZE).normalisation
    for i, (_, t) in enumerate(data.frames):
        maps_data, maps_mask, layers = source.frame(t)
        maps = type("M", (), {"data": maps_data, "mask": maps_mask})
        quantised = {k: np.rint(np.clip(v, 0, 1) * 255).astype(np.uint8) for k, v in layers.items()}
        for label in ("sc0-rv0-ar0", "sc2-rv1-ar3", "sc3-rv3-ar3"):
            np.testing.assert_array_equal(
                data.drawing_uint8(i, label), lsd.compose(quantised, label)
            )
        stored, mask = data.maps(i)
        np.testing.assert_array_equal(mask, maps.mask)
        np.testing.assert_allclose(stored, maps.data, atol=4e-3, rtol=1e-3)  # float16 storage
        assert data.drawing(i, "sc0-rv0-ar0").sum() >= data.drawing(i, "sc3-rv3-ar3").sum() > 0
        assert data.drawing(i, "canny0").sum() > 0


def test_shared_canny_pass_equals_one_skimage_canny_per_level():
    from linestyle_training.data.canny import canny_drawings, canny_reference

    rng = np.random.default_rng(0)
    for size in (128, 300):
        # squares of rising contrast on a textured ground: each level drops the weakest edges
        image = 0.05 * rng.random((size, size)).astype(np.float32)
        for i, height in enumerate((0.08, 0.2, 0.35, 0.8)):
            y, x = int(size * (0.1 + 0.2 * i)), int(size * 0.2)
            image[y : y + size // 8, x : x + size // 2] += height
        fast, ref = canny_drawings(image), canny_reference(image)
        np.testing.assert_array_equal(fast, ref)
        ink = fast.sum(axis=(1, 2))
        assert ink[0] > ink[3] > 0 and len(set(ink.tolist())) >= 3, ink
        assert all((fast[c] >= fast[c + 1]).all() for c in range(3))


@pytest.mark.slow
def test_real_npr_two_workers_and_two_shards_equal_one_run(tmp_path):
    """Workers and shards get the normalisation and levels measured once and stored."""
    stage = ROOT / "tests" / "data" / "robot_dance_baked.usdc"
    plan = make.plan_dataset([stage], size=SIZE, frames="0:3")
    make.generate(plan, tmp_path / "one")
    make.generate(plan, tmp_path / "two", workers=2)
    for i in range(2):
        make.generate(plan, tmp_path / f"part{i}", shard=(i, 2))
    make.merge([tmp_path / "part0", tmp_path / "part1"], tmp_path / "merged")
    one = _arrays(tmp_path / "one")
    _assert_same_frames(one, _arrays(tmp_path / "two"))
    _assert_same_frames(one, _arrays(tmp_path / "merged"))


def test_preview_contact_sheet(full, tmp_path):
    from linestyle.imaging import read_drawing

    sheet = read_drawing(make.preview(full, tmp_path / "sheet.png"))
    assert sheet.shape == (64 + 4, 8 * (64 + 4))
    assert sheet[:, 68:].max() > 0.9  # strokes are black on white


def test_frame_range_and_step_select_the_frames(stage, tmp_path):
    plan = make.plan_dataset([stage, stage], size=SIZE, frames="1:5", step=2, source="synthetic")
    assert plan.frames == [("turntable", 1.0), ("turntable", 3.0), ("turntable", 5.0)] + [
        ("turntable-2", 1.0),
        ("turntable-2", 3.0),
        ("turntable-2", 5.0),
    ]
    assert make.shard_frames(plan.frames, (1, 4)) == [("turntable", 3.0), ("turntable-2", 5.0)]
    code, err = _run(
        [
            "dataset",
            str(stage),
            "-o",
            str(tmp_path / "d"),
            "--frames",
            "40:50",
            "--source",
            "synthetic",
        ]
    )
    assert code == 2 and "holds no frame" in err
