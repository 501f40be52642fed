"""The LineStyleAPI schema plugin and the sidecar keyframe layer: registration in a fresh process,
the same keyframes with and without the plugin (a host that initialised pxr first), byte-identical
shots, an empty sidecar after the last removal, one-line errors, and `linestyle keyframes`."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import linestyle as ls
import numpy as np
import pytest
from click.testing import CliRunner
from linestyle.cli import main
from linestyle.errors import KeyframeError
from linestyle.keyframes import Keyframes
from linestyle.testing.stages import write_turntable
from linestyle.usd import (
    find_sidecar,
    is_sidecar,
    load_keyframes,
    load_style,
    save_keyframes,
    shot_of,
    sidecar_path,
)
from linestyle.usd import schema as lss

ROOT = Path(__file__).resolve().parents[2]
PLUGIN = ROOT / "usd_plugin"


def _sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _shot(folder: Path, name: str = "shot.usda", frames: int = 8) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    return write_turntable(folder / name, frames=frames)  # time codes 0..frames-1, /Root default


def _keys(tmp: Path, d: int = 12) -> Keyframes:
    z = np.random.default_rng(3).standard_normal((3, d)).astype(np.float32)
    drawing = tmp / "drawings" / "key2.png"
    drawing.parent.mkdir(parents=True, exist_ok=True)
    drawing.write_bytes(b"not really a png")
    keys = Keyframes(ease=True)
    keys.add(0, z[0])
    keys.add(
        2,
        z[1],
        drawing=drawing,
        drawing_hash=_sha(drawing),
        report={"final_loss": 0.0625, "losses": [0.25, 0.0625], "method": "gradient"},
    )
    keys.add(6.5, z[2])
    return keys


def _run(script: str, *args) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------------------------------
# The plugin files
# --------------------------------------------------------------------------------------------------


def test_plugin_files_are_generated_relative_and_codeless(tmp_path):
    text = (PLUGIN / "plugInfo.json").read_text()
    assert "@PLUG_INFO" not in text
    info = json.loads("\n".join(line for line in text.splitlines() if not line.startswith("#")))
    plugin = info["Plugins"][0]
    assert plugin["Name"] == "linestyle" and plugin["Type"] == "resource"
    assert (plugin["LibraryPath"], plugin["ResourcePath"], plugin["Root"]) == ("", ".", ".")
    assert plugin["Info"]["Types"]["LinestyleLineStyleAPI"]["schemaKind"] == "singleApplyAPI"
    assert "skipCodeGeneration = true" in (PLUGIN / "schema.usda").read_text()
    assert (ROOT / "sdk" / "linestyle" / "usd_plugin" / "plugInfo.json").is_file()  # packaged
    pytest.importorskip("jinja2")
    # generatedSchema.usda is exactly what usdGenSchema makes of schema.usda today
    out = tmp_path / "gen"
    out.mkdir()
    proc = subprocess.run(
        [sys.executable, "-m", "pxr.Usd.usdGenSchema", "-q", str(PLUGIN / "schema.usda"), str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (out / "generatedSchema.usda").read_text() == (
        PLUGIN / "generatedSchema.usda"
    ).read_text()
    fresh = (out / "plugInfo.json").read_text()
    for key, value in (("LIBRARY_PATH", ""), ("RESOURCE_PATH", "."), ("ROOT", ".")):
        fresh = fresh.replace(f'"@PLUG_INFO_{key}@"', json.dumps(value))
    assert fresh == text


_REGISTERED = """
    import json, sys
    import linestyle  # registers usd_plugin/ before anything builds the schema registry
    from pxr import Usd
    from linestyle.keyframes import Keyframes
    from linestyle.usd import load_keyframes, plugin_registered, save_keyframes, schema

    def plain(v):
        if hasattr(v, "__len__") and not isinstance(v, str):
            return [plain(x) for x in v]
        return v.path if hasattr(v, "resolvedPath") else v

    sidecar, shot_b, expected = sys.argv[1], sys.argv[2], sys.argv[3]
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("LineStyleAPI")
    stage = Usd.Stage.Open(sidecar)
    prim = schema.find_style_prim(stage)
    memory = Usd.Stage.CreateInMemory()
    fresh = memory.DefinePrim("/P", "Xform")
    applied = fresh.ApplyAPI("LineStyleAPI")
    fallbacks = {n: plain(definition.GetAttributeFallbackValue(n)) for n in schema.FALLBACKS}
    got = {n: plain(fresh.GetAttribute(n).Get()) for n in schema.FALLBACKS}
    save_keyframes(shot_b, Keyframes.load(expected))
    print(json.dumps({
        "registered": plugin_registered(),
        "applied_api": Usd.SchemaRegistry.IsAppliedAPISchema("LineStyleAPI"),
        "properties": sorted(definition.GetPropertyNames()),
        "has_api": prim.HasAPI("LineStyleAPI"),
        "schemas": list(prim.GetAppliedSchemas()),
        "apply": applied,
        "fallbacks": fallbacks,
        "fresh_values": got,
        "read": load_keyframes(sidecar).to_json(),
    }))
