"""The checkpoint format shared by the training loop and the exporter.

A checkpoint is one ``torch.save`` file holding a dict::

    {
        "format": "linestyle-checkpoint",       # marker, checked on load
        "version": 1,
        "config": Config.to_dict(),              # the full resolved config (JSON types)
        "state_dict": {                          # one state dict per network name
            "geonet": ..., "stylenet": ..., "generator": ...,    # required (geonet: if the config
            "discriminator": ...,                                 #  uses geometry); D optional
        },
        "step": int,                             # training steps done
        "provenance": {...},                     # JSON types: data, commit, command, dataset
                                                 #  manifest, "normalisation" (scales/clips), labels
        ...                                      # anything else the training loop keeps (optimiser,
                                                 #  RNG states): passed through ``extra``
    }

Write with :func:`save_checkpoint` (atomic: temp file, fsync, rename — an interrupted or failed write
leaves the previous checkpoint intact), read with :func:`load_checkpoint`, which rebuilds the
networks with :func:`linestyle_training.networks.build_networks` and loads their weights.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from linestyle.errors import LineStyleError, OutputError

__all__ = [
    "CheckpointError",
    "NETWORK_NAMES",
    "save_checkpoint",
    "load_checkpoint",
    "read_checkpoint",
]

FORMAT = "linestyle-checkpoint"
VERSION = 1
#: network names stored in a checkpoint (the discriminator is optional: the exporter ignores it)
NETWORK_NAMES = ("geonet", "stylenet", "generator", "discriminator")


class CheckpointError(LineStyleError):
    """A checkpoint is missing, unreadable, or does not match its config."""


def _state_dicts(nets: Any) -> dict[str, dict]:
    """State dicts from a ``Networks`` module or a ``{name: module}`` mapping."""
    out = {}
    for name in NETWORK_NAMES:
        module = nets.get(name) if isinstance(nets, Mapping) else getattr(nets, name, None)
        if module is not None:
            out[name] = module.state_dict()
    return out


def save_checkpoint(
    path: str | os.PathLike,
    config: Any,
    nets: Any,
    step: int,
    provenance: Mapping | None = None,
    **extra: Any,
) -> Path:
    """Write a checkpoint atomically (temp file beside ``path``, fsync, rename, fsync the folder).

    Parameters
    ----------
    path : destination file (parent folders are created).
    config : a :class:`linestyle_training.configs.Config` (or its ``to_dict()``).
    nets : a ``Networks`` module (``.geonet``, ``.stylenet``, ``.generator``, ``.discriminator``)
        or a mapping ``{name: nn.Module}``; missing (None) networks are skipped.
    step : training steps done.
    provenance : JSON-typed dict (data paths, commit, dataset manifest, normalisation, labels).
    extra : more top-level keys (optimiser state, RNG states, ...), passed through unchanged.

    Raises
    ------
    OutputError : the file cannot be written (disk full, permissions); the previous file survives.
    """
    import torch

    path = Path(path)
    cfg = config.to_dict() if hasattr(config, "to_dict") else dict(config)
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "config": cfg,
        "state_dict": _state_dicts(nets),
        "step": int(step),
        "provenance": dict(provenance or {}),
        **extra,
    }
    from linestyle.imaging import atomic_write

    try:
        with atomic_write(path) as handle:
            torch.save(payload, handle)
        with contextlib.suppress(OSError):  # make the rename itself durable
            fd = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
    except (OSError, OutputError) as exc:
        # atomic_write already turns OSError into a one-line OutputError; say what survives.
        reason = getattr(exc, "strerror", None) or str(exc).split("(", 1)[-1].split(")", 1)[0]
        raise OutputError(
            f"{path}: cannot write checkpoint ({reason}); the previous checkpoint "
            "is kept — free disk space or choose another output"
        ) from None
    return path


def read_checkpoint(path: str | os.PathLike) -> dict:
    """The raw checkpoint dict (tensors on CPU), checked for the keys of the format."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file; pass the path of a .pt checkpoint")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for truncated / foreign files
        reason = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(
            f"{path}: not a readable checkpoint ({reason}); re-save it with save_checkpoint"
        ) from None
    if not isinstance(data, dict) or "config" not in data:
        raise CheckpointError(
            f"{path}: not a linestyle checkpoint (no 'config' key); write it with "
            "linestyle_export.checkpoint.save_checkpoint"
        )
    if "state_dict" not in data:  # tolerate the flat layout {geonet: sd, stylenet: sd, ...}
        data["state_dict"] = {k: data[k] for k in NETWORK_NAMES if k in data}
    data.setdefault("step", 0)
    data.setdefault("provenance", {})
    return data


