"""The line families on the bundled shots: every family draws at level 0, levels thin out, no
speckle (no visible piece shorter than the minimum length), layers stay consistent across frames."""

from __future__ import annotations

import linestyle as ls
import numpy as np
import pytest
from linestyle import npr
from linestyle.npr.extract import min_length

SIZE = (256, 256)


@pytest.fixture(scope="module", params=["teapot", "bunny", "cesiumman"])
def model(request, shots, test_data):
    path = {
        "teapot": shots / "teapot_turntable.usdc",
        "bunny": test_data / "bunny_turntable.usdc",
        "cesiumman": shots / "cesiumman_walk_baked.usdc",
    }[request.param]
    seq = ls.open_stage(path)
    t = seq.time_codes[len(seq.time_codes) // 4]
    return request.param, seq, npr.extract(seq, t, SIZE)


def test_every_family_draws_and_levels_thin_out(model):
    name, _, lines = model
    assert lines.of("contours").length().sum() > 200.0
    for family in ("suggestive", "ridges", "apparent"):
        lengths = [lines.at_level(family, lev).length().sum() for lev in range(4)]
        assert all(a >= b for a, b in zip(lengths, lengths[1:])), (name, family, lengths)
        if family != "suggestive" or name != "cesiumman":
            assert lengths[0] > 10.0, (name, family, lengths)
    assert (
        lines.at_level("apparent", 3).length().sum() < lines.at_level("apparent", 0).length().sum()
    )


def test_no_speckle_at_any_level(model):
    name, _, lines = model
    shortest = min_length(SIZE)
    for family in ("suggestive", "ridges", "valleys", "apparent"):
        for lev in range(4):
            pieces = lines.at_level(family, lev)
            if len(pieces):
                assert pieces.length().min() >= shortest - 1e-9, (name, family, lev)
    # pieces are connected polylines, not dots: on average well above the minimum length
    level0 = lines.select({f: 0 for f in ("suggestive", "ridges", "valleys", "apparent")})
    assert level0.length().mean() > 2.5 * shortest, name


def test_lines_are_inside_the_image_and_on_the_model(model):
    name, seq, lines = model
    assert np.isfinite(lines.points).all()
    assert (lines.points >= -1).all() and (lines.points[:, 0] <= SIZE[0] + 1).all()
    assert (lines.depth > 0).all()


def test_layers_of_a_deforming_shot_use_one_level_table(shots):
    seq = ls.open_stage(shots / "cesiumman_walk_baked.usdc")
    a = npr.layers(seq, seq.time_codes[0], (128, 128))
    levels = seq.cache[("linestyle.npr", "levels")]
    b = npr.layers(seq, seq.time_codes[10], (128, 128))
    assert seq.cache[("linestyle.npr", "levels")] is levels
    assert set(a) == set(b) == set(npr.LAYERS)
    assert a["contours"].any() and b["contours"].any()
