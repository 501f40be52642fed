"""VGG16 feature extractor for the perceptual and interpolation losses (paper eqs. 6, 9-10).

Defined here (no torchvision) up to ``relu3_3``: the losses need several passes per step, and VGG16
at 256² is ~18 GMAC per image; at the configs' ``percep_resolution`` (128²) up to relu3_3 it is ~3.
Layer indices match torchvision's ``vgg16().features``, so its ImageNet state dict
(``vgg16-397923af.pth``, keys ``features.N.weight``) loads unchanged.

Weights
-------
ImageNet weights come from a local file: the ``weights`` argument (the CLIs' ``--vgg-weights``) or
the environment variable ``LINESTYLE_VGG_WEIGHTS``. Nothing is downloaded. Without a file the
documented fallback is a **fixed random-weight VGG16**: Kaiming-normal (fan-in, ReLU gain) weights
and zero biases drawn from ``torch.Generator().manual_seed(0)``, identical on every machine. Random
deep features still respond to edges and their spatial arrangement (a known property of untrained
conv nets), but they are not ImageNet features; which one a run used is never silent: it is logged
as a warning and :func:`vgg_status` returns a dict that the training loop stores in the run config
and every report.

Drawings (ink = 1 on paper = 0) are turned into images as VGG expects them: black ink on white,
replicated to RGB and ImageNet-normalised, after area down-sampling to ``resolution``.
"""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path

import torch
import torch.nn.functional as F
from linestyle.errors import ConfigError
from torch import nn

__all__ = [
    "VGG16Features",
    "load_vgg16",
    "vgg_status",
    "drawing_to_vgg_input",
    "VGG_WEIGHTS_ENV",
    "LAYER_INDEX",
]

log = logging.getLogger(__name__)

VGG_WEIGHTS_ENV = "LINESTYLE_VGG_WEIGHTS"
FALLBACK_SEED = 0

#: torchvision ``vgg16().features`` index of each tapped ReLU output
LAYER_INDEX = {"relu1_2": 3, "relu2_2": 8, "relu3_3": 15}

_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)

# conv widths of VGG16 blocks 1-3; "M" = 2x2 max-pool
_CFG = (64, 64, "M", 128, 128, "M", 256, 256, 256)


