"""The losses on hand-made drawings: paper Fig. 2 toy orderings, the blank-drawing degeneracy,
stop-gradients, R1, schedules and the per-batch entry points.

Which orderings need real (ImageNet) VGG weights: none of the asserted ones. L_stroke orderings are
pixel-level (Gaussian + 0.5-norm). L_interp(case 1) < L_interp(case 2) holds for pixels and for
the random-weight fallback VGG. L_interp(case 1) < L_interp(case 3) cannot hold for pixel L1 (the
drawings are binary and nested: both cases differ from the end points by the same pixel count,
asserted below); with VGG features it is checked by ``test_interp_fragmented_needs_features``,
which runs with ImageNet weights when $LINESTYLE_VGG_WEIGHTS is set and otherwise with the fallback.
"""

from __future__ import annotations

import math

import pytest
import torch
from linestyle_training.configs import get_config
from linestyle_training.losses import (
    balanced_bce_loss,
    dice_loss,
    discriminator_active,
    discriminator_losses,
    focal_loss,
    generator_losses,
    half_norm,
    interpolation_loss,
    intrinsic_loss,
    l1_loss,
    loss_weights,
    perceptual_loss,
    r1_penalty,
    reconstruction_loss,
    relative_intrinsic_loss,
    sparsity_loss,
    strokeness_loss,
)
from linestyle_training.networks import build_networks
from linestyle_training.vgg import VGG16Features, load_vgg16, vgg_status


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Tiny tensors: one thread is faster, and far faster on a shared, oversubscribed machine."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _canvas():
    return torch.zeros(1, 1, 32, 32)


def _stroke(c0: int, c1: int, row: int = 16) -> torch.Tensor:
    img = _canvas()
    img[..., row, c0:c1] = 1.0
    return img


@pytest.fixture(scope="module")
def fig2():
    """Paper Fig. 2: I_1 a short stroke, I_2 the long one; three in-betweens."""
    i_1, i_2 = _stroke(4, 12), _stroke(4, 28)
    case1 = _stroke(4, 20)  # grows continuously in one direction
    case2 = _stroke(4, 12)
    case2[..., 8:16, 11] = 1.0  # grows off the path, beyond the range of I_2
    case3 = _stroke(4, 12)
    case3[..., 16, 12:28:2] = 1.0  # grows in fragments (same pixel count as case 1)
    assert case1.sum() == case3.sum()
    return i_1, i_2, {1: case1, 2: case2, 3: case3}


@pytest.fixture(scope="module")
def vgg() -> VGG16Features:
    return load_vgg16()


@pytest.fixture(scope="module")
def cfg32():
    return get_config("tiny", ["resolution=32", "percep_resolution=64"])


def test_stroke_prefers_whole_strokes(fig2):
    i_1, i_2, case = fig2
    s = {k: float(strokeness_loss(i_1, v, i_2, kernel_size=7)) for k, v in case.items()}
    assert s[1] < s[3]
    assert s[1] < s[2]


def test_interp_prefers_minimum_path(fig2, vgg, cfg32):
    i_1, i_2, case = fig2
    pix = {k: float(interpolation_loss(i_1, v, i_2, features="pixel")) for k, v in case.items()}
    assert pix[1] < pix[2]
    # binary nested drawings: pixel L1 cannot tell fragments from a whole stroke
    assert pix[1] == pytest.approx(pix[3])
    feat = {k: float(interpolation_loss(i_1, v, i_2, cfg32, vgg)) for k, v in case.items()}
    assert feat[1] < feat[2]


def test_interp_fragmented_needs_features(fig2, vgg, cfg32):
    i_1, i_2, case = fig2
    f1 = float(interpolation_loss(i_1, case[1], i_2, cfg32, vgg))
    f3 = float(interpolation_loss(i_1, case[3], i_2, cfg32, vgg))
    assert f1 < f3, vgg_status(vgg)


