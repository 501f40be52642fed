"""Line selection in the style code (issue 22, linestyle.selection): the keyframe's line families are
fitted at embedding and re-drawn on every frame's own NPR lines."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import linestyle as ls
import numpy as np
import pytest
from linestyle.errors import BundleError
from linestyle.render import model_fingerprint
from linestyle.selection import (
    BANDS,
    Selection,
    bands_from_layers,
    frame_bands,
    groups_for,
    preset_weights,
    register,
)

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"


def _with_selection(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    manifest = json.loads((dst / "manifest.json").read_text())
    sel = Selection(int(manifest["z_dim"]), tolerance=1.0)  # 1 px at the tiny model's 64²
    manifest["style_code"] = {"selection": sel.as_manifest()}
    (dst / "manifest.json").write_text(json.dumps(manifest, indent=2))
    return dst


@pytest.fixture(scope="module")
def sel_model(tmp_path_factory):
    path = _with_selection(TINY, tmp_path_factory.mktemp("sel") / "bundle")
    return ls.load_model(path, threads=2)


@pytest.fixture(scope="module")
def spot():
    return ls.open_stage(str(SHOT))


# ---- synthetic bands -------------------------------------------------------------------------
def _line(shape, y0, x0, y1, x1, width=1):
    img = np.zeros(shape, np.float32)
    n = int(max(abs(y1 - y0), abs(x1 - x0))) * 2 + 1
    ys = np.linspace(y0, y1, n).round().astype(int)
    xs = np.linspace(x0, x1, n).round().astype(int)
    for d in range(width):
        img[np.clip(ys + d, 0, shape[0] - 1), xs] = 1.0
    return img


def _bands(shape=(96, 96)):
    """contours: a box; sc bands: horizontal lines; rv: vertical; ar: a diagonal that runs along
    the first rv line for half its length (a ridge and an apparent ridge often coincide)."""
    b = np.zeros((13,) + shape, np.float32)
    box = _line(shape, 8, 8, 8, 88) + _line(shape, 88, 8, 88, 88)
    box += _line(shape, 8, 8, 88, 8) + _line(shape, 8, 88, 88, 88)
    b[0] = np.minimum(box, 1)
    for lev in range(4):
        b[1 + lev] = _line(shape, 20 + 6 * lev, 20, 20 + 6 * lev, 76)
        b[5 + lev] = _line(shape, 20, 30 + 12 * lev, 80, 30 + 12 * lev)
    b[9] = np.maximum(_line(shape, 20, 30, 50, 30), _line(shape, 50, 30, 80, 70))  # ar0
    b[10] = _line(shape, 60, 14, 60, 26)
    b[11] = _line(shape, 66, 14, 66, 26)
    b[12] = _line(shape, 72, 14, 72, 26)
    return b


def test_bands_from_layers_are_disjoint_levels_whose_union_is_the_layer():
    shape = (40, 40)
    layers = {"contours": _line(shape, 2, 2, 2, 37)}
    for prefix in ("sc", "rv", "ar"):
        nested = [_line(shape, 10 + 4 * k, 5, 10 + 4 * k, 35) for k in range(4)]
        for lev in range(4):  # level L keeps the lines of levels L..3
            layers[f"{prefix}{lev}"] = np.max(nested[lev:], axis=0)
    b = bands_from_layers(layers)
    assert b.shape == (13,) + shape and BANDS[0] == "contours" and BANDS[1] == "sc0"
    for fi, prefix in enumerate(("sc", "rv", "ar")):
        fam = b[1 + 4 * fi : 5 + 4 * fi]
        assert ((fam >= 0.5).sum(0) <= 1).all()  # disjoint
        for lev in range(4):
            np.testing.assert_array_equal(fam[lev:].max(0), layers[f"{prefix}{lev}"])


def test_fit_reads_the_families_and_levels_a_drawing_has():
    sel = Selection(offset=4)
    b = _bands()
    # contours + suggestive contours from level 1 + ridges/valleys from level 0
    drawing = np.max(b[[0, 2, 3, 4, 5, 6, 7, 8]], axis=0)
    w = sel.fit(drawing, b)
    assert w.shape == (13,)
    np.testing.assert_array_equal(w >= 0.5, np.isin(np.arange(13), [0, 2, 3, 4, 5, 6, 7, 8]))
    # the apparent ridge that half runs along a ridge is not taken for it
    assert w[9] == 0.0


def test_fit_registers_a_drawing_drawn_a_few_pixels_off():
    sel = Selection(offset=4)
    b = _bands()
    drawing = np.max(b[[0, 1, 2, 3, 4]], axis=0)
    moved = np.roll(np.roll(drawing, 5, axis=0), -4, axis=1)
    assert register(moved, b) == (5, -4)
    np.testing.assert_array_equal(sel.fit(moved, b) >= 0.5, sel.fit(drawing, b) >= 0.5)
    # without registration the offset reads another selection (the contours box is missed)
    unregistered = Selection(offset=4, max_shift=0).fit(moved, b) >= 0.5
    assert not unregistered[0] and (unregistered != (sel.fit(drawing, b) >= 0.5)).any()


def test_apply_adds_the_selected_lines_only_and_takes_batches():
    sel = Selection(offset=4)
    b = _bands()
    g = np.full(b.shape[1:], 0.1, np.float32)
    w = np.zeros(13, np.float32)
    w[[1, 5]] = [1.0, 0.5]
    out = sel.apply(g, w, b)
    np.testing.assert_allclose(out, np.maximum(g, np.maximum(b[1], 0.5 * b[5])))
    only_ar = (b[9] >= 0.5) & (b[1] < 0.5)
    assert out[only_ar].max() <= 0.5 + 1e-6  # the unselected ar line is not drawn
    batch = sel.apply(np.stack([g, g]), np.stack([w, np.zeros(13)]), np.stack([b, b]))
    np.testing.assert_allclose(batch[0], out)
    np.testing.assert_allclose(batch[1], g)
    with pytest.raises(BundleError, match="bands have shape"):
        sel.apply(g, w, b[:5])


def test_preset_names_give_their_selection():
    w = preset_weights("sc1-rv0-ar3")
    np.testing.assert_array_equal(np.flatnonzero(w), [0, 2, 3, 4, 5, 6, 7, 8, 12])
    np.testing.assert_array_equal(np.flatnonzero(preset_weights("canny2")), [0])


def test_a_malformed_selection_table_is_one_clear_error(tmp_path):
    path = _with_selection(TINY, tmp_path / "b")
    m = json.loads((path / "manifest.json").read_text())
    m["style_code"]["selection"]["offset"] = 3
    (path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(BundleError, match="re-export the bundle"):
        ls.load_model(path)


# ---- a bundle with line selection ------------------------------------------------------------
def test_model_codes_carry_the_selection(sel_model, spot):
    plain = ls.load_model(TINY)
    m = sel_model
    assert m.z_dim == plain.z_dim + 13 and m.net_z_dim == plain.z_dim
    assert model_fingerprint(m) != model_fingerprint(plain)  # codes mean something else
    for name, code in m.presets.items():
        assert code.shape == (m.z_dim,)
        np.testing.assert_array_equal(code[: m.net_z_dim], plain.presets[name])
    maps = ls.geometry_maps(spot, 0.0, size=m.size)
    bands = frame_bands(spot, 0.0, m.size)
    assert bands.shape == (13,) + tuple(m.size)[::-1]
    drawing = np.max(bands[[0, 1, 2, 3, 4]], axis=0)  # contours + suggestive contours, level 0
    z, report = m.embed(drawing, maps, steps=3, bands=bands)
    assert z.shape == (m.z_dim,) and report.iterations >= 1
    w = z[m.net_z_dim :]
    from linestyle.embed import prepare_drawing, training_stroke_width

    prepared = prepare_drawing(drawing, training_stroke_width(m.size))
    np.testing.assert_array_equal(w, m.selection.fit(prepared, bands))
    assert w[0] >= 0.5  # (at the tiny model's 64² the interior bands hug the contours)
    with pytest.raises(BundleError, match="bands="):
        m.embed(drawing, maps, steps=1)
    g = m.encode_geometry(maps)
    zs = m.full_code(z[: m.net_z_dim], preset_weights("sc0"))  # a code selecting suggestive c.
    with pytest.raises(BundleError, match="bands="):
        m.generate(g, zs, maps.data)
    out = m.generate(g, zs, maps.data, bands=bands)
    plain_out = plain.generate(g, z[: m.net_z_dim], maps.data)
    sc = np.max(bands[1:5], axis=0)
    np.testing.assert_allclose(out, m.selection.apply(plain_out, preset_weights("sc0"), bands))
    assert (out >= np.maximum(plain_out, sc) - 1e-6).all()  # G's lines and every sc line
    z0 = m.encode_style(drawing, maps, bands=bands)
    assert z0.shape == (m.z_dim,)
    np.testing.assert_allclose(z0[m.net_z_dim :], w)


def test_render_carries_the_keyframe_selection_to_other_frames(sel_model, spot, tmp_path):
    """A keyframe with suggestive contours at frame 0: frame 12 has frame 12's own suggestive
    contours (not frame 0's) and no ridge that the keyframe did not draw."""
    from linestyle.keyframes import Keyframes

    m = sel_model
    bands0 = frame_bands(spot, 0.0, m.size)
    # a keyframe code that selects the suggestive contours from level 0 (what embedding such a
    # drawing gives at 256², see the style-accuracy eval)
    z = m.full_code(m.presets["default"][: m.net_z_dim], preset_weights("sc0"))
    keys = Keyframes({0.0: z})
    frames = dict(ls.render(spot, m, keys, times=[0.0, 12.0]))
    b12 = frame_bands(spot, 12.0, m.size)
    sc = np.max(b12[1:5], axis=0) >= 0.5
    assert sc.sum() > 20
    assert (frames[12.0][sc] >= 0.5).mean() > 0.95
    moved = (np.max(bands0[1:5], axis=0) >= 0.5) & ~sc  # frame 0's lines that moved away
    assert moved.any() and (frames[12.0][moved] >= 0.5).mean() < 0.5


def test_old_keyframes_are_reembedded_for_a_selection_bundle(sel_model, tmp_path, caplog):
    """A sidecar written with the plain bundle (z alone) renders with the selection bundle: the
    stored drawing is re-embedded (one notice) into a full code."""
    from linestyle.dataset import compose
    from linestyle.imaging import write_drawing
    from linestyle.keyframes import Keyframes
    from linestyle.render import content_hash, refresh_keyframes

    plain = ls.load_model(TINY)
    shot = tmp_path / "spot.usdc"
    shutil.copy(SHOT, shot)
    seq = ls.open_stage(str(shot))
    path = tmp_path / "key.png"
    write_drawing(path, compose(ls.npr.layers(seq, 0.0, plain.size), "sc0-rv0-ar0"))
    old = Keyframes(z_dim=plain.z_dim)
    old.add(0.0, plain.presets["default"], str(path), content_hash(path),
            model_fingerprint=model_fingerprint(plain))  # fmt: skip
    with caplog.at_level(logging.WARNING):
        keys = refresh_keyframes(seq, sel_model, old)
    assert "re-embedding" in caplog.text
    assert keys.codes.shape == (1, sel_model.z_dim)
    from linestyle.embed import prepare_drawing, training_stroke_width
    from linestyle.imaging import read_drawing

    drawn = prepare_drawing(
        read_drawing(path, size=sel_model.size), training_stroke_width(sel_model.size)
    )
    want = sel_model.selection.fit(drawn, frame_bands(seq, 0.0, sel_model.size))
    np.testing.assert_array_equal(keys.codes[0, sel_model.net_z_dim :], want)
    assert want[0] == 1.0


def test_only_the_families_a_code_draws_are_extracted(spot):
    full = frame_bands(spot, 5.0, (96, 96))
    assert groups_for(preset_weights("rv1")) == ("rv",)  # the contours are G's to draw
    seq = ls.open_stage(str(SHOT))  # a fresh cache
    part = frame_bands(seq, 5.0, (96, 96), groups=("rv",))
    np.testing.assert_array_equal(part[5:9], full[5:9])
    assert not part[[0, 1, 2, 3, 4, 9, 10, 11, 12]].any()
    # asking for more later extracts the union, not a second partial pass
    more = frame_bands(seq, 5.0, (96, 96), groups=("sc",))
    np.testing.assert_array_equal(more[1:9], full[1:9])


def test_a_code_selecting_nothing_draws_g_alone_without_bands(sel_model, spot):
    m = sel_model
    maps = ls.geometry_maps(spot, 3.0, size=m.size)
    g = m.encode_geometry(maps)
    z = m.full_code(m.presets["default"][: m.net_z_dim])  # no weight on any band
    assert not m.needs_bands(z)
    np.testing.assert_array_equal(
        m.generate(g, z, maps.data), ls.load_model(TINY).generate(g, z[: m.net_z_dim], maps.data)
    )
    assert m.needs_bands(m.full_code(z[: m.net_z_dim], preset_weights("canny0")))  # contours


def test_contours_fill_where_g_draws_none_and_are_not_doubled():
    b = _bands()
    w = np.zeros(13, np.float32)
    w[0] = 1.0
    g = np.zeros(b.shape[1:], np.float32)
    g[8, 8:48] = 1.0  # G drew the left half of the box's top edge itself
    g[9, 8:48] = 0.3
    out = Selection(offset=4).apply(g, w, b)
    np.testing.assert_array_equal(out[7:11, 10:46], g[7:11, 10:46])  # not doubled beside G's line
    assert (out[8, 52:88] == 1.0).all()  # the NPR draws the half G left out
    assert (Selection(offset=4, contours="on").apply(g, w, b)[8, 8:88] == 1.0).all()
    np.testing.assert_array_equal(Selection(offset=4, contours="off").apply(g, w, b), g)
    assert groups_for(w, contours=True) == ("contours",) and groups_for(w) == ()


def test_a_family_drawn_3_px_beside_another_is_not_explained_away():
    """A ridge 3 px beside an apparent ridge, both drawn: both are selected (the hero of the
    line-set style test lost its ridges at a 4-px explain-away radius)."""
    shape = (96, 96)
    b = np.zeros((13,) + shape, np.float32)
    b[0] = _line(shape, 8, 8, 8, 88)
    b[5] = _line(shape, 20, 40, 80, 40)  # rv0
    b[9] = _line(shape, 20, 43, 80, 43)  # ar0, 3 px to the right
    sel = Selection(offset=4)
    both = np.max(b[[0, 5, 9]], axis=0)
    w = sel.fit(both, b)
    assert w[5] == 1.0 and w[9] == 1.0
    w = sel.fit(np.max(b[[0, 9]], axis=0), b)  # the apparent ridge alone
    assert w[9] == 1.0 and w[5] == 0.0
