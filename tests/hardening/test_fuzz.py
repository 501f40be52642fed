"""Property-based fuzzing of the input readers (hypothesis, derandomized, <= 200 examples each):
whatever bytes a USD stage, a drawing, an SVG or a JSON code file holds, the reader returns a
valid value or raises its one-line ``LineStyleError`` — never anything else."""

from __future__ import annotations

import io
import json
import zlib
from pathlib import Path

import numpy as np
import pytest
from corpus import CUBE_INDICES, lines_image, png_bytes, stage_text
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from linestyle.errors import LineStyleError

FUZZ = settings(
    derandomize=True,
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def _one_line(exc: LineStyleError) -> None:
    assert "\n" not in str(exc) and str(exc).strip()


# -- USD --------------------------------------------------------------------------------------------

_numbers = st.one_of(
    st.integers(-10, 10).map(str),
    st.sampled_from(["0", "-0", "nan", "inf", "-inf", "1e308", "1e-320", "-50", "3.5"]),
)
_fields = st.fixed_dictionaries(
    {
        "focal": _numbers,
        "haperture": _numbers,
        "vaperture": _numbers,
        "clipping": st.tuples(_numbers, _numbers).map(lambda p: f"({p[0]}, {p[1]})"),
        "counts": st.lists(st.integers(-2, 6), min_size=0, max_size=8).map(str),
        "indices": st.one_of(
            st.just(CUBE_INDICES), st.lists(st.integers(-2, 12), max_size=30).map(str)
        ),
        "metadata": st.tuples(_numbers, _numbers, _numbers).map(
            lambda m: (
                f"startTimeCode = {m[0]}\n    endTimeCode = {m[1]}\n    framesPerSecond = {m[2]}"
            )
        ),
    }
)


def _check_sequence(seq) -> None:
    assert len(seq) >= 1 and seq.fps > 0
    frame = seq.frame(seq.time_codes[0])
    assert np.all(np.isfinite(frame.vertices))
    assert frame.faces.size == 0 or frame.faces.max() < len(frame.vertices)
    cam = frame.camera
    near, far = cam.clipping_range
    assert 0 < near < far and cam.horizontal_aperture > 0 and cam.vertical_aperture > 0


@FUZZ
@given(fields=_fields)
def test_fuzzed_stage_fields(scratch, fields):
    import linestyle as ls

    path = scratch / "shot.usda"
    path.write_text(stage_text(**fields))
    try:
        seq = ls.open_stage(path)
        _check_sequence(seq)
    except LineStyleError as exc:
        _one_line(exc)


_GOOD_USDA = stage_text().encode()


@FUZZ
@given(data=st.data())
def test_fuzzed_stage_bytes(scratch, data):
    import linestyle as ls

    raw = bytearray(_GOOD_USDA)
    for _ in range(data.draw(st.integers(1, 6))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(len(raw) // 2, len(raw)))
    path = scratch / "bytes.usda"
    path.write_bytes(bytes(raw[:cut]))
    try:
        _check_sequence(ls.open_stage(path))
    except LineStyleError as exc:
        _one_line(exc)


# -- drawings ---------------------------------------------------------------------------------------

_GOOD_PNG = png_bytes(lines_image(32))


@FUZZ
@given(data=st.data())
def test_fuzzed_drawing_bytes(scratch, data):
    from linestyle.imaging import read_drawing

    raw = bytearray(_GOOD_PNG)
    for _ in range(data.draw(st.integers(0, 4))):
        i = data.draw(st.integers(8, len(raw) - 1))  # keep the signature: reach the decoder
        raw[i] = data.draw(st.integers(0, 255))
    raw = raw[: data.draw(st.integers(8, len(raw)))]
    path = scratch / "d.png"
    path.write_bytes(bytes(raw))
    try:
        ink = read_drawing(path)
    except LineStyleError as exc:
        _one_line(exc)
        return
    assert ink.ndim == 2 and ink.dtype == np.float32
    assert np.all(np.isfinite(ink)) and ink.min() >= 0.0 and ink.max() <= 1.0


@FUZZ
@given(
    mode=st.sampled_from(["L", "P", "RGB", "RGBA", "LA", "1", "I;16", "I", "F", "CMYK"]),
    width=st.integers(1, 48),
    height=st.integers(1, 48),
    seed=st.integers(0, 2**16),
    fmt=st.sampled_from(["PNG", "TIFF", "BMP", "JPEG", "GIF", "WEBP"]),
)
def test_fuzzed_drawing_modes(scratch, mode, width, height, seed, fmt):
    from linestyle.imaging import read_drawing
    from PIL import Image

    rng = np.random.default_rng(seed)
    if mode in ("I;16",):
        img = Image.fromarray(rng.integers(0, 65535, (height, width), dtype=np.uint16))
    elif mode == "I":
        img = Image.fromarray(rng.integers(0, 65535, (height, width), dtype=np.int32))
    elif mode == "F":
        img = Image.fromarray(rng.random((height, width), dtype=np.float32))
    else:
        img = Image.fromarray(rng.integers(0, 255, (height, width, 3), dtype=np.uint8)).convert(
            mode
        )
    buf = io.BytesIO()
    try:
        img.save(buf, fmt)
    except (OSError, ValueError, KeyError):
        return  # Pillow cannot write this mode in this format: nothing to read
    path = scratch / f"m.{fmt.lower()}"
    path.write_bytes(buf.getvalue())
    try:
        ink = read_drawing(path)
    except LineStyleError as exc:
        _one_line(exc)
        return
    assert ink.shape == (height, width) and np.all(np.isfinite(ink))
    assert ink.min() >= 0.0 and ink.max() <= 1.0


# -- SVG --------------------------------------------------------------------------------------------

_svg_number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32).map(repr),
    st.integers(-(10**12), 10**12).map(str),
    st.sampled_from(["", "x", "1e999", "-0", "10px", "50%"]),
)
_path_token = st.one_of(st.sampled_from(list("MLHVCSQTAZmlhvcsqtaz")), _svg_number)


@FUZZ
@given(
    width=_svg_number,
    height=_svg_number,
    box=st.lists(_svg_number, max_size=5).map(" ".join),
    d=st.lists(_path_token, max_size=24).map(" ".join),
    stroke_width=_svg_number,
    transform=st.sampled_from(
        ["", "scale(0)", "scale(1e300)", "matrix(1 0 0 1 nan 0)", "rotate(x)"]
    ),
)
def test_fuzzed_svg(scratch, width, height, box, d, stroke_width, transform):
    from linestyle.strokes.pipeline import read_strokes

    text = (
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'viewBox="{box}"><g transform="{transform}"><path d="{d}" fill="none" stroke="black" '
        f'stroke-width="{stroke_width}"/><path d="M 1 1 L 9 9" stroke="black"/></g></svg>'
    )
    path = scratch / "f.svg"
    path.write_text(text)
    try:
        strokes, size = read_strokes(path)
    except LineStyleError as exc:
        _one_line(exc)
        return
    assert all(np.all(np.isfinite(s.points)) for s in strokes)
    assert 1 <= size[0] <= 16384 and 1 <= size[1] <= 16384


# -- JSON codes -------------------------------------------------------------------------------------

_json_leaf = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True), st.text(max_size=4)
)
_json = st.recursive(
    _json_leaf,
    lambda kids: (
        st.lists(kids, max_size=5) | st.dictionaries(st.text(max_size=3), kids, max_size=3)
    ),
    max_leaves=40,
)


