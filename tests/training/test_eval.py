"""Evaluation: every metric on constructed inputs, the embedding, the held-out drawings, the
figures, and ``linestyle-train eval`` end to end on tiny runs (ours + a vanilla baseline)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from linestyle_training.configs import get_config
from linestyle_training.eval import figures
from linestyle_training.eval import metrics as M
from linestyle_training.eval.embedding import StyleModel, embed, pyramid_loss
from linestyle_training.eval.heldout import (
    choose_frames,
    compose_spec,
    edit_strokes,
    freehand_jitter,
    random_unseen_spec,
)
from linestyle_training.networks import build_networks
from linestyle_training.vgg import load_vgg16

ROOT = Path(__file__).resolve().parents[2]
SPOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"

TINY_VANILLA = {
    "generator_input": "const",
    "mapping_layers": "2",
    "geometry_skips": "none",
    "d_condition": "false",
}


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """Batch-1 passes on a shared 2-core machine: one torch thread is several times faster."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def vgg():
    return load_vgg16(None).eval()


@pytest.fixture(scope="module")
def cfg():
    return get_config("tiny")


def _lines(h=64, w=64, offset=0):
    """A drawing of a few one-pixel strokes (ink = 1)."""
    d = np.zeros((h, w), np.float32)
    d[20 + offset, 10:50] = 1.0
    d[10:40, 30 + offset] = 1.0
    d[45, 15:25] = 1.0
    return d


# ---- metrics ------------------------------------------------------------------------------------


def test_perfect_reconstruction_scores_zero(cfg, vgg):
    d = _lines()
    errs = M.reconstruction_errors(d, d, cfg, vgg)
    assert errs == {"l1": 0.0, "percep": 0.0, "l1+percep": 0.0}
    other = M.reconstruction_errors(np.zeros_like(d), d, cfg, vgg)
    assert other["l1"] == pytest.approx(d.mean())
    assert other["percep"] > 0.0


def test_blank_model_scores_badly_on_normalised_interpolation(cfg, vgg):
    blank = torch.zeros(5, 1, 64, 64)
    m = M.interpolation_metrics(blank, cfg, vgg)
    # Table 1's raw statistics reward drawing nothing ...
    assert m["sparsity"] == 0.0 and m["interp"] == 0.0
    # ... the normalised one does not: end points coincide -> the worst score
    assert math.isinf(m["interp_normalised"])
    # a real in-between sequence (strokes growing from one drawing to the other) is finite, >= 1
    a, b = _lines(), _lines(offset=6)
    seq = [np.maximum(a, b * (k >= 2)) if k < 4 else b for k in range(5)]
    seq[0] = a
    good = M.interpolation_metrics(seq, cfg, vgg)
    assert 1.0 - 1e-6 <= good["interp_normalised"] < 10.0
    assert good["endpoint_distance"] > 0 and good["stroke"] > 0 and good["sparsity"] > 0


def test_interpolation_metrics_prefer_straight_paths(cfg, vgg):
    a, b = _lines(), _lines(offset=6)
    straight = [a, 0.5 * (a + b), b]
    detour = [a, np.roll(a, 17, axis=1), b]
    s = M.interpolation_metrics(straight, cfg, vgg)
    d = M.interpolation_metrics(detour, cfg, vgg)
    assert s["interp_normalised"] < d["interp_normalised"]
    assert s["interp"] < d["interp"]


def test_normalised_interpolation_edge_cases():
    assert M.normalised_interpolation(0.3, 0.1) == pytest.approx(3.0)
    assert math.isinf(M.normalised_interpolation(0.0, 0.0))
    assert math.isinf(M.normalised_interpolation(1.0, float("nan")))


