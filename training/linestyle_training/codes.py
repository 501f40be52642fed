"""Style codes of a trained model over a dataset: the bundle's named presets and its PCA basis.

A preset is the mean StyleNet code of one training label (``sc2-rv1-ar0``, ``canny1``, …) over the
dataset's frames; the codes of every (frame, label) pair give the PCA basis used by gradient-free
embedding. :func:`style_codes` writes them in the ``.npz`` layout ``linestyle-export --presets`` reads:
one array ``(N, z_dim)`` per label.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import torch

log = logging.getLogger(__name__)

__all__ = ["style_codes", "write_codes"]


@torch.no_grad()
def style_codes(
    nets,
    data,
    frames_per_label: int = 16,
    seed: int = 0,
    resolution: int | None = None,
    labels=None,
) -> dict[str, np.ndarray]:
    """StyleNet codes per label: ``{label: (n, z_dim) float32}`` over up to ``frames_per_label``
    frames spread over the dataset (all shots).

    ``data`` is a dataset folder (or list of shard folders) or an opened
    :class:`linestyle.dataset.Dataset`. Drawings are centre-cropped/resampled to ``resolution``.
    """
    import linestyle.dataset as lsd

    ds = data if hasattr(data, "labels") else lsd.open(data)
    labels = list(labels or ds.labels)
    rng = np.random.default_rng(seed)
    n = len(ds)
    picks = np.sort(rng.choice(n, size=min(frames_per_label, n), replace=False))
    device = next(nets.parameters()).device
    was = nets.training
    nets.eval()
    out: dict[str, list[np.ndarray]] = {label: [] for label in labels}
    try:
        for i in picks:
            got = ds.read(int(i), labels)
            maps = torch.from_numpy(_fit(got["maps"], resolution))[None].to(device)
            drawings = torch.from_numpy(
                np.stack([_fit(got[label][None], resolution) for label in labels])
            ).to(device)
            z = nets.stylenet(drawings, maps.expand(len(labels), -1, -1, -1))
            for label, code in zip(labels, z.cpu().numpy(), strict=True):
                out[label].append(code.astype(np.float32))
    finally:
        nets.train(was)
    return {label: np.stack(codes) for label, codes in out.items()}


def _fit(array: np.ndarray, resolution: int | None) -> np.ndarray:
    """Centre-crop (C,H,W) to a square and resample to ``resolution`` (area / bilinear)."""
    import torch.nn.functional as F

    c, h, w = array.shape
    s = min(h, w)
    top, left = (h - s) // 2, (w - s) // 2
    array = array[:, top : top + s, left : left + s]
    if resolution and s != resolution:
        t = torch.from_numpy(np.ascontiguousarray(array))[None]
        mode = "area" if s > resolution else "bilinear"
        t = F.interpolate(t, size=(resolution, resolution), mode=mode)
        array = t[0].numpy()
    return np.ascontiguousarray(array, dtype=np.float32)


def write_codes(path: str | os.PathLike, codes: dict[str, np.ndarray]) -> Path:
    from linestyle.imaging import atomic_write

    path = Path(path)
    with atomic_write(path) as f:
        np.savez(f, **codes)
    return path
