"""Named, frozen training configs: ``paper``, ``lite``, ``tiny`` and ``lite-vanilla``.

A config is one flat frozen dataclass holding everything that decides the networks, the losses and
the optimiser. Select one by name and override any field::

    cfg = get_config("lite", ["resolution=128", "w_percep=0.5"])      # or {"resolution": "128"}
    cfg.to_dict()                       # JSON-able; saved beside every checkpoint
    Config.from_dict(d)                 # re-creates it exactly

Unknown names, unknown fields and unparsable values raise :class:`linestyle.errors.ConfigError` with
a one-line message (the CLI prints it and exits 2).

The presets
-----------
``paper``
    The paper's model (§3, supp. §3.3): 512², GeoNet widths 32-64-256-512 to g at H/16,
    StyleNet trunk plus five more layers to z of 2048, StyleGAN2 generator started from g with
    residual blocks (variance adjustment), random noise, L1 reconstruction and all seven losses
    with equal weights. The paper's text gives lr 0.02; we keep StyleGAN2's 0.002 with Adam betas
    (0, 0.99), the value Adam with equalised learning rate is stable at (``lr=0.02`` follows the
    text).
``lite``
    CPU-trainable, 256² inference, z 512, generator widths 128-64-32-16 from C = 128 at H/16
    (≤ 35 ms in ONNX Runtime on 2 cores), geometry maps re-injected at every generator
    resolution, and an ink-aware reconstruction (class-balanced BCE + Dice on logits) because the
    paper's pixel terms prefer a blank drawing (L_recon + L_sparsity = 1 on every ink pixel
    whatever the output is). The sparsity weight is small and ramps in after ink appears; the
    adversarial term starts later; L_interp / L_stroke run every 4th step (lazy, like R1).
    StyleNet pools shallow local geometry features by the ink ("ink-pooled") and the intrinsic
    loss is taken relative to the batch's code spread ("relative"): with the paper's StyleNet and
    eq. (7) the codes stayed dominated by the geometry, then collapsed to one code, and both
    styles of the synthetic gate were drawn identically (bench/learnability.py).
``tiny``
    64², a few thousand parameters per network; for tests.
``lite-vanilla``
    The vanilla StyleGAN2 baseline of the supplementary's Fig. 6 / Table 1 at ``lite`` scale:
    constant input, an 8-layer mapping network, no geometry anywhere in the generator.
"""

from __future__ import annotations

import dataclasses
import json
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields

from linestyle.errors import ConfigError
from linestyle.gaussian import blur_pyramid_kernel_sizes

__all__ = ["Config", "get_config", "config_names", "parse_overrides", "CHOICES"]

#: allowed values of the string-valued fields
CHOICES: dict[str, tuple[str, ...]] = {
    "geonet_norm": ("group", "batch", "sync", "none"),
    "stylenet_norm": ("group", "batch", "sync", "none"),
    "generator_input": ("geometry", "const"),
    "architecture": ("skip", "resnet"),
    "noise_mode": ("random", "const", "off"),
    "geometry_skips": ("none", "concat", "spade"),
    "recon": ("l1", "bce", "focal", "dice", "bce+dice", "focal+dice"),
    "intrinsic": ("paper", "relative"),
    "stylenet_arch": ("paper", "ink-pooled"),
}

#: the VGG16 layers the perceptual, interpolation and embedding losses can tap
VGG_LAYERS = ("relu1_2", "relu2_2", "relu3_3")