def test_flicker_of_static_drawing_under_rigid_motion_is_zero():
    prev = _lines()
    dx, dy = 3, 2
    cur = np.roll(np.roll(prev, dy, axis=0), dx, axis=1)  # the drawing moved rigidly by (3, 2)
    motion = np.zeros((64, 64, 2), np.float32)
    motion[..., 0], motion[..., 1] = -dx, -dy  # pixels of cur came from (x - 3, y - 2)
    assert M.flicker(prev, cur, motion) == pytest.approx(0.0, abs=1e-6)
    assert M.flicker(prev, cur, None) > 1.5  # without compensation the strokes "jump"
    seq = [prev, cur, np.roll(np.roll(cur, dy, axis=0), dx, axis=1)]
    assert M.frame_flickers(seq, [motion, motion]) == pytest.approx([0.0, 0.0], abs=1e-6)
    assert M.flicker_sequence(seq, [motion, motion]) == pytest.approx(0.0, abs=1e-6)
    # a sub-pixel motion: the bilinear warp is exact for constant shifts up to anti-aliasing
    half = np.full((64, 64, 2), 0.0, np.float32)
    assert M.flicker(prev, prev, half) == pytest.approx(0.0)
    assert math.isnan(M.flicker(np.zeros((8, 8)), np.zeros((8, 8))))


def test_path_smoothness_and_pca():
    even = np.stack([np.linspace(0, 1, 6), np.zeros(6)], axis=1)
    jump = even.copy()
    jump[3:, 0] += 5.0
    assert M.path_smoothness(even)["max_over_mean"] == pytest.approx(1.0)
    assert M.path_smoothness(jump)["max_over_mean"] > 3.0
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 5)) * np.array([10.0, 3.0, 0.1, 0.1, 0.1])
    mean, basis = M.pca_fit(x)
    assert basis.shape == (2, 5)
    assert abs(basis[0, 0]) > 0.99 and abs(basis[1, 1]) > 0.99
    assert M.pca_project(x, mean, basis).shape == (50, 2)


def test_pooled_features_shape(cfg, vgg):
    f = M.pooled_features(torch.zeros(3, 1, 64, 64), cfg, vgg, grid=2)
    assert f.shape[0] == 3 and f.shape[1] == 4 * (64 + 128 + 256)


# ---- embedding ----------------------------------------------------------------------------------


def _model(overrides=None, seed=0):
    config = get_config("tiny", overrides)
    nets = build_networks(config, seed=seed)
    return StyleModel(config, nets, name="m")


def test_pyramid_loss_zero_for_identical_and_kernels_scale(cfg):
    d = torch.from_numpy(_lines())[None, None]
    assert float(pyramid_loss(d, d, cfg.pyramid_kernels)) == 0.0
    assert tuple(get_config("lite").pyramid_kernels) == (1, 17, 33)
    assert tuple(get_config("paper").pyramid_kernels) == (1, 33, 65)


def test_embed_lowers_loss_from_projection():
    m = _model()
    maps = torch.rand(1, 6, 64, 64, generator=torch.Generator().manual_seed(1))
    target = torch.from_numpy(_lines())[None, None]
    g = m.geometry(maps)
    for pyramid in (True, False):
        res = embed(m, target, maps, g, pyramid=pyramid, steps=4)
        assert res.final_loss <= res.start_loss
        assert res.evaluations >= 2 and res.code.shape == (1, m.config.z_dim)
        assert res.kernels == (tuple(m.config.pyramid_kernels) if pyramid else (1,))
        start = float(pyramid_loss(m.draw(g, m.project(target, maps), maps), target, res.kernels))
        end = float(pyramid_loss(m.draw(g, res.code, maps), target, res.kernels))
        assert start == pytest.approx(res.start_loss, rel=1e-4)
        assert end == pytest.approx(res.final_loss, rel=1e-4)


