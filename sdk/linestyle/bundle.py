"""Reading model bundles (DESIGN §4): manifest, format version, checksums. numpy only, no torch.

A bundle is a folder, or a ``.zip`` of one, written by ``linestyle-export``::

    manifest.json   geonet.onnx  stylenet.onnx  generator.onnx  embed_loss.onnx  embed_grad.onnx
    weights.bin     (initialisers shared by all graphs)   codes.npz   (presets, PCA basis)

:func:`open_bundle` refuses a bundle whose manifest is missing or unreadable, whose
``format_version`` this SDK does not read, or whose files are missing or fail their sha256 — each
with a one-line :class:`~linestyle.errors.BundleError` naming the file and saying what to do.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
import weakref
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import BundleError
from .jsonio import parse_json

__all__ = [
    "FORMAT_VERSION",
    "MANIFEST",
    "WEIGHTS_FILE",
    "CODES_FILE",
    "GRAPH_FILES",
    "Bundle",
    "open_bundle",
]

#: the bundle layout this SDK reads (bumped on any incompatible change of graphs or manifest)
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
WEIGHTS_FILE = "weights.bin"
CODES_FILE = "codes.npz"
GRAPH_FILES = {
    "geonet": "geonet.onnx",
    "stylenet": "stylenet.onnx",
    "generator": "generator.onnx",
    "embed_loss": "embed_loss.onnx",
    "embed_grad": "embed_grad.onnx",
}
_REQUIRED_GRAPHS = ("stylenet", "generator")


@dataclass(eq=False)
class Bundle:
    """A verified bundle on disk.

    ``root`` is the folder holding the files (for a zip: a private temporary extraction that lives
    as long as this object). ``source`` is the path the user gave.
    """

    source: Path
    root: Path
    manifest: dict
    _tmp: object = field(default=None, repr=False)

    def file(self, name: str) -> Path:
        """Path of a bundle file (checked to exist at open)."""
        return self.root / name

    def graph(self, name: str) -> Path:
        """Path of graph ``name`` (``geonet``, ``stylenet``, ...); BundleError if not shipped."""
        if name not in self.manifest.get("graphs", {}):
            raise BundleError(
                f"{self.source}: this bundle has no {GRAPH_FILES.get(name, name)}; "
                "re-export it with linestyle-export (gradient graphs need the default options)"
            )
        return self.root / self.manifest["graphs"][name]["file"]

    def has_graph(self, name: str) -> bool:
        return name in self.manifest.get("graphs", {})

    def where(self, name: str) -> str:
        """How to name file ``name`` in a message: ``bundle/file`` or ``bundle.zip:file``."""
        if self.source.suffix == ".zip":
            return f"{self.source}:{name}"
        return str(self.source / name)

    def codes(self) -> dict[str, np.ndarray]:
        """Arrays of ``codes.npz`` (``preset_codes``, ``pca_mean``, ``pca_components``, ...)."""
        path = self.root / CODES_FILE
        if not path.is_file():
            return {}
        try:
            with np.load(path, allow_pickle=False) as data:
                return {k: data[k] for k in data.files}
        except (OSError, ValueError) as exc:
            raise BundleError(f"{self.where(CODES_FILE)}: unreadable ({exc}); re-export") from None


#: caps on what a bundle may make this process read or extract (the default model is ~12 MB)
MAX_MANIFEST_BYTES = 8 * 1024 * 1024
MAX_MEMBER_BYTES = 4 * 1024**3  # one file
MAX_BUNDLE_BYTES = 8 * 1024**3  # all files together
MAX_COMPRESSION_RATIO = 200  # uncompressed / compressed size of one zip member (zip bombs)
_RATIO_FLOOR = 1024 * 1024  # members smaller than this are never refused for their ratio
_SHA256 = re.compile(r"[0-9a-f]{64}")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _plain_name(name, where: str, field: str) -> str:
    """A bundle file name: a plain file name (no folder part, not absolute, not ``..``)."""
    if (
        not isinstance(name, str)
        or not name
        or name in (".", "..")
        or "/" in name
        or "\\" in name
        or "\0" in name
        or ":" in name
        or len(name) > 255
    ):
        raise BundleError(
            f"{where}: {field} {str(name)[:80]!r} is not a plain file name inside the bundle; "
            "a bundle only names its own files — re-export it"
        )
    return name


def _inside(root: Path, name: str, where: str) -> Path:
    """``root / name``, refused when it resolves outside ``root`` (a symbolic link out)."""
    path = root / name
    real_root = root.resolve()
    try:
        real = path.resolve()
    except (OSError, RuntimeError):
        real = None
    if real is None or real.parent != real_root:
        raise BundleError(
            f"{where}: {name} resolves outside the bundle folder; copy the real file into the "
            "bundle (links out of a bundle are refused)"
        )
    return path


def _manifest_files(manifest: dict, where: str) -> dict[str, str]:
    """The ``files`` table (name → sha256), every name plain; BundleError otherwise."""
    files = manifest.get("files")
    if not isinstance(files, dict) or not files:
        raise BundleError(f"{where}: 'files' is not a table of file name → sha256; re-export")
    for name, digest in files.items():
        _plain_name(name, where, "files entry")
        if name == MANIFEST:
            raise BundleError(f"{where}: lists itself under 'files'; re-export the bundle")
        if not isinstance(digest, str) or not _SHA256.fullmatch(digest):
            raise BundleError(
                f"{where}: files[{name!r}] is not a sha256 hex digest; re-export the bundle"
            )
    return files


def _positive_int(value, where: str, field: str, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= hi:
        raise BundleError(
            f"{where}: {field} is {str(value)[:40]!r}, expected an integer in 1..{hi}; re-export"
        )
    return value


def _check_manifest(manifest: dict, where: str) -> None:
    """Types of every field the SDK reads, and the graphs' declared inputs against resolution,
    z_dim, map_channels and g_shape. One BundleError line naming the field."""
    res = _positive_int(manifest["resolution"], where, "'resolution'", 8192)
    z_dim = _positive_int(manifest["z_dim"], where, "'z_dim'", 65536)
    channels = _positive_int(manifest["map_channels"], where, "'map_channels'", 64)
    size = manifest.get("size")
    if size is not None and (
        not isinstance(size, list)
        or len(size) != 2
        or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in size)
    ):
        raise BundleError(f"{where}: 'size' is not [width, height]; re-export the bundle")
    names = manifest.get("channels")
    if names is not None and (
        not isinstance(names, list)
        or not all(isinstance(n, str) for n in names)
        or len(names) != channels
    ):
        raise BundleError(
            f"{where}: 'channels' is not a list of {channels} channel names (map_channels); "
            "re-export the bundle"
        )
    g_shape = manifest.get("g_shape")
    if g_shape is not None:
        if not isinstance(g_shape, list) or len(g_shape) != 3:
            raise BundleError(f"{where}: 'g_shape' is not [C, H, W]; re-export the bundle")
        for v in g_shape:
            _positive_int(v, where, "a 'g_shape' entry", 1 << 16)
    for key, kind in (
        ("presets", list),
        ("normalisation", dict),
        ("generator", dict),
        ("embedding", dict),
        ("weights", dict),
        ("pca", dict),
        ("provenance", dict),
        ("parity", dict),
    ):
        if key == "parity" and manifest.get(key) is None:
            continue  # exported with --no-check
        if key in manifest and not isinstance(manifest[key], kind):
            raise BundleError(
                f"{where}: {key!r} is a {type(manifest[key]).__name__}, expected a "
                f"{kind.__name__}; re-export the bundle"
            )
    if not all(isinstance(p, str) for p in manifest.get("presets", [])):
        raise BundleError(f"{where}: 'presets' holds a name that is not text; re-export")
    default = manifest.get("default_preset")
    if default is not None and not isinstance(default, str):
        raise BundleError(f"{where}: 'default_preset' is not a name; re-export the bundle")
    for key in ("weights", "pca"):
        if isinstance(manifest.get(key), dict) and "file" in manifest[key]:
            _plain_name(manifest[key]["file"], where, f"{key}.file")
    graphs = manifest["graphs"]
    if not isinstance(graphs, dict):
        raise BundleError(f"{where}: 'graphs' is not a table of graphs; re-export the bundle")
    # What each named input of a graph must look like (after the batch axis).
    expected = {"maps": [channels, res, res], "drawing": [1, res, res], "target": [1, res, res]}
    expected["z"] = [z_dim]
    if g_shape is not None:
        expected["g"] = list(g_shape)
    for name, info in graphs.items():
        label = f"graphs.{name}"
        if not isinstance(name, str) or not isinstance(info, dict):
            raise BundleError(f"{where}: {label} is not a graph entry; re-export the bundle")
        _plain_name(info.get("file"), where, f"{label}.file")
        inputs = info.get("inputs", {})
        if not isinstance(inputs, dict):
            raise BundleError(f"{where}: {label}.inputs is not a table; re-export the bundle")
        for input_name, shape in inputs.items():
            if not isinstance(shape, list) or not all(
                isinstance(d, str) or (isinstance(d, int) and not isinstance(d, bool) and d > 0)
                for d in shape
            ):
                raise BundleError(
                    f"{where}: {label}.inputs.{input_name} is not a shape; re-export the bundle"
                )
            want = expected.get(input_name)
            if want is not None and list(shape[1:]) != want:
                raise BundleError(
                    f"{where}: {label} input {input_name!r} is {shape}, but the manifest's "
                    f"resolution/z_dim/map_channels/g_shape make it [batch, "
                    f"{', '.join(map(str, want))}]; the manifest does not match its graphs — "
                    "re-export the bundle"
                )


def _zip_members(archive: zipfile.ZipFile, path: Path) -> tuple[str, dict[str, zipfile.ZipInfo]]:
    """(prefix, plain name → ZipInfo) of a bundle zip: its contents at the top or in one folder."""
    infos = archive.infolist()
    names = [i.filename for i in infos]
    prefix = ""
    if MANIFEST not in names:
        tops = [n for n in names if n.endswith("/" + MANIFEST) and n.count("/") == 1]
        if len(tops) != 1:
            raise BundleError(
                f"{path}:{MANIFEST}: missing; {path} is not a model bundle (export one with "
                "linestyle-export)"
            )
        prefix = tops[0][: -len(MANIFEST)]
    members: dict[str, zipfile.ZipInfo] = {}
    for info in infos:
        name = info.filename
        if info.is_dir() and name == prefix:
            continue
        rel = name[len(prefix) :] if name.startswith(prefix) else None
        if (
            rel is None
            or not rel
            or "/" in rel
            or "\\" in rel
            or rel in (".", "..")
            or info.is_dir()
        ):
            raise BundleError(
                f"{path}: member {name[:80]!r} is not a file of the bundle; a bundle zip holds "
                "only its manifest and the files it lists — re-export it"
            )
        if rel in members:
            raise BundleError(f"{path}: member {rel!r} appears twice; re-export the bundle")
        members[rel] = info
    return prefix, members


def _check_member_size(info: zipfile.ZipInfo, path: Path, rel: str, cap: int) -> None:
    if info.file_size > cap:
        raise BundleError(
            f"{path}:{rel}: {info.file_size} bytes uncompressed, over the {cap}-byte limit; "
            "refusing to extract it"
        )
    ratio = info.file_size / max(info.compress_size, 1)
    if info.file_size > _RATIO_FLOOR and ratio > MAX_COMPRESSION_RATIO:
        raise BundleError(
            f"{path}:{rel}: compressed {ratio:.0f}:1 (a zip bomb?); refusing to extract it"
        )


def _copy_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, dst: Path) -> None:
    """Extract one member, never writing more than its declared size."""
    left = info.file_size
    with archive.open(info) as src, open(dst, "wb") as out:
        while True:
            chunk = src.read(min(1 << 20, left + 1))
            if not chunk:
                break
            left -= len(chunk)
            if left < 0:
                raise zipfile.BadZipFile("member is larger than its declared size")
            out.write(chunk)


def _open_zip(path: Path) -> tuple[Path, tempfile.TemporaryDirectory, dict]:
    """Check a bundle zip from its directory and manifest alone, then extract the listed files.

    Nothing but ``manifest.json`` is read before every member is known to be listed and within
    the size caps (sizes from the zip's directory, ``ZipInfo``)."""
    where = f"{path}:{MANIFEST}"
    try:
        archive = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise BundleError(f"{path}: not a readable zip bundle ({exc}); re-export it") from None
    with archive:
        prefix, members = _zip_members(archive, path)
        minfo = members.pop(MANIFEST)
        if minfo.file_size > MAX_MANIFEST_BYTES:
            raise BundleError(
                f"{where}: {minfo.file_size} bytes, over the {MAX_MANIFEST_BYTES}-byte limit "
                "of a manifest; re-export the bundle"
            )
        try:
            raw = archive.open(minfo).read(MAX_MANIFEST_BYTES + 1)
        except (OSError, zipfile.BadZipFile, RuntimeError, NotImplementedError) as exc:
            raise BundleError(f"{where}: cannot be read ({exc}); re-export") from None
        manifest = _parse_manifest(raw, where)
        files = _manifest_files(manifest, where)
        unlisted = sorted(set(members) - set(files))
        if unlisted:
            raise BundleError(
                f"{path}:{unlisted[0]}: not listed in {MANIFEST}; a bundle zip holds only the "
                "files its manifest lists — re-export it"
            )
        total = 0
        for rel in sorted(files):
            info = members.get(rel)
            if info is None:
                raise BundleError(
                    f"{path}:{rel}: missing from the bundle; copy the whole bundle or re-export it"
                )
            _check_member_size(info, path, rel, MAX_MEMBER_BYTES)
            total += info.file_size
        if total > MAX_BUNDLE_BYTES:
            raise BundleError(
                f"{path}: {total} bytes uncompressed, over the {MAX_BUNDLE_BYTES}-byte limit of a "
                "bundle; refusing to extract it"
            )
        tmp = tempfile.TemporaryDirectory(prefix="linestyle-bundle-")
        root = Path(tmp.name)
        try:
            (root / MANIFEST).write_bytes(raw)
            for rel in sorted(files):
                _copy_member(archive, members[rel], root / rel)
        except (OSError, zipfile.BadZipFile, RuntimeError, NotImplementedError) as exc:
            tmp.cleanup()
            reason = getattr(exc, "strerror", None) or exc
            raise BundleError(f"{path}: cannot be extracted ({reason}); re-export it") from None
    return root, tmp, manifest


def _parse_manifest(raw: bytes | str, where: str) -> dict:
    manifest = parse_json(
        raw, where, BundleError, max_bytes=MAX_MANIFEST_BYTES, advice="re-export the bundle"
    )
    if not isinstance(manifest, dict) or manifest.get("format") != "linestyle-bundle":
        raise BundleError(f"{where}: not a linestyle bundle manifest; re-export the bundle")
    version = manifest.get("format_version")
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise BundleError(
            f"{where}: bundle format version {str(version)[:20]}, this linestyle reads version "
            f"{FORMAT_VERSION}; re-export the bundle with this linestyle's linestyle-export"
        )
    for key in ("resolution", "z_dim", "graphs", "files", "map_channels"):
        if key not in manifest:
            raise BundleError(f"{where}: no {key!r} entry; the manifest is incomplete, re-export")
    _manifest_files(manifest, where)
    _check_manifest(manifest, where)
    missing = [g for g in _REQUIRED_GRAPHS if g not in manifest["graphs"]]
    if missing:
        raise BundleError(f"{where}: lists no {', '.join(missing)} graph; re-export the bundle")
    return manifest


def open_bundle(path: str | os.PathLike, verify: bool = True) -> Bundle:
    """Open and check a bundle folder or ``.zip``.

    Parameters
    ----------
    path : the bundle folder, or a ``.zip`` of it.
    verify : check the sha256 of every file listed in the manifest (on by default; costs about
        5 ms per MB).

    Raises
    ------
    BundleError : missing path or manifest, unreadable manifest, other format version, a field of
        the wrong type or a graph input that does not match resolution / z_dim / map_channels, a
        file name that is not plain or resolves outside the bundle, a zip member that is not
        listed or over the size caps, a missing file or a checksum mismatch — one line naming the
        file. Nothing but ``manifest.json`` is read before the manifest and (for a zip) the zip's
        directory passed these checks.
    """
    source = Path(path)
    tmp = None
    if not source.exists():
        raise BundleError(
            f"{source}: no such model bundle; pass a folder or .zip written by linestyle-export"
        )
    if source.is_dir():
        root = source
        where = str(source / MANIFEST)
        mpath = root / MANIFEST
        if not mpath.is_file():
            raise BundleError(
                f"{where}: missing; {source} is not a model bundle (export one with "
                "linestyle-export)"
            )
        try:
            size = mpath.stat().st_size
            if size > MAX_MANIFEST_BYTES:
                raise BundleError(
                    f"{where}: {size} bytes, over the {MAX_MANIFEST_BYTES}-byte limit of a "
                    "manifest; re-export the bundle"
                )
            raw = mpath.read_bytes()
        except OSError as exc:
            raise BundleError(f"{where}: cannot be read ({exc.strerror}); re-export") from None
        manifest = _parse_manifest(raw, where)
    elif zipfile.is_zipfile(source):
        root, tmp, manifest = _open_zip(source)
    else:
        raise BundleError(
            f"{source}: not a model bundle (neither a folder nor a .zip); "
            "pass a folder or .zip written by linestyle-export"
        )
    bundle = Bundle(source, root, {}, tmp)
    if tmp is not None:
        weakref.finalize(bundle, tmp.cleanup)
    where = bundle.where(MANIFEST)
    files = manifest["files"]
    needed = {info["file"] for info in manifest["graphs"].values()}
    for key in ("weights", "pca"):
        if isinstance(manifest.get(key), dict) and "file" in manifest[key]:
            needed.add(manifest[key]["file"])
    for name in sorted(needed - set(files)):
        raise BundleError(
            f"{bundle.where(name)}: not covered by a checksum in {MANIFEST}; re-export"
        )
    for name in sorted(files):  # every name is plain and inside before any file is opened
        _inside(root, name, where)
    for name, digest in sorted(files.items()):
        fpath = root / name
        if not fpath.is_file():
            raise BundleError(
                f"{bundle.where(name)}: missing from the bundle; copy the whole bundle or re-export it"
            )
        if verify and _sha256(fpath) != digest:
            raise BundleError(
                f"{bundle.where(name)}: checksum mismatch (sha256 differs from {MANIFEST}); "
                "the bundle is corrupt or was edited — re-export or copy it again"
            )
    bundle.manifest = manifest
    return bundle