"""

_UNREGISTERED_HOST = """
    import json, sys, types
    from pathlib import Path
    from pxr import Tf, Usd
    sidecar, shot_c, expected = sys.argv[1], sys.argv[2], sys.argv[3]
    # The host (a DCC) initialised pxr and its schema registry before linestyle was imported ...
    host_stage = Usd.Stage.Open(sidecar)
    Usd.SchemaRegistry().FindConcretePrimDefinition("Xform")
    # ... and linestyle's plugin folder is hidden from it.
    stub = types.ModuleType("linestyle._usd")
    stub.PLUGIN_DIR = Path("/nonexistent/usd_plugin")
    stub.ensure_plugins = lambda: False
    stub.require_usd = lambda what="": __import__("pxr")
    sys.modules["linestyle._usd"] = stub
    import linestyle
    from linestyle.keyframes import Keyframes
    from linestyle.usd import load_keyframes, plugin_registered, save_keyframes
    memory = Usd.Stage.CreateInMemory()
    probe = memory.DefinePrim("/Q")
    try:
        probe.ApplyAPI("LineStyleAPI")
        refused = ""
    except Tf.ErrorException as exc:
        refused = str(exc)
    save_keyframes(shot_c, Keyframes.load(expected))
    print(json.dumps({
        "registered": plugin_registered(),
        "refused": refused,
        "read": load_keyframes(sidecar).to_json(),
    }))
