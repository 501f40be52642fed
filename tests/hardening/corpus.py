"""The malformed-input corpus: every case is generated here (nothing binary is checked in) and
declares its outcome.

A :class:`Case` writes its inputs into a fresh folder and returns what to run: CLI arguments
(``cli``), a Python callable (``api``) or a studio request (``studio``). ``expect`` is ``"ok"``
(exit 0 / a value, then ``verify`` checks the output) or ``"error"`` (exit 2 with one line, a
``LineStyleError`` subclass, or a 4xx/507 JSON error) and ``names`` is the text the one-line
message must contain (the file, prim or frame).
"""

from __future__ import annotations

import io
import json
import struct
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"


@dataclass
class Case:
    name: str
    kind: str  # "cli" | "api" | "studio"
    make: Callable[[Path], object]  # folder -> CLI args | callable | (method, url, kwargs)
    expect: str = "error"  # "ok" | "error"
    names: str | Callable[[Path], str] = ""  # text the error line must contain
    verify: Callable[[Path, object], None] | None = None  # for "ok": checks the result
    status: int | None = None  # studio: the expected HTTP status
    error: type | None = None  # api: the LineStyleError subclass expected
    tags: tuple[str, ...] = field(default_factory=tuple)


# -- stages -----------------------------------------------------------------------------------------

CUBE_POINTS = (
    "[(-0.5, -0.5, -0.5), (0.5, -0.5, -0.5), (0.5, 0.5, -0.5), (-0.5, 0.5, -0.5), "
    "(-0.5, -0.5, 0.5), (0.5, -0.5, 0.5), (0.5, 0.5, 0.5), (-0.5, 0.5, 0.5)]"
)
CUBE_COUNTS = "[4, 4, 4, 4, 4, 4]"
CUBE_INDICES = "[0, 3, 2, 1, 4, 5, 6, 7, 0, 1, 5, 4, 2, 3, 7, 6, 1, 2, 6, 5, 0, 4, 7, 3]"


def stage_text(
    metadata: str | None = None,
    points: str = f"point3f[] points = {CUBE_POINTS}",
    counts: str = CUBE_COUNTS,
    indices: str = CUBE_INDICES,
    focal: str = "50",
    haperture: str = "36",
    vaperture: str = "24",
    clipping: str = "(0.1, 100)",
    camera: bool = True,
    extra: str = "",
) -> str:
    meta = (
        metadata
        if metadata is not None
        else "startTimeCode = 0\n    endTimeCode = 3\n    framesPerSecond = 24\n"
        "    timeCodesPerSecond = 24"
    )
    cam = (
        f"""
    def Camera "Camera"
    {{
        float focalLength = {focal}
        float horizontalAperture = {haperture}
        float verticalAperture = {vaperture}
        float2 clippingRange = {clipping}
        double3 xformOp:translate = (0, 0, 6)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }}"""
        if camera
        else ""
    )
    return f"""#usda 1.0
(
    defaultPrim = "Root"
    {meta}
    upAxis = "Y"
)

def Xform "Root"
{{
    def Mesh "Cube"
    {{
        int[] faceVertexCounts = {counts}
        int[] faceVertexIndices = {indices}
        {points}
        uniform token subdivisionScheme = "none"
    }}{cam}
{extra}
}}
"""


def _write(folder: Path, name: str, data: str | bytes) -> Path:
    path = folder / "inputs" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data)
    return path


def _info(name: str, text_or_bytes, suffix=".usda"):
    def make(folder: Path):
        return ["info", str(_write(folder, name + suffix, text_or_bytes))]

    return make


def _frames_verify(n: int, first: float):
    def verify(folder: Path, out: str) -> None:
        info = json.loads(out)
        assert info["frames"] == n and info["first"] == first, info

    return verify


