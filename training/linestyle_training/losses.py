"""The seven losses of the paper (eqs. 5-12) plus the ink-aware reconstruction of ``lite``.

Batch contract
--------------
:func:`generator_losses` and :func:`discriminator_losses` take ``batch``, a mapping of float32
tensors on the networks' device (drawings: ink = 1.0, paper = 0.0; maps in DESIGN §4 channel order)::

    maps_a      (B, 6, H, W)  geometry maps M_a at frame a
    maps_b      (B, 6, H, W)  geometry maps M_b at another frame b
    drawing_a   (B, 1, H, W)  I_{a,x}: label (NPR parameter set) x at frame a   -- the target
    drawing_b   (B, 1, H, W)  I_{b,x}: the same label x at frame b              -- style reference
    drawing_a2  (B, 1, H, W)  I_{a,y}: another label y at frame a               -- second style
                              (optional: without it L_interp, L_stroke and recon_2 are skipped)

What is computed (``z`` are StyleNet codes, 2nd-moment normalised)::

    g      = E_G(M_a)
    z_1    = E_S(I_{b,x}, M_b)      style from another frame, same label (paper §3.2)
    z_a    = E_S(I_{a,x}, M_a)      for L_intrinsic (eq. 7)
    z_2    = E_S(I_{a,y}, M_a)      second style at the same frame
    z_t    = (1 - t) z_1 + t z_2,   t ~ U(0, 1) per sample (codes detached: config.interp_detach_codes)
    I'_1   = G(g; z_1)  -> recon (eq. 5 or ink-aware), percep (eq. 6), sparsity (eq. 8), adv
    I'_2   = G(g; z_2)  -> recon_2 ("apply L_recon to both end points")
    I'_t   = G(g; z_t)  -> interp (eqs. 9-10), stroke (eqs. 11-12) with I'_1, I'_2 detached,
                           [adv]; every ``config.interp_interval`` steps (lazy, like R1)

Stop-gradients: :func:`interpolation_loss` and :func:`strokeness_loss` detach their end points, so
they move only I'_t; otherwise both are minimised by making the two styles draw the same thing.

Returned dicts map names to scalar tensors: each term already multiplied by its (scheduled) weight,
``"total"`` their sum (call ``losses["total"].backward()``), ``"stat/..."`` detached diagnostics, and
``"fake/..."`` the detached generated drawings, which :func:`discriminator_losses` reuses so the D
step needs no extra generator pass.

One training step (what ``linestyle_training.synthetic.train_synthetic`` does)::

    nets.discriminator.requires_grad_(False)          # G's adv term must not leave grads in D
    out = generator_losses(nets, batch, config, step)
    opt_g.zero_grad(); out["total"].backward(); opt_g.step()
    nets.discriminator.requires_grad_(True)
    if discriminator_active(config, step):
        fakes = {k: v for k, v in out.items() if k.startswith("fake/")}
        d = discriminator_losses(nets, batch, config, step, fakes=fakes)
        opt_d.zero_grad(); d["total"].backward(); opt_d.step()

Why ``lite`` differs from ``paper``
-----------------------------------
With equal weights L_recon + L_sparsity = |1 - y| + |y| = 1 on every ink pixel whatever y is, and
ink covers a few percent of a drawing, so the pixel terms are minimised by a blank drawing; measured
here, the faithful recipe collapses to all-white within 20 steps. ``lite`` therefore uses an
ink-aware reconstruction on logits (class-balanced BCE, focal or Dice; ``config.recon``), a small
sparsity weight ramped in from ``sparsity_start`` (after ink appears) and the adversarial term from
``adv_start``. ``paper`` keeps L1 and equal weights from step 0.

Units: every term is a mean (over pixels, feature elements, code dimensions), not the paper's sums,
so weights do not depend on the resolution or z_dim; L_intrinsic is ``mean((z_a - z_b)²)``, i.e.
the paper's ``||z_a - z_b||²`` divided by z_dim.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .configs import Config
from .gaussian import gaussian_blur2d
from .networks import Networks
from .vgg import VGG16Features, default_vgg, drawing_to_vgg_input

__all__ = [
    "BATCH_KEYS",
    "reconstruction_loss",
    "l1_loss",
    "balanced_bce_loss",
    "focal_loss",
    "dice_loss",
    "perceptual_loss",
    "vgg_features",
    "intrinsic_loss",
    "relative_intrinsic_loss",
    "sparsity_loss",
    "interpolation_loss",
    "strokeness_loss",
    "half_norm",
    "generator_adversarial_loss",
    "discriminator_adversarial_loss",
    "r1_penalty",
    "loss_weights",
    "discriminator_active",
    "generator_losses",
    "discriminator_losses",
]

BATCH_KEYS = ("maps_a", "maps_b", "drawing_a", "drawing_b", "drawing_a2")


# ---------------------------------------------------------------------------------------------
# reconstruction
# ---------------------------------------------------------------------------------------------


def l1_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. (5): mean |I - I'| (on drawings in [0, 1])."""
    return (pred - target).abs().mean()


