"""A fast synthetic frame source: fake maps and 13 distinguishable layers, for tests and dry runs.

``linestyle-train dataset --source synthetic`` runs the whole pipeline (planning, workers, storage,
resume, shards, readers) without rendering: the maps are smooth fields and each layer is its own
shape, so a test can tell from a drawing which levels it was composed from:

* ``contours`` — a circle of radius 0.35·H around a centre that moves with the time code;
* ``sc{i}`` — a horizontal line at row (0.15 + 0.05 i)·H;
* ``rv{j}`` — a vertical line at column (0.15 + 0.05 j)·W;
* ``ar{k}`` — a diagonal line offset by 0.1 k·W.

The environment variable ``LINESTYLE_SYNTHETIC_DELAY`` (seconds) makes each frame that slow, so an
interrupted run can be tested.
"""

from __future__ import annotations

import os
import time

import numpy as np


def _line_image(dist: np.ndarray) -> np.ndarray:
    """Anti-aliased 1-px stroke from a distance field (pixels)."""
    return np.clip(1.0 - np.abs(dist) + 0.5, 0.0, 1.0).astype(np.float32)


def synthetic_layers(size: tuple[int, int], t: float) -> dict[str, np.ndarray]:
    """The 13 layers of frame ``t`` at ``size`` = (width, height)."""
    width, height = size
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32) + 0.5
    cx = width * (0.5 + 0.05 * np.sin(0.7 * t))
    cy = height * 0.5
    layers = {
        "contours": _line_image(np.hypot(xx - cx, yy - cy) - 0.35 * height),
    }
    for i in range(4):
        layers[f"sc{i}"] = _line_image(yy - (0.15 + 0.05 * i) * height)
        layers[f"rv{i}"] = _line_image(xx - (0.15 + 0.05 * i) * width)
        layers[f"ar{i}"] = _line_image((xx - yy - 0.1 * i * width) / np.sqrt(2.0))
    return layers


def synthetic_maps(size: tuple[int, int], t: float) -> tuple[np.ndarray, np.ndarray]:
    """(6,H,W) float32 maps and (H,W) mask: a shaded disc matching the contour layer.

    The last channel (``q1``) is the max of all 13 layers, unmasked: "the geometry the strokes lie
    on", so a test can check that an augmented drawing still lands on it.
    """
    width, height = size
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32) + 0.5
    cx = width * (0.5 + 0.05 * np.sin(0.7 * t))
    cy = height * 0.5
    r = np.hypot(xx - cx, yy - cy) / (0.35 * height)
    mask = r < 1.0
    ndotv = np.sqrt(np.clip(1.0 - r**2, 0.0, 1.0))
    maps = np.stack(
        [
            ndotv,
            np.where(mask, 1.0 - 0.9 * r, 0.0),
            np.sin(xx / 7.0 + t) * mask,
            np.clip(np.cos(yy / 5.0), 0, None) * mask,
            np.clip(-np.cos(yy / 5.0), 0, None) * mask,
        ]
    ).astype(np.float32)
    strokes = np.max(np.stack(list(synthetic_layers(size, t).values())), axis=0)
    return np.concatenate([maps * mask, strokes[None]]), mask


class SyntheticSource:
    """Frame source protocol: ``sequence_info()`` and ``frame(t) -> (maps, mask, layers)``."""

    def __init__(
        self, seq, size: tuple[int, int], renderer: str = "auto", info: dict | None = None
    ):
        self.seq = seq
        self.size = tuple(size)
        self.delay = float(os.environ.get("LINESTYLE_SYNTHETIC_DELAY", "0") or 0)

    def sequence_info(self) -> dict:
        return {
            "normalisation": {"source": "synthetic", "scales": {"dwkr": 1.0}},
            "npr_thresholds": {"source": "synthetic"},
        }

    def frame(self, t: float):
        if self.delay:
            time.sleep(self.delay)
        maps, mask = synthetic_maps(self.size, t)
        return maps, mask, synthetic_layers(self.size, t)

    def close(self) -> None:
        pass
