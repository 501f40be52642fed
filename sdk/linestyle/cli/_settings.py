"""The shot's settings for a command: flag > sidecar (``LineStyleAPI``) > stage / bundle default.

``render``, ``embed`` and ``studio`` call :func:`shot_settings` so that a sidecar naming a model,
camera, resolution or stroke style renders exactly as the explicit flags would. A sidecar naming a
model bundle that does not exist is an error (exit 2), never a silent fallback to the default model.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import BundleError


@dataclass
class ShotSettings:
    """Resolved settings and where each came from (``"flag"``, ``"sidecar"`` or ``"default"``)."""

    model: Path | None = None  # None: the bundled default model
    camera: str | None = None  # informational: open_stage applies the camera order itself
    size: tuple[int, int] | None = None  # None: the model's resolution
    stroke_style: str | None = None
    sidecar: Path | None = None  # the layer the sidecar settings were read from
    extrapolate: str | None = None  # the sidecar's lineStyle:extrapolation (None: none stored)
    ease: bool | None = None  # the sidecar's lineStyle:interpolation == "ease"
    source: dict = field(default_factory=dict)

    def load_model(self, threads: int | None = None):
        from ..model import load_model

        return load_model(self.model, threads=threads)


def _pick(name: str, flag, stored, source: dict):
    if flag is not None:
        source[name] = "flag"
        return flag
    if stored is not None:
        source[name] = "sidecar"
        return stored
    source[name] = "default"
    return None


def shot_settings(
    stage: str | os.PathLike,
    model: str | os.PathLike | None = None,
    camera: str | None = None,
    size: tuple[int, int] | None = None,
    stroke_style: str | None = None,
) -> ShotSettings:
    """Merge the command's flags (None: not given) with the shot's sidecar settings.

    Raises BundleError when the sidecar's ``lineStyle:model`` names a bundle that does not exist
    (and no ``--model`` overrides it).
    """
    stored = None
    sidecar = None
    if Path(os.fspath(stage)).exists():
        from ..usd import load_style

        style = load_style(stage)
        if style is not None:
            stored = style.settings
            sidecar = style.sidecar or style.shot
    source: dict = {}
    out = ShotSettings(sidecar=sidecar, source=source)
    if stored is not None:
        out.extrapolate, out.ease = style.keyframes.extrapolate, bool(style.keyframes.ease)
    out.model = _pick("model", model, stored.model if stored else None, source)
    out.camera = _pick("camera", camera, stored.camera if stored else None, source)
    out.size = _pick("size", size, stored.size if stored else None, source)
    out.stroke_style = _pick(
        "stroke_style", stroke_style, stored.stroke_style if stored else None, source
    )
    if out.model is not None:
        out.model = Path(os.fspath(out.model))
        if source["model"] == "sidecar" and not out.model.exists():
            raise BundleError(
                f"{sidecar}: lineStyle:model names {out.model}, which does not exist; restore the "
                "bundle there, or pass --model to use another (its codes may not match)"
            )
    return out

    # (keyframes given on the command line take the sidecar's interpolation and extrapolation:
    # see apply_interpolation)


def apply_interpolation(keys, chosen: ShotSettings):
    """Give command-line keyframes the sidecar's interpolation/extrapolation (flag keyframes have
    no such setting of their own); returns ``keys``."""
    if keys is not None and chosen.extrapolate is not None:
        keys.extrapolate = chosen.extrapolate
        keys.ease = bool(chosen.ease)
    return keys
