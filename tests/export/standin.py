"""A small StyleGAN2-like stand-in generator for the gradient-export technique (tests only).

Modulated convolution written as input scaling + fixed convolution + demodulation scaling, ×2
bilinear upsampling, leaky ReLU, reflect padding — the operations the real generator uses.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class ModConv(nn.Module):
    def __init__(self, cin: int, cout: int, z_dim: int, k: int = 3, demod: bool = True):
        super().__init__()
        self.weight = nn.Parameter(torch.randn(cout, cin, k, k))
        self.bias = nn.Parameter(torch.randn(cout) * 0.1)
        self.affine = nn.Linear(z_dim, cin)
        nn.init.ones_(self.affine.bias)
        self.k, self.demod, self.gain = k, demod, 1 / math.sqrt(cin * k * k)

    def forward(self, x, z):
        s = self.affine(z)
        w = self.weight * self.gain
        x = x * s[:, :, None, None]
        if self.k > 1:
            x = F.pad(x, [self.k // 2] * 4, mode="reflect")
        y = F.conv2d(x, w)
        if self.demod:
            d = torch.rsqrt((w[None] ** 2 * s[:, None, :, None, None] ** 2).sum((2, 3, 4)) + 1e-8)
            y = y * d[:, :, None, None]
        return y + self.bias[None, :, None, None]


class StandInGenerator(nn.Module):
    """g (B, C, r/16, r/16), z (B, z_dim) -> drawing (B, 1, r, r) in [0, 1]."""

    def __init__(self, c: int = 16, z_dim: int = 8, widths=(16, 8, 8, 4)):
        super().__init__()
        chans = (c,) + tuple(widths)
        self.convs = nn.ModuleList(ModConv(a, b, z_dim) for a, b in zip(chans[:-1], chans[1:]))
        self.to_rgb = ModConv(chans[-1], 1, z_dim, k=1, demod=False)
        self.down = nn.Conv2d(c, c, 3, stride=2, padding=1)  # a stride-2 conv on the input side

    def forward(self, g, z):
        x = g + 0.1 * F.interpolate(self.down(g), scale_factor=2, mode="bilinear")
        for conv in self.convs:
            x = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
            x = F.leaky_relu(conv(x, z), 0.2) * math.sqrt(2)
        return torch.sigmoid(self.to_rgb(x, z))