def test_vanilla_model_embeds_in_w_without_geometry():
    m = _model(TINY_VANILLA)
    assert m.nets.geonet is None and m.space == "w" and not m.uses_geometry
    maps = torch.rand(1, 6, 64, 64)
    assert m.geometry(maps) is None
    target = torch.from_numpy(_lines())[None, None]
    w0 = m.project(target, maps)
    # drawing from w = mapping(z) equals the generator's own forward from z
    z = m.nets.stylenet(target, maps)
    ref = m.nets.generate(None, z, maps, noise_mode="off")
    assert torch.allclose(m.draw(None, w0, maps), ref, atol=1e-6)
    res = embed(m, target, maps, None, steps=3)
    assert res.final_loss <= res.start_loss


# ---- held-out drawings ------------------------------------------------------------------------


def test_unseen_specs_are_never_training_labels():
    from linestyle.dataset import NPR_LABELS

    rng = np.random.default_rng(0)
    specs = {random_unseen_spec(rng) for _ in range(200)}
    assert specs and not specs & set(NPR_LABELS)
    layers = {
        n: np.zeros((8, 8), np.float32)
        for n in ["contours"] + [f"{f}{i}" for f in ("sc", "rv", "ar") for i in range(4)]
    }
    layers["contours"][0, 0] = 1.0
    layers["rv2"][1, 1] = 1.0
    layers["sc1"][2, 2] = 1.0
    d = compose_spec(layers, "rv2-ar0")
    assert d[0, 0] == 1.0 and d[1, 1] == 1.0 and d[2, 2] == 0.0


def test_edit_and_jitter_change_strokes_but_keep_contours():
    rng = np.random.default_rng(3)
    contours = np.zeros((64, 64), np.float32)
    contours[5, 5:60] = 1.0
    inner = np.zeros_like(contours)
    for r in range(12, 60, 6):
        inner[r, 20:30] = 1.0
    drawing = np.maximum(contours, inner)
    donor = np.zeros_like(contours)
    for c in range(40, 60, 4):
        donor[20:40, c] = 1.0
    edited = edit_strokes(drawing, donor, rng, remove=0.5, add=0.5, protect=contours, arcs=0)
    assert np.all(edited[5, 5:60] == 1.0)  # contours kept
    removed = np.sum((drawing > 0.5) & (edited < 0.5))
    added = np.sum((drawing < 0.5) & (edited > 0.5))
    assert removed > 0 and added > 0
    jit = freehand_jitter(drawing, np.random.default_rng(1), drop=0.0)
    assert abs(jit.sum() - drawing.sum()) / drawing.sum() < 0.1  # ink moved, not lost
    assert np.abs(jit - drawing).sum() > 0.2 * drawing.sum()


def test_choose_frames_takes_the_longest_unseen_run():
    codes = [float(t) for t in range(12)]
    times, unseen = choose_frames(codes, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 4)
    assert times == [7.0, 8.0, 9.0, 10.0] and unseen
    times, unseen = choose_frames(codes, codes, 3)
    assert times == [9.0, 10.0, 11.0] and not unseen
    times, unseen = choose_frames(codes, codes, 3, frames=[2.0, 3.0, 4.0])
    assert times == [2.0, 3.0, 4.0] and not unseen


# ---- figures --------------------------------------------------------------------------------------


def test_training_times_reads_a_rebuilt_checkpoints_provenance():
    from linestyle_training.eval.heldout import training_times

    class Data:  # the evaluation dataset
        frames = [(name, float(t)) for name in ("spot_turntable", "fox") for t in range(4)]

    shots = {"teapot_turntable": "/elsewhere/teapot.usdc", "fox": "/elsewhere/fox.usdc"}
    run = {"data": ["/not/here"], "shots": shots}
    rebuilt = {"command": "checkpoint-from-bundle", "bundle_provenance": run}
    # the run named its shots and Spot is not one of them: no frame of it was seen
    assert training_times(run, Data(), "spot_turntable") == []
    assert training_times(rebuilt, Data(), "spot_turntable") == []
    # a shot the run trained on whose dataset is unreadable: every frame counts as seen
    assert training_times(rebuilt, Data(), "fox") == [0.0, 1.0, 2.0, 3.0]
    assert training_times({}, Data(), "spot_turntable") == [0.0, 1.0, 2.0, 3.0]