def test_half_norm_and_stroke_of_identical_drawings():
    x = torch.tensor([0.0, 1.0, 4.0])
    assert float(half_norm(x, eps=0.0)) == pytest.approx((0 + 1 + 2) / 3)
    a = _stroke(4, 20)
    # identical drawings: only the eps floor remains, 2 * sqrt(eps)
    assert float(strokeness_loss(a, a, a, eps=1e-4)) == pytest.approx(2 * math.sqrt(1e-4))


def test_stop_gradients_into_end_points(fig2, vgg, cfg32):
    i_1, i_2, case = fig2
    for fn in (
        lambda a, t, b: strokeness_loss(a, t, b),
        lambda a, t, b: interpolation_loss(a, t, b, features="pixel"),
        lambda a, t, b: interpolation_loss(a, t, b, cfg32, vgg),
    ):
        a = (i_1 * 0.9 + 0.05).requires_grad_(True)
        b = (i_2 * 0.9 + 0.05).requires_grad_(True)
        t = (case[1] * 0.5 + 0.2).requires_grad_(True)
        fn(a, t, b).backward()
        assert a.grad is None and b.grad is None
        assert t.grad is not None and float(t.grad.abs().sum()) > 0


def test_paper_pixel_terms_prefer_blank():
    """L_recon + L_sparsity with equal weights: a blank drawing scores as well as the perfect one,
    and any grey ink scores worse; the ink-aware reconstruction prefers the perfect drawing."""
    target = _stroke(4, 28)
    perfect, blank = target.clone(), torch.zeros_like(target)
    paper = lambda p: float(l1_loss(p, target) + sparsity_loss(p))  # noqa: E731
    assert paper(blank) == pytest.approx(paper(perfect))
    assert paper(blank) < paper(0.5 * target + 0.0) + 1e-9
    logit = lambda p: torch.logit(p.clamp(0.01, 0.99))  # noqa: E731
    for kind in ("bce", "focal", "dice", "bce+dice", "focal+dice"):
        cfg = get_config("tiny", [f"recon={kind}"])
        good = float(reconstruction_loss(logit(perfect), target, cfg))
        bad = float(reconstruction_loss(logit(blank), target, cfg))
        assert good < bad, kind


def test_reconstruction_values():
    target = _stroke(4, 28)
    zeros = torch.zeros_like(target)
    # a 0.5 everywhere prediction scores log 2 in the class-balanced BCE
    assert float(balanced_bce_loss(zeros, target)) == pytest.approx(math.log(2), rel=1e-5)
    assert float(focal_loss(zeros, target, gamma=0.0)) == pytest.approx(math.log(2), rel=1e-5)
    assert float(dice_loss(target, target, smooth=0.0)) == pytest.approx(0.0, abs=1e-6)
    assert float(dice_loss(zeros, target, smooth=0.0)) == pytest.approx(1.0)
    assert float(l1_loss(zeros, target)) == pytest.approx(float(target.mean()))
    cfg = get_config("paper", ["resolution=32"])
    assert float(reconstruction_loss(torch.full_like(target, 20.0), target, cfg)) == pytest.approx(
        1.0 - float(target.mean()), rel=1e-4
    )


def test_relative_intrinsic_is_not_met_by_collapse():
    z = torch.randn(6, 16)
    same = z[:1].repeat(6, 1)
    # one code for everything: paper's eq. 7 is zero, the relative form is not lowered
    assert float(intrinsic_loss(same[:3], same[3:])) == 0.0
    assert float(relative_intrinsic_loss(same[:3], same[3:], same)) == 0.0  # 0/eps guarded
    styles = torch.cat([z[:1].repeat(3, 1), z[1:2].repeat(3, 1)])
    noisy = styles + 0.3 * torch.randn(6, 16)
    # codes that keep the label score lower than codes that ignore it
    assert float(relative_intrinsic_loss(noisy[:2], noisy[1:3], noisy)) < float(
        relative_intrinsic_loss(z[:2], z[2:4], z)
    )
    scaled = relative_intrinsic_loss(3 * noisy[:2], 3 * noisy[1:3], 3 * noisy)
    assert float(scaled) == pytest.approx(
        float(relative_intrinsic_loss(noisy[:2], noisy[1:3], noisy))
    )