@FUZZ
@given(value=_json, nest=st.integers(0, 3) | st.just(5000))
def test_fuzzed_json_code(scratch, value, nest):
    from linestyle.cli.keyframes import _read_code

    text = "[" * nest + json.dumps(value) + "]" * nest
    path = scratch / "code.json"
    path.write_text(text)
    try:
        code = _read_code(path)
    except LineStyleError as exc:
        _one_line(exc)
        return
    assert code.ndim == 1 and code.dtype == np.float32


@FUZZ
@given(value=_json, nest=st.integers(0, 2) | st.just(3000))
def test_fuzzed_keyframes_json(value, nest):
    from linestyle.keyframes import Keyframes

    text = "[" * nest + json.dumps(value) + "]" * nest
    try:
        keys = Keyframes.from_json(text, "keys.json")
    except LineStyleError as exc:
        _one_line(exc)
        return
    assert all(np.all(np.isfinite(k.code)) for k in keys)


@FUZZ
@given(data=st.binary(max_size=200), compress=st.booleans())
def test_fuzzed_npy_code(scratch, data, compress):
    from linestyle.cli.keyframes import _read_code

    header = io.BytesIO()
    np.save(header, np.zeros(8, np.float32))
    raw = header.getvalue()[:128] + (zlib.compress(data) if compress else data)
    path = scratch / "code.npy"
    path.write_bytes(raw)
    try:
        code = _read_code(path)
    except LineStyleError as exc:
        _one_line(exc)
        return
    assert code.ndim == 1