def _ink_fraction(target: torch.Tensor) -> torch.Tensor:
    return target.mean().clamp(1e-4, 1.0 - 1e-4)


def balanced_bce_loss(
    logits: torch.Tensor,
    target: torch.Tensor,
    pos_weight_max: float = 50.0,
    ink_weight: torch.Tensor | None = None,
) -> torch.Tensor:
    """Class-balanced BCE on logits: ink pixels weighted by ``(1 - p) / p`` (p = ink fraction of the
    batch, capped at ``pos_weight_max``), normalised so a constant 0.5 prediction scores log 2.

    ``ink_weight`` (same shape, optional) multiplies the weight of ink pixels — the per-line-family
    balance of issue 22 (c): thin interior families count as much as the contours."""
    p = _ink_fraction(target)
    pos_weight = ((1.0 - p) / p).clamp(max=pos_weight_max).detach()
    if ink_weight is not None:
        pos_weight = pos_weight * ink_weight.detach()
    weights = torch.where(target > 0.5, pos_weight, torch.ones_like(target))
    bce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    return (weights * bce).sum() / weights.sum()


def focal_loss(
    logits: torch.Tensor, target: torch.Tensor, gamma: float = 2.0, pos_weight_max: float = 50.0
) -> torch.Tensor:
    """Class-balanced focal loss (Lin et al. 2017) on logits: the balanced BCE times (1 - p_t)^gamma."""
    p = _ink_fraction(target)
    pos_weight = ((1.0 - p) / p).clamp(max=pos_weight_max).detach()
    weights = torch.where(target > 0.5, pos_weight, torch.ones_like(target))
    bce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    prob = torch.sigmoid(logits)
    p_t = prob * target + (1.0 - prob) * (1.0 - target)
    return (weights * (1.0 - p_t).pow(gamma) * bce).sum() / weights.sum()


def dice_loss(prob: torch.Tensor, target: torch.Tensor, smooth: float = 1.0) -> torch.Tensor:
    """Soft Dice, ``1 - (2 Σ p y + s) / (Σ p + Σ y + s)`` per drawing, averaged over the batch."""
    dims = tuple(range(1, prob.ndim))
    inter = (prob * target).sum(dims)
    return (1.0 - (2.0 * inter + smooth) / (prob.sum(dims) + target.sum(dims) + smooth)).mean()


def reconstruction_loss(
    logits: torch.Tensor,
    target: torch.Tensor,
    config: Config,
    ink_weight: torch.Tensor | None = None,
) -> torch.Tensor:
    """``config.recon``: "l1" (eq. 5), "bce", "focal", "dice", "bce+dice" or "focal+dice".

    ``ink_weight``: per-pixel family balance of the ink pixels (BCE part; ignored by the others)."""
    kind = config.recon
    prob = torch.sigmoid(logits)
    total = logits.new_zeros(())
    if kind == "l1":
        return l1_loss(prob, target)
    if kind.startswith("bce"):
        total = total + balanced_bce_loss(
            logits, target, config.bce_pos_weight_max, ink_weight=ink_weight
        )
    if kind.startswith("focal"):
        total = total + focal_loss(logits, target, config.focal_gamma, config.bce_pos_weight_max)
    if kind.endswith("dice"):
        total = total + dice_loss(prob, target)
    return total


