"""GeoNet, StyleNet, Generator, Discriminator: shapes, modulation reference, equalised LR, noise,
export."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from linestyle_training.configs import get_config
from linestyle_training.networks import (
    Conv2dLayer,
    FullyConnectedLayer,
    GeoNet,
    SynthesisLayer,
    build_networks,
    count_macs,
    count_parameters,
    modulated_conv2d,
    modulated_conv2d_grouped,
)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Tiny tensors: one thread is faster, and far faster on a shared, oversubscribed machine."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def tiny():
    return get_config("tiny")


@pytest.fixture(scope="module")
def tiny_nets(tiny):
    return build_networks(tiny, seed=0)


def _inputs(cfg, b=2, seed=0):
    gen = torch.Generator().manual_seed(seed)
    h = cfg.resolution
    maps = torch.rand(b, cfg.map_channels, h, h, generator=gen)
    drawing = (torch.rand(b, 1, h, h, generator=gen) > 0.95).float()
    return maps, drawing


def test_shapes_tiny(tiny, tiny_nets):
    maps, drawing = _inputs(tiny, b=3)
    g = tiny_nets.geonet(maps)
    assert g.shape == (3, tiny.g_channels, 4, 4)  # H/16
    z = tiny_nets.stylenet(drawing, maps)
    assert z.shape == (3, tiny.z_dim)
    # 2nd-moment normalised codes: mean(z²) = 1 per sample
    torch.testing.assert_close(z.square().mean(1), torch.ones(3), atol=1e-4, rtol=0)
    img = tiny_nets.generate(g, z, maps)
    assert img.shape == (3, 1, 64, 64) and img.min() >= 0 and img.max() <= 1
    logits = tiny_nets.generate(g, z, maps, return_logits=True)
    torch.testing.assert_close(torch.sigmoid(logits), img, atol=1e-6, rtol=0, check_dtype=False)
    assert tiny_nets.discriminator(img, maps).shape == (3,)


def test_paper_geonet_widths_and_output():
    cfg = get_config("paper", ["resolution=64"])
    geo = GeoNet(cfg)
    convs = [m for m in geo.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [32, 64, 256, 512]
    assert isinstance(
        [m for m in geo.modules() if isinstance(m, torch.nn.PReLU)][0], torch.nn.PReLU
    )
    assert geo(torch.rand(1, 6, 64, 64)).shape == (1, 512, 4, 4)


@pytest.mark.parametrize(
    "overrides",
    [
        ["architecture=resnet"],
        ["geometry_skips=spade"],
        ["geometry_skips=none"],
        ["geonet_norm=batch", "stylenet_norm=none"],
        ["d_condition=false", "d_mbstd_group=0"],
        ["stylenet_arch=paper"],
    ],
)
def test_variants_run(overrides):
    cfg = get_config("tiny", overrides)
    nets = build_networks(cfg, seed=1)
    maps, drawing = _inputs(cfg)
    z = nets.stylenet(drawing, maps)
    img = nets.generate(nets.geometry(maps), z, maps)
    assert img.shape == (2, 1, 64, 64)
    assert nets.discriminator(img, maps).shape == (2,)


def test_vanilla_generator_needs_no_geometry():
    cfg = get_config(
        "lite-vanilla",
        [
            "resolution=64",
            "widths=16,16,8,8",
            "z_dim=16",
            "geonet_channels=8,16,16,16",
            "mapping_layers=2",
        ],
    )
    nets = build_networks(cfg, seed=0)
    assert nets.geonet is None
    img = nets.generator(None, torch.randn(2, 16))
    assert img.shape == (2, 1, 64, 64)


def test_generator_asks_for_maps_and_g(tiny_nets, tiny):
    maps, _ = _inputs(tiny)
    g, z = tiny_nets.geonet(maps), torch.randn(2, tiny.z_dim)
    with pytest.raises(ValueError, match="pass maps"):
        tiny_nets.generator(g, z)
    with pytest.raises(ValueError, match="pass g"):
        tiny_nets.generator(None, z, maps)


@pytest.mark.parametrize("demodulate", [True, False])
@pytest.mark.parametrize("k", [1, 3])
def test_modulated_conv_equals_grouped_reference(demodulate, k):
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(3, 8, 9, 9, generator=gen, dtype=torch.float64)
    weight = torch.randn(5, 8, k, k, generator=gen, dtype=torch.float64) / math.sqrt(8 * k * k)
    styles = torch.randn(3, 8, generator=gen, dtype=torch.float64) + 1.0
    a = modulated_conv2d(x, weight, styles, demodulate=demodulate, padding=k // 2)
    b = modulated_conv2d_grouped(x, weight, styles, demodulate=demodulate, padding=k // 2)
    assert (a - b).abs().max() <= 1e-5 * max(1.0, b.abs().max())
    # float32 too
    a32 = modulated_conv2d(x.float(), weight.float(), styles.float(), demodulate, k // 2)
    assert (a32.double() - b).abs().max() <= 1e-5


def test_synthesis_layer_equals_reference_with_equalised_lr():
    torch.manual_seed(0)
    layer = SynthesisLayer(8, 4, w_dim=6, resolution=8, up=True, noise_mode="off")
    with torch.no_grad():
        layer.bias.normal_()
    x, w = torch.randn(2, 8, 4, 4), torch.randn(2, 6)
    y = layer(x, w)
    # reference: explicit equalised-LR affine, per-sample demodulated weights, grouped conv
    styles = F.linear(w, layer.affine.weight / math.sqrt(6), layer.affine.bias)
    xu = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
    ref = modulated_conv2d_grouped(xu, layer.weight / math.sqrt(8 * 9), styles, True, 1)
    ref = F.leaky_relu(ref + layer.bias[None, :, None, None], 0.2) * math.sqrt(2)
    assert (y - ref).abs().max() <= 1e-5


def test_equalised_learning_rate():
    torch.manual_seed(0)
    fc = FullyConnectedLayer(256, 512, lr_multiplier=0.01)
    # parameters stored at unit scale (/lr_mul), used at He scale lr_mul / sqrt(fan_in)
    assert abs(float(fc.weight.std()) * 0.01 - 1.0) < 0.02
    assert abs(float(fc.effective_weight().std()) * math.sqrt(256) - 1.0) < 0.02
    x = torch.randn(4, 256)
    torch.testing.assert_close(fc(x), F.linear(x, fc.effective_weight(), fc.bias * 0.01))
    # the raw parameter's gradient is the effective weight's gradient times the runtime gain
    fc.zero_grad()
    fc(x).sum().backward()
    w_eff = fc.effective_weight().detach().requires_grad_(True)
    F.linear(x, w_eff, fc.bias.detach() * 0.01).sum().backward()
    torch.testing.assert_close(fc.weight.grad, w_eff.grad * fc.weight_gain)
    conv = Conv2dLayer(16, 8, 3)
    assert abs(float(conv.weight.std()) - 1.0) < 0.05
    assert conv.weight_gain == pytest.approx(1 / math.sqrt(16 * 9))


def test_noise_modes(tiny):
    nets = build_networks(tiny, seed=0)
    for m in nets.generator.modules():
        if isinstance(m, SynthesisLayer):
            m.noise_strength.data.fill_(0.5)
    maps, drawing = _inputs(tiny)
    with torch.no_grad():
        g, z = nets.geonet(maps), nets.stylenet(drawing, maps)
        run = lambda mode: nets.generate(g, z, maps, noise_mode=mode)  # noqa: E731
        assert not torch.equal(run("random"), run("random"))
        assert torch.equal(run("const"), run("const"))
        assert torch.equal(run("off"), run("off"))
        assert not torch.equal(run("const"), run("off"))
        nets.generator.set_noise_mode("off")
        assert torch.equal(nets.generate(g, z, maps), run("off"))
    with pytest.raises(ValueError):
        nets.generator.set_noise_mode("loud")


def test_build_is_deterministic_and_counts(tiny):
    a, b = build_networks(tiny, seed=3), build_networks(tiny, seed=3)
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert ka == kb and torch.equal(va, vb)
    assert count_parameters(a.generator) > 10_000 and count_parameters(None) == 0
    maps, drawing = _inputs(tiny, b=1)
    g, z = a.geonet(maps), a.stylenet(drawing, maps)
    m1 = count_macs(lambda: a.generate(g, z, maps))
    m2 = count_macs(
        lambda: a.generate(g.repeat(2, 1, 1, 1), z.repeat(2, 1), maps.repeat(2, 1, 1, 1))
    )
    assert m1 > 1_000_000 and m2 == 2 * m1


def test_lite_generator_budget():
    """lite's generator stays near the measured-fast shape (ORT ≤ 35 ms: see bench_train.py)."""
    cfg = get_config("lite")
    nets = build_networks(cfg, seed=0)
    maps = torch.zeros(1, 6, 256, 256)
    g, z = torch.zeros(1, 128, 16, 16), torch.zeros(1, cfg.z_dim)
    macs = count_macs(lambda: nets.generate(g, z, maps, noise_mode="off"))
    assert macs < 2.5e9


