"""Bundles are confined: file names in the manifest are plain and inside the folder, a zip is
checked from its directory (listed members only, sizes against caps) before anything but
manifest.json is read or extracted, and manifest fields are checked by type and against the
graphs' declared inputs."""

from __future__ import annotations

import hashlib
import json
import shutil
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from linestyle import bundle as bundle_module
from linestyle.bundle import open_bundle
from linestyle.errors import BundleError

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_model"
MANIFEST = json.loads((TINY / "manifest.json").read_text())


def _bundle(tmp_path: Path, edit=None, name="bundle") -> Path:
    out = tmp_path / name
    shutil.copytree(TINY, out)
    if edit is not None:
        manifest = json.loads((out / "manifest.json").read_text())
        edit(manifest)
        (out / "manifest.json").write_text(json.dumps(manifest))
    return out


def _zip(folder: Path, path: Path, extra: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(folder.iterdir()):
            z.write(p, p.name)
        for name, data in (extra or {}).items():
            z.writestr(name, data)
    return path


@pytest.fixture
def reads(monkeypatch):
    """Every bundle file opened (hashed) or zip member opened, and every extraction folder made."""
    seen = {"hashed": [], "members": [], "extracted": 0}
    real_sha, real_open = bundle_module._sha256, zipfile.ZipFile.open
    real_tmp = bundle_module.tempfile.TemporaryDirectory

    def sha(path):
        seen["hashed"].append(Path(path).name)
        return real_sha(path)

    def member_open(self, name, *args, **kwargs):
        seen["members"].append(getattr(name, "filename", name))
        return real_open(self, name, *args, **kwargs)

    def tmpdir(*args, **kwargs):
        seen["extracted"] += 1
        return real_tmp(*args, **kwargs)

    monkeypatch.setattr(bundle_module, "_sha256", sha)
    monkeypatch.setattr(zipfile.ZipFile, "open", member_open)
    monkeypatch.setattr(bundle_module.tempfile, "TemporaryDirectory", tmpdir)
    return seen


def _one_line(exc) -> str:
    text = str(exc.value)
    assert "\n" not in text and "Traceback" not in text
    return text


def test_intact_folder_and_zip_open(tmp_path):
    assert open_bundle(TINY).manifest["z_dim"] == 32
    z = _zip(TINY, tmp_path / "b.zip")
    assert open_bundle(z).manifest["z_dim"] == 32


@pytest.mark.parametrize("evil", ["../outside.bin", "/etc/passwd", "sub/x.bin", "..", "a\\b", ""])
@pytest.mark.parametrize("field", ["files", "graph"])
def test_names_outside_the_bundle_are_refused_unread(tmp_path, reads, evil, field):
    outside = tmp_path / "outside.bin"
    outside.write_bytes(b"secret")
    digest = hashlib.sha256(b"secret").hexdigest()

    def edit(m):
        m["files"][evil] = digest
        if field == "graph":
            m["graphs"]["generator"]["file"] = evil

    b = _bundle(tmp_path, edit)
    with pytest.raises(BundleError) as exc:
        open_bundle(b)
    msg = _one_line(exc)
    assert "plain file name" in msg and "manifest.json" in msg
    assert reads["hashed"] == []


def test_symlink_out_of_the_bundle_is_refused_unread(tmp_path, reads):
    b = _bundle(tmp_path)
    outside = tmp_path / "elsewhere.bin"
    shutil.move(b / "weights.bin", outside)
    (b / "weights.bin").symlink_to(outside)
    with pytest.raises(BundleError) as exc:
        open_bundle(b)
    assert "outside the bundle" in _one_line(exc) and reads["hashed"] == []


def test_zip_with_unlisted_member_is_refused_before_extraction(tmp_path, reads):
    z = _zip(TINY, tmp_path / "b.zip", {"extra.bin": b"x" * 100})
    reads["members"].clear()
    with pytest.raises(BundleError) as exc:
        open_bundle(z)
    assert "extra.bin" in _one_line(exc) and "not listed" in str(exc.value)
    assert reads["members"] == ["manifest.json"] and reads["extracted"] == 0


@pytest.mark.parametrize("member", ["../evil.bin", "/abs.bin", "sub/x.bin"])
def test_zip_with_path_member_is_refused_before_reading(tmp_path, reads, member):
    z = _zip(TINY, tmp_path / "b.zip", {member: b"x"})
    reads["members"].clear()
    with pytest.raises(BundleError) as exc:
        open_bundle(z)
    _one_line(exc)
    assert reads["members"] == [] and reads["extracted"] == 0
    assert not (tmp_path / "evil.bin").exists()


def test_zip_bomb_member_is_refused_before_extraction(tmp_path, reads):
    # A listed member of 32 MiB of zeros compresses ~1000:1: refused from its ZipInfo alone.
    b = _bundle(tmp_path)
    bomb = b"\0" * (32 * 1024 * 1024)
    manifest = json.loads((b / "manifest.json").read_text())
    manifest["files"]["codes.npz"] = hashlib.sha256(bomb).hexdigest()
    (b / "manifest.json").write_text(json.dumps(manifest))
    (b / "codes.npz").unlink()
    z = _zip(b, tmp_path / "b.zip", {"codes.npz": bomb})
    reads["members"].clear()
    reads["members"].clear()
    assert z.stat().st_size < 1024 * 1024
    with pytest.raises(BundleError) as exc:
        open_bundle(z)
    assert "codes.npz" in _one_line(exc) and "zip bomb" in str(exc.value)
    assert reads["members"] == ["manifest.json"] and reads["extracted"] == 0


def test_zip_member_over_the_size_cap_is_refused(tmp_path, reads, monkeypatch):
    monkeypatch.setattr(bundle_module, "MAX_MEMBER_BYTES", 100_000)  # weights.bin is ~500 kB
    z = _zip(TINY, tmp_path / "b.zip")
    reads["members"].clear()
    with pytest.raises(BundleError) as exc:
        open_bundle(z)
    assert "over the 100000-byte limit" in _one_line(exc)
    assert reads["members"] == ["manifest.json"] and reads["extracted"] == 0


def test_zip_total_over_the_cap_is_refused(tmp_path, reads, monkeypatch):
    monkeypatch.setattr(bundle_module, "MAX_BUNDLE_BYTES", 600_000)
    z = _zip(TINY, tmp_path / "b.zip")
    reads["members"].clear()
    with pytest.raises(BundleError) as exc:
        open_bundle(z)
    assert "limit of a bundle" in _one_line(exc) and reads["extracted"] == 0


def test_huge_manifest_is_refused_unread(tmp_path, monkeypatch):
    monkeypatch.setattr(bundle_module, "MAX_MANIFEST_BYTES", 1000)
    with pytest.raises(BundleError, match="limit of a manifest"):
        open_bundle(TINY)
    with pytest.raises(BundleError, match="limit of a manifest"):
        open_bundle(_zip(TINY, tmp_path / "b.zip"))


def test_deeply_nested_manifest_is_one_line(tmp_path):
    b = _bundle(tmp_path)
    (b / "manifest.json").write_text('{"format": ' + "[" * 50000 + "]" * 50000 + "}")
    with pytest.raises(BundleError) as exc:
        open_bundle(b)
    assert "nested" in _one_line(exc)


WRONG_FIELDS = [
    ("resolution", "64"),
    ("resolution", 0),
    ("resolution", True),
    ("resolution", 63),  # no longer matches the graphs' 64x64 inputs
    ("z_dim", 31),
    ("z_dim", [32]),
    ("map_channels", 5),
    ("map_channels", None),
    ("channels", "ndotv"),
    ("g_shape", [32, 4]),
    ("g_shape", [32, 8, 8]),
    ("graphs", []),
    ("graphs", {"stylenet": "stylenet.onnx"}),
    ("files", ["generator.onnx"]),
    ("files", {"generator.onnx": 7}),
    ("presets", "canny0"),
    ("normalisation", [1, 2]),
    ("generator", "on"),
    ("size", [64]),
    ("default_preset", 3),
    ("format_version", "1"),
]


@pytest.mark.parametrize(("key", "value"), WRONG_FIELDS)
def test_manifest_fields_are_checked_by_type_and_against_graphs(tmp_path, reads, key, value):
    def edit(m):
        m[key] = value

    with pytest.raises(BundleError) as exc:
        open_bundle(_bundle(tmp_path, edit))
    assert "manifest.json" in _one_line(exc)
    assert reads["hashed"] == []


def test_graph_input_shape_mismatch_names_the_graph(tmp_path):
    def edit(m):
        m["graphs"]["generator"]["inputs"]["z"] = ["batch", 16]

    with pytest.raises(BundleError) as exc:
        open_bundle(_bundle(tmp_path, edit))
    assert "graphs.generator" in _one_line(exc) and "'z'" in str(exc.value)


_json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-5, 100)
    | st.floats(allow_nan=False)
    | st.text(max_size=8),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4)
    ),
    max_leaves=12,
)
_paths = st.sampled_from(
    [
        ("resolution",),
        ("z_dim",),
        ("map_channels",),
        ("channels",),
        ("g_shape",),
        ("files",),
        ("graphs",),
        ("graphs", "generator"),
        ("graphs", "generator", "file"),
        ("graphs", "generator", "inputs"),
        ("graphs", "stylenet", "inputs", "maps"),
        ("files", "weights.bin"),
        ("presets",),
        ("weights",),
        ("weights", "file"),
        ("pca",),
        ("size",),
        ("normalisation",),
        ("format",),
        ("default_preset",),
    ]
)


@pytest.fixture(scope="module")
def fuzz_bundle(tmp_path_factory) -> Path:
    """A bundle folder of hard links to the tiny model (inside the folder), manifest rewritten
    by each example."""
    b = tmp_path_factory.mktemp("fuzz") / "bundle"
    b.mkdir()
    for p in TINY.iterdir():
        if p.name != "manifest.json":
            try:
                (b / p.name).hardlink_to(p)
            except OSError:
                shutil.copy(p, b / p.name)
    return b


@settings(
    derandomize=True,
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(edits=st.lists(st.tuples(_paths, _json_values), min_size=1, max_size=3))
def test_fuzzed_manifests_open_or_refuse_in_one_line(fuzz_bundle, edits):
    import linestyle as ls

    manifest = json.loads(json.dumps(MANIFEST))
    for path, value in edits:
        node = manifest
        for key in path[:-1]:
            node = node.get(key) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node[path[-1]] = value
    (fuzz_bundle / "manifest.json").write_text(json.dumps(manifest))
    try:
        model = ls.load_model(fuzz_bundle, threads=1)
    except BundleError as exc:
        assert "\n" not in str(exc)
        return
    assert model.z_dim >= 1 and model.resolution >= 8 and model.map_channels >= 1