# ---------------------------------------------------------------------------------------------
# perceptual, intrinsic, sparsity
# ---------------------------------------------------------------------------------------------


def vgg_features(vgg: VGG16Features, drawing: torch.Tensor, config: Config) -> list[torch.Tensor]:
    """VGG16 taps ``config.percep_layers`` of a (B, 1, H, W) drawing at ``percep_resolution``."""
    x = drawing_to_vgg_input(drawing, config.percep_resolution, vgg)
    return vgg(x, tuple(config.percep_layers))


def _feature_l1(fa: list[torch.Tensor], fb: list[torch.Tensor]) -> torch.Tensor:
    return sum((a - b).abs().mean() for a, b in zip(fa, fb))


def perceptual_loss(
    pred: torch.Tensor, target: torch.Tensor, config: Config, vgg: VGG16Features | None = None
) -> torch.Tensor:
    """Eq. (6): Σ_k mean |VGG_k(I) - VGG_k(I')| (target features without gradient)."""
    vgg = vgg or default_vgg(pred.device)
    with torch.no_grad():
        ft = vgg_features(vgg, target, config)
    return _feature_l1(vgg_features(vgg, pred, config), ft)


def intrinsic_loss(z_a: torch.Tensor, z_b: torch.Tensor) -> torch.Tensor:
    """Eq. (7) on normalised codes, as a mean over dimensions: mean((z_a - z_b)²)."""
    return (z_a - z_b).square().mean()


def relative_intrinsic_loss(
    z_a: torch.Tensor, z_b: torch.Tensor, codes: torch.Tensor, eps: float = 1e-8
) -> torch.Tensor:
    """Eq. (7) relative to the spread of the batch: mean((z_a - z_b)²) / mean over all pairs of
    ``codes`` (N, z_dim) of mean((z_i - z_j)²).

    The paper's form is also minimised by one constant code for every drawing, after which the
    generator has no style to read. This ratio cannot be lowered that way: same-label codes must
    be close *compared with the others*, so the codes keep the label and drop the geometry.
    """
    spread = 2.0 * codes.var(dim=0, unbiased=False).mean()
    return intrinsic_loss(z_a, z_b) / (spread + eps)


def pyramid_distance(
    a: torch.Tensor, b: torch.Tensor, kernels: tuple[int, ...] = (1, 5, 9)
) -> torch.Tensor:
    """Per-sample blur-pyramid L1 ``Σ_k mean |GauSm_k a - GauSm_k b|`` of (B, 1, H, W) drawings."""
    from .gaussian import gaussian_blur2d

    total = a.new_zeros(a.shape[0])
    for k in kernels:
        total = total + (gaussian_blur2d(a, k) - gaussian_blur2d(b, k)).abs().mean(dim=(1, 2, 3))
    return total


def style_triplet_loss(
    pred: torch.Tensor,
    positive: torch.Tensor,
    negative: torch.Tensor,
    margin: float = 0.5,
    kernels: tuple[int, ...] = (1, 5, 9),
    eps: float = 1e-4,
) -> torch.Tensor:
    """Issue 22 (a): ``pred`` (drawn with style x's code) must be nearer the drawing of x than the
    drawing of y at the same frame, by ``margin`` times their own distance::

        relu(d(pred, I_x) - d(pred, I_y) + margin d(I_x, I_y)) / d(I_x, I_y)

    averaged over the samples whose two drawings differ (d(I_x, I_y) > eps). It is 0 at
    pred = I_x (then pos - neg = -d(I_x, I_y)) and 1 + margin at pred = I_y; dividing by
    d(I_x, I_y) makes it scale-free, so a difference of a few thin interior lines counts as much
    as a large one.
    """
    with torch.no_grad():
        sep = pyramid_distance(positive, negative, kernels)
    pos = pyramid_distance(pred, positive, kernels)
    neg = pyramid_distance(pred, negative, kernels)
    valid = sep > eps
    if not bool(valid.any()):
        return pred.new_zeros(())
    hinge = F.relu(pos - neg + margin * sep) / sep.clamp_min(eps)
    return hinge[valid].mean()


