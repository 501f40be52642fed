"""Line-set renders (#28) like single-set renders: farm chunks equal one run byte for byte
(chunk-safe stroke identity per set), and any ``--size W×H`` (tiles at the model's density, each
set's layer redrawn at the delivery size and snapped to that set's own mesh lines)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import linestyle as ls
import numpy as np
import pytest
from linestyle.keyframes import Keyframes
from linestyle.linesets import LineSets, composite, generate_sets, render_line_sets, set_maps
from linestyle.testing.linesets import write_character_and_set
from linestyle.usd import save_keyframes
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"
HERO = {"hero": ["/Root/Character"]}


@pytest.fixture(scope="module")
def tiny():
    if not (TINY / "manifest.json").is_file():
        pytest.skip("tests/data/tiny_model missing: run tests/data/make_tiny_model.py")
    return ls.load_model(TINY, threads=1)


@pytest.fixture(scope="module")
def shot(tmp_path_factory, tiny) -> Path:
    """The character-and-set shot with its sets and one keyframe per set in the sidecar."""
    path = write_character_and_set(tmp_path_factory.mktemp("lsr") / "shot.usda", 6)
    names = sorted(tiny.presets)
    keys = Keyframes()
    keys.add(0, tiny.presets[names[0]], line_set="hero")
    keys.add(0, tiny.presets[names[-1]])
    keys.add(3, tiny.presets[names[len(names) // 2]], line_set="hero")
    save_keyframes(path, keys, line_sets=LineSets(HERO))
    return path


def _cli(*args):
    from click.testing import CliRunner
    from linestyle.cli import main

    result = CliRunner().invoke(main, ["-q", *map(str, args)], catch_exceptions=False)
    assert result.exit_code == 0, result.stderr[-3000:]
    return result


def _files(folder: Path) -> dict:
    """Every output file under ``folder`` (caches and the manifest aside) → sha256."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and ".linestyle-cache" not in p.parts and p.name != "linestyle-render.json"
        and not p.name.startswith(".")
    }  # fmt: skip


def test_line_set_chunks_equal_one_run_byte_for_byte(shot, tmp_path):
    """Stroke identity is history: a chunk that starts inside a tracking segment replays from the
    segment's anchor, per set, so its PNG layers, SVG groups (stroke ids) and the USD curve
    scopes equal those of one run over the shot."""
    common = ["--model", TINY, "--line-sets", "--stroke-style", "brushy", "--svg",
              "--stroke-reset", 2, "--renderer", "embree"]  # fmt: skip
    one = tmp_path / "one"
    _cli("render", shot, "-o", one, "--frames", "0:5", "--usd-curves", one / "c.usda", *common)
    farm = tmp_path / "farm"
    replayed = []
    for chunk in ("3:5", "1:1", "0:0", "2:2"):  # out of order, as farm tasks finish
        r = _cli("render", shot, "-o", farm, "--frames", chunk, "--usd-curves",
                 farm / "c.usda", "--json", *common)  # fmt: skip
        replayed.append(json.loads(r.stdout)["replayed"])
    # anchors: the hero's 0, 2, 3, 4 (keyframes 0, 3; every 2nd), the set's 0, 2, 4 — so 3:5
    # replays frame 2 (for the set), 1:1 replays 0
    assert replayed == [1, 1, 0, 0]
    a, b = _files(one), _files(farm)
    assert len(a) == 6 * (1 + 2 + 1 + 1) + 1  # composite, 2 layers, layers.json, svg; curves
    assert a == b
    svg = (one / "frame.0003.svg").read_text()
    assert 'data-line-set="hero"' in svg and 'data-id="s1-' in svg  # ids of a later segment