@dataclass(frozen=True)
class Config:
    """Everything that decides networks, losses and optimiser. All fields overridable by name."""

    name: str = "custom"
    # ---- data --------------------------------------------------------------------------------
    resolution: int = 256  # H = W of training and inference drawings
    crop_size: int = 0  # random training crop (0: no crop, the full resolution)
    map_channels: int = 6  # ndotv, depth, dwkr, k1_pos, k1_neg, q1 (DESIGN §4)
    # ---- GeoNet E_G: H -> H/16 ---------------------------------------------------------------
    geonet_channels: tuple[int, ...] = (32, 64, 128, 128)  # one stride-2 stage each; last = C of g
    geonet_extra_convs: int = 0  # stride-1 conv layers added after each stage
    geonet_norm: str = "group"  # paper: BatchNorm with one sample per GPU; GroupNorm by default
    # ---- StyleNet E_S: drawing ⊕ maps -> z -----------------------------------------------------
    stylenet_channels: tuple[int, ...] = (32, 64, 128, 128)  # trunk like GeoNet's
    stylenet_extra_channels: tuple[int, ...] = (256, 256, 512)  # more stride-2 layers, then mean
    stylenet_norm: str = "group"
    # "paper": trunk + global mean; "ink-pooled": shallow local features pooled by the ink
    stylenet_arch: str = "ink-pooled"
    z_dim: int = 512
    # ---- Generator G ---------------------------------------------------------------------------
    generator_input: str = (
        "geometry"  # "geometry": start from g (paper); "const": vanilla StyleGAN2
    )
    mapping_layers: int = 0  # z -> w MLP depth (0: z modulates directly, as in the paper)
    widths: tuple[int, ...] = (128, 64, 32, 16)  # blocks at H/8, H/4, H/2, H (H/16 has C of g)
    architecture: str = "skip"  # "skip" (toRGB sum) or "resnet" (residual, variance-adjusted)
    noise_mode: str = "random"  # "random" training, "const" fixed buffer, "off"
    geometry_skips: str = "concat"  # maps re-injected at every generator resolution
    # issue 22: per-channel gates on the re-injected maps from the style code, 1 + tanh(A z),
    # A zero-initialised (identity at the start, so a fine-tune starts from the old model);
    # lets the code switch a line family's evidence (dwkr, k1±, q1) on or off directly
    map_gates: bool = False
    # ---- Discriminator D -----------------------------------------------------------------------
    d_channel_base: int = 4096  # channels at resolution r: min(base / r, max) (StyleGAN2 rule)
    d_channel_max: int = 64
    d_condition: bool = True  # concatenate the geometry maps to D's input
    d_mbstd_group: int = 4  # minibatch-stddev group size (0: off)
    # ---- losses (paper eqs. 5-12); weight 0 switches a term off ------------------------------
    recon: str = "bce+dice"  # "l1" is eq. (5); the others are ink-aware
    w_recon: float = 1.0
    w_percep: float = 1.0
    w_intrinsic: float = 1.0
    # "paper": mean((z_a - z_b)²) (eq. 7), which one constant code for every drawing also meets;
    # "relative": the same divided by the spread of all codes in the batch, so it is met only by
    # codes that keep the style and drop the geometry (no collapse)
    intrinsic: str = "relative"
    w_sparsity: float = 0.1
    w_interp: float = 1.0
    w_stroke: float = 1.0
    w_adv: float = 0.1
    sparsity_start: int = 300  # step where L_sparsity starts ramping in ("after ink appears")
    sparsity_ramp: int = 300  # steps of linear ramp to w_sparsity
    adv_start: int = 300  # step where the adversarial term (G and D) starts
    adv_on_interp: bool = False  # also show D the in-between drawing I'_t
    interp_interval: int = 4  # L_interp / L_stroke every N steps (lazy, like R1; saves a G pass)
    interp_detach_codes: bool = (
        True  # z_t built from detached z_1, z_2 (never pulls styles together)
    )
    r1_gamma: float = 1.0
    r1_interval: int = 16  # lazy R1 every N D steps (scaled by N, StyleGAN2)
    percep_resolution: int = 128  # VGG16 runs at this size (down-sampled by area averaging)
    percep_layers: tuple[str, ...] = VGG_LAYERS
    stroke_kernel: int = 7  # GauSm_k of eqs. (11)-(12)
    stroke_eps: float = 1e-4  # ||x||_0.5 = mean((|x| + eps)^0.5)
    # ---- style separation (issue 22): all off by default --------------------------------------
    # (a) cross-frame triplet on G's output: G(g_a; z of x from frame b) nearer I_{a,x} than I_{a,y}
    #     by a margin of triplet_margin * d(I_{a,x}, I_{a,y}) (blur-pyramid L1, triplet_kernels)
    w_triplet: float = 0.0
    triplet_margin: float = 0.5
    triplet_kernels: tuple[int, ...] = (1, 5, 9)
    # (c) ink pixels of each line family weighted so every family present counts equally
    family_balance: bool = False
    # (d) StyleNet separates styles: the code of x at another frame must be nearer the code of x
    #     at this frame than the code of y at this frame, by code_margin * the batch's code spread
    w_code_triplet: float = 0.0
    # (d') a linear head on StyleNet's code predicts each family's level (0-3, or off): cross-entropy
    w_family: float = 0.0
    code_margin: float = 0.25
    family_weight_max: float = 8.0
    # (e) probability that a training pair uses a style composed from the NPR layers (contours plus
    #     any subset of suggestive / ridges+valleys / apparent at any level; needs --keep-layers
    #     data), with y a hard negative: x with one family switched on or off
    composed_labels: float = 0.0
    focal_gamma: float = 2.0
    bce_pos_weight_max: float = 50.0  # cap of the class-balancing ink weight
    pyramid_kernels: tuple[int, ...] = ()  # embedding blur pyramid; () -> scaled supp. eq. (1)
    # ---- optimiser -----------------------------------------------------------------------------
    lr: float = 0.002
    betas: tuple[float, ...] = (0.0, 0.99)
    batch_size: int = 4

    def __post_init__(self) -> None:
        if not self.pyramid_kernels:
            object.__setattr__(self, "pyramid_kernels", blur_pyramid_kernel_sizes(self.resolution))
        self.validate()

    # ---- checks ------------------------------------------------------------------------------
    def validate(self) -> None:
        """Raise :class:`ConfigError` for values no network or loss can use."""
        for key, allowed in CHOICES.items():
            value = getattr(self, key)
            if value not in allowed:
                raise ConfigError(
                    f"config {self.name!r}: {key}={value!r} is not one of {', '.join(allowed)}"
                )
        if self.resolution < 16 or self.resolution & (self.resolution - 1):
            raise ConfigError(
                f"config {self.name!r}: resolution={self.resolution} must be a power of two >= 16"
            )
        if len(self.geonet_channels) != 4:
            raise ConfigError(
                f"config {self.name!r}: geonet_channels needs 4 widths (H/2, H/4, H/8, H/16), "
                f"got {len(self.geonet_channels)}"
            )
        if len(self.widths) != 4:
            raise ConfigError(
                f"config {self.name!r}: widths needs 4 widths (H/8, H/4, H/2, H), "
                f"got {len(self.widths)}"
            )
        if len(self.stylenet_channels) != 4:
            raise ConfigError(f"config {self.name!r}: stylenet_channels needs 4 widths")
        bad = [layer for layer in self.percep_layers if layer not in VGG_LAYERS]
        if bad:
            raise ConfigError(
                f"config {self.name!r}: percep_layers {bad} not in {', '.join(VGG_LAYERS)}"
            )
        if self.stroke_kernel < 1 or self.stroke_kernel % 2 == 0:
            raise ConfigError(
                f"config {self.name!r}: stroke_kernel must be odd, got {self.stroke_kernel}"
            )
        if any(k < 1 or k % 2 == 0 for k in self.pyramid_kernels):
            raise ConfigError(f"config {self.name!r}: pyramid_kernels must be odd sizes")
        if min(self.z_dim, self.batch_size, self.r1_interval, self.interp_interval) < 1:
            raise ConfigError(
                f"config {self.name!r}: z_dim, batch_size, r1_interval, interp_interval must be >= 1"
            )
        if len(self.betas) != 2:
            raise ConfigError(f"config {self.name!r}: betas needs two values, got {self.betas}")

    # ---- derived -----------------------------------------------------------------------------
    @property
    def g_channels(self) -> int:
        """Channels of the geometry feature g (GeoNet's last width, the generator's first)."""
        return self.geonet_channels[-1]

    @property
    def g_resolution(self) -> int:
        """Spatial size of g: H/16."""
        return self.resolution // 16

    @property
    def uses_geometry(self) -> bool:
        """Whether the generator consumes GeoNet's g (False for the vanilla baseline)."""
        return self.generator_input == "geometry"

    @property
    def generator_needs_maps(self) -> bool:
        """Whether ``Generator.forward`` needs the full-resolution maps (geometry skips)."""
        return self.geometry_skips != "none"

    def d_channels(self, resolution: int) -> int:
        return int(min(max(self.d_channel_base // resolution, 1), self.d_channel_max))

    # ---- (de)serialisation ---------------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-able dict of every field (tuples as lists)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: Mapping) -> Config:
        """Re-create a config saved with :meth:`to_dict` (unknown keys raise ConfigError)."""
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ConfigError(
                f"saved config has unknown field(s) {', '.join(unknown)}; "
                "was it written by a newer linestyle?"
            )
        kwargs = {}
        for key, value in data.items():
            kwargs[key] = tuple(value) if isinstance(value, list) else value
        return cls(**kwargs)

    def replace(self, **changes) -> Config:
        """A copy with fields changed (the embedding pyramid follows a changed resolution)."""
        if "resolution" in changes and "pyramid_kernels" not in changes:
            changes["pyramid_kernels"] = ()
        return dataclasses.replace(self, **changes)


_PRESETS: dict[str, dict] = {
    "paper": dict(
        resolution=512,
        geonet_channels=(32, 64, 256, 512),
        stylenet_channels=(32, 64, 256, 512),
        stylenet_extra_channels=(512, 1024, 1024, 2048, 2048),
        stylenet_arch="paper",
        intrinsic="paper",
        z_dim=2048,
        widths=(512, 256, 128, 64),
        architecture="resnet",
        noise_mode="random",
        geometry_skips="none",
        d_channel_base=32768,
        d_channel_max=512,
        d_condition=False,
        adv_on_interp=True,
        interp_interval=1,
        recon="l1",
        w_recon=1.0,
        w_percep=1.0,
        w_intrinsic=1.0,
        w_sparsity=1.0,
        w_interp=1.0,
        w_stroke=1.0,
        w_adv=1.0,
        sparsity_start=0,
        sparsity_ramp=0,
        adv_start=0,
        r1_gamma=10.0,
        batch_size=4,
    ),
    "lite": dict(),
    "tiny": dict(
        resolution=64,
        geonet_channels=(8, 16, 32, 32),
        stylenet_channels=(8, 16, 32, 32),
        stylenet_extra_channels=(32, 32),
        z_dim=32,
        widths=(32, 16, 16, 8),
        d_channel_base=512,
        d_channel_max=32,
        percep_resolution=32,
        batch_size=2,
        sparsity_start=10,
        sparsity_ramp=10,
        adv_start=10,
    ),
    "lite-vanilla": dict(
        generator_input="const",
        mapping_layers=8,
        geometry_skips="none",
        d_condition=False,
    ),
}


def config_names() -> list[str]:
    """Names accepted by :func:`get_config`."""
    return list(_PRESETS)


def _field_types() -> dict[str, typing.Any]:
    hints = typing.get_type_hints(Config)
    return {f.name: hints[f.name] for f in fields(Config)}


def _parse_value(key: str, text: str, kind: typing.Any, where: str):
    origin = typing.get_origin(kind)
    try:
        if kind is bool:
            low = text.strip().lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError(text)
        if kind is int:
            return int(text)
        if kind is float:
            return float(text)
        if kind is str:
            return text
        if origin is tuple:
            (item,) = {a for a in typing.get_args(kind) if a is not Ellipsis}
            parts = [p for p in text.replace(" ", "").strip("()[]").split(",") if p]
            return tuple(_parse_value(key, p, item, where) for p in parts)
    except ValueError:
        pass
    name = getattr(kind, "__name__", str(kind))
    raise ConfigError(f"{where}: cannot read {key}={text!r} as {name}; e.g. {key}=<{name}>")


def parse_overrides(
    overrides: Mapping[str, object] | Iterable[str] | None, where: str = "config"
) -> dict[str, object]:
    """Typed field values from ``["field=value", ...]`` or ``{"field": "value"}``.

    Values that are already of the field's type (from Python code) pass through.
    """
    if not overrides:
        return {}
    if isinstance(overrides, Mapping):
        items = list(overrides.items())
    else:
        items = []
        for text in overrides:
            if "=" not in text:
                raise ConfigError(f"{where}: override {text!r} is not field=value; e.g. lr=0.001")
            k, v = text.split("=", 1)
            items.append((k.strip(), v.strip()))
    types = _field_types()
    out: dict[str, object] = {}
    for key, value in items:
        if key not in types:
            raise ConfigError(
                f"{where}: unknown field {key!r}; fields are those of "
                "linestyle_training.configs.Config (e.g. resolution, z_dim, lr, w_recon)"
            )
        kind = types[key]
        if isinstance(value, str) and kind is not str:
            value = _parse_value(key, value, kind, where)
        elif isinstance(value, list):
            value = tuple(value)
        out[key] = value
    return out


def get_config(name: str, overrides: Mapping[str, object] | Iterable[str] | None = None) -> Config:
    """The named preset with overrides applied.

    Parameters
    ----------
    name : one of :func:`config_names` (``paper``, ``lite``, ``tiny``, ``lite-vanilla``).
    overrides : ``{"field": "value"}`` or ``["field=value", ...]``; values are strings parsed by
        the field's type (tuples as ``32,64,128``) or already-typed Python values.

    Raises
    ------
    ConfigError : unknown config name, unknown field, unparsable or invalid value.
    """
    if name not in _PRESETS:
        raise ConfigError(f"unknown config {name!r}; choose one of {', '.join(config_names())}")
    values = dict(_PRESETS[name])
    values["name"] = name
    changes = parse_overrides(overrides, where=f"config {name!r}")
    if "resolution" in changes and "pyramid_kernels" not in changes:
        values.pop("pyramid_kernels", None)
    values.update(changes)
    try:
        return Config(**values)
    except TypeError as exc:  # pragma: no cover - fields are checked above
        raise ConfigError(f"config {name!r}: {exc}") from None