def sparsity_loss(pred: torch.Tensor) -> torch.Tensor:
    """Eq. (8): mean |I'| (drawings are >= 0, so the mean ink)."""
    return pred.abs().mean()


# ---------------------------------------------------------------------------------------------
# interpolation and strokeness
# ---------------------------------------------------------------------------------------------


def interpolation_loss(
    i_1: torch.Tensor,
    i_t: torch.Tensor,
    i_2: torch.Tensor,
    config: Config | None = None,
    vgg: VGG16Features | None = None,
    features: str = "vgg",  # "vgg" (eqs. 9-10) or "pixel" (L1 on the drawings themselves)
) -> torch.Tensor:
    """Eqs. (9)-(10): Σ_k |VGG_k(I'_2) - VGG_k(I'_t)| + |VGG_k(I'_t) - VGG_k(I'_1)| (means).

    The end points ``i_1`` and ``i_2`` are detached (stop-gradient): the loss moves only ``i_t``.
    ``features="pixel"`` replaces VGG by the identity (for tests and ablations; for binary nested
    drawings it cannot tell fragmented growth from smooth growth, paper Fig. 2 cases 1 and 3).
    """
    i_1, i_2 = i_1.detach(), i_2.detach()
    if features == "pixel":
        return (i_2 - i_t).abs().mean() + (i_t - i_1).abs().mean()
    if config is None:
        raise ValueError("interpolation_loss with VGG features needs the config (percep layers)")
    vgg = vgg or default_vgg(i_t.device)
    with torch.no_grad():
        f1 = vgg_features(vgg, i_1, config)
        f2 = vgg_features(vgg, i_2, config)
    ft = vgg_features(vgg, i_t, config)
    return _feature_l1(f2, ft) + _feature_l1(ft, f1)


def half_norm(x: torch.Tensor, eps: float = 1e-4) -> torch.Tensor:
    """``||x||_0.5`` as the issue defines it: mean((|x| + eps)^0.5)."""
    return (x.abs() + eps).sqrt().mean()


def strokeness_loss(
    i_1: torch.Tensor,
    i_t: torch.Tensor,
    i_2: torch.Tensor,
    kernel_size: int = 7,
    eps: float = 1e-4,
) -> torch.Tensor:
    """Eqs. (11)-(12): ||GauSm_k(|I'_2 - I'_t|)||_0.5 + ||GauSm_k(|I'_t - I'_1|)||_0.5.

    Smoothing spreads scattered differences over more pixels than a compact one, and the 0.5-norm
    rewards few non-zero pixels, so growing a stroke as a whole scores lower than growing it in
    fragments. End points are detached (stop-gradient).
    """
    i_1, i_2 = i_1.detach(), i_2.detach()
    d2 = gaussian_blur2d((i_2 - i_t).abs(), kernel_size)
    d1 = gaussian_blur2d((i_t - i_1).abs(), kernel_size)
    return half_norm(d2, eps) + half_norm(d1, eps)


# ---------------------------------------------------------------------------------------------
# adversarial
# ---------------------------------------------------------------------------------------------


def generator_adversarial_loss(fake_logits: torch.Tensor) -> torch.Tensor:
    """Non-saturating logistic: mean softplus(-D(G(.)))."""
    return F.softplus(-fake_logits).mean()


def discriminator_adversarial_loss(
    real_logits: torch.Tensor, fake_logits: torch.Tensor
) -> torch.Tensor:
    """mean softplus(D(fake)) + mean softplus(-D(real))."""
    return F.softplus(fake_logits).mean() + F.softplus(-real_logits).mean()


def r1_penalty(real_logits: torch.Tensor, real: torch.Tensor) -> torch.Tensor:
    """R1 (Mescheder et al. 2018): mean over the batch of ||∇_x D(x)||² at real drawings ``real``
    (which must require grad and be the input of ``real_logits``)."""
    (grad,) = torch.autograd.grad(real_logits.sum(), real, create_graph=True)
    return grad.square().sum(dim=tuple(range(1, grad.ndim))).mean()


# ---------------------------------------------------------------------------------------------
# schedules and the per-step entry points
# ---------------------------------------------------------------------------------------------


