"""The one Gaussian-kernel rule (numpy, no torch)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from linestyle.gaussian import (
    blur_pyramid_kernel_sizes,
    gaussian_blur,
    gaussian_kernel1d,
    gaussian_kernel2d,
    sigma_from_kernel_size,
)


def test_sigma_rule_and_kernels():
    assert sigma_from_kernel_size(7) == pytest.approx(1.4)
    assert sigma_from_kernel_size(33) == pytest.approx(5.3)
    assert sigma_from_kernel_size(65) == pytest.approx(10.1)
    for k in (1, 3, 7, 33):
        taps = gaussian_kernel1d(k)
        assert taps.shape == (k,) and taps.dtype == np.float32
        assert taps.sum() == pytest.approx(1.0, abs=1e-6)
        np.testing.assert_allclose(taps, taps[::-1])
    assert gaussian_kernel2d(7).sum() == pytest.approx(1.0, abs=1e-6)
    with pytest.raises(ValueError):
        gaussian_kernel1d(4)


def test_pyramid_sizes_follow_supplementary_eq1():
    assert blur_pyramid_kernel_sizes(512) == (1, 33, 65)
    assert blur_pyramid_kernel_sizes(256) == (1, 17, 33)
    assert blur_pyramid_kernel_sizes(128) == (1, 9, 17)
    assert blur_pyramid_kernel_sizes(64) == (1, 5, 9)


def test_blur_is_zero_padded_and_mass_preserving_inside():
    img = np.zeros((2, 31, 31), np.float32)
    img[:, 15, 15] = 1.0
    out = gaussian_blur(img, 7)
    assert out.shape == img.shape
    assert out.sum() == pytest.approx(2.0, abs=1e-5)
    np.testing.assert_allclose(out[0, 12:19, 12:19], gaussian_kernel2d(7), atol=1e-7)
    corner = np.zeros((9, 9), np.float32)
    corner[0, 0] = 1.0
    assert gaussian_blur(corner, 7).sum() < 0.5  # mass leaves through the zero border
    np.testing.assert_array_equal(gaussian_blur(img, 1), img)


def test_module_imports_without_torch():
    code = "import sys, linestyle.gaussian; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