class VGG16Features(nn.Module):
    """VGG16 ``features`` up to relu3_3; :meth:`forward` returns the requested taps in order."""

    def __init__(self):
        super().__init__()
        layers: list[nn.Module] = []
        cin = 3
        for v in _CFG:
            if v == "M":
                layers.append(nn.MaxPool2d(2, 2))
            else:
                layers += [nn.Conv2d(cin, int(v), 3, padding=1), nn.ReLU(inplace=False)]
                cin = int(v)
        self.features = nn.Sequential(*layers)
        self.register_buffer(
            "mean", torch.tensor(_IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False
        )
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self.status: dict = {"weights": "uninitialised"}

    def forward(
        self, x: torch.Tensor, layers: tuple[str, ...] = ("relu1_2", "relu2_2", "relu3_3")
    ) -> list[torch.Tensor]:
        """``x``: (B, 3, h, w) ImageNet-normalised RGB -> one feature map per name in ``layers``."""
        wanted = {LAYER_INDEX[name]: name for name in layers}
        last = max(wanted)
        out: dict[str, torch.Tensor] = {}
        for i, layer in enumerate(self.features):
            x = layer(x)
            if i in wanted:
                out[wanted[i]] = x
            if i == last:
                break
        return [out[name] for name in layers]


def drawing_to_vgg_input(
    drawing: torch.Tensor, resolution: int | None, vgg: VGG16Features
) -> torch.Tensor:
    """(B, 1, H, W) drawing, ink = 1 -> (B, 3, r, r) black-on-white ImageNet-normalised RGB."""
    x = drawing
    if resolution is not None and x.shape[-1] != resolution:
        if x.shape[-1] > resolution:
            x = F.interpolate(x, size=(resolution, resolution), mode="area")
        else:
            x = F.interpolate(
                x, size=(resolution, resolution), mode="bilinear", align_corners=False
            )
    rgb = (1.0 - x).expand(-1, 3, -1, -1)
    return (rgb - vgg.mean) / vgg.std


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _random_init(model: VGG16Features) -> None:
    gen = torch.Generator().manual_seed(FALLBACK_SEED)
    with torch.no_grad():
        for m in model.features:
            if isinstance(m, nn.Conv2d):
                fan_in = m.in_channels * m.kernel_size[0] * m.kernel_size[1]
                std = (2.0 / fan_in) ** 0.5
                m.weight.copy_(torch.randn(m.weight.shape, generator=gen) * std)
                m.bias.zero_()


def load_vgg16(weights: str | os.PathLike | None = None) -> VGG16Features:
    """Frozen VGG16 features in eval mode (see module doc for where weights come from).

    Parameters
    ----------
    weights : path of a torchvision VGG16 state dict (or one with only ``features.*`` keys); ``None``
        reads ``$LINESTYLE_VGG_WEIGHTS``; if that is unset too, the fixed random fallback.

    Raises
    ------
    ConfigError : the given file is missing or is not a VGG16 state dict.
    """
    model = VGG16Features()
    source = "argument"
    if weights is None and os.environ.get(VGG_WEIGHTS_ENV):
        weights, source = os.environ[VGG_WEIGHTS_ENV], f"${VGG_WEIGHTS_ENV}"
    if weights is not None:
        path = Path(weights)
        if not path.is_file():
            raise ConfigError(
                f"{path}: VGG16 weights file not found (from {source}); pass a torchvision "
                f"vgg16 .pth or unset {VGG_WEIGHTS_ENV} for the random fallback"
            )
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
            if isinstance(state, dict) and "state_dict" in state:
                state = state["state_dict"]
            own = {k: v for k, v in state.items() if k.startswith("features.")}
            keys = set(model.state_dict())
            own = {k: v for k, v in own.items() if k in keys}
            missing = keys - set(own)
            if missing:
                raise KeyError(sorted(missing)[0])
            model.load_state_dict(own, strict=True)
        except Exception as exc:  # noqa: BLE001 - any failure here is a bad file
            raise ConfigError(
                f"{path}: not a VGG16 state dict ({type(exc).__name__}: {exc}); "
                "pass torchvision's vgg16 weights"
            ) from None
        model.status = {"weights": "imagenet", "path": str(path), "sha256": _sha256(path)}
        log.info("VGG16: ImageNet weights from %s", path)
    else:
        _random_init(model)
        model.status = {
            "weights": "random-fallback",
            "seed": FALLBACK_SEED,
            "note": f"no VGG16 weights (set {VGG_WEIGHTS_ENV} or --vgg-weights); perceptual and "
            "interpolation losses use a fixed random-weight VGG16",
        }
        log.warning(
            "VGG16: no ImageNet weights (set %s or pass --vgg-weights); using the fixed "
            "random-weight fallback (seed %d) for the perceptual and interpolation losses",
            VGG_WEIGHTS_ENV,
            FALLBACK_SEED,
        )
    for p in model.parameters():
        p.requires_grad_(False)
    return model.eval()


_CACHE: dict[str, VGG16Features] = {}


def default_vgg(device: torch.device | str = "cpu") -> VGG16Features:
    """Process-wide VGG16 from ``$LINESTYLE_VGG_WEIGHTS`` or the fallback, one per device."""
    key = f"{os.environ.get(VGG_WEIGHTS_ENV, '')}|{device}"
    if key not in _CACHE:
        _CACHE[key] = load_vgg16().to(device)
    return _CACHE[key]


def vgg_status(model: VGG16Features | None = None) -> dict:
    """Which VGG16 weights ``model`` (default: :func:`default_vgg`) has: ``{"weights":
    "imagenet", "path", "sha256"}`` or ``{"weights": "random-fallback", "seed", "note"}``."""
    return dict((model or default_vgg()).status)