def test_figures_write_pngs(tmp_path):
    from PIL import Image

    p = figures.drawing_grid(
        tmp_path / "g.png",
        [[_lines(), None], [_lines()]],
        ["a", "b"],
        ["x", "y"],
        [["c1", "c2"], ["c3"]],
        tile=40,
    )
    w, h = Image.open(p).size
    assert w > 80 and h > 80
    p = figures.line_plot(
        tmp_path / "l.png",
        {"s": ([0, 1, 2], [1.0, float("nan"), 3.0])},
        title="t",
        xlabel="x",
        ylabel="y",
    )
    assert Image.open(p).size[1] == 300 and Image.open(p).size[0] > 520  # + legend margin
    p = figures.scatter_plot(
        tmp_path / "s.png",
        np.random.default_rng(0).normal(size=(20, 2)),
        {"t": np.array([[0, 0], [1, 1]])},
    )
    img = np.asarray(Image.open(p).convert("RGB"))
    assert (img != 255).any()


# ---- end to end ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """A 64² dataset of spot frames 1..4, a tiny run and a tiny vanilla baseline (2 steps each)."""
    from linestyle_training.cli import main

    threads = torch.get_num_threads()  # fit --threads sets torch's global thread count
    root = tmp_path_factory.mktemp("eval")
    runner = CliRunner()
    data = root / "data"
    r = runner.invoke(
        main, ["-q", "dataset", str(SPOT), "-o", str(data), "--size", "64", "--frames", "1:4"]
    )
    assert r.exit_code == 0, r.output
    cheap = [
        "--set",
        "w_percep=0",
        "--set",
        "w_interp=0",
        "--set",
        "w_stroke=0",
        "--steps",
        "2",
        "--threads",
        "1",  # batch-1/2 passes: one thread is much faster on a shared machine
    ]
    r = runner.invoke(
        main, ["-q", "fit", str(data), "--config", "tiny", "-o", str(root / "run")] + cheap
    )
    assert r.exit_code == 0, r.output
    # the lite-vanilla preset (constant input, mapping network, no GeoNet) at tiny widths
    shrink = [
        f"--set={k}={v}"
        for k, v in get_config("tiny").to_dict().items()
        if k
        in (
            "resolution",
            "geonet_channels",
            "stylenet_channels",
            "stylenet_extra_channels",
            "z_dim",
            "widths",
            "d_channel_base",
            "d_channel_max",
            "percep_resolution",
            "batch_size",
        )
    ]
    shrink = [s.replace("[", "").replace("]", "").replace(" ", "") for s in shrink]
    r = runner.invoke(
        main,
        [
            "-q",
            "fit",
            str(data),
            "--config",
            "lite-vanilla",
            "-o",
            str(root / "vanilla"),
            "--set",
            "mapping_layers=2",
        ]
        + shrink
        + cheap,
    )
    assert r.exit_code == 0, r.output
    # "a model of one shot fine-tuned on another": here simply one more step on the same data
    ft = ["-q", "finetune", str(root / "run"), str(data), "-o", str(root / "ft")]
    r = runner.invoke(main, ft + cheap[:-4] + ["--steps", "1", "--threads", "1"])
    assert r.exit_code == 0, r.output
    torch.set_num_threads(threads)
    return root