def stage_cases() -> list[Case]:
    bad = {
        # topology
        "counts_exceed_indices": (stage_text(counts="[4, 4, 4, 4, 4, 40]"), "/Root/Cube"),
        "negative_count": (stage_text(counts="[4, 4, 4, 4, 4, -4]"), "/Root/Cube"),
        "index_out_of_range": (stage_text(indices=CUBE_INDICES.replace("3]", "99]")), "/Root/Cube"),
        "negative_index": (stage_text(indices=CUBE_INDICES.replace("[0,", "[-5,")), "/Root/Cube"),
        "nan_points": (
            stage_text(
                points=f"point3f[] points = {CUBE_POINTS.replace('(-0.5, -0.5, -0.5)', '(nan, 0, 0)', 1)}"
            ),
            "/Root/Cube",
        ),
        "inf_points": (
            stage_text(
                points=f"point3f[] points = {CUBE_POINTS.replace('(0.5, 0.5, 0.5)', '(inf, 0, 0)', 1)}"
            ),
            "/Root/Cube",
        ),
        "fewer_points_than_indexed": (
            stage_text(points="point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]"),
            "/Root/Cube",
        ),
        # cameras
        "focal_zero": (stage_text(focal="0"), "focalLength"),
        "focal_negative": (stage_text(focal="-50"), "focalLength"),
        "focal_nan": (stage_text(focal="nan"), "focalLength"),
        "haperture_zero": (stage_text(haperture="0"), "horizontalAperture"),
        "vaperture_negative": (stage_text(vaperture="-24"), "verticalAperture"),
        "haperture_inf": (stage_text(haperture="inf"), "horizontalAperture"),
        "clipping_inverted": (stage_text(clipping="(100, 0.1)"), "clippingRange"),
        "clipping_equal": (stage_text(clipping="(1, 1)"), "clippingRange"),
        "clipping_near_zero": (stage_text(clipping="(0, 100)"), "clippingRange"),
        "clipping_near_negative": (stage_text(clipping="(-1, 100)"), "clippingRange"),
        "clipping_far_inf": (stage_text(clipping="(0.1, inf)"), "clippingRange"),
        # time and metadata
        "fps_zero": (
            stage_text("startTimeCode = 0\n    endTimeCode = 3\n    framesPerSecond = 0"),
            "framesPerSecond",
        ),
        "fps_negative": (
            stage_text("startTimeCode = 0\n    endTimeCode = 3\n    framesPerSecond = -24"),
            "framesPerSecond",
        ),
        "tcps_zero": (
            stage_text("startTimeCode = 0\n    endTimeCode = 3\n    timeCodesPerSecond = 0"),
            "timeCodesPerSecond",
        ),
        "billion_frames": (
            stage_text("startTimeCode = 1\n    endTimeCode = 1000000000"),
            "1000000000",
        ),
        "start_after_end": (stage_text("startTimeCode = 10\n    endTimeCode = 2"), "time range"),
        "fps_wrong_type": (
            stage_text('startTimeCode = 0\n    endTimeCode = 3\n    framesPerSecond = "fast"'),
            "Error parsing",
        ),
        # files
        "syntax_error": ('#usda 1.0\n(\n    startTimeCode = 0\n\ndef Xform "Root" {', "shot"),
        "empty_usda": ("", "shot"),
        "no_mesh": (
            stage_text().replace('def Mesh "Cube"', 'def Xform "Cube"'),
            "no visible render mesh",
        ),
    }
    cases = [
        Case(f"stage/{name}", "cli", _info("shot", text), names=lambda f, n=needle: n)
        for name, (text, needle) in bad.items()
    ]
    binary = {
        "truncated_usdc": b"PXR-USDC" + b"\0" * 40,
        "garbage_usdc": bytes(range(256)) * 8,
        "zero_bytes_usdc": b"",
    }
    cases += [
        Case(f"stage/{name}", "cli", _info("shot", data, ".usdc"), names="shot.usdc")
        for name, data in binary.items()
    ]
    cases.append(
        Case(
            "stage/usdc_reason_not_location",
            "cli",
            _info("shot", b"PXR-USDC" + b"\0" * 40, ".usdc"),
            names="File too small",  # USD's reason, not "Error in '…' at line … in file …"
        )
    )

    def missing(folder):
        return ["info", str(folder / "inputs" / "nope.usda")]

    def folder_as_stage(folder):
        (folder / "inputs" / "dir.usda").mkdir(parents=True)
        return ["info", str(folder / "inputs" / "dir.usda")]

    def bad_camera_option(folder):
        return ["info", str(_write(folder, "shot.usda", stage_text())), "--camera", "/Root/Nope"]

    cases += [
        Case("stage/missing_file", "cli", missing, names="nope.usda"),
        Case("stage/folder_not_file", "cli", folder_as_stage, names="dir.usda"),
        Case("stage/camera_option_missing", "cli", bad_camera_option, names="/Root/Nope"),
    ]
    # accepted stages, verified
    samples = stage_text(
        metadata="framesPerSecond = 24",
        points="point3f[] points.timeSamples = {"
        + ", ".join(f"{t}: {CUBE_POINTS}" for t in (1, 3, 5))
        + "}",
    )
    cases += [
        Case(
            "stage/ok_plain",
            "cli",
            lambda f: ["info", "--json", str(_write(f, "shot.usda", stage_text()))],
            expect="ok",
            verify=_frames_verify(4, 0.0),
        ),  # fmt: skip
        Case(
            "stage/ok_range_from_point_samples",
            "cli",
            lambda f: ["info", "--json", str(_write(f, "shot.usda", samples))],
            expect="ok",
            verify=_frames_verify(5, 1.0),
        ),  # fmt: skip
        Case(
            "stage/ok_no_camera",
            "cli",
            lambda f: ["info", "--json", str(_write(f, "shot.usda", stage_text(camera=False)))],
            expect="ok",
            verify=_frames_verify(4, 0.0),
        ),  # fmt: skip
        Case(
            "stage/ok_orthographic_without_focal",
            "cli",
            lambda f: [
                "info",
                "--json",
                str(
                    _write(
                        f,
                        "shot.usda",
                        stage_text(focal="0", extra="").replace(
                            "float focalLength = 0",
                            'float focalLength = 0\n        token projection = "orthographic"',
                        ),
                    )
                ),
            ],
            expect="ok",
            verify=_frames_verify(4, 0.0),
        ),  # fmt: skip
    ]
    return cases


