"""GeoNet E_G, StyleNet E_S, the StyleGAN2 generator G started from geometry, the discriminator D.

Paper §3.1 and supplementary §3.3 (Wang, Wang, Dorsey)::

    g   = E_G(M_a)                  (1)  maps (B, 6, H, W) -> g (B, C, H/16, W/16)
    z   = E_S(I_a, M_a)             (2)  drawing (B, 1, H, W) ⊕ maps -> z (B, z_dim), normalised
    I'a = G(g; z)                   (4)  -> drawing (B, 1, H, W) in [0, 1], ink = 1

The generator follows StyleGAN2 (Karras et al. 2020): per-layer affine maps from z to styles,
modulated + demodulated 3x3 convolutions with equalised learning rate, bilinear up-sampling, noise
injection, leaky ReLU, "skip" (toRGB sum) or "resnet" (variance-adjusted residual) blocks. It starts
from g instead of a learned constant. Beyond the paper, ``geometry_skips`` re-injects the geometry
maps (average-pooled) at every generator resolution, by concatenation or SPADE-style modulation:
strokes are local functions of geometry, and placing one-pixel lines from an H/16 bottleneck alone
is slow to learn.

Modulation is written to export with constant weights: :func:`modulated_conv2d` scales the input
activations by the style, convolves with the fixed weight and scales the output by the demodulation
factor (StyleGAN2's non-fused path). :func:`modulated_conv2d_grouped` is the per-sample-weight
grouped-convolution reference; a test holds the two equal.

Generator inputs by config (the export issue builds on this)::

    Generator.forward(g, z, maps=None, noise_mode=None, return_logits=False)
      g    : (B, C, H/16, W/16)   None when config.generator_input == "const" (vanilla baseline)
      z    : (B, z_dim)           normalised inside (idempotent on StyleNet codes), so interpolated
                                  or optimised codes land on the same sphere
      maps : (B, 6, H, W)         required when config.geometry_skips != "none"
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn

from .configs import Config

__all__ = [
    "normalize_2nd_moment",
    "modulated_conv2d",
    "modulated_conv2d_grouped",
    "FullyConnectedLayer",
    "Conv2dLayer",
    "MappingNetwork",
    "SynthesisLayer",
    "ToImageLayer",
    "SynthesisBlock",
    "GeoNet",
    "StyleNet",
    "Generator",
    "Discriminator",
    "Networks",
    "build_networks",
    "count_parameters",
    "count_macs",
]

_LRELU_GAIN = math.sqrt(2.0)


def normalize_2nd_moment(x: torch.Tensor, dim: int = 1, eps: float = 1e-8) -> torch.Tensor:
    """``x / sqrt(mean(x²))`` along ``dim`` (StyleGAN's mapping-input normalisation)."""
    return x * (x.square().mean(dim=dim, keepdim=True) + eps).rsqrt()


def _lrelu(x: torch.Tensor) -> torch.Tensor:
    return F.leaky_relu(x, 0.2) * _LRELU_GAIN


# ---------------------------------------------------------------------------------------------
# modulated convolution
# ---------------------------------------------------------------------------------------------


def modulated_conv2d(
    x: torch.Tensor,  # (B, I, H, W) input activations
    weight: torch.Tensor,  # (O, I, k, k) shared weight (already scaled by the equalised-LR gain)
    styles: torch.Tensor,  # (B, I) per-sample modulation
    demodulate: bool = True,
    padding: int = 0,
    eps: float = 1e-8,
) -> torch.Tensor:
    """StyleGAN2 modulated convolution, export-friendly form.

    ``conv(x * s, w) * d`` with ``d[b, o] = rsqrt(sum_i,k (w[o, i, k] s[b, i])² + eps)`` equals the
    convolution with per-sample weights ``w' = w s / ||w s||`` (:func:`modulated_conv2d_grouped`)
    but needs only one fixed-weight ``Conv`` and two broadcast multiplications.
    """
    x = x * styles[:, :, None, None]
    x = F.conv2d(x, weight, padding=padding)
    if demodulate:
        dcoefs = (styles.square() @ weight.square().sum(dim=(2, 3)).t() + eps).rsqrt()  # (B, O)
        x = x * dcoefs[:, :, None, None]
    return x


def modulated_conv2d_grouped(
    x: torch.Tensor,
    weight: torch.Tensor,
    styles: torch.Tensor,
    demodulate: bool = True,
    padding: int = 0,
    eps: float = 1e-8,
) -> torch.Tensor:
    """Reference: per-sample modulated (and demodulated) weights in a grouped convolution."""
    b, i, h, w_ = x.shape
    o = weight.shape[0]
    wts = weight[None] * styles[:, None, :, None, None]  # (B, O, I, k, k)
    if demodulate:
        wts = wts * (wts.square().sum(dim=(2, 3, 4)) + eps).rsqrt()[:, :, None, None, None]
    y = F.conv2d(
        x.reshape(1, b * i, h, w_),
        wts.reshape(b * o, i, *weight.shape[2:]),
        padding=padding,
        groups=b,
    )
    return y.reshape(b, o, *y.shape[2:])


# ---------------------------------------------------------------------------------------------
# equalised-learning-rate layers
# ---------------------------------------------------------------------------------------------


class FullyConnectedLayer(nn.Module):
    """Linear layer, equalised learning rate: weight ~ N(0, 1) scaled by lr_mul / sqrt(fan_in)."""

    def __init__(
        self,
        in_features: int,
        out_features: int,
        bias: bool = True,
        bias_init: float = 0.0,
        lr_multiplier: float = 1.0,
        activation: str = "linear",  # "linear" or "lrelu"
    ):
        super().__init__()
        self.in_features, self.out_features = in_features, out_features
        self.activation = activation
        self.weight = nn.Parameter(torch.randn(out_features, in_features) / lr_multiplier)
        self.bias = nn.Parameter(torch.full([out_features], float(bias_init))) if bias else None
        self.weight_gain = lr_multiplier / math.sqrt(in_features)
        self.bias_gain = lr_multiplier

    def effective_weight(self) -> torch.Tensor:
        return self.weight * self.weight_gain

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b = self.bias * self.bias_gain if self.bias is not None else None
        x = F.linear(x, self.effective_weight(), b)
        return _lrelu(x) if self.activation == "lrelu" else x

    def extra_repr(self) -> str:
        return f"in={self.in_features}, out={self.out_features}, activation={self.activation}"


class Conv2dLayer(nn.Module):
    """Conv with equalised learning rate; ``down=True`` average-pools 2x2 before convolving."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: int,
        bias: bool = True,
        activation: str = "linear",
        down: bool = False,
    ):
        super().__init__()
        self.activation, self.down, self.padding = activation, down, kernel_size // 2
        self.weight = nn.Parameter(torch.randn(out_channels, in_channels, kernel_size, kernel_size))
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        self.weight_gain = 1.0 / math.sqrt(in_channels * kernel_size * kernel_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.down:
            x = F.avg_pool2d(x, 2)
        x = F.conv2d(x, self.weight * self.weight_gain, self.bias, padding=self.padding)
        return _lrelu(x) if self.activation == "lrelu" else x


class MappingNetwork(nn.Module):
    """z -> w MLP of the vanilla StyleGAN2 baseline (lr multiplier 0.01, as StyleGAN2)."""

    def __init__(self, z_dim: int, w_dim: int, num_layers: int = 8, lr_multiplier: float = 0.01):
        super().__init__()
        dims = [z_dim] + [w_dim] * num_layers
        self.layers = nn.ModuleList(
            FullyConnectedLayer(a, b, activation="lrelu", lr_multiplier=lr_multiplier)
            for a, b in zip(dims[:-1], dims[1:])
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        x = normalize_2nd_moment(z)
        for layer in self.layers:
            x = layer(x)
        return x


# ---------------------------------------------------------------------------------------------
# generator
# ---------------------------------------------------------------------------------------------

NOISE_MODES = ("random", "const", "off")


class SynthesisLayer(nn.Module):
    """Modulated 3x3 conv (+ optional 2x bilinear up-sampling), noise, bias, leaky ReLU."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        w_dim: int,
        resolution: int,
        up: bool = False,
        noise_mode: str = "random",
        kernel_size: int = 3,
    ):
        super().__init__()
        self.in_channels, self.out_channels = in_channels, out_channels
        self.resolution, self.up, self.noise_mode = resolution, up, noise_mode
        self.padding = kernel_size // 2
        self.affine = FullyConnectedLayer(w_dim, in_channels, bias_init=1.0)
        self.weight = nn.Parameter(torch.randn(out_channels, in_channels, kernel_size, kernel_size))
        self.weight_gain = 1.0 / math.sqrt(in_channels * kernel_size * kernel_size)
        self.bias = nn.Parameter(torch.zeros(out_channels))
        self.noise_strength = nn.Parameter(torch.zeros([]))
        self.register_buffer("noise_const", torch.randn(resolution, resolution))

    def forward(
        self, x: torch.Tensor, w: torch.Tensor, noise_mode: str | None = None
    ) -> torch.Tensor:
        mode = noise_mode or self.noise_mode
        if self.up:
            x = F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
        styles = self.affine(w)
        x = modulated_conv2d(x, self.weight * self.weight_gain, styles, padding=self.padding)
        if mode == "random":
            noise = torch.randn(
                x.shape[0], 1, x.shape[2], x.shape[3], device=x.device, dtype=x.dtype
            )
            x = x + noise * self.noise_strength
        elif mode == "const":
            h, w_ = x.shape[2], x.shape[3]
            if h > self.noise_const.shape[0] or w_ > self.noise_const.shape[1]:
                raise ValueError(
                    f"const noise buffer is {tuple(self.noise_const.shape)}, input is {h}x{w_}"
                )
            x = x + self.noise_const[:h, :w_] * self.noise_strength
        elif mode != "off":
            raise ValueError(f"noise_mode must be one of {NOISE_MODES}, got {mode!r}")
        return _lrelu(x + self.bias[None, :, None, None])

    def extra_repr(self) -> str:
        return (
            f"in={self.in_channels}, out={self.out_channels}, resolution={self.resolution}, "
            f"up={self.up}, noise_mode={self.noise_mode}"
        )