def test_eval_end_to_end_writes_every_table_and_figure(tiny_runs):
    from linestyle_training.cli import main

    root = tiny_runs
    out = root / "report"
    r = CliRunner().invoke(
        main,
        [
            "-q",
            "eval",
            str(root / "run"),
            str(root / "data"),
            "-o",
            str(out),
            "--baseline",
            str(root / "vanilla" / "checkpoints" / "best.pt"),
            "--finetuned",
            str(root / "ft"),
            "--quick",
            "--steps",
            "2",
            "--max-frames",
            "3",
        ],
    )
    assert r.exit_code == 0, r.output
    text = (out / "report.md").read_text()
    for heading in (
        "## 1. Embedding",
        "## 2. Disentanglement",
        "## 3. Interpolation",
        "### At a fixed frame (Table 1)",
        "### Across frames",
        "## 4. Temporal coherence",
        "## 5. Generalisation",
        "## 6. Baseline",
    ):
        assert heading in text
    assert "not seen in training" in text  # frames 5..7 are outside the 1..4 training frames
    assert "| ours |" in text and "| baseline |" in text and "| finetuned |" in text
    assert "L_interp / d" in text and "L_stroke" in text
    results = json.loads((out / "results.json").read_text())
    assert results["frames"] == [5.0, 6.0, 7.0]
    assert results["models"]["baseline"]["space"] == "w"
    assert results["models"]["baseline"]["geometry"] is False
    for name in results["figures"].values():
        assert (out / name).is_file()
        assert f"]({name})" in text
    expected = {
        "embedding_ours",
        "embedding_baseline",
        "embedding_curves",
        "disentanglement_ours",
        "disentanglement_baseline",
        "interp_static",
        "interp_frames",
        "pca",
        "flicker",
        "temporal_strip",
        "generalisation",
    }
    assert expected <= set(results["figures"])
    for role in ("ours", "baseline"):
        for kind in ("npr", "edited", "freehand"):
            stats = results["interpolation"][role][kind]
            assert set(stats) >= {"sparsity", "interp", "stroke", "interp_normalised"}
            e = results["embedding"][role][kind][0]
            assert e["pyramid"]["l1"] >= 0 and e["projection"]["percep"] >= 0


def test_eval_rejects_a_resolution_mismatch(tiny_runs, tmp_path):
    from linestyle_export.checkpoint import save_checkpoint
    from linestyle_training.cli import main

    config = get_config("tiny", {"resolution": "32"})
    ckpt = save_checkpoint(tmp_path / "m.pt", config, build_networks(config, seed=0), 0)
    r = CliRunner().invoke(
        main, ["eval", str(ckpt), str(tiny_runs / "data"), "-o", str(tmp_path / "rep"), "--quick"]
    )
    assert r.exit_code == 2
    assert "make the dataset at --size 32" in r.output


def test_normalised_stroke_rewards_switching_strokes_over_cross_fades(cfg, vgg):
    a, b = _lines(), _lines(offset=6)
    # strokes switch whole: each in-between takes every pixel from one end point or the other
    h = a.shape[1]
    switch = [a] + [np.where(np.arange(h)[None, :] < h * t / 4, b, a) for t in (1, 2, 3)] + [b]
    fade = [a] + [(1 - t / 4) * a + (t / 4) * b for t in (1, 2, 3)] + [b]
    s = M.interpolation_metrics(switch, cfg, vgg)
    f = M.interpolation_metrics(fade, cfg, vgg)
    assert 1.0 - 1e-6 <= s["stroke_normalised"] < f["stroke_normalised"] < 2.0
    assert s["endpoint_stroke"] == pytest.approx(f["endpoint_stroke"])
    # a blank model: both terms and the end-point distance reduce to sqrt(eps) -> exactly 2
    blank = M.interpolation_metrics(torch.zeros(5, 1, 64, 64), cfg, vgg)
    assert blank["stroke_normalised"] == pytest.approx(2.0)
    assert M.normalised_stroke(0.1, 0.0) == math.inf


# ---- line selection (issue 22) ----------------------------------------------------------------


def _selection_frames(root, times):
    from linestyle.dataset import open as open_dataset
    from linestyle_training.eval.heldout import EvalShot
    from linestyle_training.eval.report import _Bands, _t

    shot = EvalShot(open_dataset([root / "data"]), "spot_turntable", stage=str(SPOT))
    maps_t = {t: _t(shot.frame(t).maps) for t in times}
    return shot, _Bands(shot, True), maps_t


