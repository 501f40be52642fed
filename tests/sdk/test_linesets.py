"""Line sets (#28): definitions in the sidecar, keyframes per set, scene-wide visibility with the other
sets occluding, depth-order composite, per-set PNG / SVG / USD layers, per-set embedding — on a
generated shot of a character crossing in front of a detailed rippled torus."""

from __future__ import annotations

import json
import logging
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import linestyle as ls
import numpy as np
import pytest
from linestyle.errors import DrawingError, KeyframeError
from linestyle.keyframes import Keyframes
from linestyle.linesets import (
    LineSetError,
    LineSets,
    composite,
    embed_line_set,
    npr_line_sets,
    render_line_sets,
    set_drawing,
    set_maps,
)
from linestyle.testing.linesets import write_character_and_set
from linestyle.usd import load_style, save_keyframes
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"
FRAMES = 16
HERO = {"hero": ["/Root/Character"]}
SILHOUETTE = {"contours": 0}
ALL = {"contours": 0, "suggestive": 0, "ridges": 0, "valleys": 0, "apparent": 0}


@pytest.fixture(scope="module")
def shot(tmp_path_factory) -> Path:
    return write_character_and_set(tmp_path_factory.mktemp("linesets") / "shot.usda", FRAMES)


@pytest.fixture(scope="module")
def seq(shot):
    return ls.open_stage(shot)


@pytest.fixture(scope="module")
def tiny():
    if not (TINY / "manifest.json").is_file():
        pytest.skip("tests/data/tiny_model missing: run tests/data/make_tiny_model.py")
    return ls.load_model(TINY, threads=2)


def _cli(*args, check=True):
    """Run ``linestyle -q ARGS`` in this process (returncode, stdout, stderr like subprocess)."""
    from click.testing import CliRunner
    from linestyle.cli import main

    result = CliRunner().invoke(main, ["-q", *map(str, args)], catch_exceptions=False)
    out = subprocess.CompletedProcess(args, result.exit_code, result.stdout, result.stderr)
    if check:
        assert out.returncode == 0, out.stderr[-3000:]
    return out


def _front_interior(mask: np.ndarray) -> np.ndarray:
    """The front set's mask less its 1-px anti-aliasing rim."""
    return ndimage.binary_erosion(mask, iterations=1)


# -- definitions ---------------------------------------------------------------------------------


def test_line_sets_validate_names_and_paths_and_round_trip_json():
    sets = LineSets({"hero": ["/Root/Character"], "props": ["/Root/Cup", "/Root.collection:p"]})
    assert sets.keys == ["", "hero", "props"]
    assert LineSets.from_json(sets.to_json()) == sets
    assert sets.check("default") == "" and sets.check("hero") == "hero"
    with pytest.raises(LineSetError, match="not valid"):
        LineSets({"my set": ["/Root"]})
    with pytest.raises(LineSetError, match="default set"):
        LineSets({"default": ["/Root"]})
    with pytest.raises(LineSetError, match="absolute prim path"):
        LineSets({"hero": ["Root/Character"]})
    with pytest.raises(LineSetError, match="no line set 'villain'.*keyframes line-set"):
        sets.check("villain")
    with pytest.raises(LineSetError, match="valid JSON"):
        LineSets.from_json("{not json")


def test_sets_resolve_prim_paths_and_collections_to_face_labels(seq):
    frame = seq.frame(0)
    by_path = LineSets(HERO).assign(seq)
    by_collection = LineSets({"hero": ["/Root.collection:character"]}).assign(seq)
    assert (
        by_path.mesh_set
        == by_collection.mesh_set
        == {
            "/Root/Character/Body": 1,
            "/Root/Character/Head": 1,
        }
    )
    labels = by_path.face_labels(frame)
    ranges = {r.path: (r.face_start, r.face_stop) for r in frame.meshes}
    a, b = ranges["/Root/Set/Wall"]
    assert (labels[a:b] == 0).all()
    for name in ("/Root/Character/Body", "/Root/Character/Head"):
        a, b = ranges[name]
        assert (labels[a:b] == 1).all()


def test_bad_sets_fail_in_one_line_naming_the_set_and_prim(seq):
    with pytest.raises(LineSetError, match=r"line set 'hero': no prim at /Root/Nobody"):
        LineSets({"hero": ["/Root/Nobody"]}).assign(seq)
    with pytest.raises(LineSetError, match="no collection /Root.collection:nope"):
        LineSets({"hero": ["/Root.collection:nope"]}).assign(seq)
    with pytest.raises(LineSetError, match="Body is in line sets 'a' and 'b'"):
        LineSets({"a": ["/Root/Character"], "b": ["/Root/Character/Body"]}).assign(seq)


# -- keyframes per set and the sidecar -------------------------------------------------------------