def test_perceptual_intrinsic_sparsity(vgg, cfg32):
    a, b = _stroke(4, 20), _stroke(4, 20, row=8)
    assert float(perceptual_loss(a, a, cfg32, vgg)) == 0.0
    assert float(perceptual_loss(a, b, cfg32, vgg)) > 0.0
    z = torch.randn(3, 16)
    assert float(intrinsic_loss(z, z)) == 0.0
    assert float(intrinsic_loss(z, -z)) == pytest.approx(float((2 * z).square().mean()))
    assert float(sparsity_loss(a)) == pytest.approx(16 / 1024)


def test_vgg_status_is_recorded(vgg, tmp_path, monkeypatch):
    st = vgg_status(vgg)
    assert st["weights"] in ("imagenet", "random-fallback")
    monkeypatch.delenv("LINESTYLE_VGG_WEIGHTS", raising=False)
    fallback = load_vgg16()
    assert vgg_status(fallback)["weights"] == "random-fallback"
    again = load_vgg16()  # fixed fallback: identical weights every time
    assert torch.equal(fallback.features[0].weight, again.features[0].weight)
    # a state dict with torchvision's key layout loads as "imagenet" with its sha256
    path = tmp_path / "vgg16.pth"
    torch.save({**fallback.state_dict(), "classifier.0.weight": torch.zeros(1)}, path)
    loaded = load_vgg16(path)
    assert vgg_status(loaded)["weights"] == "imagenet" and len(vgg_status(loaded)["sha256"]) == 64
    from linestyle.errors import ConfigError

    with pytest.raises(ConfigError, match="not found"):
        load_vgg16(tmp_path / "missing.pth")
    (tmp_path / "bad.pth").write_bytes(b"nope")
    with pytest.raises(ConfigError, match="not a VGG16 state dict"):
        load_vgg16(tmp_path / "bad.pth")


class _Linear(torch.nn.Module):
    def __init__(self, a: torch.Tensor):
        super().__init__()
        self.a = a

    def forward(self, x, maps=None):
        return (x * self.a).sum(dim=(1, 2, 3))


def test_r1_penalty_matches_analytic():
    a = torch.randn(1, 1, 8, 8)
    x = torch.rand(3, 1, 8, 8, requires_grad=True)
    pen = r1_penalty(_Linear(a)(x), x)
    assert float(pen) == pytest.approx(float(a.square().sum()), rel=1e-5)
    # create_graph: the penalty is differentiable w.r.t. D's parameters
    w = torch.ones(1, requires_grad=True)
    x2 = torch.rand(2, 1, 8, 8, requires_grad=True)
    r1_penalty((x2 * a * w).sum(dim=(1, 2, 3)), x2).backward()
    assert float(w.grad) == pytest.approx(2 * float(a.square().sum()), rel=1e-5)


def _batch(cfg, b=2, seed=0):
    gen = torch.Generator().manual_seed(seed)
    h = cfg.resolution
    maps = lambda: torch.rand(b, 6, h, h, generator=gen)  # noqa: E731
    ink = lambda: (torch.rand(b, 1, h, h, generator=gen) > 0.9).float()  # noqa: E731
    return {
        "maps_a": maps(),
        "maps_b": maps(),
        "drawing_a": ink(),
        "drawing_b": ink(),
        "drawing_a2": ink(),
    }


@pytest.fixture(scope="module")
def tiny():
    return get_config("tiny", ["adv_start=0", "percep_resolution=32"])


