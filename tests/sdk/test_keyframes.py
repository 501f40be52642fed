"""Style keyframes: linear interpolation, hold and linear extrapolation, smoothstep ease, editing,
z_dim checks and the JSON round trip (paper §5)."""

from __future__ import annotations

import json

import linestyle as ls
import numpy as np
import pytest
from linestyle.errors import KeyframeError
from linestyle.keyframes import Keyframe, Keyframes, check_time_in_range, file_sha256, smoothstep


def _codes(n=3, d=16, seed=0):
    return np.random.default_rng(seed).standard_normal((n, d)).astype(np.float32)


def test_public_name_and_repr():
    assert ls.Keyframes is Keyframes
    keys = Keyframes({10: [1.0, 2.0], 2.5: [0.0, 0.0]}, ease=True)
    assert keys.times == [2.5, 10.0] and keys.z_dim == 2 and len(keys) == 2
    assert repr(keys) == "Keyframes([2.5, 10], z_dim=2, ease=True)"


def test_linear_interpolation_values_and_exact_keys():
    z = _codes()
    keys = Keyframes({0: z[0], 10: z[1], 30: z[2]})
    np.testing.assert_allclose(keys.at(5), 0.5 * z[0] + 0.5 * z[1], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(keys.at(2.5), 0.75 * z[0] + 0.25 * z[1], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(keys.at(25), 0.25 * z[1] + 0.75 * z[2], rtol=1e-6, atol=1e-6)
    for t, code in zip((0, 10, 30), z):  # bit-exact at the keyframes
        out = keys.at(t)
        assert out.dtype == np.float32 and out.shape == (16,)
        assert np.array_equal(out, code)
    assert keys(5).tolist() == keys.at(5).tolist()


def test_hold_outside_is_default_and_linear_extrapolation():
    keys = Keyframes({10: [0.0, 1.0], 20: [1.0, 3.0]})
    assert keys.at(0).tolist() == [0.0, 1.0]
    assert keys.at(100).tolist() == [1.0, 3.0]
    assert keys.at(0, extrapolate="linear").tolist() == [-1.0, -1.0]
    assert keys.at(25, extrapolate="linear").tolist() == [1.5, 4.0]
    linear = Keyframes({10: [0.0, 1.0], 20: [1.0, 3.0]}, extrapolate="linear")
    assert linear.at(30).tolist() == [2.0, 5.0]
    assert linear.at(30, extrapolate="hold").tolist() == [1.0, 3.0]
    # one keyframe: the code everywhere, whatever the extrapolation
    single = Keyframes({4: [2.0, -1.0]}, extrapolate="linear")
    assert single.codes_at([-10, 4, 99]).tolist() == [[2.0, -1.0]] * 3
    with pytest.raises(KeyframeError, match="choose 'hold' or 'linear'"):
        keys.at(0, extrapolate="mirror")


def test_ease_is_smoothstep_between_keyframes():
    keys = Keyframes({0: [0.0], 8: [1.0], 16: [3.0]}, ease=True)
    assert keys.at(2)[0] == pytest.approx(0.15625)  # 3u^2 - 2u^3 at u = 1/4
    assert keys.at(4)[0] == pytest.approx(0.5)
    assert keys.at(6)[0] == pytest.approx(0.84375)
    assert keys.at(12)[0] == pytest.approx(2.0)
    assert keys.at(10)[0] == pytest.approx(1.0 + 2.0 * 0.15625)
    assert keys.at(8)[0] == 1.0 and keys.at(16)[0] == 3.0
    # hold outside is unchanged by ease; linear extrapolation continues the end segment
    assert keys.at(-4)[0] == 0.0 and keys.at(40)[0] == 3.0
    assert keys.at(20, extrapolate="linear")[0] == pytest.approx(4.0)
    assert keys.at(2, ease=False)[0] == pytest.approx(0.25)
    np.testing.assert_allclose(smoothstep(np.array([-1.0, 0.0, 0.5, 1.0, 2.0])), [0, 0, 0.5, 1, 1])


def test_codes_at_is_vectorised_and_matches_at():
    z = _codes(4, 8, seed=1)
    keys = Keyframes({3: z[0], 7: z[1], 8: z[2], 20: z[3]})
    times = np.linspace(-5, 30, 71)
    for extrapolate in ("hold", "linear"):
        for ease in (False, True):
            batch = keys.codes_at(times, extrapolate=extrapolate, ease=ease)
            assert batch.shape == (71, 8) and batch.dtype == np.float32
            single = np.stack([keys.at(t, extrapolate=extrapolate, ease=ease) for t in times])
            np.testing.assert_array_equal(batch, single)


def test_add_replace_remove():
    z = _codes(3, 4)
    keys = Keyframes(z_dim=4)
    assert keys.add(20, z[0]) is None
    assert keys.add(5, z[1]) is None
    assert keys.times == [5.0, 20.0]
    old = keys.add(20, z[2], drawing="d20.png", drawing_hash="ab")
    assert np.array_equal(old.code, z[0]) and keys[20].drawing == "d20.png"
    old = keys.replace(5, z[0])
    assert np.array_equal(old.code, z[1]) and np.array_equal(keys[5].code, z[0])
    assert 5 in keys and 5.0000001 in keys and 6 not in keys
    with pytest.raises(
        KeyframeError, match="no keyframe at frame 6 to replace; keyframes are at 5, 20"
    ):
        keys.replace(6, z[0])
    removed = keys.remove(5)
    assert removed.time == 5.0 and keys.times == [20.0]
    with pytest.raises(KeyframeError, match="no keyframe at frame 5; keyframes are at 20"):
        keys.remove(5)
    keys.remove(20)
    assert len(keys) == 0 and not keys and keys.z_dim == 4
    with pytest.raises(KeyframeError, match="no keyframes"):
        keys.at(3)
    with pytest.raises(KeyframeError, match="there are no keyframes"):
        keys.remove(20)
    # the code is a read-only copy
    code = np.ones(4, np.float32)
    keys.add(1, code)
    code[0] = 9
    assert keys[1].code[0] == 1.0
    with pytest.raises(ValueError):
        keys[1].code[0] = 5


def test_z_dim_and_code_checks():
    keys = Keyframes({0: np.zeros(8)})
    with pytest.raises(KeyframeError) as info:
        keys.add(4, np.zeros(6))
    msg = str(info.value)
    assert "frame 4 has 6 values" in msg and "8 (z_dim)" in msg and "\n" not in msg
    with pytest.raises(KeyframeError, match="8 values but the model uses 16"):
        keys.check_z_dim(16)
    keys.check_z_dim(8)
    with pytest.raises(KeyframeError, match="NaN"):
        keys.add(1, np.full(8, np.nan))
    with pytest.raises(KeyframeError, match="shape"):
        keys.add(1, np.zeros((2, 4)))
    keys.add(2, np.ones((1, 8)))  # a batch of one, as a model returns it
    assert keys[2].code.shape == (8,)
    with pytest.raises(KeyframeError, match="not a number"):
        keys.add("x", np.zeros(8))
    with pytest.raises(KeyframeError, match="z_dim"):
        Keyframes(z_dim=0)
    with pytest.raises(KeyframeError, match="4 values but the style codes have 3"):
        Keyframes({0: np.zeros(4)}, z_dim=3)


def test_range_check_message():
    keys = Keyframes({0: [0.0], 60: [1.0]})
    keys.check_range(0, 60)
    with pytest.raises(KeyframeError) as info:
        keys.check_range(1, 48, "shot.usdc")
    assert str(info.value) == (
        "shot.usdc: keyframe at frame 0 is outside the shot (1..48); pick a frame in that range"
    )
    assert check_time_in_range(12, 1, 48) == 12.0
    with pytest.raises(KeyframeError, match="frame 48.5 is outside"):
        check_time_in_range(48.5, 1, 48)


def test_json_round_trip_is_bit_exact(tmp_path):
    z = _codes(3, 64, seed=7) * np.float32(1e3)
    keys = Keyframes(extrapolate="linear", ease=True)
    keys.add(1, z[0])
    keys.add(
        12.5,
        z[1],
        drawing=tmp_path / "d.png",
        drawing_hash="f" * 64,
        report={"final_loss": np.float32(0.125), "losses": np.array([0.5, 0.25]), "method": "x"},
    )
    keys.add(40, z[2], report={"iterations": np.int64(12)})
    text = keys.to_json()
    back = Keyframes.from_json(text)
    assert back == keys
    for a, b in zip(back, keys):
        assert a.code.tobytes() == b.code.tobytes()
    assert back[12.5].report == {"final_loss": 0.125, "losses": [0.5, 0.25], "method": "x"}
    assert back[12.5].drawing == str(tmp_path / "d.png")
    assert back.extrapolate == "linear" and back.ease is True
    assert json.loads(text)["format"] == "linestyle.keyframes"
    path = keys.save(tmp_path / "keys.json")
    assert Keyframes.load(path) == keys
    assert Keyframes.from_json(Keyframes(z_dim=5).to_json()).z_dim == 5
    copy = keys.copy()
    assert copy == keys and copy is not keys and copy.ease and copy.extrapolate == "linear"


def test_json_errors_are_one_line(tmp_path):
    with pytest.raises(KeyframeError, match="not valid JSON"):
        Keyframes.from_json("{nope", "keys.json")
    with pytest.raises(KeyframeError, match="not a linestyle keyframes file"):
        Keyframes.from_json('{"format": "other"}')
    newer = Keyframes({0: [1.0]}).to_dict()
    newer["version"] = 99
    with pytest.raises(KeyframeError, match="version 99 is newer"):
        Keyframes.from_dict(newer)
    broken = Keyframes({0: [1.0]}).to_dict()
    del broken["keyframes"][0]["code"]
    with pytest.raises(KeyframeError, match="malformed keyframe entry"):
        Keyframes.from_dict(broken, "k.json")
    with pytest.raises(KeyframeError, match="cannot read keyframes"):
        Keyframes.load(tmp_path / "missing.json")


def test_keyframe_objects_and_hash(tmp_path):
    f = tmp_path / "d.png"
    f.write_bytes(b"ink")
    import hashlib

    assert file_sha256(f) == hashlib.sha256(b"ink").hexdigest()
    k = Keyframe(3.0, np.zeros(2, np.float32))
    keys = Keyframes([k, Keyframe(1.0, np.ones(2, np.float32), drawing="a.png")])
    assert keys.times == [1.0, 3.0] and keys[1].drawing == "a.png"
    assert Keyframes({5: k}).times == [5.0]
    with pytest.raises(KeyframeError, match="expected Keyframe objects"):
        Keyframes([1, 2])
