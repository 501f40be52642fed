"""Gaussian smoothing in torch, built on the SDK's one kernel rule (:mod:`linestyle.gaussian`).

Used by the strokeness loss (paper eqs. 11-12, ``k = 7``) and by the keyframe-embedding blur pyramid
(supplementary eq. 1) that the export issue turns into ``embed_loss.onnx``: the blur is two
zero-padded depthwise ``conv2d`` calls with constant weights (plain ONNX ``Conv`` nodes).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from linestyle.gaussian import blur_pyramid_kernel_sizes, gaussian_kernel1d, sigma_from_kernel_size

__all__ = [
    "gaussian_kernel",
    "gaussian_blur2d",
    "GaussianBlur2d",
    "blur_pyramid_kernel_sizes",
    "sigma_from_kernel_size",
]


def gaussian_kernel(
    kernel_size: int, device: torch.device | None = None, dtype: torch.dtype = torch.float32
) -> torch.Tensor:
    """(k,) normalised taps from :func:`linestyle.gaussian.gaussian_kernel1d`."""
    return torch.as_tensor(gaussian_kernel1d(kernel_size), device=device, dtype=dtype)


def gaussian_blur2d(x: torch.Tensor, kernel_size: int) -> torch.Tensor:
    """Separable zero-padded Gaussian blur of ``x`` (B, C, H, W); ``kernel_size = 1``: identity."""
    if x.ndim != 4:
        raise ValueError(f"gaussian_blur2d expects (B, C, H, W), got shape {tuple(x.shape)}")
    if kernel_size == 1:
        return x
    c = x.shape[1]
    taps = gaussian_kernel(kernel_size, x.device, x.dtype)
    k = taps.numel()
    wx = taps.view(1, 1, 1, k).expand(c, 1, 1, k)
    wy = taps.view(1, 1, k, 1).expand(c, 1, k, 1)
    x = F.conv2d(x, wx, padding=(0, k // 2), groups=c)
    return F.conv2d(x, wy, padding=(k // 2, 0), groups=c)


class GaussianBlur2d(torch.nn.Module):
    """Module form of :func:`gaussian_blur2d`; taps in a non-persistent buffer (export folds)."""

    def __init__(self, kernel_size: int):
        super().__init__()
        self.kernel_size = int(kernel_size)
        self.register_buffer("taps", gaussian_kernel(self.kernel_size), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.kernel_size == 1:
            return x
        c, k = x.shape[1], self.kernel_size
        taps = self.taps.to(x.dtype)
        x = F.conv2d(x, taps.view(1, 1, 1, k).expand(c, 1, 1, k), padding=(0, k // 2), groups=c)
        return F.conv2d(x, taps.view(1, 1, k, 1).expand(c, 1, k, 1), padding=(k // 2, 0), groups=c)

    def extra_repr(self) -> str:
        return f"kernel_size={self.kernel_size}, sigma={sigma_from_kernel_size(self.kernel_size)}"
