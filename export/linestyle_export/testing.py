"""Test helpers: a deterministic ``tiny`` checkpoint and its bundle, built once and cached.

Both the export tests and the torch-free runtime tests need a bundle; exporting one takes tens of
seconds, so :func:`tiny_bundle` keys the result by a hash of the code that decides its content and
reuses it (a file lock makes parallel test workers wait for one export).
"""

from __future__ import annotations

import fcntl
import hashlib
import os
from pathlib import Path

__all__ = ["tiny_checkpoint", "tiny_bundle", "source_key"]

_SOURCES = (
    "linestyle_export/graphs.py",
    "linestyle_export/bundle.py",
    "linestyle_export/parity.py",
    "linestyle_export/checkpoint.py",
    "linestyle_training/networks.py",
    "linestyle_training/configs.py",
    "linestyle_training/gaussian.py",
    "linestyle/gaussian.py",
    "linestyle/bundle.py",
)


def source_key() -> str:
    """Hash of the sources that decide a tiny bundle's bytes (graphs, networks, configs, ...)."""
    import importlib.util

    def where(package: str) -> Path:  # works for namespace packages too (stale editable installs)
        spec = importlib.util.find_spec(package)
        return Path(list(spec.submodule_search_locations)[0])

    roots = {name: where(name) for name in ("linestyle", "linestyle_export", "linestyle_training")}
    h = hashlib.sha256()
    for rel in _SOURCES:
        pkg, name = rel.split("/", 1)
        path = roots[pkg] / name
        h.update(rel.encode())
        h.update(path.read_bytes() if path.is_file() else b"-")
    return h.hexdigest()[:16]


def tiny_checkpoint(path: str | os.PathLike, seed: int = 0, step: int = 0) -> Path:
    """An untrained ``tiny`` checkpoint (weights from ``seed``) at ``path``."""
    from linestyle_training.configs import get_config
    from linestyle_training.networks import build_networks

    from .checkpoint import save_checkpoint

    config = get_config("tiny")
    nets = build_networks(config, seed=seed)
    provenance = {"data": "none (untrained test model)", "seed": seed}
    return save_checkpoint(path, config, nets, step, provenance)


def tiny_bundle(cache_dir: str | os.PathLike) -> tuple[Path, Path]:
    """``(checkpoint, bundle)`` of the tiny test model under ``cache_dir/<source key>/``."""
    root = Path(cache_dir) / source_key()
    root.mkdir(parents=True, exist_ok=True)
    checkpoint, bundle = root / "tiny.pt", root / "tiny_bundle"
    with open(root / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (bundle / "manifest.json").is_file():
            import logging

            from .bundle import export_checkpoint

            for noisy in ("onnx_ir", "onnxscript", "torch.onnx"):
                logging.getLogger(noisy).setLevel(logging.ERROR)
            tiny_checkpoint(checkpoint)
            export_checkpoint(checkpoint, bundle)
    return checkpoint, bundle
