"""The evaluation measurements, each a plain function on drawings or features.

Drawings are float tensors (B, 1, H, W) or (1, H, W) with ink = 1, paper = 0 (DESIGN §4); perceptual
terms use the training losses' VGG16 taps (``config.percep_layers`` at ``config.percep_resolution``),
so numbers are in the units of the training losses (means, not the paper's sums).

Table 1 of the supplementary measures an interpolated sequence ``I'_0 … I'_n`` (end points included)::

    L_sparsity = mean_t ‖I'_t‖₁                                        eq. (8), whole sequence
    L_interp   = mean_t Σ_k |VGG_k(I'_n) − VGG_k(I'_t)| + |VGG_k(I'_t) − VGG_k(I'_0)|   eqs. (9-10)
    L_stroke   = mean_t ‖GauSm_7 |I'_n − I'_t|‖_0.5 + ‖GauSm_7 |I'_t − I'_0|‖_0.5      eqs. (11-12)

(in-betweens ``0 < t < n``). A model that draws nothing scores 0 on all three, so the report adds
``L_interp / d(I'_0, I'_n)`` with ``d`` the same feature distance between the end points: by the
triangle inequality it is >= 1, equal to 1 when every in-between lies on a perceptually straight
path, and undefined (reported as +inf, the worst score) when the two end points are the same
drawing — which is what a blank model produces.

``L_stroke`` gets the same treatment: ``L_stroke / s(I'_0, I'_n)`` with
``s = ‖GauSm_7 |I'_n − I'_0|‖_0.5`` the stroke distance of the end points. The square root is
subadditive, so the ratio is >= 1; it is close to 1 when every in-between takes each pixel whole from one end
point or the other (strokes switch, the behaviour eqs. 11-12 reward), about √2 at the middle of a
cross-fade (more where blurred differences are near eps), and 2 for a blank model (both terms and
``s`` reduce to √eps).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from linestyle.metrics import flicker, flicker_sequence

from ..gaussian import gaussian_blur2d
from ..losses import half_norm, sparsity_loss, vgg_features

__all__ = [
    "as_batch",
    "l1_error",
    "perceptual_error",
    "feature_distance",
    "reconstruction_errors",
    "interpolation_metrics",
    "normalised_interpolation",
    "normalised_stroke",
    "flicker",
    "flicker_sequence",
    "frame_flickers",
    "path_smoothness",
    "pooled_features",
    "pca_fit",
    "pca_project",
]

#: end-point distances below this count as "the same drawing" (normalised metric undefined)
DISTANCE_EPS = 1e-6


def as_batch(x) -> torch.Tensor:
    """(H, W), (1, H, W) or (B, 1, H, W) array/tensor -> (B, 1, H, W) float32 tensor."""
    t = torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x).float()
    while t.ndim < 4:
        t = t.unsqueeze(0)
    if t.shape[1] != 1:
        raise ValueError(f"a drawing batch is (B, 1, H, W); got shape {tuple(t.shape)}")
    return t


def l1_error(pred, target) -> float:
    """Mean |I − I'| over pixels (eq. 5 as a mean); 0 for a perfect reconstruction."""
    return float((as_batch(pred) - as_batch(target)).abs().mean())


@torch.no_grad()
def _features(drawings: torch.Tensor, config, vgg) -> list[torch.Tensor]:
    return vgg_features(vgg, drawings, config)


def feature_distance(fa: Sequence[torch.Tensor], fb: Sequence[torch.Tensor]) -> torch.Tensor:
    """Σ_k mean |f_k(a) − f_k(b)| per sample: (B,) for batched feature lists."""
    return sum((a - b).abs().flatten(1).mean(1) for a, b in zip(fa, fb))


def perceptual_error(pred, target, config, vgg) -> float:
    """Eq. (6) as a mean over feature elements, averaged over the batch; 0 when identical."""
    fp = _features(as_batch(pred), config, vgg)
    ft = _features(as_batch(target), config, vgg)
    return float(feature_distance(fp, ft).mean())


def reconstruction_errors(pred, target, config, vgg) -> dict[str, float]:
    """``{"l1", "percep", "l1+percep"}`` of a reconstruction (the paper's Fig. 4 ``L1 + VGG``)."""
    l1 = l1_error(pred, target)
    pc = perceptual_error(pred, target, config, vgg)
    return {"l1": l1, "percep": pc, "l1+percep": l1 + pc}


def normalised_interpolation(l_interp: float, distance: float) -> float:
    """``L_interp / d(I'_0, I'_n)``; +inf when the end points coincide (blank or collapsed model)."""
    if not math.isfinite(distance) or distance <= DISTANCE_EPS:
        return math.inf
    return float(l_interp / distance)


def normalised_stroke(l_stroke: float, endpoint_stroke: float) -> float:
    """``L_stroke / s(I'_0, I'_n)`` (>= 1; 1 = strokes switch whole, 2 = blank model)."""
    if not math.isfinite(endpoint_stroke) or endpoint_stroke <= 0.0:
        return math.inf
    return float(l_stroke / endpoint_stroke)