def test_keyframes_belong_to_a_set_and_interpolate_per_set():
    keys = Keyframes()
    keys.add(0, np.zeros(4))
    keys.add(0, np.ones(4), line_set="hero")
    keys.add(10, np.full(4, 3.0), line_set="hero")
    assert keys.line_sets == ["", "hero"] and len(keys) == 3
    assert keys[(0, "hero")].code.tolist() == [1, 1, 1, 1] and keys[0].code.tolist() == [0] * 4
    with pytest.raises(KeyframeError, match="several line sets"):
        keys.codes_at([5])
    assert keys.of_set("hero").at(5).tolist() == [2.0] * 4
    assert keys.of_set("").at(5).tolist() == [0.0] * 4
    again = Keyframes.from_json(keys.to_json())
    assert again == keys and again[(10, "hero")].line_set == "hero"
    keys.remove(0, "hero")
    assert keys.of_set("hero").times == [10.0] and 0 in keys
    with pytest.raises(KeyframeError, match="no keyframe at frame 0 of line set 'hero'"):
        keys.remove(0, "hero")


def test_sidecar_stores_sets_and_the_set_of_every_keyframe(shot, tmp_path):
    local = tmp_path / "shot.usda"
    local.write_bytes(shot.read_bytes())
    keys = Keyframes()
    keys.add(2, np.arange(4, dtype=np.float32))
    keys.add(2, np.ones(4), line_set="hero")
    with pytest.raises(KeyframeError, match="line set 'hero', which is not defined"):
        save_keyframes(local, keys)
    side = save_keyframes(local, keys, line_sets=LineSets(HERO))
    text = side.read_text()
    assert "lineStyle:lineSets" in text and "lineStyle:keyframes:lineSets" in text
    style = load_style(local)
    assert style.settings.line_sets == HERO
    assert style.keyframes == keys
    # keyframes of the default set only: the optional per-keyframe attribute is not written
    only = Keyframes({2: np.zeros(4)})
    save_keyframes(local, only)
    assert "lineStyle:keyframes:lineSets" not in side.read_text()
    assert load_style(local).settings.line_sets == HERO  # kept when not given


# -- rendering: occlusion, layers, composite --------------------------------------------------------


def test_npr_line_sets_occlusion_on_every_frame(seq):
    size = (128, 128)
    sets = LineSets(HERO)
    sel = {"hero": SILHOUETTE, "default": ALL}
    inside = []
    for t in seq.time_codes:
        frame, lines = npr_line_sets(seq, t, size, sets, sel)
        front = _front_interior(frame.masks["hero"])
        assert front.sum() > 100, "the character is in view on every frame"
        back = frame.layers["default"]
        inside.append(float(back[front].max(initial=0.0)))
        assert back.sum() > 20 and frame.layers["hero"].sum() > 20
        # set styles: the hero has silhouettes only, the set every family
        assert lines["hero"].families == ["contours"]
        assert {"ridges", "suggestive"} <= set(lines["default"].families)
        # the composite is the layers composited farthest first; the hero is nearer
        assert frame.order == ["default", "hero"]
        want = composite([frame.layers[n] for n in frame.order])
        assert np.abs(frame.composite - want).max() == 0
    assert max(inside) == 0.0, f"background ink inside the character: {inside}"


def test_npr_line_set_drops_only_the_occluded_background_lines(seq):
    size = (128, 128)
    sets = LineSets(HERO)
    frame, lines = npr_line_sets(seq, 6, size, sets, {"hero": ALL, "default": ALL})
    whole = ls.npr.draw(
        ls.npr.extract(seq, 6, size, lines=tuple(ALL)).select({**ALL, "boundaries": 0})
    )
    # drawn one set at a time with the whole scene occluding, the union is the scene's drawing
    assert np.abs(np.maximum(frame.layers["hero"], frame.layers["default"]) - whole).mean() < 2e-3


def test_model_line_sets_occlude_composite_and_use_each_sets_style(seq, tiny):
    sets = LineSets(HERO)
    names = sorted(tiny.presets)
    keys = Keyframes()
    keys.add(0, tiny.presets[names[0]], line_set="hero")
    keys.add(0, tiny.presets[names[-1]])
    frames = list(render_line_sets(seq, tiny, sets, keys, size=tiny.size))
    assert [f.time for f in frames] == seq.time_codes
    data = ls.geometry_maps(seq, 4, size=tiny.size)
    for f in frames:
        assert set(f.layers) == {"default", "hero"}
        assert f.layers["default"][_front_interior(f.masks["hero"])].max(initial=0) == 0
        want = composite([f.layers[n] for n in f.order])
        assert np.allclose(f.composite, want)
    # a set's layer is the generator on that set's own maps (the rest of the scene: background)
    f4 = frames[4]
    labels = sets.assign(seq).pixel_labels(seq.frame(4), data.visibility.face_id)
    hero_maps = set_maps(data.data, labels, 1)
    g = tiny.encode_geometry(hero_maps)
    alone = tiny.generate(g, tiny.presets[names[0]], hero_maps)
    alone = np.where((labels >= 0) & (labels != 1), 0.0, alone)
    assert np.allclose(f4.layers["hero"], alone, atol=1e-5)
    assert (hero_maps[:, labels != 1] == 0).all()