def loss_weights(config: Config, step: int) -> dict[str, float]:
    """Scheduled weight of each generator-side term at ``step``."""
    if config.sparsity_ramp > 0:
        ramp = min(max((step - config.sparsity_start) / config.sparsity_ramp, 0.0), 1.0)
    else:
        ramp = 1.0 if step >= config.sparsity_start else 0.0
    return {
        "recon": config.w_recon,
        "recon_2": config.w_recon,
        "percep": config.w_percep,
        "intrinsic": config.w_intrinsic,
        "sparsity": config.w_sparsity * ramp,
        "interp": config.w_interp,
        "stroke": config.w_stroke,
        "adv": config.w_adv if discriminator_active(config, step) else 0.0,
        "triplet": config.w_triplet,
        "code_triplet": config.w_code_triplet,
        "family": config.w_family,
    }


def discriminator_active(config: Config, step: int) -> bool:
    """Whether the adversarial game (G's adv term and the D step) runs at ``step``."""
    return config.w_adv > 0 and step >= config.adv_start


def code_triplet_loss(
    z_anchor: torch.Tensor,
    z_positive: torch.Tensor,
    z_negative: torch.Tensor,
    codes: torch.Tensor,
    margin: float = 0.25,
    eps: float = 1e-8,
) -> torch.Tensor:
    """Issue 22 (d): StyleNet separates styles. ``z_positive`` (the same style at another frame)
    must be nearer ``z_anchor`` than ``z_negative`` (another style at the anchor's frame) is, by
    ``margin`` times the spread of the batch's ``codes``::

        relu(d(z_a, z_+) - d(z_a, z_-) + margin s) / s,   d = mean((u - v)^2),  s = 2 mean var(codes)

    The negative shares the anchor's geometry, so the only way to meet it is a code that carries
    the style and not the frame; relative to the spread, it cannot be met by shrinking all codes.
    """
    spread = 2.0 * codes.var(dim=0, unbiased=False).mean() + eps
    pos = (z_anchor - z_positive).square().mean(dim=1)
    neg = (z_anchor - z_negative).square().mean(dim=1)
    return (F.relu(pos - neg + margin * spread) / spread).mean()


def family_loss(head, codes: torch.Tensor, levels: torch.Tensor) -> torch.Tensor:
    """Issue 22 (d'): cross-entropy of a linear head on the codes (N, z_dim) against each line
    family's level (N, F) in 0..4 (4 = off; -1 = unknown, e.g. a Canny label: ignored)."""
    logits = head(codes).reshape(codes.shape[0], levels.shape[1], -1)  # (N, F, levels)
    if not bool((levels >= 0).any()):
        return codes.new_zeros(())
    return F.cross_entropy(logits.permute(0, 2, 1), levels, ignore_index=-1)


def _check_batch(batch, need_second: bool) -> None:
    keys = BATCH_KEYS if need_second else BATCH_KEYS[:4]
    missing = [k for k in keys if k not in batch]
    if missing:
        raise KeyError(f"batch lacks {', '.join(missing)}; see linestyle_training.losses doc")
    b, _, h, w = batch["maps_a"].shape
    for k in keys:
        shape = tuple(batch[k].shape)
        c = batch["maps_a"].shape[1] if k.startswith("maps") else 1
        if shape != (b, c, h, w):
            raise ValueError(f"batch[{k!r}] has shape {shape}, expected {(b, c, h, w)}")