def test_line_selection_carries_suggestive_contours_to_each_frames_own_lines(tiny_runs):
    from linestyle.selection import BANDS, Selection, bands_from_layers, preset_weights
    from linestyle_training.eval.report import _Geometry, _t, draw_across, load_model
    from scipy import ndimage

    m = load_model(tiny_runs / "run", "ours").with_selection()
    assert isinstance(m.selection, Selection) and m.selection.offset == m.config.z_dim
    assert m.selection.tolerance == 1.0  # 2 px at 256², at least 1 px
    times = [5.0, 15.0, 25.0]  # far apart: the turntable has turned, the lines have moved
    shot, bands, maps_t = _selection_frames(tiny_runs, times)
    np.testing.assert_array_equal(bands(15.0), bands_from_layers(shot.frame(15.0).layers))
    # keyframes of contours + every suggestive contour (level 0) at the first and last frame
    keys = {t: shot.frame(t).drawing("sc0") for t in (5.0, 25.0)}
    res = {t: embed(m, _t(keys[t]), maps_t[t], steps=2, bands=bands(t)) for t in keys}
    for t, r in res.items():
        assert r.code.shape == (1, m.config.z_dim + len(BANDS))
        np.testing.assert_array_equal(r.weights, m.selection.fit(keys[t], bands(t)))
        np.testing.assert_array_equal(m.selection_weights(r.code)[0], r.weights)
    # The coverage fit itself is tested in tests/sdk/test_selection.py (at 64² a few pixels per
    # band make it unreliable); here the keyframes' codes select what their style has.
    w = preset_weights("sc0")
    c_a, c_b = (m.full_code(m.generator_code(res[t].code), w) for t in (5.0, 25.0))
    sc = [BANDS.index(f"sc{lev}") for lev in range(4)]

    drawn = draw_across(m, c_a, c_b, times, maps_t, _Geometry(), bands)
    own = {t: (bands(t)[sc] >= 0.5).any(axis=0) for t in times}
    for t, d in zip(times, drawn):
        assert own[t].sum() >= 10
        assert (d[own[t]] >= 0.5).all(), f"frame {t:g} lacks its own suggestive contours"
    # frame 15 draws its own lines, not a keyframe's: the ones no keyframe has nearby
    only = own[15.0] & ~ndimage.binary_dilation(own[5.0] | own[25.0], iterations=1)
    assert only.sum() >= 5 and (drawn[1][only] >= 0.5).all()
    # it is the selection that draws them: the generator alone (same code) mostly does not
    g15 = m.render(m.geometry(maps_t[15.0]), 0.5 * (c_a + c_b), maps_t[15.0])
    assert (g15[0, 0].numpy()[own[15.0]] < 0.5).mean() > 0.5
    # the weights interpolate with z: half-way from "sc0" to "contours only" draws the
    # suggestive contours at half strength
    c_off = m.full_code(m.generator_code(c_b), preset_weights("default"))
    half = draw_across(m, c_a, c_off, times, maps_t, _Geometry(), bands)[1]
    w_half = 0.5 * (w + preset_weights("default"))
    assert w_half[sc[0]] == 0.5
    expected = m.selection.apply(g15[0, 0].numpy(), w_half, bands(15.0))
    np.testing.assert_allclose(half, expected, atol=1e-6)
    assert (half[only] < 0.5).any()  # faded: no longer drawn at full strength
    shot.close()


