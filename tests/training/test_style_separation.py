"""Issue 22 training terms: the cross-frame style triplet (a), per-line-family balanced
reconstruction (c) and styles composed from the NPR layers with hard negatives (e)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from linestyle_training.data.torch_dataset import (  # noqa: E402
    CANONICAL_STYLES,
    compose_style,
    family_weights,
    npr_label_spec,
    sample_composed,
    style_index,
    style_name,
)
from linestyle_training.losses import (  # noqa: E402
    balanced_bce_loss,
    code_triplet_loss,
    style_triplet_loss,
)


def _line(h=32, w=32, row=None, col=None):
    d = torch.zeros(1, 1, h, w)
    if row is not None:
        d[..., row, 4:-4] = 1.0
    if col is not None:
        d[..., 4:-4, col] = 1.0
    return d


def test_triplet_is_zero_at_the_positive_and_largest_at_the_negative():
    pos = torch.maximum(_line(row=8), _line(col=20))  # contours + an interior line
    neg = _line(row=8)  # contours only
    assert float(style_triplet_loss(pos.clone(), pos, neg, margin=0.5)) == 0.0
    at_neg = float(style_triplet_loss(neg.clone(), pos, neg, margin=0.5))
    assert at_neg == pytest.approx(1.5, rel=1e-4)  # (0 + d + 0.5 d) / d
    halfway = float(style_triplet_loss(0.5 * (pos + neg), pos, neg, margin=0.5))
    assert 0.0 < halfway < at_neg
    # a generator that ignores the code (same image for both styles) gets a gradient towards x
    pred = (0.5 * (pos + neg)).requires_grad_(True)
    style_triplet_loss(pred, pos, neg).backward()
    g = pred.grad[0, 0]
    assert float(g[4:-4, 20].sum()) < 0  # raising the interior line of x lowers the loss
    # identical drawings carry no triplet
    assert float(style_triplet_loss(pos.clone(), pos, pos.clone())) == 0.0


def test_code_triplet_separates_styles_not_frames():
    g = torch.Generator().manual_seed(0)
    style_x, style_y, frame = (torch.randn(2, 16, generator=g) for _ in range(3))
    # a StyleNet that encodes the frame: x at frame b is farther from x at frame a than y at a
    frame_coded = code_triplet_loss(
        frame + 0.1 * style_x,
        -frame + 0.1 * style_x,
        frame + 0.1 * style_y,
        torch.cat([frame, -frame]),
        margin=0.25,
    )
    # one that encodes the style: met with zero loss
    style_coded = code_triplet_loss(
        style_x + 0.1 * frame,
        style_x - 0.1 * frame,
        style_y + 0.1 * frame,
        torch.cat([style_x, style_y]),
        margin=0.25,
    )
    assert float(frame_coded) > 1.0
    assert float(style_coded) == 0.0
    # shrinking every code does not lower it (relative to the batch spread)
    a, p, n = style_x, style_y, style_x + 0.05 * frame
    codes = torch.cat([a, p, n])
    big = code_triplet_loss(a, p, n, codes)
    small = code_triplet_loss(0.01 * a, 0.01 * p, 0.01 * n, 0.01 * codes)
    assert float(big) == pytest.approx(float(small), rel=1e-4)
    # the gradient pulls the positive towards the anchor
    pos = p.clone().requires_grad_(True)
    code_triplet_loss(a, pos, n, codes).backward()
    assert float((pos - 1e-2 * pos.grad - a).square().sum() - (p - a).square().sum()) < 0


def test_family_balance_makes_a_thin_family_count_like_the_contours():
    h = w = 64
    contours = np.zeros((h, w), np.float32)
    contours[4, :] = contours[-5, :] = contours[:, 4] = contours[:, -5] = 1.0  # 4 long lines
    sc = np.zeros((h, w), np.float32)
    sc[30, 20:30] = 1.0  # one short interior stroke
    layers = {"contours": contours, "sc0": sc, "rv0": np.zeros_like(sc), "ar0": np.zeros_like(sc)}
    spec = (0, None, None)
    drawing = compose_style(layers, spec)
    weights = family_weights(layers, spec, weight_max=100.0)
    ink = drawing > 0.5
    share_c = float(weights[contours > 0.5].sum() / weights[ink].sum())
    share_s = float(weights[sc > 0.5].sum() / weights[ink].sum())
    assert share_c == pytest.approx(0.5, abs=0.02) and share_s == pytest.approx(0.5, abs=0.02)
    assert (weights[~ink] == 1.0).all()
    capped = family_weights(layers, spec, weight_max=4.0)
    assert capped.max() == pytest.approx(4.0)
    # the BCE with these weights punishes a missing interior stroke much more
    target = torch.from_numpy(drawing)[None, None]
    missing = torch.where(torch.from_numpy(sc > 0.5)[None, None], -6.0, 6.0 * (2 * target - 1))
    plain = float(balanced_bce_loss(missing, target))
    balanced = float(balanced_bce_loss(missing, target, ink_weight=torch.from_numpy(weights)))
    assert balanced > 3 * plain


def test_composed_styles_and_hard_negatives():
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(400):
        x, y = sample_composed(rng)
        assert x != y and sum(a != b for a, b in zip(x, y)) == 1  # one family differs
        seen.add(x)
    assert set(CANONICAL_STYLES) <= seen
    assert style_name((None, None, None)) == "c" and style_name((0, None, 2)) == "c+sc0+ar2"
    assert npr_label_spec("sc1-rv0-ar3") == (1, 0, 3) and npr_label_spec("canny2") is None
    assert len({style_index(s) for s in seen}) == len(seen) and min(map(style_index, seen)) >= 1000


def test_map_gates_start_as_the_plain_generator_and_follow_the_code():
    from linestyle_training.configs import get_config
    from linestyle_training.networks import build_networks

    plain = build_networks(get_config("tiny"), seed=0)
    gated = build_networks(get_config("tiny", ["map_gates=true"]), seed=0)
    missing = gated.generator.load_state_dict(plain.generator.state_dict(), strict=False)
    assert missing.missing_keys == ["map_gate.weight", "map_gate.bias"]
    res, c = plain.config.resolution, plain.config.map_channels
    g = torch.Generator().manual_seed(1)
    maps = torch.rand(2, c, res, res, generator=g)
    z = torch.randn(2, plain.config.z_dim, generator=g)
    for nets in (plain, gated):
        nets.generator.set_noise_mode("off")
    geo = plain.geometry(maps)
    # zero-initialised gates: exactly the generator without them
    torch.testing.assert_close(gated.generator(geo, z, maps), plain.generator(geo, z, maps))
    # the gates get a gradient from the drawing and then depend on the code
    out = gated.generator(geo, z, maps)
    out.mean().backward()
    assert float(gated.generator.map_gate.weight.grad.abs().sum()) > 0
    with torch.no_grad():
        gated.generator.map_gate.weight.normal_()
    a = gated.generator(geo, z, maps)
    b = gated.generator(geo, -z, maps)
    assert float((a - b).abs().max()) > 1e-4


def test_a_fine_tune_may_add_map_gates(tmp_path):
    from linestyle_training.configs import get_config
    from linestyle_training.fit import _architecture, _load_states
    from linestyle_training.networks import build_networks

    old, new = get_config("tiny"), get_config("tiny", ["map_gates=true"])
    assert _architecture(old, gates=False) == _architecture(new, gates=False)
    assert _architecture(old) != _architecture(new)
    states = {"generator": build_networks(old, seed=0).generator.state_dict()}
    nets = build_networks(new, seed=0)
    _load_states(nets, states, allow_missing=("map_gate.",))
    with pytest.raises(RuntimeError, match="(?i)missing"):
        _load_states(nets, states)  # strict without the allowance
    del states["generator"]["blocks.0.conv1.weight"]
    with pytest.raises(RuntimeError, match="blocks.0.conv1.weight"):
        _load_states(nets, states, allow_missing=("map_gate.",))


def test_family_head_loss_reads_the_levels_and_ignores_unknown():
    from linestyle_training.data.torch_dataset import family_levels
    from linestyle_training.losses import family_loss

    assert family_levels((0, None, 2)) == [0, 4, 2]
    assert family_levels(None) == [-1, -1, -1]  # a Canny drawing: no family targets
    head = torch.nn.Linear(8, 15)
    codes = torch.randn(4, 8)
    levels = torch.tensor([[0, 4, 2], [4, 4, 4], [-1, -1, -1], [1, 0, 3]])
    loss = family_loss(head, codes, levels)
    logits = head(codes).reshape(4, 3, 5)
    keep = levels >= 0
    expected = torch.nn.functional.cross_entropy(logits[keep], levels[keep])
    assert float(loss) == pytest.approx(float(expected), rel=1e-6)
    assert float(family_loss(head, codes, torch.full((4, 3), -1))) == 0.0
    # a code that holds the levels linearly can be fitted to a low loss
    opt = torch.optim.Adam(head.parameters(), lr=0.05)
    codes = torch.eye(8)[:4] * 3.0
    for _ in range(200):
        opt.zero_grad()
        family_loss(head, codes, levels).backward()
        opt.step()
    assert float(family_loss(head, codes, levels)) < 0.05


def test_family_head_is_training_only_and_loads_either_way():
    from linestyle_training.configs import get_config
    from linestyle_training.fit import _load_states
    from linestyle_training.networks import build_networks

    plain = build_networks(get_config("tiny"), seed=0)
    probed = build_networks(get_config("tiny", ["w_family=1"]), seed=0)
    assert plain.stylenet.family_head is None and probed.stylenet.family_head is not None
    # the head is trained with the encoders
    ids = {id(p) for p in probed.generator_parameters()}
    assert all(id(p) in ids for p in probed.stylenet.family_head.parameters())
    # a checkpoint without the head into a config with it, and the reverse
    _load_states(probed, {"stylenet": plain.stylenet.state_dict()})
    _load_states(plain, {"stylenet": probed.stylenet.state_dict()})
    res, c = plain.config.resolution, plain.config.map_channels
    d, m = torch.rand(1, 1, res, res), torch.rand(1, c, res, res)
    torch.testing.assert_close(plain.stylenet(d, m), probed.stylenet(d, m))