def test_visibility_is_computed_once_per_frame_for_every_set(seq, tiny, monkeypatch):
    from linestyle.maps import sequence_normalisation
    from linestyle.raster import Rasterizer

    sequence_normalisation(seq, tiny.size)  # once per shot (cached), not per frame
    calls = []
    original = Rasterizer.render

    def counting(self, frame):
        calls.append(float(frame.time))
        return original(self, frame)

    monkeypatch.setattr(Rasterizer, "render", counting)
    three = LineSets({"hero": ["/Root/Character/Body"], "head": ["/Root/Character/Head"]})
    frames = list(render_line_sets(seq, tiny, three, None, tiny.size, [1, 2, 3], style=None))
    assert sorted(calls) == [1.0, 2.0, 3.0]
    assert all(set(f.layers) == {"default", "hero", "head"} for f in frames)
    assert ls.LineSets is LineSets and ls.render_line_sets is render_line_sets


def test_render_line_sets_cli_writes_layers_svg_groups_and_usd_scopes(shot, tmp_path):
    local = tmp_path / "shot.usda"
    local.write_bytes(shot.read_bytes())
    keys = Keyframes()
    model = ls.load_model(TINY)
    keys.add(0, model.presets[sorted(model.presets)[0]], line_set="hero")
    save_keyframes(local, keys, line_sets=LineSets(HERO))
    out = tmp_path / "out"
    usd = tmp_path / "curves.usda"
    _cli(
        "render",
        local,
        "-o",
        out,
        "--model",
        TINY,
        "--line-sets",
        "--frames",
        "2:4",
        "--svg",
        "--usd-curves",
        usd,
    )
    from PIL import Image
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(usd))
    for t in (2, 3, 4):
        meta = json.loads((out / f"frame.{t:04d}.layers.json").read_text())
        assert meta["order"] == ["default", "hero"]
        comp = 1.0 - np.asarray(Image.open(out / f"frame.{t:04d}.png").convert("L")) / 255.0
        layers = []
        for name in meta["order"]:
            rgba = np.asarray(Image.open(out / meta["layers"][name]))
            assert rgba.shape[-1] == 4 and (rgba[..., :3] == 0).all()  # black ink, alpha = ink
            layers.append(rgba[..., 3] / 255.0)
        assert np.abs(composite(layers) - comp).max() <= 2.5 / 255
        root = ET.parse(out / f"frame.{t:04d}.svg").getroot()
        groups = {g.get("id"): g for g in root.iter("{http://www.w3.org/2000/svg}g")}
        assert set(groups) == {"default", "hero"}
        for name, g in groups.items():
            paths = g.findall("{http://www.w3.org/2000/svg}path")
            curves = UsdGeom.BasisCurves(stage.GetPrimAtPath(f"/LineStyle/LineSets/{name}/Strokes"))
            assert curves.GetPrim().GetParent().GetTypeName() == "Scope"
            counts = curves.GetCurveVertexCountsAttr().Get(t)
            assert len(counts) == len(paths) > 0  # the same strokes in both files
    # without --line-sets the set keyframes are not used and one frame per time is written
    plain = tmp_path / "plain"
    _cli("render", local, "-o", plain, "--model", TINY, "--frames", "2:2")
    assert sorted(p.name for p in plain.glob("frame.*")) == ["frame.0002.png"]