@torch.no_grad()
def interpolation_metrics(
    sequence, config, vgg, stroke_kernel: int | None = None, stroke_eps: float | None = None
) -> dict[str, float]:
    """Table 1's statistics of an interpolated sequence (end points first and last).

    Parameters
    ----------
    sequence : (n+1, 1, H, W) drawings ``I'_0 … I'_n`` (n >= 2), or a list of (1, H, W) / (H, W).

    Returns
    -------
    dict with ``sparsity``, ``interp``, ``stroke`` (Table 1), ``endpoint_distance`` (the
    feature distance d between the end points), ``interp_normalised`` (interp / d),
    ``endpoint_stroke`` (the stroke distance s between the end points) and ``stroke_normalised``
    (stroke / s).
    """
    if isinstance(sequence, (list, tuple)):
        seq = torch.cat([as_batch(s) for s in sequence])
    else:
        seq = as_batch(sequence)
    if seq.shape[0] < 3:
        raise ValueError("an interpolated sequence needs both end points and one in-between")
    k = config.stroke_kernel if stroke_kernel is None else stroke_kernel
    eps = config.stroke_eps if stroke_eps is None else stroke_eps
    first, last, mid = seq[:1], seq[-1:], seq[1:-1]
    feats = _features(seq, config, vgg)
    f0 = [f[:1] for f in feats]
    fn = [f[-1:] for f in feats]
    fm = [f[1:-1] for f in feats]
    interp = feature_distance([f.expand_as(m) for f, m in zip(fn, fm)], fm) + feature_distance(
        fm, [f.expand_as(m) for f, m in zip(f0, fm)]
    )
    strokes = []
    for i in range(mid.shape[0]):
        it = mid[i : i + 1]
        d2 = gaussian_blur2d((last - it).abs(), k)
        d1 = gaussian_blur2d((it - first).abs(), k)
        strokes.append(float(half_norm(d2, eps) + half_norm(d1, eps)))
    distance = float(feature_distance(f0, fn)[0])
    endpoint_stroke = float(half_norm(gaussian_blur2d((last - first).abs(), k), eps))
    l_interp = float(interp.mean())
    l_stroke = float(np.mean(strokes))
    return {
        "sparsity": float(sparsity_loss(seq)),
        "interp": l_interp,
        "stroke": l_stroke,
        "endpoint_distance": distance,
        "interp_normalised": normalised_interpolation(l_interp, distance),
        "endpoint_stroke": endpoint_stroke,
        "stroke_normalised": normalised_stroke(l_stroke, endpoint_stroke),
    }


def frame_flickers(drawings: Sequence[np.ndarray], motions: Sequence[np.ndarray | None]) -> list:
    """Flicker of each consecutive pair (:func:`linestyle.metrics.flicker`); ``motions[i]`` maps
    pixels of frame i+1 to frame i (NaN entries where neither frame has ink)."""
    return [
        flicker(np.asarray(drawings[i]), np.asarray(drawings[i + 1]), motions[i])
        for i in range(len(drawings) - 1)
    ]


def path_smoothness(points) -> dict[str, float]:
    """Step lengths along a trajectory (n, D): ``{"mean_step", "max_step", "max_over_mean"}``.

    A smooth, evenly paced path has ``max_over_mean`` near 1; a jump makes it large.
    """
    p = np.asarray(points, dtype=np.float64)
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    mean = float(steps.mean()) if steps.size else 0.0
    big = float(steps.max()) if steps.size else 0.0
    return {
        "mean_step": mean,
        "max_step": big,
        "max_over_mean": big / mean if mean > 0 else math.inf,
    }


@torch.no_grad()
def pooled_features(drawings, config, vgg, grid: int = 4) -> np.ndarray:
    """Perceptual descriptor per drawing (B, D): every VGG tap average-pooled to ``grid``², flattened
    and concatenated (the paper's Fig. 8 embeds VGG features of drawings)."""
    feats = _features(as_batch(drawings), config, vgg)
    pooled = [torch.nn.functional.adaptive_avg_pool2d(f, grid).flatten(1) for f in feats]
    return torch.cat(pooled, dim=1).double().numpy()


def pca_fit(features: np.ndarray, components: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(mean (D,), basis (components, D)) of the principal axes of ``features`` (n, D)."""
    x = np.asarray(features, dtype=np.float64)
    mean = x.mean(axis=0)
    _, _, vt = np.linalg.svd(x - mean, full_matrices=False)
    basis = vt[:components]
    # A deterministic sign: the largest-magnitude coefficient of each axis is positive.
    signs = np.sign(basis[np.arange(basis.shape[0]), np.abs(basis).argmax(axis=1)])
    return mean, basis * signs[:, None]


def pca_project(features: np.ndarray, mean: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """(n, components) coordinates of ``features`` in a :func:`pca_fit` basis."""
    return (np.asarray(features, dtype=np.float64) - mean) @ basis.T