class ToImageLayer(nn.Module):
    """StyleGAN2's toRGB with one output channel: modulated 1x1 conv, no demodulation -> logits."""

    def __init__(self, in_channels: int, w_dim: int, out_channels: int = 1):
        super().__init__()
        self.affine = FullyConnectedLayer(w_dim, in_channels, bias_init=1.0)
        self.weight = nn.Parameter(torch.randn(out_channels, in_channels, 1, 1))
        self.bias = nn.Parameter(torch.zeros(out_channels))
        self.weight_gain = 1.0 / math.sqrt(in_channels)

    def forward(self, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        styles = self.affine(w) * self.weight_gain
        x = modulated_conv2d(x, self.weight, styles, demodulate=False)
        return x + self.bias[None, :, None, None]


class SpadeModulation(nn.Module):
    """SPADE-style injection: ``x * (1 + gamma(maps)) + beta(maps)``, small convs on the maps."""

    def __init__(self, channels: int, map_channels: int, hidden: int = 32):
        super().__init__()
        self.shared = Conv2dLayer(map_channels, hidden, 3, activation="lrelu")
        self.gamma = Conv2dLayer(hidden, channels, 3)
        self.beta = Conv2dLayer(hidden, channels, 3)

    def forward(self, x: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
        h = self.shared(maps)
        return x * (1.0 + self.gamma(h)) + self.beta(h)


class SynthesisBlock(nn.Module):
    """One generator resolution: [up-sampling conv0], geometry skip, conv1, [toImage], [resid.]."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        w_dim: int,
        resolution: int,
        is_first: bool,
        is_last: bool,
        architecture: str = "skip",
        noise_mode: str = "random",
        geometry_skips: str = "none",
        map_channels: int = 6,
        const_input: bool = False,
    ):
        super().__init__()
        self.resolution, self.is_first, self.is_last = resolution, is_first, is_last
        self.architecture, self.geometry_skips = architecture, geometry_skips
        self.const = (
            nn.Parameter(torch.randn(in_channels, resolution, resolution)) if const_input else None
        )
        self.conv0 = (
            None
            if is_first
            else SynthesisLayer(in_channels, out_channels, w_dim, resolution, True, noise_mode)
        )
        c = in_channels if is_first else out_channels
        extra = map_channels if geometry_skips == "concat" else 0
        self.spade = SpadeModulation(c, map_channels) if geometry_skips == "spade" else None
        self.conv1 = SynthesisLayer(c + extra, out_channels, w_dim, resolution, False, noise_mode)
        self.to_image = (
            ToImageLayer(out_channels, w_dim) if (is_last or architecture == "skip") else None
        )
        self.skip = (
            Conv2dLayer(in_channels, out_channels, 1, bias=False)
            if architecture == "resnet" and not is_first
            else None
        )

    def forward(
        self,
        x: torch.Tensor | None,
        img: torch.Tensor | None,
        w: torch.Tensor,
        maps: torch.Tensor | None,
        noise_mode: str | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        if self.const is not None:
            x = self.const[None].repeat(w.shape[0], 1, 1, 1)
        x_in = x
        if self.conv0 is not None:
            x = self.conv0(x, w, noise_mode)
        if self.geometry_skips == "concat":
            x = torch.cat([x, maps], dim=1)
        elif self.spade is not None:
            x = self.spade(x, maps)
        x = self.conv1(x, w, noise_mode)
        if self.skip is not None:  # residual block with variance adjustment (StyleGAN2 "resnet")
            y = self.skip(
                F.interpolate(x_in, scale_factor=2.0, mode="bilinear", align_corners=False)
            )
            x = (y + x) * math.sqrt(0.5)
        if img is not None:
            img = F.interpolate(img, scale_factor=2.0, mode="bilinear", align_corners=False)
        if self.to_image is not None:
            y = self.to_image(x, w)
            img = y if img is None else img + y
        return x, img


class Generator(nn.Module):
    """StyleGAN2 synthesis network from g (H/16) to a one-channel drawing at H (see module doc)."""

    def __init__(self, config: Config):
        super().__init__()
        self.config = config
        self.z_dim = config.z_dim
        self.resolution = config.resolution
        self.const_input = config.generator_input == "const"
        self.geometry_skips = config.geometry_skips
        self.mapping = (
            MappingNetwork(config.z_dim, config.z_dim, config.mapping_layers)
            if config.mapping_layers > 0
            else None
        )
        r0 = config.g_resolution
        chans = [config.g_channels, *config.widths]
        blocks = []
        for i in range(5):
            blocks.append(
                SynthesisBlock(
                    in_channels=chans[i - 1] if i > 0 else chans[0],
                    out_channels=chans[i],
                    w_dim=config.z_dim,
                    resolution=r0 * 2**i,
                    is_first=i == 0,
                    is_last=i == 4,
                    architecture=config.architecture,
                    noise_mode=config.noise_mode,
                    geometry_skips=config.geometry_skips,
                    map_channels=config.map_channels,
                    const_input=self.const_input and i == 0,
                )
            )
        self.blocks = nn.ModuleList(blocks)
        self.map_gate = None
        if getattr(config, "map_gates", False) and config.geometry_skips != "none":
            self.map_gate = FullyConnectedLayer(config.z_dim, config.map_channels)
            with torch.no_grad():
                self.map_gate.weight.zero_()  # gates = 1: the generator without them

    def set_noise_mode(self, mode: str) -> None:
        """Set the default noise mode of every layer ("random", "const", "off")."""
        if mode not in NOISE_MODES:
            raise ValueError(f"noise_mode must be one of {NOISE_MODES}, got {mode!r}")
        for m in self.modules():
            if isinstance(m, SynthesisLayer):
                m.noise_mode = mode

    def forward(
        self,
        g: torch.Tensor | None,
        z: torch.Tensor,
        maps: torch.Tensor | None = None,
        noise_mode: str | None = None,
        return_logits: bool = False,
    ) -> torch.Tensor:
        w = self.mapping(z) if self.mapping is not None else normalize_2nd_moment(z)
        pyramid: list[torch.Tensor | None] = [None] * 5
        if self.geometry_skips != "none":
            if maps is None:
                raise ValueError("this generator re-injects geometry maps: pass maps (B, 6, H, W)")
            level = maps
            pyramid[4] = level
            for i in range(3, -1, -1):
                level = F.avg_pool2d(level, 2)
                pyramid[i] = level
            if self.map_gate is not None:
                # per-channel gates commute with the average pooling; applied after it, the
                # code's gradient does not pass through the pooling (no avg_pool2d_backward in
                # the exported embed_grad graph)
                gate = (1.0 + torch.tanh(self.map_gate(w)))[:, :, None, None]
                pyramid = [level * gate for level in pyramid]
        if not self.const_input and g is None:
            raise ValueError("this generator starts from geometry: pass g = GeoNet(maps)")
        x, img = (None if self.const_input else g), None
        for block, m in zip(self.blocks, pyramid):
            x, img = block(x, img, w, m, noise_mode)
        return img if return_logits else torch.sigmoid(img)


# ---------------------------------------------------------------------------------------------
# encoders
# ---------------------------------------------------------------------------------------------


def _norm_layer(kind: str, channels: int) -> nn.Module:
    if kind == "group":
        groups = math.gcd(channels, max(1, min(32, channels // 4)))
        return nn.GroupNorm(groups, channels)
    if kind in ("batch", "sync"):
        # "sync": a BatchNorm2d that the DDP training loop converts with
        # nn.SyncBatchNorm.convert_sync_batchnorm once the process group exists.
        return nn.BatchNorm2d(channels)
    if kind == "none":
        return nn.Identity()
    raise ValueError(f"unknown norm {kind!r}")


class _ConvPReLUNorm(nn.Sequential):
    """conv -> PReLU -> normalisation (supp. §3.3: "convolutional layers followed by PReLU ... and
    batch normalization")."""

    def __init__(self, cin: int, cout: int, stride: int, norm: str):
        super().__init__(
            nn.Conv2d(cin, cout, 3, stride=stride, padding=1),
            nn.PReLU(cout),
            _norm_layer(norm, cout),
        )


def _trunk(cin: int, widths, extra_convs: int, norm: str) -> nn.Sequential:
    layers: list[nn.Module] = []
    for cout in widths:
        layers.append(_ConvPReLUNorm(cin, cout, 2, norm))
        for _ in range(extra_convs):
            layers.append(_ConvPReLUNorm(cout, cout, 1, norm))
        cin = cout
    return nn.Sequential(*layers)


class GeoNet(nn.Module):
    """E_G: geometry maps (B, 6, H, W) -> g (B, C, H/16, W/16); four stride-2 stages (eq. 1)."""

    def __init__(self, config: Config):
        super().__init__()
        self.trunk = _trunk(
            config.map_channels,
            config.geonet_channels,
            config.geonet_extra_convs,
            config.geonet_norm,
        )

    def forward(self, maps: torch.Tensor) -> torch.Tensor:
        return self.trunk(maps)


#: line families a composed style switches (suggestive contours, ridges+valleys, apparent ridges)
FAMILIES = ("sc", "rv", "ar")
#: classes of the family head: levels 0-3, and 4 = the family is off
FAMILY_LEVELS = 5


class StyleNet(nn.Module):
    """E_S: drawing (B, 1, H, W) ⊕ maps (B, 6, H, W) -> z (B, z_dim), 2nd-moment normalised (eq. 2).

    ``stylenet_arch = "paper"``: a GeoNet-like trunk, then ``len(stylenet_extra_channels)`` more
    stride-2 layers (five in the paper), a global mean and a linear layer.

    ``stylenet_arch = "ink-pooled"`` (lite): an NPR style is a function of *which local geometry
    gets ink*, and a deep trunk's global mean is dominated by the geometry itself (measured: codes
    of two styles on one frame were 10x closer than codes of one style on two frames, and stayed
    so in training). So the input also holds ``drawing * maps`` (the geometry under the strokes),
    a shallow conv stack (to H/4, receptive field 17 px) describes the local geometry, and its
    features are pooled twice - weighted by the ink and over the whole frame - before an MLP.

    The normalisation makes ``mean(z²) = 1``, so the intrinsic loss cannot be met by shrinking z.
    """

    def __init__(self, config: Config):
        super().__init__()
        self.arch = config.stylenet_arch
        m = config.map_channels
        if self.arch == "paper":
            widths = tuple(config.stylenet_channels) + tuple(config.stylenet_extra_channels)
            self.trunk = _trunk(1 + m, widths, 0, config.stylenet_norm)
            self.to_code = nn.Linear(widths[-1], config.z_dim)
        else:
            c0, c1 = config.stylenet_channels[0], config.stylenet_channels[1]
            self.local = nn.Sequential(
                nn.Conv2d(1 + 2 * m, c0, 3, stride=2, padding=1),
                nn.PReLU(c0),
                nn.Conv2d(c0, c0, 3, padding=1),
                nn.PReLU(c0),
                nn.Conv2d(c0, c1, 3, stride=2, padding=1),
                nn.PReLU(c1),
                nn.Conv2d(c1, c1, 3, padding=1),
                nn.PReLU(c1),
            )
            hidden = config.stylenet_extra_channels[-1]
            self.to_code = nn.Sequential(
                nn.Linear(2 * c1, hidden), nn.LeakyReLU(0.2), nn.Linear(hidden, config.z_dim)
            )
        # issue 22 (d): a linear probe of the code for each line family's level (training only;
        # not part of the exported graph): it makes the families linearly readable from z
        self.family_head = (
            nn.Linear(config.z_dim, FAMILY_LEVELS * len(FAMILIES))
            if getattr(config, "w_family", 0.0) > 0
            else None
        )

    def forward(self, drawing: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
        if self.arch == "paper":
            h = self.trunk(torch.cat([drawing, maps], dim=1)).mean(dim=(2, 3))
        else:
            local = self.local(torch.cat([drawing, maps, drawing * maps], dim=1))
            ink = F.avg_pool2d(drawing, 4)
            weight = ink / (ink.sum(dim=(2, 3), keepdim=True) + 1e-6)
            h = torch.cat([(local * weight).sum(dim=(2, 3)), local.mean(dim=(2, 3))], dim=1)
        return normalize_2nd_moment(self.to_code(h))


# ---------------------------------------------------------------------------------------------
# discriminator
# ---------------------------------------------------------------------------------------------


class DiscriminatorBlock(nn.Module):
    """StyleGAN2 residual D block: conv, down-sampling conv, 1x1 down-sampling skip, x sqrt(1/2)."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__()
        self.conv0 = Conv2dLayer(in_channels, in_channels, 3, activation="lrelu")
        self.conv1 = Conv2dLayer(in_channels, out_channels, 3, activation="lrelu", down=True)
        self.skip = Conv2dLayer(in_channels, out_channels, 1, bias=False, down=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.skip(x)
        x = self.conv1(self.conv0(x))
        return (y + x) * math.sqrt(0.5)


class MinibatchStdLayer(nn.Module):
    def __init__(self, group_size: int):
        super().__init__()
        self.group_size = group_size

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        g = min(self.group_size, b)
        while b % g:
            g -= 1
        y = x.reshape(g, -1, c, h, w)
        y = (y - y.mean(dim=0)).square().mean(dim=0).add(1e-8).sqrt()  # (B/g, C, H, W)
        y = y.mean(dim=(1, 2, 3)).reshape(-1, 1, 1, 1).repeat(g, 1, h, w)
        return torch.cat([x, y], dim=1)


class Discriminator(nn.Module):
    """StyleGAN2 residual discriminator on drawings, optionally conditioned on the maps.

    ``forward(drawing (B, 1, H, W), maps (B, 6, H, W) | None) -> logits (B,)``. Channels at
    resolution r are ``min(d_channel_base / r, d_channel_max)``; keep them small on CPU (the D pass
    and the adversarial term were 40-58 % of a measured 256² step).
    """

    def __init__(self, config: Config):
        super().__init__()
        self.condition = config.d_condition
        res = config.resolution
        cin = 1 + (config.map_channels if self.condition else 0)
        self.from_image = Conv2dLayer(cin, config.d_channels(res), 1, activation="lrelu")
        blocks = []
        r = res
        while r > 4:
            blocks.append(DiscriminatorBlock(config.d_channels(r), config.d_channels(r // 2)))
            r //= 2
        self.blocks = nn.Sequential(*blocks)
        c4 = config.d_channels(4)
        self.mbstd = MinibatchStdLayer(config.d_mbstd_group) if config.d_mbstd_group > 0 else None
        self.conv = Conv2dLayer(c4 + (1 if self.mbstd else 0), c4, 3, activation="lrelu")
        self.fc = FullyConnectedLayer(c4 * 16, c4, activation="lrelu")
        self.out = FullyConnectedLayer(c4, 1)

    def forward(self, drawing: torch.Tensor, maps: torch.Tensor | None = None) -> torch.Tensor:
        x = drawing * 2.0 - 1.0
        if self.condition:
            if maps is None:
                raise ValueError("this discriminator is conditioned on the maps: pass maps")
            x = torch.cat([x, maps], dim=1)
        x = self.blocks(self.from_image(x))
        if x.shape[-1] != 4:  # crops: pool whatever is left to the 4x4 epilogue
            x = F.adaptive_avg_pool2d(x, 4)
        if self.mbstd is not None:
            x = self.mbstd(x)
        x = self.fc(self.conv(x).flatten(1))
        return self.out(x).squeeze(1)


# ---------------------------------------------------------------------------------------------
# all four
# ---------------------------------------------------------------------------------------------


class Networks(nn.Module):
    """The four networks of one config. ``generator_parameters()`` feed G's optimiser (E_G, E_S, G),
    ``discriminator.parameters()`` D's. ``geonet`` is None for the vanilla baseline."""

    def __init__(self, config: Config):
        super().__init__()
        self.config = config
        self.geonet = GeoNet(config) if config.uses_geometry else None
        self.stylenet = StyleNet(config)
        self.generator = Generator(config)
        self.discriminator = Discriminator(config)

    def generator_parameters(self) -> list[nn.Parameter]:
        mods = [m for m in (self.geonet, self.stylenet, self.generator) if m is not None]
        return [p for m in mods for p in m.parameters()]

    def geometry(self, maps: torch.Tensor) -> torch.Tensor | None:
        """g = E_G(maps), or None for the vanilla baseline."""
        return self.geonet(maps) if self.geonet is not None else None

    def generate(
        self,
        g: torch.Tensor | None,
        z: torch.Tensor,
        maps: torch.Tensor,
        noise_mode: str | None = None,
        return_logits: bool = False,
    ) -> torch.Tensor:
        """G(g; z), passing the maps when the config re-injects them."""
        return self.generator(
            g, z, maps if self.config.generator_needs_maps else None, noise_mode, return_logits
        )


def build_networks(config: Config, seed: int | None = None) -> Networks:
    """GeoNet, StyleNet, Generator and Discriminator of ``config`` (deterministic with ``seed``)."""
    if seed is not None:
        state = torch.random.get_rng_state()
        torch.manual_seed(seed)
        try:
            return Networks(config)
        finally:
            torch.random.set_rng_state(state)
    return Networks(config)


# ---------------------------------------------------------------------------------------------
# accounting
# ---------------------------------------------------------------------------------------------


def count_parameters(module: nn.Module | None) -> int:
    """Trainable parameter count (0 for None)."""
    return 0 if module is None else sum(p.numel() for p in module.parameters() if p.requires_grad)


def count_macs(fn: Callable[[], object]) -> int:
    """Multiply-accumulates of running ``fn()`` once (convolutions and matmuls, via torch's
    FLOP counter; element-wise work is not counted). Divide by the batch size for per-frame MACs."""
    from torch.utils.flop_counter import FlopCounterMode

    with torch.no_grad(), FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops() // 2)