def generator_losses(
    nets: Networks,
    batch,
    config: Config,
    step: int,
    vgg: VGG16Features | None = None,
    generator: torch.Generator | None = None,  # for t ~ U(0, 1)
) -> dict[str, torch.Tensor]:
    """All generator-side losses of one batch (see the module doc for the batch contract)."""
    w = loss_weights(config, step)
    second = "drawing_a2" in batch and (w["interp"] > 0 or w["stroke"] > 0 or w["recon_2"] > 0)
    _check_batch(batch, second)
    maps_a, maps_b = batch["maps_a"], batch["maps_b"]
    drawing_a, drawing_b = batch["drawing_a"], batch["drawing_b"]
    b = maps_a.shape[0]
    out: dict[str, torch.Tensor] = {}

    # style codes: one StyleNet call for every drawing
    drawings = [drawing_b, drawing_a] + ([batch["drawing_a2"]] if second else [])
    maps_s = [maps_b, maps_a] + ([maps_a] if second else [])
    codes = nets.stylenet(torch.cat(drawings), torch.cat(maps_s))
    z_1, z_a = codes[:b], codes[b : 2 * b]

    # drawings: one generator call for I'_1 [, I'_2, I'_t]
    g = nets.geometry(maps_a)
    zs = [z_1]
    interp_now = second and step % config.interp_interval == 0
    if second:
        z_2 = codes[2 * b :]
        zs.append(z_2)
    if interp_now:
        t = torch.rand(b, 1, device=z_1.device, generator=generator)
        z1c, z2c = (z_1.detach(), z_2.detach()) if config.interp_detach_codes else (z_1, z_2)
        zs.append((1.0 - t) * z1c + t * z2c)
    n = len(zs)
    g_rep = None if g is None else g.repeat(n, 1, 1, 1)
    logits = nets.generate(g_rep, torch.cat(zs), maps_a.repeat(n, 1, 1, 1), return_logits=True)
    images = torch.sigmoid(logits)
    i_1, logit_1 = images[:b], logits[:b]

    zero = logits.new_zeros(())
    balance = config.family_balance
    out["recon"] = w["recon"] * reconstruction_loss(
        logit_1, drawing_a, config, batch.get("ink_weight_a") if balance else None
    )
    if second:
        i_2 = images[b : 2 * b]
        i_t = images[2 * b :] if interp_now else None
        out["recon_2"] = w["recon_2"] * reconstruction_loss(
            logits[b : 2 * b],
            batch["drawing_a2"],
            config,
            batch.get("ink_weight_a2") if balance else None,
        )
    if w["triplet"] > 0 and second:
        # I'_1 comes from z_1 = E_S(I_{b,x}, M_b): style x embedded at another frame (cross-frame);
        # I'_2 from z_2 = E_S(I_{a,y}, M_a): the mirrored triplet for y
        out["triplet"] = (
            w["triplet"]
            * 0.5
            * (
                style_triplet_loss(
                    i_1,
                    drawing_a,
                    batch["drawing_a2"],
                    config.triplet_margin,
                    config.triplet_kernels,
                )
                + style_triplet_loss(
                    i_2,
                    batch["drawing_a2"],
                    drawing_a,
                    config.triplet_margin,
                    config.triplet_kernels,
                )
            )
        )
    if w["code_triplet"] > 0 and second:
        # anchor z_a = E_S(I_{a,x}); positive z_1 = E_S(I_{b,x}); negative z_2 = E_S(I_{a,y})
        out["code_triplet"] = w["code_triplet"] * code_triplet_loss(
            z_a, z_1, z_2, codes, config.code_margin
        )
    head = getattr(nets.stylenet, "family_head", None)
    if w["family"] > 0 and head is not None and "family_x" in batch:
        # codes of I_{b,x}, I_{a,x} [, I_{a,y}] against their styles' family levels
        targets = [batch["family_x"], batch["family_x"]] + ([batch["family_y"]] if second else [])
        out["family"] = w["family"] * family_loss(head, codes, torch.cat(targets))
    if not w["intrinsic"]:
        out["intrinsic"] = zero
    elif config.intrinsic == "relative":
        out["intrinsic"] = w["intrinsic"] * relative_intrinsic_loss(z_a, z_1, codes)
    else:
        out["intrinsic"] = w["intrinsic"] * intrinsic_loss(z_a, z_1)
    out["sparsity"] = w["sparsity"] * sparsity_loss(i_1) if w["sparsity"] else zero

    vgg_interp = interp_now and w["interp"] > 0
    if w["percep"] > 0 or vgg_interp:
        vgg = vgg or default_vgg(logits.device)
        with_grad = [i_1] + ([i_t] if vgg_interp else [])
        feats = vgg_features(vgg, torch.cat(with_grad), config)
        with torch.no_grad():
            no_grad = [drawing_a] + ([i_2.detach()] if vgg_interp else [])
            feats_ng = vgg_features(vgg, torch.cat(no_grad), config)
        f_1 = [f[:b] for f in feats]
        f_target = [f[:b] for f in feats_ng]
        out["percep"] = w["percep"] * _feature_l1(f_1, f_target) if w["percep"] else zero
        if vgg_interp:
            f_t = [f[b:] for f in feats]
            f_2 = [f[b:] for f in feats_ng]
            f_1d = [f.detach() for f in f_1]  # stop-gradient into I'_1
            out["interp"] = w["interp"] * (_feature_l1(f_2, f_t) + _feature_l1(f_t, f_1d))
    else:
        out["percep"] = zero
    if second:
        out.setdefault("interp", zero)
        out["stroke"] = (
            w["stroke"] * strokeness_loss(i_1, i_t, i_2, config.stroke_kernel, config.stroke_eps)
            if w["stroke"] and interp_now
            else zero
        )

    fakes = [i_1] + ([i_t] if interp_now and config.adv_on_interp else [])
    if w["adv"] > 0:
        fake = torch.cat(fakes)
        fake_maps = maps_a.repeat(len(fakes), 1, 1, 1) if config.d_condition else None
        out["adv"] = w["adv"] * generator_adversarial_loss(nets.discriminator(fake, fake_maps))
    else:
        out["adv"] = zero

    out["total"] = sum(v for v in out.values())
    with torch.no_grad():
        out["stat/ink_pred"] = (i_1 > 0.5).float().mean()
        out["stat/ink_target"] = drawing_a.mean()
        out["stat/w_sparsity"] = zero + w["sparsity"]
        out["stat/z_distance"] = (z_a - z_1).square().mean()
        out["stat/z_spread"] = 2.0 * codes.var(dim=0, unbiased=False).mean()
    out["fake/a"] = i_1.detach()
    if second:
        out["fake/2"] = i_2.detach()
    if interp_now:
        out["fake/t"] = i_t.detach()
    return out