# -- drawings ---------------------------------------------------------------------------------------


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_header_only(width: int, height: int) -> bytes:
    """A PNG whose header claims width x height (a pixel-count bomb in a few bytes)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    idat = zlib.compress(b"\0" * 64)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _png_chunk(b"IHDR", ihdr)
        + _png_chunk(b"IDAT", idat)
        + _png_chunk(b"IEND", b"")
    )


def lines_image(size=64, mode="L", ink=0, paper=255) -> object:
    from PIL import Image, ImageDraw

    img = Image.new("L", (size, size), paper)
    draw = ImageDraw.Draw(img)
    draw.line((8, 8, size - 8, size - 8), fill=ink, width=3)
    draw.line((8, size - 8, size - 8, 8), fill=ink, width=3)
    return img if mode == "L" else img.convert(mode)


def png_bytes(img, **kwargs) -> bytes:
    buf = io.BytesIO()
    img.save(buf, "PNG", **kwargs)
    return buf.getvalue()


def ztxt_bomb() -> bytes:
    """A valid PNG with a zTXt chunk that inflates to 64 MiB (Pillow's text-chunk limit)."""
    good = png_bytes(lines_image(16))
    text = b"Comment\0\0" + zlib.compress(b"A" * (64 * 1024 * 1024), 9)
    end = good.rindex(b"IEND") - 4
    return good[:end] + _png_chunk(b"zTXt", text) + good[end:]


def _sixteen_bit() -> bytes:
    from PIL import Image

    arr = np.full((64, 64), 65535, np.uint16)
    arr[30:34, 8:56] = 0  # a black line on white, 16-bit
    return png_bytes(Image.fromarray(arr))


def _tiff16() -> bytes:
    from PIL import Image

    arr = (np.asarray(lines_image(), np.uint16) * 257).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, "TIFF")
    return buf.getvalue()


def _read(folder: Path, name: str, data: bytes):
    path = _write(folder, name, data)

    def call():
        from linestyle.imaging import read_drawing

        return read_drawing(path)

    return call


def _ink_on_lines(folder: Path, ink) -> None:
    assert ink.ndim == 2 and ink.dtype == np.float32
    assert 0.0 <= float(ink.min()) and float(ink.max()) <= 1.0
    assert float(ink.max()) > 0.5, "the lines must read as ink"
    assert float(np.median(ink)) < 0.1, "the paper must read as paper"