"""


def test_registered_and_unregistered_processes_agree(tmp_path):
    tmp_path = tmp_path.resolve()
    shot_a, shot_b, shot_c = (_shot(tmp_path / d) for d in "abc")
    before = {p: _sha(p) for p in (shot_a, shot_b, shot_c)}
    keys = _keys(tmp_path)
    expected = keys.save(tmp_path / "expected.json")
    side_a = save_keyframes(shot_a, keys)  # this (pytest) process, whatever its registry state
    assert side_a == tmp_path / "a" / "shot.linestyle.usda"

    reg = _run(_REGISTERED, side_a, shot_b, expected)
    assert reg["registered"] and reg["applied_api"] and reg["apply"]
    assert reg["has_api"] and reg["schemas"] == ["LineStyleAPI"]
    assert set(lss.FALLBACKS) <= set(reg["properties"]) and "lineStyle:camera" in reg["properties"]
    # fallbacks present, and the SDK's own fallbacks (used without the plugin) are the same
    want = {k: list(v) if isinstance(v, tuple) else v for k, v in lss.FALLBACKS.items()}
    assert reg["fallbacks"] == want and reg["fresh_values"] == want
    assert reg["fallbacks"]["lineStyle:schemaVersion"] == lss.SCHEMA_VERSION
    assert Keyframes.from_json(reg["read"]) == Keyframes.load(expected)

    host = _run(_UNREGISTERED_HOST, side_a, shot_c, expected)
    assert host["registered"] is False
    assert "Cannot find a valid schema" in host["refused"]  # why the SDK writes attributes directly
    assert Keyframes.from_json(host["read"]) == Keyframes.load(expected)

    # the three sidecars are the same file, and each reads back the same keyframes here
    texts = [(shot.parent / "shot.linestyle.usda").read_text() for shot in (shot_a, shot_b, shot_c)]
    assert texts[0] == texts[1] == texts[2]
    for shot in (shot_a, shot_b, shot_c):
        back = load_keyframes(shot)
        assert back == keys
        assert back.codes.tobytes() == keys.codes.tobytes()
        assert back[2].drawing == str(tmp_path / "drawings" / "key2.png")
    assert "@../drawings/key2.png@" in texts[0] and "@./shot.usda@" in texts[0]
    assert before == {p: _sha(p) for p in (shot_a, shot_b, shot_c)}


# --------------------------------------------------------------------------------------------------
# The sidecar layer (in this process)
# --------------------------------------------------------------------------------------------------


def test_sidecar_composes_the_shot_and_keeps_it_byte_identical(shots, tmp_path):
    shot = tmp_path / "cesiumman_walk_skel.usdc"
    shutil.copy(shots / "cesiumman_walk_skel.usdc", shot)
    digest = _sha(shot)
    assert load_keyframes(shot) is None and find_sidecar(shot) is None
    keys = Keyframes({1: np.ones(8, np.float32), 48: np.zeros(8, np.float32)})
    side = save_keyframes(
        shot, keys, model=tmp_path / "bundle", size=(320, 240), stroke_style="brushy", camera=None
    )
    assert side == sidecar_path(shot) == tmp_path / "cesiumman_walk_skel.linestyle.usda"
    assert find_sidecar(shot) == side and find_sidecar(side) == side and is_sidecar(side)
    assert shot_of(side) == shot and not is_sidecar(shot)
    assert _sha(shot) == digest
    style = load_style(shot)
    assert style.keyframes == keys and style.sidecar == side and style.shot == shot
    assert style.settings.model == str(tmp_path / "bundle")
    assert style.settings.size == (320, 240) and style.settings.stroke_style == "brushy"
    assert style.settings.prim == "/Root" and style.settings.schema_version == lss.SCHEMA_VERSION
    # settings are kept when only keyframes are saved again
    keys.add(24, np.full(8, 0.5, np.float32))
    save_keyframes(shot, keys)
    assert load_style(side).settings.size == (320, 240)
    # the sidecar is a full shot: same frames, same geometry
    a, b = ls.open_stage(shot), ls.open_stage(side)
    assert a.time_codes == b.time_codes and a.fps == b.fps and a.up_axis == b.up_axis
    np.testing.assert_array_equal(a.frame(24).vertices, b.frame(24).vertices)
    assert load_keyframes(b) == keys  # a Sequence opened from the sidecar
    assert _sha(shot) == digest


def test_removing_the_last_keyframe_leaves_a_valid_sidecar(tmp_path):
    from pxr import Sdf, Usd

    shot = _shot(tmp_path)
    digest = _sha(shot)
    keys = Keyframes({3: np.arange(5, dtype=np.float32)})
    side = save_keyframes(shot, keys)
    keys.remove(3)
    save_keyframes(shot, keys)
    assert Sdf.Layer.OpenAsAnonymous(str(side)) is not None
    stage = Usd.Stage.Open(str(side))
    prim = stage.GetPrimAtPath("/Root")
    assert lss.has_api(prim) and list(prim.GetAttribute(lss.TIMES_ATTR).Get()) == []
    empty = load_keyframes(shot)
    assert empty is not None and len(empty) == 0 and empty.z_dim == 5
    assert ls.open_stage(side).time_codes == ls.open_stage(shot).time_codes
    keys.add(4, np.ones(5, np.float32))  # and it takes keyframes again
    save_keyframes(side, keys)
    assert load_keyframes(shot).times == [4.0]
    assert _sha(shot) == digest


def test_custom_sidecar_path_and_shot_without_default_prim(tmp_path):
    from pxr import Usd, UsdGeom

    shot = _shot(tmp_path / "shots")
    custom = tmp_path / "layers" / "mine.usda"
    custom.parent.mkdir()
    keys = Keyframes({1: [1.0, 2.0]})
    save_keyframes(shot, keys, sidecar=custom)
    assert "@../shots/shot.usda@" in custom.read_text()
    assert is_sidecar(custom) and shot_of(custom) == shot
    assert load_keyframes(custom) == keys and load_keyframes(shot, sidecar=custom) == keys
    assert load_keyframes(shot) is None  # nothing beside the shot
    with pytest.raises(KeyframeError, match="does not sublayer"):
        save_keyframes(_shot(tmp_path / "other"), keys, sidecar=custom)

    bare = tmp_path / "bare" / "bare.usda"
    bare.parent.mkdir()
    stage = Usd.Stage.CreateNew(str(bare))
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(4)
    UsdGeom.Mesh.Define(stage, "/Geo").CreatePointsAttr([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Geo"))
    mesh.CreateFaceVertexCountsAttr([3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
    stage.GetRootLayer().Save()
    digest = _sha(bare)
    save_keyframes(bare, keys)
    assert 'def Scope "LineStyle"' in sidecar_path(bare).read_text()
    assert load_style(bare).settings.prim == "/LineStyle" and load_keyframes(bare) == keys
    assert _sha(bare) == digest


def test_stale_time_range_is_reported_and_refreshed(tmp_path, caplog):
    from pxr import Sdf

    shot = _shot(tmp_path, frames=8)
    save_keyframes(shot, Keyframes({1: [0.0]}))
    layer = Sdf.Layer.FindOrOpen(str(shot))
    layer.endTimeCode = 20
    layer.Save()
    with caplog.at_level("WARNING"):
        load_keyframes(shot)
    assert "endTimeCode" in caplog.text
    save_keyframes(shot, Keyframes({15: [0.0]}))
    assert "endTimeCode = 20" in sidecar_path(shot).read_text()


def test_errors_are_one_line(tmp_path):
    from pxr import Sdf

    shot = _shot(tmp_path)  # 0..7
    with pytest.raises(KeyframeError) as info:
        save_keyframes(shot, Keyframes({9: [0.0, 1.0]}))
    assert str(info.value) == (
        f"{shot}: keyframe at frame 9 is outside the shot (0..7); pick a frame in that range"
    )
    assert not sidecar_path(shot).exists()  # nothing written
    with pytest.raises(KeyframeError, match=r"2 values but the model uses 64 \(z_dim\)"):
        save_keyframes(shot, Keyframes({1: [0.0, 1.0]}), z_dim=64)
    side = save_keyframes(shot, Keyframes({1: [0.0, 1.0]}))
    with pytest.raises(KeyframeError, match="stored codes have 2 values"):
        save_keyframes(shot, Keyframes({1: [0.0, 1.0, 2.0]}))
    with pytest.raises(KeyframeError, match="not a camera prim"):
        save_keyframes(shot, Keyframes({1: [0.0, 1.0]}), camera="/Root/Turntable")
    # a sidecar written by a newer linestyle is refused, for reading and for writing
    layer = Sdf.Layer.FindOrOpen(str(side))
    layer.GetAttributeAtPath("/Root.lineStyle:schemaVersion").default = 3
    layer.Save()
    digest = _sha(side)
    for action in (lambda: load_keyframes(shot), lambda: save_keyframes(shot, Keyframes())):
        with pytest.raises(KeyframeError) as info:
            action()
        msg = str(info.value)
        assert "\n" not in msg and "newer linestyle" in msg and "schema version 3" in msg
        assert str(side) in msg
    assert _sha(side) == digest
    # damaged and unreadable sidecars
    layer.GetAttributeAtPath("/Root.lineStyle:schemaVersion").default = 1
    layer.GetAttributeAtPath("/Root.lineStyle:keyframes:codes").default = [1.0, 2.0, 3.0]
    layer.Save()
    with pytest.raises(KeyframeError, match="holds 3 values, expected 1 keyframe"):
        load_keyframes(shot)
    side.write_text("#usda 1.0\nthis is not usd {{{\n")
    with pytest.raises(KeyframeError, match="not a readable USD layer") as info:
        load_keyframes(shot)
    assert "\n" not in str(info.value)


# --------------------------------------------------------------------------------------------------
# linestyle keyframes
# --------------------------------------------------------------------------------------------------


def _cli(*args):
    result = CliRunner().invoke(main, ["-q", *map(str, args)])
    return result.exit_code, result.stdout, result.stderr


def test_cli_add_code_list_remove(shots, tmp_path):
    shot = tmp_path / "cesiumman_walk_skel.usdc"
    shutil.copy(shots / "cesiumman_walk_skel.usdc", shot)
    digest = _sha(shot)
    z = np.random.default_rng(5).standard_normal(16).astype(np.float32)
    np.save(tmp_path / "z.npy", z)
    np.save(tmp_path / "z_batch.npy", z[None] * 2)
    rc, out, err = _cli("keyframes", "add", shot, "--frame", 12, "--code", tmp_path / "z.npy")
    assert rc == 0, err
    assert out.startswith("added keyframe at frame 12 in ") and "(1 keyframe(s))" in out
    rc, out, _ = _cli(
        "keyframes",
        "add",
        shot,
        "-f",
        30,
        "-c",
        tmp_path / "z_batch.npy",
        "--ease",
        "--extrapolate",
        "linear",
        "--size",
        "320x240",
    )
    assert rc == 0 and out.startswith("added keyframe at frame 30")
    rc, out, _ = _cli("keyframes", "add", shot, "-f", 30, "-c", tmp_path / "z.npy")
    assert rc == 0 and out.startswith("replaced keyframe at frame 30") and "(2 keyframe(s))" in out
    keys = load_keyframes(shot)
    assert keys.times == [12.0, 30.0] and keys.ease and keys.extrapolate == "linear"
    assert np.array_equal(keys[30].code, z) and keys[30].drawing is None
    rc, out, _ = _cli("keyframes", "list", shot)
    assert rc == 0
    assert "2 keyframe(s), z_dim 16, eased, linear outside" in out and "size 320x240" in out
    assert re.search(r"frame\s+12\s+\|z\|", out)
    rc, out, _ = _cli("keyframes", "list", sidecar_path(shot), "--json")
    data = json.loads(out)
    assert Keyframes.from_dict(data["keyframes"]) == keys and data["settings"]["size"] == [320, 240]
    for t in (12, 30):
        rc, out, _ = _cli("keyframes", "remove", shot, "--frame", t)
        assert rc == 0 and out.startswith(f"removed keyframe at frame {t}")
    rc, out, _ = _cli("keyframes", "list", shot)
    assert rc == 0 and "0 keyframe(s)" in out
    assert _sha(shot) == digest


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["add", "{shot}", "--frame", "99", "--code", "{z}"],
            "{shot}: keyframe at frame 99 is outside the shot (0..7); pick a frame in that range",
        ),
        (
            ["add", "{shot}", "--frame", "3", "--code", "{z3}"],
            "{z3}: code for frame 3 has 3 values but the style codes have 16 (z_dim); "
            "embed it with the same model",
        ),
        (
            ["add", "{shot}", "--frame", "3", "--code", "{missing}"],
            "{missing}: code file not found; give a .npy written by `linestyle embed`",
        ),
        (
            ["remove", "{shot}", "--frame", "5"],
            "{side}: no keyframe at frame 5; keyframes are at 1",
        ),
        (["list", "{nofile}"], "{nofile}: file not found; check the path of the shot"),
    ],
)
def test_cli_errors_exit_2_with_one_line(tmp_path, args, message):
    shot = _shot(tmp_path)
    names = {
        "shot": shot,
        "side": sidecar_path(shot),
        "z": tmp_path / "z.npy",
        "z3": tmp_path / "z3.npy",
        "missing": tmp_path / "missing.npy",
        "nofile": tmp_path / "nope.usda",
    }
    np.save(names["z"], np.zeros(16, np.float32))
    np.save(names["z3"], np.zeros(3, np.float32))
    assert _cli("keyframes", "add", shot, "--frame", 1, "--code", names["z"])[0] == 0
    rc, out, err = _cli("keyframes", *[a.format(**names) for a in args])
    assert rc == 2
    assert err == f"error: {message.format(**names)}\n"


def test_cli_newer_schema_in_a_real_process(tmp_path):
    from pxr import Sdf

    shot = _shot(tmp_path)
    side = save_keyframes(shot, Keyframes({1: [0.0]}))
    layer = Sdf.Layer.FindOrOpen(str(side))
    layer.GetAttributeAtPath("/Root.lineStyle:schemaVersion").default = 7
    layer.Save()
    proc = subprocess.run(
        [sys.executable, "-m", "linestyle", "keyframes", "list", str(shot)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {side}: /Root was written by a newer")


class _FakeReport:
    def as_dict(self):
        return {"method": "gradient", "z0_loss": 0.5, "final_loss": 0.125, "iterations": 4}


class _FakeModel:
    z_dim = 4
    size = (32, 24)

    def __init__(self, path=None):
        self.path = path
        self.calls = []

    def embed(self, drawing, maps):
        self.calls.append((drawing.shape, maps.shape))
        return np.full(self.z_dim, drawing.mean(), np.float32), _FakeReport()


def test_cli_add_drawing_embeds_with_the_model(tmp_path, monkeypatch):
    from linestyle.imaging import write_drawing

    shot = _shot(tmp_path)
    digest = _sha(shot)
    models, maps_calls = [], []

    def fake_load_model(path=None):
        models.append(_FakeModel(path))
        return models[-1]

    def fake_maps(seq, t, size):
        maps_calls.append((t, size))
        return np.zeros((6, size[1], size[0]), np.float32)

    monkeypatch.setitem(vars(ls), "load_model", fake_load_model)
    monkeypatch.setitem(vars(ls), "geometry_maps", fake_maps)
    ink = np.zeros((24, 32), np.float32)
    ink[10:14, :] = 1.0
    drawing = tmp_path / "key.png"
    write_drawing(drawing, ink)
    bundle = tmp_path / "bundle"
    rc, out, err = _cli(
        "keyframes",
        "add",
        shot,
        "--frame",
        4,
        "--drawing",
        drawing,
        "--model",
        bundle,
        "--camera",
        "/Root/Camera",
    )
    assert rc == 0, err
    assert models[0].path == bundle and maps_calls == [(4.0, (32, 24))]
    assert models[0].calls == [((24, 32), (6, 24, 32))]
    style = load_style(shot)
    key = style.keyframes[4]
    assert key.drawing == str(drawing) and key.drawing_hash == _sha(drawing)
    assert key.report["final_loss"] == 0.125
    np.testing.assert_allclose(key.code, np.full(4, ink.mean()), atol=1e-2)
    assert style.settings.model == str(bundle) and style.settings.size == (32, 24)
    assert style.settings.camera == "/Root/Camera"
    assert "@./key.png@" in sidecar_path(shot).read_text()
    # a stored code of another length than the model's is refused
    np.save(tmp_path / "z8.npy", np.zeros(8, np.float32))
    rc, _, err = _cli(
        "keyframes", "add", shot, "-f", 5, "-c", tmp_path / "z8.npy", "--model", bundle
    )
    assert rc == 2 and "8 values but the model uses 4 (z_dim)" in err and err.count("\n") == 1
    assert _sha(shot) == digest


def test_cli_add_drawing_without_a_model_runtime(tmp_path, monkeypatch):
    shot = _shot(tmp_path)

    def unavailable(path=None):
        raise ImportError("No module named 'onnxruntime'")

    monkeypatch.setitem(vars(ls), "load_model", unavailable)
    (tmp_path / "d.png").write_bytes(b"")
    rc, _, err = _cli("keyframes", "add", shot, "-f", 1, "-d", tmp_path / "d.png")
    assert rc == 2 and err.startswith("error: loading a model bundle is not available")
    assert err.count("\n") == 1
    rc, _, err = _cli("keyframes", "add", shot, "-f", 1)
    assert rc == 2 and "exactly one of --drawing" in err


def test_a_host_loads_the_plugin_from_pxr_pluginpath_name(tmp_path):
    """What docs/integration.md tells DCC users: no linestyle import, only PXR_PLUGINPATH_NAME."""
    import os

    shot = _shot(tmp_path)
    side = save_keyframes(shot, Keyframes({2: [0.5, 0.25]}))
    script = """
        import json, sys
        from pxr import Usd
        stage = Usd.Stage.Open(sys.argv[1])
        prim = stage.GetDefaultPrim()
        print(json.dumps({
            "has_api": prim.HasAPI("LineStyleAPI"),
            "resolution": list(prim.GetAttribute("lineStyle:resolution").Get()),
            "doc": prim.GetAttribute("lineStyle:keyframes:times").GetCustomDataByKey("userDocBrief"),
            "linestyle": "linestyle" in sys.modules,
        }))
    """
    env = dict(os.environ, PXR_PLUGINPATH_NAME=str(PLUGIN))
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script), str(side)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out == {
        "has_api": True,
        "resolution": [256, 256],
        "doc": "Keyframe time codes, increasing.",
        "linestyle": False,
    }
