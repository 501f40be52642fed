"""Named configs: presets, overrides, errors, round trip."""

from __future__ import annotations

import json

import pytest
from linestyle.errors import ConfigError
from linestyle_training.configs import Config, config_names, get_config


def test_presets_exist_and_differ():
    assert {"paper", "lite", "tiny", "lite-vanilla"} <= set(config_names())
    paper, lite, tiny = get_config("paper"), get_config("lite"), get_config("tiny")
    assert (paper.resolution, paper.z_dim, paper.geonet_channels) == (512, 2048, (32, 64, 256, 512))
    assert len(paper.stylenet_extra_channels) == 5  # "five more layers" (supp. §3.3)
    assert paper.recon == "l1" and paper.w_sparsity == paper.w_recon == paper.w_adv == 1.0
    assert (lite.resolution, lite.z_dim, lite.widths) == (256, 512, (128, 64, 32, 16))
    assert lite.recon != "l1" and lite.w_sparsity < 1.0 and lite.sparsity_start > 0
    assert tiny.resolution == 64
    vanilla = get_config("lite-vanilla")
    assert vanilla.generator_input == "const" and vanilla.mapping_layers == 8
    assert vanilla.geometry_skips == "none"
    assert lite.lr == 0.002 and lite.betas == (0.0, 0.99)
    assert paper.stylenet_arch == "paper" and paper.intrinsic == "paper"
    assert lite.stylenet_arch == "ink-pooled" and lite.intrinsic == "relative"


def test_pyramid_kernels_scale_with_resolution():
    assert get_config("paper").pyramid_kernels == (1, 33, 65)  # supp. eq. (1)
    assert get_config("lite").pyramid_kernels == (1, 17, 33)
    assert get_config("lite", ["resolution=128"]).pyramid_kernels == (1, 9, 17)
    assert get_config("lite", ["resolution=128", "pyramid_kernels=1,5"]).pyramid_kernels == (1, 5)


def test_overrides_list_and_dict_are_typed():
    a = get_config("lite", ["lr=0.001", "widths=64,32,16,8", "d_condition=false", "recon=focal"])
    b = get_config(
        "lite", {"lr": "0.001", "widths": "64,32,16,8", "d_condition": "0", "recon": "focal"}
    )
    assert a == b
    assert a.lr == 0.001 and a.widths == (64, 32, 16, 8) and a.d_condition is False
    assert get_config("tiny", {"z_dim": 16}).z_dim == 16  # typed values pass through


@pytest.mark.parametrize(
    "call, words",
    [
        (lambda: get_config("huge"), ["unknown config 'huge'", "paper", "lite", "tiny"]),
        (lambda: get_config("lite", ["no_such=1"]), ["unknown field 'no_such'"]),
        (lambda: get_config("lite", {"no_such": "1"}), ["unknown field 'no_such'"]),
        (lambda: get_config("lite", ["lr"]), ["not field=value"]),
        (lambda: get_config("lite", ["z_dim=big"]), ["z_dim='big'", "int"]),
        (lambda: get_config("lite", ["noise_mode=loud"]), ["noise_mode='loud'", "random"]),
        (lambda: get_config("lite", ["resolution=100"]), ["power of two"]),
        (lambda: get_config("lite", ["widths=1,2"]), ["widths needs 4"]),
        (lambda: get_config("lite", ["percep_layers=relu9_9"]), ["relu9_9"]),
    ],
)
def test_errors_are_one_line_config_errors(call, words):
    with pytest.raises(ConfigError) as info:
        call()
    msg = str(info.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg
    assert info.value.exit_code == 2


def test_round_trip_through_json():
    cfg = get_config("lite", ["resolution=128", "w_adv=0.5"])
    again = Config.from_dict(json.loads(cfg.to_json()))
    assert again == cfg
    with pytest.raises(ConfigError, match="unknown field"):
        Config.from_dict({**cfg.to_dict(), "bogus": 1})


def test_replace_recomputes_pyramid():
    cfg = get_config("paper").replace(resolution=256)
    assert cfg.pyramid_kernels == (1, 17, 33)
