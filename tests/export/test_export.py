"""Export of the tiny model: graphs, gradient, parity, bundle layout, checkpoints and bundle errors."""

from __future__ import annotations

import json
import math
import shutil
import zipfile

import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")

import torch.nn.functional as F  # noqa: E402
from linestyle.bundle import FORMAT_VERSION, GRAPH_FILES, WEIGHTS_FILE, open_bundle  # noqa: E402
from linestyle.errors import BundleError, OutputError  # noqa: E402
from linestyle.model import load_model  # noqa: E402
from linestyle_export import graphs  # noqa: E402
from linestyle_export.checkpoint import (  # noqa: E402
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
)
from linestyle_export.parity import FORWARD_TOL, GRADIENT_TOL, check_parity  # noqa: E402
from linestyle_export.testing import tiny_bundle  # noqa: E402


@pytest.fixture(scope="module")
def tiny(request, tmp_path_factory):
    cache = request.config.cache
    root = cache.mkdir("linestyle_tiny_bundle") if cache else tmp_path_factory.mktemp("tiny")
    return tiny_bundle(root)


@pytest.fixture(scope="module")
def tiny_nets(tiny):
    return load_checkpoint(tiny[0])


def _copy(bundle, tmp_path):
    dst = tmp_path / "bundle"
    shutil.copytree(bundle, dst)
    return dst


def _one_line(exc: BaseException) -> str:
    msg = str(exc)
    assert "\n" not in msg
    return msg


# ---- decompositions (pass 1 and pass 2 of the gradient export) -----------------------------------
@pytest.mark.parametrize("shape", [(1, 3, 4, 5), (2, 2, 1, 3)])
def test_upsample_rewrite_matches_bilinear(shape):
    x = torch.randn(*shape, dtype=torch.float64)
    want = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
    got = graphs._upsample_bilinear2d(x, [2 * shape[2], 2 * shape[3]], False)
    assert torch.allclose(got, want, atol=1e-12)


@pytest.mark.parametrize("shape", [(1, 3, 4, 5), (2, 2, 1, 3)])
def test_upsample_backward_rewrite_is_the_adjoint(shape):
    x = torch.randn(*shape, dtype=torch.float64, requires_grad=True)
    y = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
    gy = torch.randn_like(y)
    (want,) = torch.autograd.grad(y, x, gy)
    got = graphs._upsample_bilinear2d_backward(gy, list(y.shape[-2:]), list(shape), False)
    assert torch.allclose(got, want, atol=1e-12)


@pytest.mark.parametrize("mode", ["reflect", "replicate"])
def test_pad_rewrite_matches_torch(mode):
    x = torch.randn(2, 3, 5, 6)
    fn = graphs._reflection_pad2d if mode == "reflect" else graphs._replication_pad2d
    assert torch.equal(fn(x, [2, 1, 1, 3]), F.pad(x, [2, 1, 1, 3], mode=mode))