def drawing_cases() -> list[Case]:

    from linestyle.errors import DrawingError

    ok = {
        "grey8": png_bytes(lines_image()),
        "grey16": _sixteen_bit(),
        "palette": png_bytes(lines_image(mode="P")),
        "rgb": png_bytes(lines_image(mode="RGB")),
        "bilevel": png_bytes(lines_image(mode="1")),
        "inverted_sheet": png_bytes(lines_image(ink=255, paper=0)),
        "rgba_opaque": png_bytes(lines_image(mode="RGBA")),
        "grey16_tiff": _tiff16(),
    }
    cases = [
        Case(
            f"drawing/ok_{name}",
            "api",
            lambda f, n=name, d=data: _read(f, f"{n}.png", d),
            expect="ok",
            verify=_ink_on_lines,
        )  # fmt: skip
        for name, data in ok.items()
    ]
    jpeg = io.BytesIO()
    lines_image(mode="RGB").convert("CMYK").save(jpeg, "JPEG")
    cases.append(Case("drawing/ok_cmyk_jpeg", "api", lambda f: _read(f, "cmyk.jpg", jpeg.getvalue()),
                      expect="ok", verify=_ink_on_lines))  # fmt: skip
    good = png_bytes(lines_image())
    bad = {
        "pixel_bomb": png_header_only(100_000, 100_000),
        "wide_bomb": png_header_only(2**31 - 1, 1),
        "ztxt_bomb": ztxt_bomb(),
        "truncated": good[: len(good) // 2],
        "zero_bytes": b"",
        "garbage": b"not an image at all" * 10,
        "text_named_png": b"hello\n",
        "bad_crc": good[:20] + bytes([good[20] ^ 0xFF]) + good[21:],
        "header_only": good[:33],
        "zero_width": png_header_only(0, 10),
    }
    cases += [
        Case(
            f"drawing/{name}",
            "api",
            lambda f, n=name, d=data: _read(f, f"{n}.png", d),
            names=f"{name}.png",
            error=DrawingError,
        )  # fmt: skip
        for name, data in bad.items()
    ]

    def missing(folder):
        def call():
            from linestyle.imaging import read_drawing

            return read_drawing(folder / "inputs" / "none.png")

        return call

    cases.append(Case("drawing/missing", "api", missing, names="none.png", error=DrawingError))
    return cases


# -- SVGs -------------------------------------------------------------------------------------------

SVG_OK = (
    '<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}"{box}>'
    '<path d="M 10 10 L 50 40 L 90 20" fill="none" stroke="black" stroke-width="{sw}"/>'
    '<path d="M 20 80 C 30 60 70 60 {x} 80" fill="none" stroke="black" stroke-width="2"/></svg>'
)


def _svg(w="100", h="100", box="", sw="2", x="80") -> str:
    return SVG_OK.format(w=w, h=h, box=box, sw=sw, x=x)


def _restyle(name: str, text: str):
    def make(folder: Path):
        src = _write(folder, name, text)
        return ["restyle", str(src), "--to", "jaggy", "-o", str(folder / "out" / "restyled.svg")]

    return make


def _svg_written(folder: Path, out: str) -> None:
    import xml.etree.ElementTree as ET

    path = folder / "out" / "restyled.svg"
    root = ET.parse(path).getroot()
    assert root.tag.endswith("svg") and len(list(root.iter())) > 2


def svg_cases() -> list[Case]:
    bad = {
        "width_inf": _svg(w="inf", h="100"),
        "height_nan": _svg(w="100", h="nan"),
        "width_huge": _svg(w="1e12", h="100"),
        "width_negative": _svg(w="-100", h="100"),
        "viewbox_huge": _svg(box=' viewBox="0 0 1e9 1e9"'),
        "viewbox_inf": _svg(box=' viewBox="0 0 inf 100"'),
        "coordinate_overflow": _svg(x="1e999"),
        "coordinate_far": _svg(x="1e15"),
        "not_xml": "<svg <<<",
        "not_svg_root": '<html xmlns="http://www.w3.org/1999/xhtml"><p>hi</p></html>',
        "no_strokes": '<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10"></svg>',
        "xxe": '<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY x SYSTEM "file:///etc/passwd">]>'
        '<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10"><text>&x;</text></svg>',
        "billion_laughs": '<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol">'
        + "".join(
            f'<!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">'
            for i in range(1, 10)
        )
        + ']><svg xmlns="http://www.w3.org/2000/svg" width="10" height="10"><text>&lol9;</text></svg>',
        "bad_path_data": '<svg xmlns="http://www.w3.org/2000/svg" width="100" height="100">'
        '<path d="M 10 10 L 20" stroke="black" fill="none"/></svg>',
    }
    cases = [
        Case(f"svg/{name}", "cli", _restyle(f"{name}.svg", text), names=f"{name}.svg")
        for name, text in bad.items()
    ]
    cases += [
        Case(
            "svg/ok_plain", "cli", _restyle("plain.svg", _svg()), expect="ok", verify=_svg_written
        ),
        Case(
            "svg/ok_viewbox",
            "cli",
            _restyle("box.svg", _svg(box=' viewBox="0 0 100 100"')),
            expect="ok",
            verify=_svg_written,
        ),  # fmt: skip
    ]
    return cases


# -- codes (keyframes add --code) -------------------------------------------------------------------


def _shot(folder: Path) -> Path:
    return _write(folder, "shot.usda", stage_text())


def _add_code(name: str, data: bytes | str | Callable[[Path], None], frame: str = "1",
              extra: tuple[str, ...] = ()):  # fmt: skip
    def make(folder: Path):
        shot = _shot(folder)
        code = folder / "inputs" / name
        if callable(data):
            data(code)
        elif isinstance(data, bytes):
            code.write_bytes(data)
        else:
            code.write_text(data)
        return ["keyframes", "add", str(shot), "--frame", frame, "--code", str(code),
                "--model", str(TINY), "--sidecar", str(folder / "out" / "shot.linestyle.usda"),
                *extra]  # fmt: skip

    return make


def _npy(arr) -> Callable[[Path], None]:
    def write(path: Path) -> None:
        np.save(path, arr, allow_pickle=True)

    return write


def _sidecar_has(times):
    def verify(folder: Path, out: str) -> None:
        from linestyle.usd import load_keyframes

        keys = load_keyframes(folder / "out" / "shot.linestyle.usda")
        assert sorted(keys.times) == list(times)

    return verify


def _missing_code(folder: Path):
    args = _add_code("x.npy", b"")(folder)
    args[args.index("--code") + 1] = str(folder / "inputs" / "none.npy")
    return args


def code_cases() -> list[Case]:
    z = np.linspace(-1, 1, 32).astype(np.float32)
    npy = io.BytesIO()
    np.save(npy, z)
    bad = {
        "deep.json": "[" * 100_000 + "]" * 100_000,
        "nan.json": json.dumps([0.0] * 31 + [float("nan")]),
        "inf.json": "[" + ", ".join(["1e999"] * 32) + "]",
        "strings.json": json.dumps(["a"] * 32),
        "object.json": json.dumps({"z": [0.0] * 32}),
        "short.json": json.dumps([0.0] * 31),
        "not_json.json": "{not json",
        "empty.json": "",
        "truncated.npy": npy.getvalue()[:60],
        "garbage.npy": b"\x93NUMPY garbage" * 4,
        "pickled.npy": _npy(np.array([object()], dtype=object)),
        "matrix.npy": _npy(np.zeros((4, 8), np.float32)),
        "nan.npy": _npy(np.full(32, np.nan, np.float32)),
        "wrong_dim.npy": _npy(np.zeros(7, np.float32)),
        "strings.npy": _npy(np.array(["a"] * 32)),
    }
    cases = [
        Case(f"code/{name}", "cli", _add_code(name, data), names=name) for name, data in bad.items()
    ]
    cases += [
        Case("code/missing_file", "cli", _missing_code, names="none.npy"),
        Case(
            "code/frame_outside", "cli", _add_code("ok.npy", npy.getvalue(), frame="99"), names="99"
        ),
        Case(
            "code/frame_nan",
            "cli",
            _add_code("ok.npy", npy.getvalue(), frame="nan"),
            names="--frame",
        ),
        Case(
            "code/frame_inf",
            "cli",
            _add_code("ok.npy", npy.getvalue(), frame="inf"),
            names="--frame",
        ),
        Case(
            "code/ok_npy",
            "cli",
            _add_code("ok.npy", npy.getvalue()),
            expect="ok",
            verify=_sidecar_has([1.0]),
        ),  # fmt: skip
        Case(
            "code/ok_json",
            "cli",
            _add_code("ok.json", json.dumps(z.tolist()), frame="2"),
            expect="ok",
            verify=_sidecar_has([2.0]),
        ),  # fmt: skip
    ]
    return cases


# -- sidecars (keyframes list) ----------------------------------------------------------------------


def _sidecar_text(body: str, sub: str = "./shot.usda") -> str:
    return f"""#usda 1.0
(
    customLayerData = {{ bool linestyleSidecar = 1 }}
    subLayers = [@{sub}@]
)

over "Root" (
    prepend apiSchemas = ["LineStyleAPI"]
)
{{
{body}
}}
"""


_GOOD_KEYS = """    uniform int lineStyle:schemaVersion = 1
    uniform int lineStyle:keyframes:codeDim = 2
    uniform double[] lineStyle:keyframes:times = [0, 2]
    uniform float[] lineStyle:keyframes:codes = [0, 1, 2, 3]"""


def _list(sidecar_text: str | bytes, name="shot.linestyle.usda"):
    def make(folder: Path):
        shot = _shot(folder)
        side = folder / "inputs" / name
        if isinstance(sidecar_text, bytes):
            side.write_bytes(sidecar_text)
        else:
            side.write_text(sidecar_text)
        return ["keyframes", "list", str(shot), "--json"]

    return make


def _listed(times):
    def verify(folder: Path, out: str) -> None:
        data = json.loads(out)
        assert [k["time"] if isinstance(k, dict) else k for k in data["keyframes"]] == times or [
            k.get("frame") for k in data["keyframes"]
        ] == times, data

    return verify


def sidecar_cases() -> list[Case]:
    bad = {
        "garbage": b"\x00\x01garbage" * 10,
        "syntax": "#usda 1.0\n(\n  subLayers = [@./shot.usda@\n",
        "times_as_string": _GOOD_KEYS.replace(
            "uniform double[] lineStyle:keyframes:times = [0, 2]",
            'uniform string lineStyle:keyframes:times = "0, 2"',
        ),
        "codes_as_int": _GOOD_KEYS.replace(
            "uniform float[] lineStyle:keyframes:codes = [0, 1, 2, 3]",
            "uniform int lineStyle:keyframes:codes = 3",
        ),  # fmt: skip
        "code_dim_as_string": _GOOD_KEYS.replace(
            "uniform int lineStyle:keyframes:codeDim = 2",
            'uniform string lineStyle:keyframes:codeDim = "2"',
        ),  # fmt: skip
        "codes_short": _GOOD_KEYS.replace("[0, 1, 2, 3]", "[0, 1, 2]"),
        "times_duplicate": _GOOD_KEYS.replace("[0, 2]", "[2, 2]"),
        "code_dim_zero": _GOOD_KEYS.replace("codeDim = 2", "codeDim = 0"),
        "newer_schema": _GOOD_KEYS.replace("schemaVersion = 1", "schemaVersion = 99"),
        "interpolation_unknown": _GOOD_KEYS
        + '\n    uniform token lineStyle:interpolation = "cubic"',
    }
    cases = []
    for name, body in bad.items():
        text = body if isinstance(body, bytes) or body.startswith("#usda") else _sidecar_text(body)
        cases.append(Case(f"sidecar/{name}", "cli", _list(text), names="shot.linestyle.usda"))
    cases.append(Case("sidecar/other_shot", "cli",
                      lambda f: _add_code("ok.npy", b"")(f) and _list(_sidecar_text(_GOOD_KEYS, "./other.usda"))(f),
                      names="other.usda"))  # fmt: skip
    cases.append(Case("sidecar/ok", "cli", _list(_sidecar_text(_GOOD_KEYS)), expect="ok",
                      verify=lambda f, out: json.loads(out)["keyframes"]))  # fmt: skip
    return cases


# -- bundles (info BUNDLE) --------------------------------------------------------------------------


def _bundle_folder(folder: Path, edit=None, name="bundle") -> Path:
    import shutil

    out = folder / "inputs" / name
    shutil.copytree(TINY, out)
    if edit is not None:
        manifest = json.loads((out / "manifest.json").read_text())
        edit(manifest)
        (out / "manifest.json").write_text(json.dumps(manifest))
    return out


def _zip_of(folder_path: Path, path: Path, extra=None, skip=()) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(folder_path.iterdir()):
            if p.name not in skip:
                z.write(p, p.name)
        for name, data in (extra or {}).items():
            z.writestr(name, data)
    return path


def bundle_cases() -> list[Case]:
    def set_(key, value):
        def edit(m):
            m[key] = value

        return edit

    def add_file(name):
        def edit(m):
            m["files"][name] = "0" * 64

        return edit

    def graph_file(name):
        def edit(m):
            m["graphs"]["generator"]["file"] = name
            m["files"][name] = "0" * 64

        return edit

    edits = {
        "files_parent": add_file("../outside.bin"),
        "files_absolute": add_file("/etc/passwd"),
        "files_subfolder": add_file("sub/x.bin"),
        "graph_parent": graph_file("../x.onnx"),
        "graph_absolute": graph_file("/etc/x.onnx"),
        "resolution_text": set_("resolution", "64"),
        "resolution_zero": set_("resolution", 0),
        "resolution_mismatch": set_("resolution", 128),
        "z_dim_mismatch": set_("z_dim", 16),
        "z_dim_list": set_("z_dim", [32]),
        "channels_mismatch": set_("map_channels", 3),
        "g_shape_mismatch": set_("g_shape", [16, 4, 4]),
        "graphs_list": set_("graphs", ["generator.onnx"]),
        "files_list": set_("files", ["generator.onnx"]),
        "digest_number": set_("files", {"generator.onnx": 1}),
        "presets_text": set_("presets", "canny0"),
        "format_version_text": set_("format_version", "1"),
        "format_other": set_("format", "something-else"),
        "no_z_dim": lambda m: m.pop("z_dim"),
        "normalisation_list": set_("normalisation", [1]),
    }
    cases = [
        Case(
            f"bundle/{name}",
            "cli",
            lambda f, e=edit: ["info", str(_bundle_folder(f, e))],
            names="manifest.json",
        )  # fmt: skip
        for name, edit in edits.items()
    ]

    def deep(folder):
        b = _bundle_folder(folder)
        (b / "manifest.json").write_text('{"a": ' + "[" * 100_000 + "]" * 100_000 + "}")
        return ["info", str(b)]

    def checksum(folder):
        b = _bundle_folder(folder)
        data = bytearray((b / "weights.bin").read_bytes())
        data[100] ^= 0xFF
        (b / "weights.bin").write_bytes(bytes(data))
        return ["info", str(b)]

    def missing_graph(folder):
        b = _bundle_folder(folder)
        (b / "generator.onnx").unlink()
        return ["info", str(b)]

    def link_out(folder):
        b = _bundle_folder(folder)
        outside = folder / "inputs" / "weights-elsewhere.bin"
        (b / "weights.bin").rename(outside)
        (b / "weights.bin").symlink_to(outside)
        return ["info", str(b)]

    def zip_extra(folder):
        return ["info", str(_zip_of(TINY, folder / "inputs" / "b.zip", {"extra.bin": b"x"}))]

    def zip_traversal(folder):
        return ["info", str(_zip_of(TINY, folder / "inputs" / "b.zip", {"../evil.bin": b"x"}))]

    def zip_bomb(folder):
        import hashlib

        bomb = b"\0" * (16 * 1024 * 1024)
        b = _bundle_folder(folder, lambda m: m["files"].update(
            {"codes.npz": hashlib.sha256(bomb).hexdigest()}))  # fmt: skip
        return ["info", str(_zip_of(b, folder / "inputs" / "b.zip", {"codes.npz": bomb},
                                    skip=("codes.npz",)))]  # fmt: skip

    def zip_missing_member(folder):
        return ["info", str(_zip_of(TINY, folder / "inputs" / "b.zip", skip=("weights.bin",)))]

    def zip_no_manifest(folder):
        return ["info", str(_zip_of(TINY, folder / "inputs" / "b.zip", skip=("manifest.json",)))]

    def not_zip(folder):
        return ["info", str(_write(folder, "b.zip", b"PK\x03\x04 not really a zip"))]

    cases += [
        Case("bundle/deep_json", "cli", deep, names="manifest.json"),
        Case("bundle/checksum", "cli", checksum, names="weights.bin"),
        Case("bundle/missing_graph", "cli", missing_graph, names="generator.onnx"),
        Case("bundle/symlink_out", "cli", link_out, names="weights.bin"),
        Case("bundle/zip_unlisted", "cli", zip_extra, names="extra.bin"),
        Case("bundle/zip_traversal", "cli", zip_traversal, names="evil.bin"),
        Case("bundle/zip_bomb", "cli", zip_bomb, names="codes.npz"),
        Case("bundle/zip_missing_member", "cli", zip_missing_member, names="weights.bin"),
        Case("bundle/zip_no_manifest", "cli", zip_no_manifest, names="manifest.json"),
        Case("bundle/not_a_zip", "cli", not_zip, names="b.zip"),
        Case(
            "bundle/ok_folder",
            "cli",
            lambda f: ["info", "--json", str(_bundle_folder(f))],
            expect="ok",
            verify=lambda f, out: json.loads(out)["z_dim"] == 32 or None,
        ),  # fmt: skip
        Case(
            "bundle/ok_zip",
            "cli",
            lambda f: ["info", "--json", str(_zip_of(TINY, f / "inputs" / "b.zip"))],
            expect="ok",
            verify=lambda f, out: json.loads(out)["z_dim"] == 32 or None,
        ),  # fmt: skip
    ]
    return cases


# -- CLI numbers and options ------------------------------------------------------------------------


def _npr(*opts):
    def make(folder: Path):
        return ["npr", str(_shot(folder)), "-o", str(folder / "out"), "--size", "32", "--frames",
                "0", *opts]  # fmt: skip

    return make


def _render(*opts):
    def make(folder: Path):
        d = _write(folder, "key.png", png_bytes(lines_image(32)))
        return ["render", str(_shot(folder)), "-o", str(folder / "out"), "--model", str(TINY),
                *[o.replace("KEY", str(d)) for o in opts]]  # fmt: skip

    return make


def _restyle_opts(*opts):
    def make(folder: Path):
        return _restyle("plain.svg", _svg())(folder) + list(opts)

    return make


def _restyle_with_set(name: str, text: str):
    def make(folder: Path):
        return _restyle("plain.svg", _svg())(folder) + ["--set", str(_write(folder, name, text))]

    return make


def _npr_written(folder: Path, out: str) -> None:
    from linestyle.imaging import read_drawing

    pngs = sorted((folder / "out").rglob("*.png"))
    assert pngs, "npr wrote no frame"
    assert read_drawing(pngs[0]).shape == (32, 32)


def cli_option_cases() -> list[Case]:
    bad = {
        "npr_width_negative": (_npr("--width", "-3"), "--width"),
        "npr_width_zero": (_npr("--width", "0"), "--width"),
        "npr_width_nan": (_npr("--width", "nan"), "--width"),
        "npr_width_inf": (_npr("--width", "inf"), "--width"),
        "npr_width_text": (_npr("--width", "thick"), "--width"),
        "npr_size_zero": (_npr("--size", "0"), "--size"),
        "npr_size_huge": (_npr("--size", "100000"), "--size"),
        "npr_size_text": (_npr("--size", "big"), "--size"),
        "npr_frames_text": (_npr("--frames", "a:b"), "a:b"),
        "npr_frames_nan": (_npr("--frames", "nan:3"), "nan:3"),
        "npr_frames_outside": (_npr("--frames", "50:60"), "50:60"),
        "render_duplicate_keyframe": (
            _render("--keyframe", "1=KEY", "--keyframe", "1.0=KEY"),
            "frame 1",
        ),
        "render_keyframe_outside": (_render("--keyframe", "40=KEY"), "40"),
        "render_keyframe_nan": (_render("--keyframe", "nan=KEY"), "nan"),
        "render_keyframe_syntax": (_render("--keyframe", "KEY"), "--keyframe"),
        "render_keyframe_missing": (_render("--keyframe", "1=/nonexistent/k.png"), "k.png"),
        "render_threads_negative": (_render("--threads", "-1"), "--threads"),
        "render_step_zero": (_render("--step", "0"), "--step"),
        "restyle_threshold_nan": (_restyle_opts("--threshold", "nan"), "--threshold"),
        "restyle_threshold_two": (_restyle_opts("--threshold", "2"), "--threshold"),
        "restyle_fps_zero": (_restyle_opts("--fps", "0"), "--fps"),
        "restyle_k_zero": (_restyle_opts("-k", "0"), "-k"),
        "restyle_unknown_style": (
            lambda f: (
                _restyle("plain.svg", _svg())(f)[:3] + ["nostyle", "-o", str(f / "out" / "x.svg")]
            ),
            "nostyle",
        ),
        "studio_budget_nan": (lambda f: ["studio", str(_shot(f)), "--budget", "nan"], "--budget"),
        "studio_port_huge": (lambda f: ["studio", str(_shot(f)), "--port", "70000"], "--port"),
        "embed_frame_nan": (
            lambda f: [
                "embed",
                str(_shot(f)),
                "--frame",
                "nan",
                "--drawing",
                "x.png",
                "-o",
                str(f / "out" / "z.npy"),
            ],
            "--frame",
        ),
        "embed_budget_negative": (
            lambda f: [
                "embed",
                str(_shot(f)),
                "--frame",
                "0",
                "--drawing",
                "x.png",
                "--time-budget",
                "-1",
                "-o",
                str(f / "out" / "z.npy"),
            ],
            "--time-budget",
        ),
    }
    for name, text in (
        ("style_set_deep", "[" * 100_000 + "]" * 100_000),
        ("style_set_not_json", "{styles"),
        ("style_set_huge_number", '{"styles": 1e999999}'),
    ):
        bad[name] = (_restyle_with_set(f"{name}.json", text), f"{name}.json")
    cases = [Case(f"cli/{name}", "cli", make, names=needle) for name, (make, needle) in bad.items()]
    cases += [
        Case("cli/ok_npr_width", "cli", _npr("--width", "1.5"), expect="ok", verify=_npr_written),
    ]
    return cases


# -- studio requests --------------------------------------------------------------------------------


def studio_cases() -> list[Case]:
    good = png_bytes(lines_image(64))

    def upload(data: bytes, frame="1"):
        return lambda f: ("POST", "/api/keyframes",
                          {"files": {"drawing": ("d.png", data, "image/png")},
                           "data": {"frame": frame, "refine": "0"}})  # fmt: skip

    def body(method, url, raw: bytes, ctype="application/json"):
        return lambda f: (method, url, {"content": raw, "headers": {"content-type": ctype}})

    def get(url):
        return lambda f: ("GET", url, {})

    cases = [
        ("upload_pixel_bomb", upload(png_header_only(100_000, 100_000)), 413),
        ("upload_big_header", upload(png_header_only(5000, 5000)), 413),
        ("upload_ztxt_bomb", upload(ztxt_bomb()), 400),
        ("upload_truncated", upload(good[: len(good) // 2]), 400),
        ("upload_garbage", upload(b"garbage" * 50), 400),
        ("upload_empty", upload(b""), 400),
        ("upload_frame_nan", upload(good, "nan"), 400),
        ("upload_frame_inf", upload(good, "inf"), 400),
        ("upload_frame_outside", upload(good, "999"), 400),
        ("upload_not_multipart", body("POST", "/api/keyframes", b"x", "text/plain"), 415),
        ("export_deep_json", body("POST", "/api/export", b"[" * 50_000 + b"]" * 50_000), 400),
        ("export_not_json", body("POST", "/api/export", b"{nope"), 400),
        ("export_list_body", body("POST", "/api/export", b"[1, 2]"), 400),
        ("export_bad_kind", body("POST", "/api/export", b'{"kind": "exe"}'), 400),
        ("frame_shading_nan", get("/api/frame/nan/shading.png"), 400),
        ("frame_shading_outside", get("/api/frame/999/shading.png"), 404),
        ("job_traversal", get("/api/jobs/..%2F..%2Fetc/files/0"), 404),
        ("keyframe_drawing_missing", get("/api/keyframes/3/drawing.png"), 404),
    ]
    return [Case(f"studio/{name}", "studio", make, status=status) for name, make, status in cases]


def all_cases() -> list[Case]:
    return (
        stage_cases()
        + drawing_cases()
        + svg_cases()
        + code_cases()
        + sidecar_cases()
        + bundle_cases()
        + cli_option_cases()
        + studio_cases()
    )
