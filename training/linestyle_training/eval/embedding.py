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

**Line selection** (issue 22, :mod:`linestyle.selection`): :meth:`StyleModel.with_selection` gives the
model the runtime's explicit line-selection part. Its codes are ``[z | w]`` (w: 13 band weights); a
drawing's w is fitted on the frame's NPR bands (``Selection.fit``), z is projected and embedded
against the part of the drawing the selected bands do not draw (``Selection.residual``), and every
drawing from a code is ``Selection.apply(G(g_t; z), w, bands_t)`` with frame t's own bands — the SDK's
numpy functions, as ``linestyle.Model`` uses them. Such a model needs the frame's bands wherever it
projects, embeds or draws (``bands=``), so a call site that forgets them fails instead of silently
drawing G alone.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from linestyle.errors import ConfigError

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
    selection : a :class:`linestyle.selection.Selection` (codes ``[z | w]``, see the module doc);
        None (default): codes are the generator's alone. See :meth:`with_selection`.
    """

    def __init__(self, config, nets, name: str = "model", noise_mode: str = "off", selection=None):
        self.config = config
        self.nets = nets.eval()
        self.name = name
        self.noise_mode = noise_mode
        for p in nets.parameters():
            p.requires_grad_(False)
        self.space = "w" if nets.generator.mapping is not None else "z"
        self.step = int(getattr(nets, "step", 0))
        self.selection = selection

    def with_selection(self, selection=None) -> StyleModel:
        """This model (the same networks) with line selection: ``selection``, default
        ``Selection(offset=z_dim, tolerance=2 px at 256², at least 1 px)`` like the runtime's."""
        if self.space != "z" or not self.uses_geometry:
            raise ConfigError(
                f"{self.name}: line selection draws each frame's own NPR lines; it needs a "
                "geometry-conditioned model with codes in z, not a vanilla W-space baseline"
            )
        from linestyle.selection import Selection

        if selection is None:
            tolerance = max(1.0, 2.0 * self.resolution / 256.0)
            selection = Selection(offset=int(self.config.z_dim), tolerance=tolerance)
        out = copy.copy(self)
        out.selection = selection
        return out

    # -- line selection ----------------------------------------------------------------------
    def _bands(self, bands, what: str) -> np.ndarray:
        if bands is None:
            raise ConfigError(
                f"{self.name} has line selection: {what} needs the frame's NPR bands "
                "(bands=linestyle.selection.bands_from_layers(frame.layers))"
            )
        return np.asarray(bands, np.float32)

    def generator_code(self, code: torch.Tensor) -> torch.Tensor:
        """The generator's part of codes (the whole code without line selection)."""
        return code if self.selection is None else code[..., : self.selection.offset]

    def selection_weights(self, code: torch.Tensor) -> np.ndarray | None:
        """(B, 13) selection weights of codes; None without line selection; zeros for a code of
        the generator alone."""
        if self.selection is None:
            return None
        c = code.detach().reshape(-1, code.shape[-1])
        if c.shape[-1] != self.selection.code_dim:
            return np.zeros((len(c), self.selection.size), np.float32)
        return c[:, self.selection.offset :].float().numpy()

    def full_code(self, z: torch.Tensor, weights) -> torch.Tensor:
        """``[z | w]`` (one weight row broadcast over a batch of z)."""
        w = torch.as_tensor(np.asarray(weights, np.float32)).reshape(1, -1)
        return torch.cat([z, w.expand(len(z), -1).to(z)], dim=1)

    def fit_selection(self, drawing: torch.Tensor, bands) -> tuple[np.ndarray, torch.Tensor]:
        """(weights (13,), residual (1, 1, H, W)) of a (1, 1, H, W) drawing on the frame's
        (13, H, W) bands: ``Selection.fit`` and ``Selection.residual``."""
        b = self._bands(bands, "fitting a drawing's line selection")
        d = drawing.detach()[0, 0].float().numpy()
        w = self.selection.fit(d, b)
        residual = self.selection.residual(d, w, b)
        return w, torch.from_numpy(np.ascontiguousarray(residual, np.float32))[None, None]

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
    def project(self, drawing: torch.Tensor, maps: torch.Tensor, bands=None) -> torch.Tensor:
        """The StyleNet projection as a code of this model's space: z, or w = mapping(z).

        With line selection: ``[StyleNet(residual) | w]``, w fitted on the frame's ``bands``
        (the runtime's ``Model.embed`` start)."""
        if self.selection is not None:
            weights, residual = self.fit_selection(drawing, bands)
            return self.full_code(self.nets.stylenet(residual, maps), weights)
        z = self.nets.stylenet(drawing, maps)
        return self.nets.generator.mapping(z) if self.space == "w" else z

    def render(self, g, code: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
        """G(g; code) as (B, 1, H, W) drawings in [0, 1] (differentiable in ``code``); the
        generator alone (with line selection, of the code's generator part)."""
        gen = self.nets.generator
        if self.space == "z":
            code = self.generator_code(code)
            return self.nets.generate(g, code, maps, noise_mode=self.noise_mode)
        return _synthesize_from_w(gen, g, code, maps, self.noise_mode)

    def draw(self, g, code, maps, bands=None) -> torch.Tensor:
        """The model's drawing of ``code`` at a frame: G(g; code), and with line selection
        ``Selection.apply(G(g; z), w, bands)`` with that frame's (13, H, W) — or per-item
        (B, 13, H, W) — ``bands`` (required then)."""
        with torch.no_grad():
            img = self.render(g, code, maps)
        if self.selection is None:
            return img
        b = self._bands(bands, "drawing a code")
        d = img[:, 0].float().numpy()
        b = np.broadcast_to(b if b.ndim == 4 else b[None], (len(d),) + b.shape[-3:])
        w = np.broadcast_to(self.selection_weights(code), (len(d), self.selection.size))
        out = self.selection.apply(d, w, b)
        return torch.from_numpy(np.ascontiguousarray(out, np.float32))[:, None].to(img)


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
    weights: np.ndarray | None = None  # line selection: the fitted (13,) weights (in ``code`` too)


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
    bands=None,  # (13, H, W) NPR bands of the drawing's frame: required with line selection
) -> EmbedResult:
    """Optimise the style code of ``drawing`` with torch L-BFGS (strong-Wolfe line search).

    The paper runs L-BFGS with learning rate 0.1 for 100 steps; with a line search the step size is
    chosen per iteration, and 20-30 iterations reach the plateau on our models (see
    docs/eval/README.md). The best code seen is returned.

    With line selection (``model.selection``) the weights w are fitted on ``bands``, the generator's
    code alone is optimised against the residual (what the selected bands do not draw; the losses
    are of that objective), starting at the generator part of ``start``, and the result's code is
    ``[z* | w]``.
    """
    t0 = time.perf_counter()
    if g is None and model.uses_geometry:
        g = model.geometry(maps)
    if kernels is None:
        kernels = tuple(model.config.pyramid_kernels) if pyramid else (1,)
    weights = None
    target = drawing.detach()
    if model.selection is not None:
        weights, target = model.fit_selection(drawing, bands)
    if start is not None:
        code0 = model.generator_code(start.detach()).clone()
    elif weights is not None:  # the projection of the residual (the weights are fitted above)
        with torch.no_grad():
            code0 = model.nets.stylenet(target, maps)
    else:
        code0 = model.project(drawing, maps)
    code = code0.clone().requires_grad_(True)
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
    found = best["code"] if weights is None else model.full_code(best["code"], weights)
    return EmbedResult(
        code=found,
        start_loss=losses[0] if losses else float("nan"),
        final_loss=best["loss"],
        losses=losses,
        evaluations=len(losses),
        seconds=time.perf_counter() - t0,
        kernels=tuple(kernels),
        weights=weights,
    )