@pytest.mark.parametrize(
    "stride,padding,dilation,groups,transposed",
    [
        (1, 1, 1, 1, False),
        (2, 1, 1, 1, False),
        (1, 2, 2, 1, False),
        (1, 1, 1, 2, False),
        (2, 0, 1, 2, False),
        (2, 1, 1, 1, True),
        (1, 0, 1, 1, False),
    ],
)
def test_convolution_backward_rewrite(stride, padding, dilation, groups, transposed):
    torch.manual_seed(0)
    x = torch.randn(2, 4, 9, 8, dtype=torch.float64, requires_grad=True)
    if transposed:
        w = torch.randn(4, 6 // groups, 3, 3, dtype=torch.float64, requires_grad=True)
        y = F.conv_transpose2d(
            x, w, None, stride, padding, 1 if stride == 2 else 0, groups, dilation
        )
    else:
        w = torch.randn(6, 4 // groups, 3, 3, dtype=torch.float64, requires_grad=True)
        y = F.conv2d(x, w, None, stride, padding, dilation, groups)
    gy = torch.randn_like(y)
    want_x, want_w = torch.autograd.grad(y, (x, w), gy)
    out_pad = [1, 1] if (transposed and stride == 2) else [0, 0]
    mask = [True, groups == 1 and not transposed, True]
    gx, gw, gb = graphs._convolution_backward(
        gy,
        x.detach(),
        w.detach(),
        [w.shape[0]],
        [stride] * 2,
        [padding] * 2,
        [dilation] * 2,
        transposed,
        out_pad,
        groups,
        mask,
    )
    assert torch.allclose(gx, want_x, atol=1e-10)
    if mask[1]:
        assert torch.allclose(gw, want_w, atol=1e-10)
    assert torch.allclose(gb, gy.sum((0, 2, 3)))


@pytest.mark.parametrize("start,end,step", [(1, 4, 1), (0, 7, 2), (2, None, 3), (-3, None, 1)])
def test_slice_backward_rewrite(start, end, step):
    x = torch.randn(3, 7, dtype=torch.float64, requires_grad=True)
    y = x[:, slice(start, end, step)]
    gy = torch.randn_like(y)
    (want,) = torch.autograd.grad(y, x, gy)
    got = graphs._slice_backward(gy, [3, 7], 1, start, end if end is not None else 2**62, step)
    assert torch.equal(got, want)


@pytest.mark.slow
def test_gradient_graph_has_no_backward_ops_left(tiny_nets):
    config, nets = tiny_nets
    names = graphs.embed_inputs(config)
    ex = graphs.example_inputs(nets, config, 1, seed=0)
    args = tuple(ex[n] for n in names)
    loss = graphs._EmbedLossPorts(graphs.embed_loss_module(nets, config), names)
    gm = graphs.trace_embed_grad(graphs.trace_embed_loss(loss, args), args, names.index("z"))
    ops = {str(n.target) for n in gm.graph.nodes if n.op == "call_function"}
    assert not any(
        "convolution_backward" in o or "upsample" in o or "slice_backward" in o for o in ops
    )
    # the generator's modulated convs and bilinear upsampling are really in the graph
    assert "aten.convolution.default" in ops
    assert names == ["g", "z", "target", "maps"]
    value, grad = gm(*args)
    assert value.shape == () and grad.shape == (1, config.z_dim)


# ---- parity (acceptance: every graph <= 1e-4, gradient rel. error <= 1e-3 at another z) ---------
def test_tiny_export_parity_at_fresh_inputs(tiny, tiny_nets):
    config, nets = tiny_nets
    manifest = json.loads((tiny[1] / "manifest.json").read_text())
    assert manifest["parity"]["ok"]
    report = check_parity(tiny[1], nets, config, seed=12345)  # not the tracing inputs
    for name in ("geonet", "stylenet", "generator", "embed_loss"):
        assert report[name]["max_abs"] <= FORWARD_TOL, name
    assert report["embed_grad"]["rel_error"] <= GRADIENT_TOL
    assert report["embed_grad"]["grad_norm"] > 0


def test_gradient_follows_z_and_matches_finite_differences(tiny, tiny_nets):
    config, nets = tiny_nets
    model = load_model(tiny[1], threads=1)
    ex = graphs.example_inputs(nets, config, 1, seed=77)
    g, maps, target = ex["g"][0].numpy(), ex["maps"][0].numpy(), ex["target"][0, 0].numpy()
    rng = np.random.default_rng(3)
    z1 = rng.standard_normal(config.z_dim).astype(np.float32)
    z2 = rng.standard_normal(config.z_dim).astype(np.float32)
    l1, g1 = model.embed_loss_and_grad(g, z1, target, maps)
    l2, g2 = model.embed_loss_and_grad(g, z2, target, maps)
    assert l1 != l2 and not np.allclose(g1, g2)  # z is a live input, not a folded constant
    assert l1 == pytest.approx(model.embed_loss(g, z1, target, maps), abs=1e-6)
    # torch autograd at z2
    zt = torch.tensor(z2[None], requires_grad=True)
    loss = graphs.embed_loss_module(nets, config, fast=False)(ex["g"], zt, ex["target"], ex["maps"])
    (want,) = torch.autograd.grad(loss, zt)
    rel = np.linalg.norm(g2 - want[0].numpy()) / np.linalg.norm(want.numpy())
    assert rel <= GRADIENT_TOL
    # directional finite difference in float64 through torch (independent of both graphs)
    d = rng.standard_normal(config.z_dim)
    d /= np.linalg.norm(d)
    import copy

    fn = graphs.embed_loss_module(copy.deepcopy(nets), config, fast=False).double()
    args = [t.double() for t in (ex["g"], ex["target"], ex["maps"])]
    eps = 1e-4
    with torch.no_grad():
        lp = fn(args[0], torch.tensor(z2[None] + eps * d[None]), args[1], args[2])
        lm = fn(args[0], torch.tensor(z2[None] - eps * d[None]), args[1], args[2])
    fd = float(lp - lm) / (2 * eps)
    assert float(g2 @ d) == pytest.approx(fd, rel=2e-2, abs=1e-5)


def test_runtime_generate_matches_torch(tiny, tiny_nets):
    config, nets = tiny_nets
    model = load_model(tiny[1], threads=1)
    ex = graphs.example_inputs(nets, config, 2, seed=5)
    with torch.no_grad():
        want_g = nets.geonet(ex["maps"]).numpy()
        want_z = nets.stylenet(ex["drawing"], ex["maps"]).numpy()
        want = nets.generator(torch.tensor(want_g), torch.tensor(want_z), ex["maps"]).numpy()
    maps = ex["maps"].numpy()
    g = model.encode_geometry(maps)
    z = model.encode_style(ex["drawing"][:, 0].numpy(), maps)
    img = model.generate(g, z, maps)
    assert g.shape == want_g.shape and z.shape == want_z.shape and img.shape == (2, 64, 64)
    assert np.abs(img - want[:, 0]).max() <= FORWARD_TOL
    # single frames give the batch's rows; one z broadcasts over a batch of g
    one = model.generate(g[1], z[1], maps[1])
    assert one.shape == (64, 64) and np.abs(one - img[1]).max() <= 1e-5
    assert np.abs(model.encode_geometry(maps[0]) - g[0]).max() <= 1e-5
    both = model.generate(g, z[0], maps)
    assert both.shape == (2, 64, 64) and np.abs(both[0] - img[0]).max() <= 1e-5


# ---- bundle layout --------------------------------------------------------------------------
def test_bundle_layout_shared_weights_and_manifest(tiny):
    bundle = tiny[1]
    manifest = json.loads((bundle / "manifest.json").read_text())
    assert manifest["format_version"] == FORMAT_VERSION
    assert manifest["resolution"] == 64 and manifest["z_dim"] == 32
    assert manifest["channels"] == ["ndotv", "depth", "dwkr", "k1_pos", "k1_neg", "q1"]
    assert manifest["embedding"]["pyramid_kernels"] == [1, 5, 9]
    assert set(manifest["graphs"]) == set(GRAPH_FILES)
    assert manifest["normalisation"]["clip"] == [-4.0, 4.0]
    assert manifest["normalisation"]["percentile"] == 90.0
    assert manifest["provenance"]["config"]["name"] == "tiny"
    assert manifest["provenance"]["step"] == 0
    assert "default" in manifest["presets"] and manifest["pca"]["components"] > 0
    files = sorted(p.name for p in bundle.iterdir() if not p.name.startswith("."))
    assert set(manifest["files"]) == set(files) - {"manifest.json"}
    # every graph keeps its large weights in the one shared file, each distinct tensor once
    locations = set()
    external = 0
    for name, fname in GRAPH_FILES.items():
        model = onnx.load(str(bundle / fname), load_external_data=False)
        for t in model.graph.initializer:
            if t.data_location == onnx.TensorProto.EXTERNAL:
                external += 1
                locations.add({e.key: e.value for e in t.external_data}["location"])
        inputs = {i.name: i for i in model.graph.input}
        if name in ("generator", "embed_loss", "embed_grad"):
            assert "z" in inputs, name  # z stays a graph input (an initialiser would be folded)
        if name in ("geonet", "stylenet", "generator"):
            for i in model.graph.input:  # dynamic batch axis
                assert i.type.tensor_type.shape.dim[0].dim_param, (name, i.name)
    assert locations == {WEIGHTS_FILE} and external > 0
    assert manifest["weights"]["deduplicated_bytes"] > 0
    weights = (bundle / WEIGHTS_FILE).stat().st_size
    assert weights < manifest["weights"]["initialiser_bytes"]


# ---- runtime errors: one line, naming the file --------------------------------------------------
def test_missing_bundle_and_manifest(tmp_path):
    with pytest.raises(BundleError) as exc:
        load_model(tmp_path / "nope")
    assert str(tmp_path / "nope") in _one_line(exc.value)
    (tmp_path / "empty").mkdir()
    with pytest.raises(BundleError) as exc:
        load_model(tmp_path / "empty")
    assert "manifest.json" in _one_line(exc.value)


def test_default_model_missing_is_clear(monkeypatch, tmp_path):
    import linestyle.model as model_module

    monkeypatch.setattr(model_module, "DEFAULT_MODEL_DIR", tmp_path / "models" / "default")
    with pytest.raises(BundleError) as exc:
        load_model()
    assert "no default model" in _one_line(exc.value)


def test_corrupt_manifest_and_wrong_version(tiny, tmp_path):
    b = _copy(tiny[1], tmp_path)
    manifest = json.loads((b / "manifest.json").read_text())
    manifest["format_version"] = FORMAT_VERSION + 1
    (b / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(BundleError) as exc:
        load_model(b)
    msg = _one_line(exc.value)
    assert "manifest.json" in msg and f"version {FORMAT_VERSION + 1}" in msg
    (b / "manifest.json").write_text("{not json")
    with pytest.raises(BundleError) as exc:
        load_model(b)
    assert "manifest.json" in _one_line(exc.value) and "JSON" in str(exc.value)


def test_missing_file_and_checksum_mismatch(tiny, tmp_path):
    b = _copy(tiny[1], tmp_path)
    (b / "generator.onnx").unlink()
    with pytest.raises(BundleError) as exc:
        load_model(b)
    assert "generator.onnx" in _one_line(exc.value) and "missing" in str(exc.value)
    shutil.copy(tiny[1] / "generator.onnx", b / "generator.onnx")
    data = bytearray((b / WEIGHTS_FILE).read_bytes())
    data[len(data) // 2] ^= 0xFF
    (b / WEIGHTS_FILE).write_bytes(bytes(data))
    with pytest.raises(BundleError) as exc:
        load_model(b)
    assert WEIGHTS_FILE in _one_line(exc.value) and "checksum" in str(exc.value)
    assert load_model(b, verify=False).z_dim == 32  # verification can be skipped knowingly


def test_corrupt_graph_with_matching_checksum(tiny, tmp_path):
    import hashlib

    b = _copy(tiny[1], tmp_path)
    (b / "geonet.onnx").write_bytes(b"garbage, not protobuf")
    manifest = json.loads((b / "manifest.json").read_text())
    manifest["files"]["geonet.onnx"] = hashlib.sha256(b"garbage, not protobuf").hexdigest()
    (b / "manifest.json").write_text(json.dumps(manifest))
    model = load_model(b)
    with pytest.raises(BundleError) as exc:
        model.encode_geometry(np.zeros((6, 64, 64), np.float32))
    assert "geonet.onnx" in _one_line(exc.value)


def test_wrong_map_size_and_code_size(tiny):
    model = load_model(tiny[1], threads=1)
    with pytest.raises(BundleError) as exc:
        model.encode_geometry(np.zeros((6, 32, 48), np.float32))
    msg = _one_line(exc.value)
    assert "48x32" in msg and "64x64" in msg and str(tiny[1]) in msg
    with pytest.raises(BundleError):
        model.encode_style(np.zeros((64, 64), np.float32), np.zeros((5, 64, 64), np.float32))
    g = np.zeros((32, 4, 4), np.float32)
    with pytest.raises(BundleError) as exc:
        model.generate(g, np.zeros(31, np.float32), np.zeros((6, 64, 64), np.float32))
    assert "(32,)" in _one_line(exc.value)
    with pytest.raises(BundleError) as exc:
        model.generate(g, np.zeros(32, np.float32))  # tiny re-injects maps
    assert "maps" in _one_line(exc.value)


# ---- CLI: zip, presets, no gradient; `linestyle info` ------------------------------------------
def test_cli_zip_presets_and_info(tiny, tmp_path):
    from click.testing import CliRunner
    from linestyle.cli import main as linestyle_main
    from linestyle_export.cli import main

    rng = np.random.default_rng(0)
    codes = {"sc2-rv1-ar0": rng.standard_normal((5, 32)), "canny1": rng.standard_normal((3, 32))}
    np.savez(tmp_path / "codes.npz", **codes)
    out = tmp_path / "lite"
    res = CliRunner().invoke(
        main,
        [
            str(tiny[0]),
            "-o",
            str(out),
            "--zip",
            "--presets",
            str(tmp_path / "codes.npz"),
            "--no-gradient",
            "--no-check",
            "-q",
        ],
    )
    assert res.exit_code == 0, res.output
    path = tmp_path / "lite.zip"
    assert zipfile.is_zipfile(path)
    model = load_model(path, threads=1)
    assert not model.has_gradient
    assert set(model.presets) == {"sc2-rv1-ar0", "canny1", "default"}
    assert np.allclose(model.presets["canny1"], codes["canny1"].mean(0), atol=1e-6)
    assert model.pca.components.shape == (7, 32)  # 8 codes -> 7 axes
    assert np.allclose(model.pca.components @ model.pca.components.T, np.eye(7), atol=1e-5)
    img = model.generate(
        model.encode_geometry(np.zeros((6, 64, 64), np.float32)),
        model.presets["canny1"],
        np.zeros((6, 64, 64), np.float32),
    )
    assert img.shape == (64, 64) and np.isfinite(img).all()
    info = CliRunner().invoke(linestyle_main, ["info", str(path), "--json"])
    assert info.exit_code == 0, info.output
    summary = json.loads(info.output)
    assert summary["z_dim"] == 32 and summary["gradient"] is False
    # errors: exit 2 and one line naming the file
    bad = CliRunner().invoke(main, [str(tmp_path / "missing.pt"), "-o", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "missing.pt" in bad.output
    assert len(bad.output.strip().splitlines()) == 1
    bad = CliRunner().invoke(linestyle_main, ["info", str(tmp_path / "x.zip")])
    assert bad.exit_code == 2


def test_zip_of_folder_loads(tiny, tmp_path):
    path = tmp_path / "b.zip"
    with zipfile.ZipFile(path, "w") as z:
        for p in tiny[1].iterdir():
            z.write(p, f"tiny_bundle/{p.name}")  # zipped with its folder name
    bundle = open_bundle(path)
    assert bundle.manifest["z_dim"] == 32
    (tmp_path / "bad.zip").write_bytes(b"PK\x03\x04 not really")
    with pytest.raises(BundleError) as exc:
        load_model(tmp_path / "bad.zip")
    assert "bad.zip" in _one_line(exc.value)


# ---- checkpoints ----------------------------------------------------------------------------
def test_checkpoint_round_trip_and_errors(tiny, tmp_path):
    from linestyle_training.configs import get_config
    from linestyle_training.networks import build_networks

    config, nets = load_checkpoint(tiny[0])
    assert config.name == "tiny" and nets.step == 0 and "seed" in nets.provenance
    path = save_checkpoint(
        tmp_path / "ck" / "a.pt", config, nets, 7, {"commit": "abc"}, optimizer={"lr": 0.1}
    )
    config2, nets2 = load_checkpoint(path)
    assert nets2.step == 7 and nets2.provenance == {"commit": "abc"}
    for a, b in zip(nets.generator.state_dict().values(), nets2.generator.state_dict().values()):
        assert torch.equal(a, b)
    assert torch.load(path, weights_only=True)["optimizer"] == {"lr": 0.1}
    # a failed write keeps the previous checkpoint and leaves no temporary file
    before = path.read_bytes()

    class Unpicklable:
        def __reduce__(self):
            raise RuntimeError("cannot pickle")

    with pytest.raises(RuntimeError, match="cannot pickle"):
        save_checkpoint(path, config, nets, 8, {}, bad=Unpicklable())
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["a.pt"]
    # errors
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(tmp_path / "none.pt")
    assert "none.pt" in _one_line(exc.value)
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(tmp_path / "junk.pt")
    assert "junk.pt" in _one_line(exc.value)
    other = get_config("tiny", ["z_dim=16"])
    save_checkpoint(tmp_path / "mix.pt", config.replace(), build_networks(other, seed=0), 0)
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(tmp_path / "mix.pt")
    assert "mix.pt" in _one_line(exc.value) and "config" in str(exc.value)
    with pytest.raises(OutputError):
        (tmp_path / "file").write_text("")
        save_checkpoint(tmp_path / "file" / "x.pt", config, nets, 0)


# ---- the stand-in of the technique (slow: one more export) -----------------------------------------
@pytest.mark.slow
def test_standin_gradient_export(tmp_path):
    import onnxruntime as ort
    from standin import StandInGenerator

    torch.manual_seed(0)
    gen = StandInGenerator().eval()
    loss = graphs.EmbedLoss(graphs.GeneratorGraph(gen, False), (1, 5, 9)).eval()
    g, z, t = torch.randn(1, 16, 4, 4), torch.randn(1, 8), (torch.rand(1, 1, 64, 64) > 0.9).float()
    gm1 = graphs.trace_embed_loss(loss, (g, z, t))
    gm2 = graphs.trace_embed_grad(gm1, (g, z, t), 1)
    graphs.export_onnx(gm2, (g, z, t), tmp_path / "g.onnx", ["g", "z", "target"], ["loss", "grad"])
    sess = ort.InferenceSession(str(tmp_path / "g.onnx"))
    z2 = torch.randn(1, 8) * 1.5
    value, grad = sess.run(None, {"g": g.numpy(), "z": z2.numpy(), "target": t.numpy()})
    z2.requires_grad_(True)
    (want,) = torch.autograd.grad(loss(g, z2, t), z2)
    assert math.isclose(float(value), float(loss(g, z2, t)), abs_tol=1e-5)
    assert np.linalg.norm(grad - want.numpy()) / np.linalg.norm(want.numpy()) <= GRADIENT_TOL


def test_normalisation_from_provenance_and_dataset_manifest(tmp_path):
    from linestyle_export.bundle import DEFAULT_NORMALISATION, _normalisation

    assert _normalisation({}) == DEFAULT_NORMALISATION
    assert _normalisation({"normalisation": {"clip": [-3, 3]}})["clip"] == [-3, 3]
    data = tmp_path / "data"
    data.mkdir()
    shot = {"normalisation": {"scales": {"dwkr": 0.5}, "clip": [-2.0, 2.0], "percentile": 95.0}}
    (data / "manifest.json").write_text(json.dumps({"shots": {"spot": shot}}))
    norm = _normalisation({"data": [str(data), str(tmp_path / "missing")]})
    assert norm["clip"] == [-2.0, 2.0] and norm["percentile"] == 95.0
    assert norm["training_shots"] == {"spot": {"dwkr": 0.5}}
    assert str(data / "manifest.json") in norm["source"]


@pytest.mark.slow
def test_map_gated_generator_exports_with_its_gradient(tmp_path):
    """Issue 22: a generator with map gates (non-zero, so the code moves them) exports, passes
    the parity check and its embedding gradient follows the gates."""
    from linestyle_export.bundle import export_checkpoint
    from linestyle_export.checkpoint import save_checkpoint
    from linestyle_training.configs import get_config
    from linestyle_training.networks import build_networks

    config = get_config("tiny", ["map_gates=true", "w_family=1"])
    nets = build_networks(config, seed=0)
    with torch.no_grad():
        nets.generator.map_gate.weight.normal_(0.0, 3.0)
    ckpt = save_checkpoint(tmp_path / "gated.pt", config, nets, 0, {"data": "none"})
    bundle = export_checkpoint(ckpt, tmp_path / "bundle")
    manifest = json.loads((bundle / "manifest.json").read_text())
    assert manifest["parity"]["ok"], manifest["parity"]
    _, loaded = load_checkpoint(ckpt)
    report = check_parity(bundle, loaded, config, seed=99)
    assert report["generator"]["max_abs"] <= FORWARD_TOL
    assert report["embed_grad"]["rel_error"] <= GRADIENT_TOL
    # the family probe is training-only: not an input or initialiser of any graph
    model = load_model(bundle, threads=1)
    assert "family" not in json.dumps(model.manifest["graphs"])


def test_enable_line_selection_on_an_exported_bundle(tiny, tmp_path):
    """issue 22: an exported bundle gains line selection in its manifest only (checksums still
    hold), its codes grow by the 13 band weights and its fingerprint changes."""
    import shutil

    from linestyle.render import model_fingerprint
    from linestyle_export.bundle import enable_line_selection

    _, bundle = tiny
    copy = shutil.copytree(bundle, tmp_path / "sel")
    enable_line_selection(copy)
    table = json.loads((copy / "manifest.json").read_text())["style_code"]["selection"]
    assert table["tolerance_px"] == 1.0  # 2 px at 256², at least 1 px (tiny: 64²)
    assert table["offset"] == json.loads((bundle / "manifest.json").read_text())["z_dim"]
    plain, sel = load_model(bundle), load_model(copy)  # verify=True: the files are untouched
    assert sel.z_dim == plain.z_dim + 13 and sel.selection.tolerance == 1.0
    assert model_fingerprint(sel) != model_fingerprint(plain)
    with pytest.raises(OutputError, match="not a bundle folder"):
        enable_line_selection(tmp_path)
