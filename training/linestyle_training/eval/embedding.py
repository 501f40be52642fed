"""Keyframe embedding in torch: L-BFGS on the style code with the blur pyramid (supp. eq. 1).

    z* = argmin_z Σ_{k ∈ K} mean |GauSm_k(I_a) − GauSm_k(G(g; z))|,   z_0 = E_S(I_a, M_a)

``K`` is ``config.pyramid_kernels`` — the supplementary's 1, 33, 65 at 512², scaled with the resolution
(1, 17, 33 at 256²) by the shared Gaussian rule :mod:`linestyle.gaussian` — or ``(1,)`` for the
"without pyramid" ablation. The SDK's runtime embedding (:mod:`linestyle.embed`) minimises the same
loss through the exported ONNX gradient; this one is for evaluation, where torch is at hand.

The vanilla StyleGAN2 baseline (``lite-vanilla``: constant input, mapping network) is embedded and
interpolated in W (the supplementary's Fig. 6 baseline): its code is ``w = mapping(E_S(I, M))`` and
the generator's synthesis blocks are driven by w directly. Our model has no mapping network, so its
code is z itself.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F

from ..gaussian import gaussian_blur2d

__all__ = ["StyleModel", "EmbedResult", "embed", "pyramid_loss"]


class StyleModel:
    """A trained model as the evaluation uses it: geometry, projection, drawing from a code.

    Parameters
    ----------
    config, nets : what :func:`linestyle_export.checkpoint.load_checkpoint` returns.
    name : the label used in the report.
    noise_mode : generator noise while evaluating ("off": deterministic, as the training loop's
        validation and samples).
    """

    def __init__(self, config, nets, name: str = "model", noise_mode: str = "off"):
        self.config = config
        self.nets = nets.eval()
        self.name = name
        self.noise_mode = noise_mode
        for p in nets.parameters():
            p.requires_grad_(False)
        self.space = "w" if nets.generator.mapping is not None else "z"
        self.step = int(getattr(nets, "step", 0))

    @property
    def uses_geometry(self) -> bool:
        return self.nets.geonet is not None

    @property
    def resolution(self) -> int:
        return self.config.resolution

    @torch.no_grad()
    def geometry(self, maps: torch.Tensor) -> torch.Tensor | None:
        """g = E_G(maps) for (B, 6, H, W) maps; None for the vanilla baseline."""
        return self.nets.geometry(maps)

    @torch.no_grad()
    def project(self, drawing: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
        """The StyleNet projection as a code of this model's space: z, or w = mapping(z)."""
        z = self.nets.stylenet(drawing, maps)
        return self.nets.generator.mapping(z) if self.space == "w" else z

    def render(self, g, code: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
        """G(g; code) as (B, 1, H, W) drawings in [0, 1] (differentiable in ``code``)."""
        gen = self.nets.generator
        if self.space == "z":
            return self.nets.generate(g, code, maps, noise_mode=self.noise_mode)
        return _synthesize_from_w(gen, g, code, maps, self.noise_mode)

    def draw(self, g, code, maps) -> torch.Tensor:
        with torch.no_grad():
            return self.render(g, code, maps)


def _synthesize_from_w(gen, g, w, maps, noise_mode):
    """Generator.forward after its mapping network (the W-space baseline)."""
    pyramid: list = [None] * 5
    if gen.geometry_skips != "none":
        level = maps
        pyramid[4] = level
        for i in range(3, -1, -1):
            level = F.avg_pool2d(level, 2)
            pyramid[i] = level
    x, img = (None if gen.const_input else g), None
    for block, m in zip(gen.blocks, pyramid):
        x, img = block(x, img, w, m, noise_mode)
    return torch.sigmoid(img)


def pyramid_loss(pred: torch.Tensor, target: torch.Tensor, kernels) -> torch.Tensor:
    """Supp. eq. (1) as means: Σ_k mean |GauSm_k(target) − GauSm_k(pred)|."""
    return sum(
        (gaussian_blur2d(pred, k) - gaussian_blur2d(target, k)).abs().mean() for k in kernels
    )


@dataclass
class EmbedResult:
    code: torch.Tensor  # (1, D) optimised code
    start_loss: float  # loss of the StyleNet projection
    final_loss: float
    losses: list[float] = field(default_factory=list)  # loss at every evaluation
    evaluations: int = 0
    seconds: float = 0.0
    kernels: tuple[int, ...] = ()


def embed(
    model: StyleModel,
    drawing: torch.Tensor,  # (1, 1, H, W) target, ink = 1
    maps: torch.Tensor,  # (1, 6, H, W)
    g: torch.Tensor | None = None,  # E_G(maps), computed when not given
    pyramid: bool = True,  # False: the plain L1 ablation (kernels = (1,))
    steps: int = 30,  # L-BFGS iterations
    max_evaluations: int | None = None,  # default 1.25 × steps
    start: torch.Tensor | None = None,  # default the StyleNet projection
    kernels: tuple[int, ...] | None = None,  # default model.config.pyramid_kernels
) -> EmbedResult:
    """Optimise the style code of ``drawing`` with torch L-BFGS (strong-Wolfe line search).

    The paper runs L-BFGS with learning rate 0.1 for 100 steps; with a line search the step size is
    chosen per iteration, and 20-30 iterations reach the plateau on our models (see
    docs/eval/README.md). The best code seen is returned.
    """
    t0 = time.perf_counter()
    if g is None and model.uses_geometry:
        g = model.geometry(maps)
    if kernels is None:
        kernels = tuple(model.config.pyramid_kernels) if pyramid else (1,)
    code0 = model.project(drawing, maps) if start is None else start.detach().clone()
    code = code0.clone().requires_grad_(True)
    target = drawing.detach()
    losses: list[float] = []
    best = {"loss": float("inf"), "code": code0.clone()}

    opt = torch.optim.LBFGS(
        [code],
        lr=1.0,
        max_iter=steps,
        max_eval=max_evaluations or int(steps * 1.25) + 1,
        history_size=10,
        tolerance_grad=1e-9,
        tolerance_change=1e-7,
        line_search_fn="strong_wolfe",
    )

    def closure():
        opt.zero_grad()
        loss = pyramid_loss(model.render(g, code, maps), target, kernels)
        loss.backward()
        value = float(loss.detach())
        losses.append(value)
        if value < best["loss"]:
            best["loss"], best["code"] = value, code.detach().clone()
        return loss

    with torch.enable_grad():
        opt.step(closure)
    return EmbedResult(
        code=best["code"],
        start_loss=losses[0] if losses else float("nan"),
        final_loss=best["loss"],
        losses=losses,
        evaluations=len(losses),
        seconds=time.perf_counter() - t0,
        kernels=tuple(kernels),
    )