def test_generator_losses_contract(tiny, vgg):
    nets = build_networks(tiny, seed=0)
    out = generator_losses(nets, _batch(tiny), tiny, step=100, vgg=vgg)
    terms = ["recon", "recon_2", "percep", "intrinsic", "sparsity", "interp", "stroke", "adv"]
    for k in terms:
        assert k in out and torch.isfinite(out[k]) and out[k].ndim == 0
    assert float(out["total"]) == pytest.approx(sum(float(out[k]) for k in terms), rel=1e-5)
    assert out["fake/a"].shape == (2, 1, 64, 64) and not out["fake/a"].requires_grad
    out["total"].backward()
    for name in ("geonet", "stylenet", "generator", "discriminator"):
        grads = [p.grad for p in getattr(nets, name).parameters()]
        assert any(g is not None and float(g.abs().sum()) > 0 for g in grads), name
    with pytest.raises(KeyError, match="maps_b"):
        generator_losses(nets, {"maps_a": out["fake/a"]}, tiny, 0, vgg=vgg)


def test_interp_and_stroke_do_not_train_stylenet(tiny, vgg):
    only = tiny.replace(w_recon=0.0, w_percep=0.0, w_intrinsic=0.0, w_sparsity=0.0, w_adv=0.0)
    nets = build_networks(only, seed=0)
    out = generator_losses(nets, _batch(only), only, step=0, vgg=vgg)
    out["total"].backward()
    assert float(out["interp"]) > 0 and float(out["stroke"]) > 0
    assert all(p.grad is None or float(p.grad.abs().sum()) == 0 for p in nets.stylenet.parameters())
    assert any(
        p.grad is not None and float(p.grad.abs().sum()) > 0 for p in nets.generator.parameters()
    )


def test_schedules(tiny):
    lite = get_config("lite")
    assert loss_weights(lite, 0)["sparsity"] == 0.0
    half = lite.sparsity_start + lite.sparsity_ramp // 2
    assert loss_weights(lite, half)["sparsity"] == pytest.approx(lite.w_sparsity / 2)
    assert loss_weights(lite, 10**6)["sparsity"] == lite.w_sparsity
    assert not discriminator_active(lite, 0) and discriminator_active(lite, lite.adv_start)
    assert loss_weights(lite, 0)["adv"] == 0.0
    paper = get_config("paper")
    # the paper's own terms carry equal weights; the issue-22 triplets (not in the paper) are off
    paper_weights = loss_weights(paper, 0)
    assert paper_weights.pop("triplet") == 0.0
    assert paper_weights.pop("code_triplet") == 0.0
    assert paper_weights.pop("family") == 0.0
    assert paper_weights == {k: 1.0 for k in paper_weights}


def test_discriminator_losses_and_lazy_r1(tiny, vgg):
    nets = build_networks(tiny, seed=0)
    batch = _batch(tiny)
    g_out = generator_losses(nets, batch, tiny, step=1, vgg=vgg)
    fakes = {k: v for k, v in g_out.items() if k.startswith("fake/")}
    d1 = discriminator_losses(nets, batch, tiny, step=1, fakes=fakes)
    assert float(d1["r1"]) == 0.0 and d1["total"].requires_grad
    d0 = discriminator_losses(nets, batch, tiny, step=tiny.r1_interval, fakes=fakes)
    assert float(d0["r1"]) > 0.0
    d0["total"].backward()
    assert all(p.grad is None for p in nets.generator.parameters())
    late = get_config("tiny", ["adv_start=50"])
    off = discriminator_losses(nets, batch, late, step=0, fakes=fakes)
    assert not off["total"].requires_grad


def test_torch_blur_matches_numpy_rule():
    import numpy as np
    from linestyle.gaussian import gaussian_blur
    from linestyle_training.gaussian import GaussianBlur2d, gaussian_blur2d

    x = torch.rand(2, 1, 40, 40)
    for k in (1, 7, 17):
        ref = gaussian_blur(x.numpy()[:, 0], k)
        np.testing.assert_allclose(gaussian_blur2d(x, k).numpy()[:, 0], ref, atol=1e-6)
        np.testing.assert_allclose(GaussianBlur2d(k)(x).numpy()[:, 0], ref, atol=1e-6)
