"""linestyle export: torch checkpoints -> ONNX model bundles (DESIGN §4).

* :func:`linestyle_export.checkpoint.save_checkpoint` / :func:`load_checkpoint` — the checkpoint
  format shared with the training loop;
* :func:`linestyle_export.bundle.export_bundle` — the five graphs (with the embedding gradient),
  shared weights, codes and manifest;
* :func:`linestyle_export.parity.check_parity` — every graph against torch;
* ``linestyle-export CHECKPOINT -o BUNDLE`` — the command line (:mod:`linestyle_export.cli`).
"""

from __future__ import annotations

__all__ = ["export_bundle", "export_checkpoint", "load_checkpoint", "save_checkpoint"]


def __getattr__(name: str):
    if name in ("load_checkpoint", "save_checkpoint"):
        from . import checkpoint

        return getattr(checkpoint, name)
    if name in ("export_bundle", "export_checkpoint"):
        from . import bundle

        return getattr(bundle, name)
    raise AttributeError(f"module 'linestyle_export' has no attribute {name!r}")