def test_line_selection_needs_bands_and_off_changes_nothing(tiny_runs):
    from linestyle.errors import ConfigError
    from linestyle_training.eval.report import EvalOptions, _t, load_model

    assert EvalOptions().line_selection is False
    plain = load_model(tiny_runs / "run", "ours")
    assert plain.selection is None
    sel = plain.with_selection()
    assert plain.selection is None and sel.nets is plain.nets  # the same networks
    shot, bands, maps_t = _selection_frames(tiny_runs, [5.0])
    maps = maps_t[5.0]
    target = _t(shot.frame(5.0).drawing("sc1-rv1-ar1"))
    g = plain.geometry(maps)
    # off: bands are ignored, every result is the model's as before
    a = embed(plain, target, maps, g, steps=2)
    b = embed(plain, target, maps, g, steps=2, bands=bands(5.0))
    assert a.weights is None and torch.equal(a.code, b.code) and a.losses == b.losses
    assert torch.equal(plain.draw(g, a.code, maps), plain.draw(g, a.code, maps, bands(5.0)))
    assert torch.equal(plain.project(target, maps), plain.project(target, maps, bands(5.0)))
    # on: the drawing is max(G, w · bands); zero weights draw G alone; no bands is an error
    code = sel.project(target, maps, bands(5.0))
    assert code.shape == (1, plain.config.z_dim + 13)
    w = sel.selection_weights(code)[0]
    drawn = sel.draw(g, code, maps, bands(5.0))[0, 0].numpy()
    gen = sel.render(g, code, maps)[0, 0].numpy()
    ref = sel.selection.apply(gen, w, bands(5.0))
    np.testing.assert_allclose(drawn, ref, atol=1e-6)
    # a code selecting the families draws their lines over G (the fit at 64² is not tested here)
    from linestyle.selection import preset_weights

    rich = sel.full_code(sel.generator_code(code), preset_weights("sc1-rv1-ar1"))
    assert (sel.draw(g, rich, maps, bands(5.0))[0, 0].numpy() > gen + 0.1).any()
    blank_w = torch.cat([code[:, : plain.config.z_dim], torch.zeros(1, 13)], dim=1)
    np.testing.assert_allclose(sel.draw(g, blank_w, maps, bands(5.0))[0, 0].numpy(), gen)
    with pytest.raises(ConfigError, match="needs the frame's NPR bands"):
        sel.draw(g, code, maps)
    with pytest.raises(ConfigError, match="needs the frame's NPR bands"):
        embed(sel, target, maps, g, steps=1)
    # the projection's z is StyleNet of what the selected bands do not draw
    _, residual = sel.fit_selection(target, bands(5.0))
    z = plain.nets.stylenet(residual, maps)
    assert torch.allclose(code[:, : plain.config.z_dim], z)
    with pytest.raises(ConfigError, match="not a vanilla W-space baseline"):
        _model(TINY_VANILLA).with_selection()
    shot.close()


def test_eval_with_line_selection_end_to_end(tiny_runs):
    from linestyle.selection import BANDS
    from linestyle_training.cli import main

    root = tiny_runs
    out = root / "report_selection"
    r = CliRunner().invoke(
        main,
        [
            "-q",
            "eval",
            str(root / "run"),
            str(root / "data"),
            "-o",
            str(out),
            "--baseline",
            str(root / "vanilla" / "checkpoints" / "best.pt"),
            "--quick",
            "--steps",
            "2",
            "--max-frames",
            "3",
            "--line-selection",
        ],
    )
    assert r.exit_code == 0, r.output
    results = json.loads((out / "results.json").read_text())
    assert results["options"]["line_selection"] is True
    assert results["models"]["ours"]["line_selection"]["bands"][1] == "sc0"
    assert results["models"]["baseline"]["line_selection"] is None  # vanilla: as it is
    for kind in ("npr", "edited", "freehand"):
        e = results["embedding"]["ours"][kind][0]
        assert len(e["selection"]["weights"]) == 13
        sel = e["selection"]
        assert sel["selected"] == [b for b, v in zip(BANDS, sel["weights"]) if v >= 0.5]
        assert set(e["pyramid_without_selection"]) == {"l1", "percep", "l1+percep"}
        assert "selection" not in results["embedding"]["baseline"][kind][0]
    npr = results["embedding"]["ours"]["npr"][0]["selection"]
    assert npr["style"] == results["specs"][0]
    text = (out / "report.md").read_text()
    assert "**Line selection** (`--line-selection`" in text
    assert "Line selection of the test drawings (ours)" in text
    assert "| ours |" in text and "| baseline |" in text