def load_checkpoint(path: str | os.PathLike, strict: bool = True):
    """Rebuild the networks of a checkpoint.

    Returns
    -------
    (config, networks) : the :class:`Config` and a ``Networks`` module in eval mode with the stored
        weights (``networks.geonet`` is None for configs without geometry input). The raw dict's
        ``step`` and ``provenance`` are attached as ``networks.step`` / ``networks.provenance``.

    Raises
    ------
    CheckpointError : missing / unreadable file, a network missing, weights of another config.
    """
    from linestyle_training.configs import Config
    from linestyle_training.networks import build_networks

    path = Path(path)
    data = read_checkpoint(path)
    config = Config.from_dict(data["config"])
    networks = build_networks(config, seed=0)
    states = data["state_dict"]
    required = [n for n in ("geonet", "stylenet", "generator") if getattr(networks, n) is not None]
    missing = [n for n in required if n not in states]
    if missing:
        raise CheckpointError(
            f"{path}: checkpoint has no weights for {', '.join(missing)}; "
            "save all networks with save_checkpoint"
        )
    for name, state in states.items():
        module = getattr(networks, name, None)
        if module is None:
            continue
        try:
            module.load_state_dict(state, strict=strict)
        except RuntimeError as exc:
            lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
            first = " ".join(lines[1:2] or lines[:1])[:200]  # the first concrete mismatch
            raise CheckpointError(
                f"{path}: {name} weights do not match config {config.name!r} ({first}); "
                "was it saved from another config?"
            ) from None
    networks.eval()
    networks.step = int(data["step"])
    networks.provenance = dict(data["provenance"])
    return config, networks


#: manifest key naming a bundle's training checkpoint: {"path": relative to the bundle, "sha256"}
BUNDLE_CHECKPOINT_KEY = "training_checkpoint"


def _file_sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def is_bundle(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a model bundle folder (has a ``manifest.json``)."""
    return Path(path).is_dir() and (Path(path) / "manifest.json").is_file()


def checkpoint_of_bundle(bundle: str | os.PathLike) -> Path:
    """The training checkpoint a bundle was exported from, checked against its recorded sha256.

    The bundle's ``manifest.json`` names it under ``"training_checkpoint"`` (a path relative to the
    bundle folder, and its sha256). The shipped default bundle's checkpoint lives in the source
    tree (``training/checkpoints/default.pt``), outside every package, so it is there in a clone
    and absent from a wheel.

    Raises
    ------
    CheckpointError : the manifest names no checkpoint, the file is missing, or its sha256 differs.
    """
    import json

    bundle = Path(bundle)
    try:
        manifest = json.loads((bundle / "manifest.json").read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{bundle}: unreadable bundle manifest ({exc})") from None
    entry = manifest.get(BUNDLE_CHECKPOINT_KEY)
    if not isinstance(entry, Mapping) or not entry.get("path"):
        named = (manifest.get("provenance") or {}).get("checkpoint")
        if isinstance(named, Mapping):
            named = named.get("checkpoint")
        for candidate in [bundle / "checkpoint.pt", Path(named) if named else None]:
            if candidate is not None and candidate.is_file():
                return candidate
        raise CheckpointError(
            f"{bundle}: this bundle records no training checkpoint; pass the run folder or .pt "
            "it was exported from"
        )
    path = (bundle / entry["path"]).resolve()
    if not path.is_file():
        raise CheckpointError(
            f"{bundle}: its training checkpoint {entry['path']} (sha256 {entry.get('sha256')}) is "
            f"not here ({path}); it ships in the source tree, not the wheel — use a clone of the "
            "repository or pass the .pt itself"
        )
    want = entry.get("sha256")
    if want and _file_sha256(path) != want:
        raise CheckpointError(
            f"{path}: sha256 differs from the one {bundle / 'manifest.json'} records; it is not "
            "the checkpoint this bundle was exported from"
        )
    return path


def record_bundle_checkpoint(bundle: str | os.PathLike, checkpoint: str | os.PathLike) -> dict:
    """Write ``"training_checkpoint": {path (relative to the bundle), sha256}`` into a bundle's
    manifest (atomically). The manifest's own file list is unchanged: graphs and weights keep
    their checksums, so the model's fingerprint does not change."""
    import json

    from linestyle.imaging import atomic_write

    bundle, checkpoint = Path(bundle), Path(checkpoint)
    manifest_path = bundle / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    entry = {
        "path": os.path.relpath(checkpoint.resolve(), bundle.resolve()),
        "sha256": _file_sha256(checkpoint),
        "bytes": checkpoint.stat().st_size,
    }
    manifest[BUNDLE_CHECKPOINT_KEY] = entry
    with atomic_write(manifest_path) as handle:
        handle.write((json.dumps(manifest, indent=2) + "\n").encode())
    return entry