def discriminator_losses(
    nets: Networks,
    batch,
    config: Config,
    step: int,
    fakes: dict[str, torch.Tensor] | None = None,
) -> dict[str, torch.Tensor]:
    """D-side losses: logistic real/fake and lazy R1 every ``r1_interval`` steps.

    ``fakes``: the ``"fake/..."`` entries of this step's :func:`generator_losses` (else the
    generator runs again without gradient). Returns ``{"adv_d", "r1", "total", "stat/..."}``; when
    :func:`discriminator_active` is False, ``total`` is a zero without gradient: skip backward.
    """
    zero = batch["maps_a"].new_zeros(())
    if not discriminator_active(config, step):
        return {"adv_d": zero, "r1": zero, "total": zero}
    maps_a = batch["maps_a"]
    if fakes is None:
        with torch.no_grad():
            got = generator_losses(
                nets, batch, config.replace(w_adv=0.0, w_percep=0.0, w_interp=0.0), step
            )
        fakes = {k: v for k, v in got.items() if k.startswith("fake/")}
    fake_list = [fakes["fake/a"]] + (
        [fakes["fake/t"]] if config.adv_on_interp and "fake/t" in fakes else []
    )
    real_list = [batch["drawing_a"]] + (
        [batch["drawing_a2"]] if len(fake_list) > 1 and "drawing_a2" in batch else []
    )
    fake = torch.cat(fake_list).detach()
    real = torch.cat(real_list).detach()
    d = nets.discriminator
    fake_maps = maps_a.repeat(len(fake_list), 1, 1, 1) if config.d_condition else None
    real_maps = maps_a.repeat(len(real_list), 1, 1, 1) if config.d_condition else None
    lazy_r1 = config.r1_gamma > 0 and step % config.r1_interval == 0
    if lazy_r1:
        real = real.requires_grad_(True)
    fake_logits = d(fake, fake_maps)
    real_logits = d(real, real_maps)
    out = {"adv_d": discriminator_adversarial_loss(real_logits, fake_logits)}
    if lazy_r1:
        out["r1"] = r1_penalty(real_logits, real) * (config.r1_gamma / 2.0) * config.r1_interval
    else:
        out["r1"] = zero
    out["total"] = out["adv_d"] + out["r1"]
    with torch.no_grad():
        out["stat/d_real"] = real_logits.mean()
        out["stat/d_fake"] = fake_logits.mean()
    return out
