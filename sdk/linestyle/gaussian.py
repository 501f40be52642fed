"""The one Gaussian-kernel rule of linestyle (numpy only, no torch).

Two places smooth drawings with a Gaussian of a given kernel size ``k`` in pixels:

* the strokeness loss of training (paper eqs. 11-12, ``GauSm_7``), and
* the blur pyramid of keyframe embedding (supplementary eq. 1, ``k = 1, 33, 65`` at 512²), both
  in the torch loss and in its ONNX export (``embed_loss.onnx``, ``embed_grad.onnx``).

All of them must use the same sigma for the same ``k``, so the rule lives here, in the runtime SDK,
and the torch side (``linestyle_training.gaussian``) builds its kernels from
:func:`gaussian_kernel1d`.

The rule is OpenCV's ``getGaussianKernel`` default, ``sigma = 0.3 * ((k - 1) / 2 - 1) + 0.8``: the
paper names only kernel sizes, and this is the convention its PyTorch/OpenCV tooling applies when a
size is given without a sigma. ``k = 1`` is the identity. Borders are zero-padded (paper outside the
canvas, ink = 1 inside), which is what a zero-padded convolution in torch and ONNX does.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "sigma_from_kernel_size",
    "gaussian_kernel1d",
    "gaussian_kernel2d",
    "blur_pyramid_kernel_sizes",
    "gaussian_blur",
]

#: kernel sizes of the embedding blur pyramid at 512² (supplementary eq. 1)
PAPER_PYRAMID_KERNELS: tuple[int, ...] = (1, 33, 65)
PAPER_PYRAMID_RESOLUTION: int = 512


def _check_kernel_size(kernel_size: int) -> int:
    k = int(kernel_size)
    if k != kernel_size or k < 1 or k % 2 == 0:
        raise ValueError(
            f"Gaussian kernel size must be a positive odd integer, got {kernel_size!r}"
        )
    return k


def sigma_from_kernel_size(kernel_size: int) -> float:
    """Standard deviation in pixels for an odd kernel size ``k``: ``0.3 * ((k - 1) / 2 - 1) + 0.8``.

    >>> sigma_from_kernel_size(7)
    1.4
    """
    k = _check_kernel_size(kernel_size)
    return round(0.3 * ((k - 1) * 0.5 - 1.0) + 0.8, 10)


def gaussian_kernel1d(kernel_size: int, sigma: float | None = None) -> np.ndarray:
    """Normalised 1-D Gaussian taps.

    Parameters
    ----------
    kernel_size : odd int ``k``; ``k = 1`` gives ``[1.0]`` (identity).
    sigma : optional override; default :func:`sigma_from_kernel_size`.

    Returns
    -------
    (k,) float32, sums to 1, symmetric.
    """
    k = _check_kernel_size(kernel_size)
    if k == 1:
        return np.ones(1, dtype=np.float32)
    s = sigma_from_kernel_size(k) if sigma is None else float(sigma)
    x = np.arange(k, dtype=np.float64) - (k - 1) / 2.0
    taps = np.exp(-0.5 * (x / s) ** 2)
    return (taps / taps.sum()).astype(np.float32)


def gaussian_kernel2d(kernel_size: int, sigma: float | None = None) -> np.ndarray:
    """(k, k) float32 outer product of :func:`gaussian_kernel1d`; sums to 1."""
    g = gaussian_kernel1d(kernel_size, sigma).astype(np.float64)
    return np.outer(g, g).astype(np.float32)


def blur_pyramid_kernel_sizes(resolution: int) -> tuple[int, ...]:
    """Embedding pyramid kernel sizes scaled with the image size (supplementary eq. 1).

    ``(1, 33, 65)`` at 512, ``(1, 17, 33)`` at 256, ``(1, 9, 17)`` at 128, ``(1, 5, 9)`` at 64: each
    blurred level keeps its width relative to the image, ``2 * round(16 r / 512) + 1`` and
    ``2 * round(32 r / 512) + 1`` (never below 3).
    """
    r = int(resolution)
    if r <= 0:
        raise ValueError(f"resolution must be positive, got {resolution!r}")
    sizes = [1]
    for base in PAPER_PYRAMID_KERNELS[1:]:
        half = (base - 1) // 2
        sizes.append(max(3, 2 * int(round(half * r / PAPER_PYRAMID_RESOLUTION)) + 1))
    return tuple(sizes)


def gaussian_blur(image: np.ndarray, kernel_size: int, sigma: float | None = None) -> np.ndarray:
    """Separable zero-padded Gaussian blur over the last two axes ``(..., H, W)``.

    Same result as the torch/ONNX path (two zero-padded depthwise convolutions) to float32
    precision.
    """
    from scipy.ndimage import convolve1d

    k = _check_kernel_size(kernel_size)
    x = np.asarray(image, dtype=np.float32)
    if k == 1:
        return x.copy()
    taps = gaussian_kernel1d(k, sigma)
    x = convolve1d(x, taps, axis=-1, mode="constant", cval=0.0)
    return convolve1d(x, taps, axis=-2, mode="constant", cval=0.0)


def pyramid_loss(a: np.ndarray, b: np.ndarray, kernel_sizes) -> float:
    """The embedding loss in numpy (supp. eq. 1): ``Σ_k mean |GaussSmooth_k(a) − GaussSmooth_k(b)|``
    over the blur-pyramid kernel sizes — the same numbers as the bundle's ``embed_loss.onnx``."""
    return float(
        sum(np.abs(gaussian_blur(a, k) - gaussian_blur(b, k)).mean() for k in kernel_sizes)
    )