def test_line_set_render_without_replay_differs(shot, tmp_path):
    """The equality above is not vacuous: the stroke ids of a chunk rendered without its replay
    (its own first frame as the anchor) differ from one run's."""
    from linestyle.linesets_io import LineSetStrokes

    seq = ls.open_stage(shot)
    model = ls.load_model(TINY, threads=1)
    frames = {f.time: f for f in render_line_sets(seq, model, LineSets(HERO), size=model.size)}

    def last(times, anchors):  # noqa: E306
        vec = LineSetStrokes(seq, model.size, ["default", "hero"], "brushy",
                             anchors={"default": anchors, "hero": anchors})  # fmt: skip
        for t in times:
            vec.frame(frames[t])
        strokes = vec.strokes["hero"][times[-1]]
        return [s.id for s in strokes], np.concatenate([s.points for s in strokes])

    def same(a, b):  # noqa: E306
        return a[0] == b[0] and a[1].shape == b[1].shape and np.array_equal(a[1], b[1])

    full = last([0.0, 1.0, 2.0, 3.0], [0.0])
    assert same(last([0.0, 1.0, 2.0, 3.0], [0.0]), full)  # deterministic
    assert same(last([2.0, 3.0], [0.0, 2.0]), last([0.0, 1.0, 2.0, 3.0], [0.0, 2.0]))  # anchored
    assert not same(last([2.0, 3.0], [0.0]), full)  # no replay: another history


def test_tiled_sets_equal_each_sets_own_tiled_drawing(shot, tiny):
    """Above the model's size a set runs only on the tiles it is seen in; the blend equals the
    set's full tiled drawing (every tile) up to what the model draws on a blank tile."""
    from linestyle.delivery import generate_tiled
    from linestyle.maps import geometry_maps

    seq = ls.open_stage(shot)
    work = (150, 64)  # three 64-px tiles across
    maps = geometry_maps(seq, 3, size=work)
    labels = LineSets(HERO).assign(seq).pixel_labels(seq.frame(3), maps.visibility.face_id)
    names = sorted(tiny.presets)
    z = np.stack([tiny.presets[names[0]], tiny.presets[names[-1]]])
    per_frame = [(maps.data, labels, maps.visibility.depth)]
    got = generate_sets(tiny, per_frame, [(0, 0), (0, 1)], z)
    zero = np.zeros((2, 6, 64, 64), np.float32)
    blank = float(tiny.generate(tiny.encode_geometry(zero), z, zero).max())
    for p, i in enumerate((0, 1)):
        want = generate_tiled(tiny, set_maps(maps.data, labels, i), z[p])
        assert got[p].shape == (64, 150)
        assert np.abs(got[p] - want).max() <= blank + 1e-5
        assert (labels == i).any() and got[p].max() > 0.1


def test_line_sets_at_any_size_deliver_each_layer_at_that_size(shot, tiny, tmp_path):
    """``--line-sets --size 160x96`` (a 5:3 frame from a square camera, twice the tiny model's
    density across): every layer at 160x96, no background ink inside the character, the composite
    is the layers over each other; the CLI writes the same files at that size."""
    seq = ls.open_stage(shot)
    size = (160, 96)
    frames = list(render_line_sets(seq, tiny, LineSets(HERO), size=size, times=[2, 5]))
    for f in frames:
        assert f.composite.shape == (96, 160)
        assert {k: v.shape for k, v in f.layers.items()} == {
            "default": (96, 160),
            "hero": (96, 160),
        }
        front = ndimage.binary_erosion(f.masks["hero"], iterations=1)
        assert front.sum() > 200 and f.masks["hero"].shape == (96, 160)
        assert f.layers["default"][front].max(initial=0.0) == 0.0
        assert f.layers["hero"].sum() > 5 and f.layers["default"].sum() > 5
        assert np.allclose(f.composite, composite([f.layers[n] for n in f.order]))
    out = tmp_path / "big"
    _cli("render", shot, "-o", out, "--model", TINY, "--line-sets", "--size", "160x96",
         "--frames", "2:2", "--svg")  # fmt: skip
    from PIL import Image

    assert Image.open(out / "frame.0002.png").size == size
    assert Image.open(out / "hero" / "frame.0002.png").size == size
    assert 'width="160" height="96"' in (out / "frame.0002.svg").read_text()