def test_cli_line_set_definitions_and_errors(shot, tmp_path):
    local = tmp_path / "shot.usda"
    local.write_bytes(shot.read_bytes())
    r = _cli("render", local, "-o", tmp_path / "o", "--model", TINY, "--line-sets", check=False)
    assert r.returncode == 2 and "no line sets in the sidecar" in r.stderr
    r = _cli("keyframes", "line-set", local, "hero", "/Root/Nobody", check=False)
    assert r.returncode == 2 and "no prim at /Root/Nobody" in r.stderr
    _cli("keyframes", "line-set", local, "hero", "/Root.collection:character")
    code = tmp_path / "z.npy"
    np.save(code, np.zeros(ls.load_model(TINY).z_dim, np.float32))
    r = _cli(
        "keyframes",
        "add",
        local,
        "--frame",
        1,
        "--code",
        code,
        "--line-set",
        "villain",
        check=False,
    )
    assert r.returncode == 2 and "no line set 'villain'" in r.stderr
    _cli("keyframes", "add", local, "--frame", 1, "--code", code, "--line-set", "hero")
    # a drawing over the whole scene, embedded for the hero: the ink off the hero is ignored
    seq = ls.open_stage(local)
    frame, _ = npr_line_sets(seq, 2, (64, 64), LineSets({"hero": ["/Root/Character"]}),
                             {"*": ALL})  # fmt: skip
    drawing = tmp_path / "whole.png"
    ls.imaging.write_drawing(drawing, frame.composite)
    r = _cli("keyframes", "add", local, "--frame", 2, "--drawing", drawing, "--line-set", "hero",
             "--model", TINY)  # fmt: skip
    notice = [line for line in r.stderr.splitlines() if "ignored" in line]
    assert (
        len(notice) == 1
        and "line set 'hero'" in notice[0]
        and "% of the drawing's ink" in notice[0]
    )
    r = _cli("keyframes", "remove", local, "--frame", 2, "--line-set", "hero")
    listing = _cli("keyframes", "list", local).stdout
    assert "line set hero: /Root.collection:character  (1 keyframe(s))" in listing
    assert "[hero]" in listing
    r = _cli("keyframes", "line-set", local, "hero", "--remove", check=False)
    assert r.returncode == 2 and "has 1 keyframe(s); remove them first" in r.stderr
    r = _cli(
        "render", local, "-o", tmp_path / "o", "--line-sets", "--keyframe", "1=x.png", check=False
    )
    assert r.returncode == 2 and "--keyframe cannot be combined with --line-sets" in r.stderr
    _cli("keyframes", "remove", local, "--frame", 1, "--line-set", "hero")
    _cli("keyframes", "line-set", local, "hero", "--remove")
    assert load_style(local).settings.line_sets is None


def test_npr_cli_line_sets_write_layers_and_svg_groups(shot, tmp_path):
    local = tmp_path / "shot.usda"
    local.write_bytes(shot.read_bytes())
    _cli("keyframes", "line-set", local, "hero", "/Root/Character")
    out = tmp_path / "npr"
    _cli(
        "npr",
        local,
        "-o",
        out,
        "--frames",
        "5:5",
        "--size",
        128,
        "--svg",
        "--line-set",
        "hero=contours",
        "--line-set",
        "default=contours,ridges,valleys",
    )
    assert (out / "hero" / "npr_0005.png").is_file() and (
        out / "default" / "npr_0005.png"
    ).is_file()
    root = ET.parse(out / "npr_0005.svg").getroot()
    ids = [g.get("id") for g in root.iter("{http://www.w3.org/2000/svg}g")]
    assert ids == ["default", "hero"]
    r = _cli("npr", local, "-o", out, "--line-set", "nobody=contours", check=False)
    assert r.returncode == 2 and "no line set 'nobody'" in r.stderr


# -- embedding a set's keyframe -----------------------------------------------------------------------


class _Spy:
    """A model that records what embedding hands it."""

    def __init__(self, model):
        self.model = model
        self.seen = []

    def __getattr__(self, name):
        return getattr(self.model, name)

    def encode_style(self, drawing, maps):
        self.seen.append((np.array(drawing), np.array(maps)))
        return self.model.encode_style(drawing, maps)


def test_embedding_uses_the_sets_maps_and_reports_ignored_ink(seq, tiny, caplog):
    size = tiny.size
    sets = LineSets(HERO)
    frame, _ = npr_line_sets(seq, 5, size, sets, {"hero": ALL, "default": ALL})
    drawing = frame.composite  # drawn over the whole scene
    maps = ls.geometry_maps(seq, 5, size=size)
    labels = sets.assign(seq).pixel_labels(seq.frame(5), maps.visibility.face_id)
    spy = _Spy(tiny)
    with caplog.at_level(logging.WARNING, logger="linestyle.linesets"):
        z, report, ignored = embed_line_set(
            spy, drawing, maps, labels, 1, "hero", method="stylenet"
        )
    kept, expect = set_drawing(drawing, labels, 1, 2.0 * ls.npr.default_width(size) + 1.0)
    assert ignored == pytest.approx(expect) and 0.2 < ignored < 0.95
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and f"{100 * ignored:.1f}% of the drawing's ink" in lines[0]
    assert "'hero'" in lines[0]
    _, seen_maps = spy.seen[0]
    assert (seen_maps[:, labels != 1] == 0).all() and np.abs(seen_maps[:, labels == 1]).sum() > 0
    assert z.shape == (tiny.z_dim,)
    with pytest.raises(DrawingError, match="no ink on line set 'hero'"):
        far = (ndimage.distance_transform_edt(labels != 1) > 10).astype(np.float32)
        embed_line_set(tiny, far, maps, labels, 1, "hero", method="stylenet")
