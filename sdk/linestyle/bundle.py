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
import json
import os
import shutil
import tempfile
import weakref
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import BundleError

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


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _extract(path: Path) -> tuple[Path, tempfile.TemporaryDirectory]:
    try:
        archive = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise BundleError(f"{path}: not a readable zip bundle ({exc}); re-export it") from None
    tmp = tempfile.TemporaryDirectory(prefix="linestyle-bundle-")
    root = Path(tmp.name)
    with archive:
        names = archive.namelist()
        # a zip of the folder itself (bundle/manifest.json) or of its contents (manifest.json)
        prefix = ""
        if MANIFEST not in names:
            tops = [n for n in names if n.endswith("/" + MANIFEST) and n.count("/") == 1]
            prefix = tops[0][: -len(MANIFEST)] if tops else ""
        for name in names:
            if not name.startswith(prefix) or name.endswith("/"):
                continue
            rel = name[len(prefix) :]
            if "/" in rel or rel in ("", ".", ".."):
                continue
            try:
                with archive.open(name) as src, open(root / rel, "wb") as dst:
                    shutil.copyfileobj(src, dst)
            except (OSError, zipfile.BadZipFile) as exc:
                tmp.cleanup()
                raise BundleError(f"{path}:{rel}: cannot be extracted ({exc}); re-export") from None
    return root, tmp


def open_bundle(path: str | os.PathLike, verify: bool = True) -> Bundle:
    """Open and check a bundle folder or ``.zip``.

    Parameters
    ----------
    path : the bundle folder, or a ``.zip`` of it.
    verify : check the sha256 of every file listed in the manifest (on by default; costs about
        5 ms per MB).

    Raises
    ------
    BundleError : missing path or manifest, unreadable manifest, other format version, a missing
        file or a checksum mismatch — one line naming the file.
    """
    source = Path(path)
    tmp = None
    if not source.exists():
        raise BundleError(
            f"{source}: no such model bundle; pass a folder or .zip written by linestyle-export"
        )
    if source.is_dir():
        root = source
    elif zipfile.is_zipfile(source):
        root, tmp = _extract(source)
    else:
        raise BundleError(
            f"{source}: not a model bundle (neither a folder nor a .zip); "
            "pass a folder or .zip written by linestyle-export"
        )
    bundle = Bundle(source, root, {}, tmp)
    if tmp is not None:
        weakref.finalize(bundle, tmp.cleanup)
    where = bundle.where(MANIFEST)
    mpath = root / MANIFEST
    if not mpath.is_file():
        raise BundleError(
            f"{where}: missing; {source} is not a model bundle (export one with linestyle-export)"
        )
    try:
        manifest = json.loads(mpath.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BundleError(f"{where}: unreadable JSON ({exc}); re-export the bundle") from None
    if not isinstance(manifest, dict) or manifest.get("format") != "linestyle-bundle":
        raise BundleError(f"{where}: not a linestyle bundle manifest; re-export the bundle")
    version = manifest.get("format_version")
    if version != FORMAT_VERSION:
        raise BundleError(
            f"{where}: bundle format version {version}, this linestyle reads version "
            f"{FORMAT_VERSION}; re-export the bundle with this linestyle's linestyle-export"
        )
    for key in ("resolution", "z_dim", "graphs", "files", "map_channels"):
        if key not in manifest:
            raise BundleError(f"{where}: no {key!r} entry; the manifest is incomplete, re-export")
    missing = [g for g in _REQUIRED_GRAPHS if g not in manifest["graphs"]]
    if missing:
        raise BundleError(f"{where}: lists no {', '.join(missing)} graph; re-export the bundle")
    files = manifest["files"]
    needed = {info["file"] for info in manifest["graphs"].values()}
    for name in sorted(needed - set(files)):
        raise BundleError(
            f"{bundle.where(name)}: not covered by a checksum in {MANIFEST}; re-export"
        )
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