def test_tiny_generator_exports_to_onnx_and_matches(tmp_path, tiny):
    ort = pytest.importorskip("onnxruntime")
    nets = build_networks(tiny, seed=0).eval()
    nets.generator.set_noise_mode("off")
    maps, drawing = _inputs(tiny, b=1)
    with torch.no_grad():
        g, z = nets.geonet(maps), nets.stylenet(drawing, maps)
        expected = nets.generate(g, z, maps).numpy()

    class Wrapped(torch.nn.Module):
        def __init__(self, generator):
            super().__init__()
            self.generator = generator

        def forward(self, g, z, maps):
            return self.generator(g, z, maps)

    path = tmp_path / "generator.onnx"
    torch.onnx.export(
        Wrapped(nets.generator),
        (g, z, maps),
        str(path),
        input_names=["g", "z", "maps"],
        output_names=["drawing"],
        dynamo=False,
        opset_version=17,
    )
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(None, {"g": g.numpy(), "z": z.numpy(), "maps": maps.numpy()})[0]
    assert got.shape == expected.shape
    np.testing.assert_allclose(got, expected, atol=1e-5)
    # the export has only constant-weight convolutions (no per-sample grouped conv)
    import onnx

    model = onnx.load(str(path))
    convs = [n for n in model.graph.node if n.op_type == "Conv"]
    assert convs and all(all(a.name != "group" or a.i == 1 for a in n.attribute) for n in convs)


def test_tiny_encoders_export_to_onnx_and_match(tmp_path, tiny):
    ort = pytest.importorskip("onnxruntime")
    nets = build_networks(tiny, seed=0).eval()
    maps, drawing = _inputs(tiny, b=1)
    cases = {
        "geonet": (nets.geonet, (maps,), ["maps"]),
        "stylenet": (nets.stylenet, (drawing, maps), ["drawing", "maps"]),
    }
    for name, (module, args, names) in cases.items():
        path = tmp_path / f"{name}.onnx"
        torch.onnx.export(
            module, args, str(path), input_names=names, dynamo=False, opset_version=17
        )
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        got = sess.run(None, {n: a.numpy() for n, a in zip(names, args)})[0]
        with torch.no_grad():
            np.testing.assert_allclose(got, module(*args).numpy(), atol=1e-5, err_msg=name)
