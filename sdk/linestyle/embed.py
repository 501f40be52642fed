"""Keyframe embedding on the CPU: find the style code z that makes G(g; z) reproduce a drawing.

Supplementary §2 of the paper: z0 = StyleNet(drawing, maps) is a good start but misses strokes that are
not in the training styles (edited NPR, freehand drawings), so z is optimised against the blur-pyramid
loss (supp. eq. 1)

    L(z) = Σ_k ‖GaussSmooth_k(target) − GaussSmooth_k(G(g; z))‖₁

with L-BFGS. Here the loss and its gradient with respect to z come from the bundle's exported ONNX graph
(``embed_grad.onnx``), so no PyTorch is needed; scipy's L-BFGS-B drives it. Bundles without a gradient
graph (or when asked) use a gradient-free CMA-ES in the bundle's PCA subspace of training codes around z0,
which needs many more loss evaluations and reaches a higher loss (see docs/embedding.md).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .errors import DrawingError

log = logging.getLogger(__name__)

__all__ = [
    "CodePrior",
    "EmbedReport",
    "embed",
    "prior_components",
    "prepare_drawing",
    "stroke_width",
    "training_stroke_width",
]


@dataclass
class EmbedReport:
    """What an embedding did: its loss curve, how many evaluations, how long."""

    method: str
    z0_loss: float
    final_loss: float
    losses: list[float] = field(default_factory=list)  # best loss after each iteration
    times: list[float] = field(default_factory=list)  # seconds since the start, per entry of losses
    evaluations_at: list[int] = field(
        default_factory=list
    )  # evaluations so far, per entry of losses
    evaluations: int = 0
    seconds: float = 0.0
    iterations: int = 0
    stopped: str = ""  # "converged", "steps", "time budget"

    @property
    def improvement(self) -> float:
        """Relative loss reduction over z0 (0.25 = 25 % lower)."""
        return 1.0 - self.final_loss / self.z0_loss if self.z0_loss > 0 else 0.0

    def as_dict(self) -> dict:
        return {
            "method": self.method,
            "z0_loss": self.z0_loss,
            "final_loss": self.final_loss,
            "losses": list(self.losses),
            "times": list(self.times),
            "evaluations_at": list(self.evaluations_at),
            "evaluations": self.evaluations,
            "seconds": self.seconds,
            "iterations": self.iterations,
            "stopped": self.stopped,
        }


def training_stroke_width(size: tuple[int, int]) -> float:
    """Stroke width of the NPR training drawings at ``size`` (``linestyle.npr.draw``'s default)."""
    from .npr.draw import default_width

    return default_width(size)


def stroke_width(drawing: np.ndarray, threshold: float = 0.5) -> float:
    """Mean stroke width in pixels: ink area over half the ink outline length (0 when blank)."""
    ink = np.asarray(drawing) >= threshold
    area = float(ink.sum())
    if area == 0:
        return 0.0
    # Outline length ≈ number of ink/paper pixel edges (4-neighbourhood).
    edges = (
        np.count_nonzero(ink[:, 1:] != ink[:, :-1])
        + np.count_nonzero(ink[1:, :] != ink[:-1, :])
        + np.count_nonzero(ink[0])
        + np.count_nonzero(ink[-1])
        + np.count_nonzero(ink[:, 0])
        + np.count_nonzero(ink[:, -1])
    )
    return 2.0 * area / max(edges, 1)


def prepare_drawing(drawing: np.ndarray, target_width: float | None = None) -> np.ndarray:
    """Bring a drawing to the training drawings' ink format: float32 in [0,1], ink = 1, anti-aliased
    strokes of about ``target_width`` pixels, quantised to 8 bits like the training data.

    A drawing whose stroke width differs from ``target_width`` by a pixel or more is vectorised
    (:func:`linestyle.strokes.vectorise`) and its strokes redrawn at ``target_width``: a faithful
    copy of every stroke at the training width (a grey erosion instead broke overlapping thick
    strokes into fragments and thinned a 4.6-px keyframe to 1.9 px). Dashes stay dashes; the
    stroke's appearance itself is learned separately (:mod:`linestyle.strokes.appearance`)."""
    d = np.clip(np.asarray(drawing, dtype=np.float32), 0.0, 1.0)
    if d.ndim != 2:
        raise DrawingError(f"a drawing is (H, W); got shape {d.shape}")
    if float(d.max()) < 0.05:
        raise DrawingError("the drawing is empty (no ink); draw some lines or pick another file")
    if target_width:
        width = stroke_width(d)
        if abs(width - target_width) >= 1.0:
            d = redraw_at_width(d, target_width)
    return np.round(np.clip(d, 0.0, 1.0) * 255.0).astype(np.float32) / 255.0


def redraw_at_width(drawing: np.ndarray, width: float) -> np.ndarray:
    """The drawing vectorised and its strokes redrawn ``width`` px wide, anti-aliased, ink = 1."""
    from .strokes.render import rasterise
    from .strokes.vectorise import vectorise

    d = np.asarray(drawing, dtype=np.float32)
    try:
        strokes = vectorise(d, threshold=0.5 * max(float(d.max()), 0.1))
    except DrawingError:
        return d
    if not strokes:
        return d
    strokes = [s.replace(thickness=np.full(len(s), float(width))) for s in strokes]
    return rasterise(strokes, (d.shape[1], d.shape[0]))


def keyframe_appearance(model, drawing: np.ndarray, maps, z: np.ndarray, bands=None):
    """The stroke appearance of a keyframe drawing: paired with G(g_t0, z*), the model's own
    drawing at that frame (:func:`linestyle.strokes.appearance.learn_appearance`)."""
    from .strokes.appearance import learn_appearance

    data = maps.data if hasattr(maps, "data") else np.asarray(maps, dtype=np.float32)
    g = model.encode_geometry(data) if getattr(model, "uses_geometry", True) else None
    kw = {"bands": bands} if bands is not None else {}
    generic = model.generate(
        g, np.asarray(z, np.float32), data if getattr(model, "needs_maps", True) else None, **kw
    )
    return learn_appearance(np.clip(np.asarray(drawing, np.float32), 0, 1), generic)


def embed(
    model,
    drawing: np.ndarray,
    maps,
    method: str = "gradient",
    steps: int = 50,
    time_budget: float | None = None,
    tolerance: float = 1e-5,
    population: int | None = None,
    seed: int = 0,
    code_prior: float | None = None,
    bands=None,
) -> tuple[np.ndarray, EmbedReport]:
    """Embed ``drawing`` (H,W, ink = 1) drawn over ``maps`` (GeometryMaps or (6,H,W)) into z.

    With a bundle that has line selection (``model.selection``, :mod:`linestyle.selection`) the
    code is ``[z | w]``: the selection weights ``w`` are fitted on the frame's ``bands``
    (:func:`linestyle.selection.frame_bands`, required then) and z is embedded against the part of
    the drawing the selected bands do not draw.

    Parameters
    ----------
    method : ``"gradient"`` (L-BFGS-B on the exported loss and gradient; default) or
        ``"gradient-free"`` (CMA-ES in the bundle's PCA subspace; for bundles without a gradient
        graph), or ``"stylenet"`` (z0 alone).
    steps : maximum iterations (L-BFGS) or generations (CMA-ES).
    time_budget : seconds; the best code so far is returned when it runs out.
    tolerance : relative loss change below which L-BFGS stops.
    code_prior : weight of the code-manifold prior during L-BFGS (issue 22 (b)): the loss gains
        ``code_prior · L(z0) · off(z)``, where ``off(z)`` is the mean square of the part of the
        normalised code outside the span of the bundle's PCA of training codes (0 on that
        subspace). It keeps the optimised code where StyleNet puts styles, so what it changes
        carries to other frames, instead of fitting the keyframe's pixels with directions G only
        uses at that frame. ``None``: the bundle's own setting (manifest ``embedding.code_prior``),
        else 0 (off). Needs the bundle's PCA.
    """
    data = maps.data if hasattr(maps, "data") else np.asarray(maps, dtype=np.float32)
    width, height = model.size
    if data.shape[-2:] != (height, width):
        from .errors import BundleError

        raise BundleError(
            f"maps are {data.shape[-1]}x{data.shape[-2]} but the model draws {width}x{height}; "
            f"compute the maps at size=({width}, {height})"
        )
    target = np.asarray(drawing, dtype=np.float32)
    if target.shape != (height, width):
        raise DrawingError(
            f"drawing is {target.shape[1]}x{target.shape[0]}, the model frame is {width}x{height}; "
            "read it with linestyle.imaging.read_drawing(path, size=model.size)"
        )
    target = prepare_drawing(target, training_stroke_width(model.size))
    start = time.perf_counter()
    selection = getattr(model, "selection", None)
    weights = None
    if selection is not None:
        if bands is None:
            from .errors import BundleError

            raise BundleError(
                f"the model {model.path} fits each keyframe's line selection on the frame's NPR "
                "lines: pass bands=linestyle.selection.frame_bands(seq, t, model.size)"
            )
        bands = np.asarray(bands, np.float32)
        weights = selection.fit(target, bands)
        target = selection.residual(target, weights, bands)
    g = model.encode_geometry(data) if getattr(model, "uses_geometry", True) else None
    z0 = (
        model.encode_style(target, data)
        if selection is None
        else model.encode_style(target, data, bands)
    )
    z0 = np.asarray(z0, dtype=np.float32).reshape(-1)
    z0 = z0[: getattr(model, "net_z_dim", z0.size)]
    if method == "stylenet":
        loss0 = float(model.embed_loss(g, z0, target, data))
        took = time.perf_counter() - start
        z, report = z0, EmbedReport("stylenet", loss0, loss0, [loss0], [took], [1], 1, took)
    elif method == "gradient" and not getattr(model, "has_gradient", True):
        log.warning("this bundle has no gradient graph; embedding gradient-free instead")
        z, report = _cma(model, g, z0, target, data, steps, time_budget, population, seed, start)
    elif method == "gradient":
        prior = _code_prior(model, code_prior)
        z, report = _lbfgs(model, g, z0, target, data, steps, time_budget, tolerance, start, prior)
    elif method == "gradient-free":
        z, report = _cma(model, g, z0, target, data, steps, time_budget, population, seed, start)
    else:
        raise ValueError(
            f"unknown embedding method {method!r}; use gradient, gradient-free or stylenet"
        )
    if weights is not None:
        z = np.concatenate([np.asarray(z, np.float32).reshape(-1), weights]).astype(np.float32)
    return z, report


class CodePrior:
    """``off(z) = mean((I - B Bᵀ)(ẑ - μ))²`` with ẑ = z / rms(z) (G reads only the direction of z)
    and B the orthonormal PCA axes of the bundle's training codes; :meth:`value_and_grad` gives it
    and its gradient with respect to the raw z."""

    def __init__(self, mean: np.ndarray, components: np.ndarray, weight: float):
        self.mean = np.asarray(mean, np.float64).reshape(-1)
        self.basis = np.asarray(components, np.float64).reshape(-1, self.mean.size)  # (K, d)
        self.weight = float(weight)

    def value_and_grad(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        z = np.asarray(z, np.float64).reshape(-1)
        d = z.size
        rms = math.sqrt(float(z @ z) / d) + 1e-12
        zh = z / rms
        v = zh - self.mean
        r = v - self.basis.T @ (self.basis @ v)  # the part off the subspace
        value = float(r @ r) / d
        g_zh = (2.0 / d) * (
            r - self.basis.T @ (self.basis @ r)
        )  # projector is symmetric, idempotent
        grad = (g_zh - zh * (float(zh @ g_zh) / d)) / rms  # through ẑ = z / rms(z)
        return value, grad


def _code_prior(model, weight: float | None) -> CodePrior | None:
    settings = getattr(model, "embedding_settings", {})
    if weight is None:
        weight = float(settings.get("code_prior", 0.0) or 0.0)
    if weight <= 0:
        return None
    pca = getattr(model, "pca", None)
    if pca is None or not len(pca.components):
        log.warning("bundle has no PCA of training codes; embedding without the code prior")
        return None
    return CodePrior(
        pca.mean,
        pca.components[: prior_components(pca.variance, settings.get("code_prior_variance", 0.99))],
        weight,
    )


def prior_components(variance, share: float = 0.99) -> int:
    """How many leading PCA axes explain ``share`` of the training codes' variance (at least 1)."""
    v = np.maximum(np.asarray(variance, np.float64).reshape(-1), 0.0)
    if not v.size or v.sum() <= 0:
        return max(1, v.size)
    return int(min(v.size, np.searchsorted(np.cumsum(v) / v.sum(), float(share)) + 1))


def _lbfgs(model, g, z0, target, maps, steps, time_budget, tolerance, start, prior=None):
    from scipy.optimize import minimize

    evals = 0
    best = {"loss": math.inf, "z": z0.copy(), "objective": math.inf}
    curve: list[float] = []
    scale = 0.0  # prior weight × L(z0), set at the first evaluation

    def fun(z):
        nonlocal evals, scale
        evals += 1
        loss, grad = model.embed_loss_and_grad(g, z.astype(np.float32), target, maps)
        loss = float(loss)
        grad = np.asarray(grad, dtype=np.float64).reshape(-1)
        objective = loss
        if prior is not None:
            if evals == 1:
                scale = prior.weight * max(loss, 1e-12)
            p_value, p_grad = prior.value_and_grad(z)
            objective = loss + scale * p_value
            grad = grad + scale * p_grad
        if objective < best["objective"]:
            best["objective"], best["loss"] = objective, loss
            best["z"] = z.astype(np.float32).copy()
        return objective, grad

    loss0, _ = fun(z0.astype(np.float64))
    curve.append(loss0)
    stamps = [time.perf_counter() - start]
    counts = [evals]
    stopped = "steps"

    def callback(intermediate_result=None):
        nonlocal stopped
        curve.append(best["loss"])
        stamps.append(time.perf_counter() - start)
        counts.append(evals)
        if time_budget is not None and time.perf_counter() - start > time_budget:
            stopped = "time budget"
            raise StopIteration

    result = minimize(
        fun,
        z0.astype(np.float64),
        jac=True,
        method="L-BFGS-B",
        callback=callback,
        options={"maxiter": int(steps), "ftol": tolerance, "gtol": 1e-9, "maxcor": 20},
    )
    if stopped == "steps" and result.nit < steps:
        stopped = "converged"
    report = EmbedReport(
        "gradient",
        loss0,
        best["loss"],
        curve,
        stamps,
        counts,
        evals,
        time.perf_counter() - start,
        int(result.nit),
        stopped,
    )
    return best["z"], report


def _cma(model, g, z0, target, maps, steps, time_budget, population, seed, start):
    """(μ/μ_w, λ)-CMA-ES (Hansen's tutorial defaults) on PCA coefficients a: z = z0 + B·(σ_pca ⊙ a)."""
    basis, scale = _pca_basis(model, z0)
    k = basis.shape[1]
    rng = np.random.default_rng(seed)
    lam = population or 4 + int(3 * math.log(k))
    mu = lam // 2
    weights = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    weights /= weights.sum()
    mueff = 1.0 / np.sum(weights**2)
    cc = (4 + mueff / k) / (k + 4 + 2 * mueff / k)
    cs = (mueff + 2) / (k + mueff + 5)
    c1 = 2 / ((k + 1.3) ** 2 + mueff)
    cmu = min(1 - c1, 2 * (mueff - 2 + 1 / mueff) / ((k + 2) ** 2 + mueff))
    damps = 1 + 2 * max(0.0, math.sqrt((mueff - 1) / (k + 1)) - 1) + cs
    chi_n = math.sqrt(k) * (1 - 1 / (4 * k) + 1 / (21 * k * k))
    mean = np.zeros(k)
    sigma = 0.3
    C = np.eye(k)
    pc, ps = np.zeros(k), np.zeros(k)

    def decode(a):
        return (z0 + basis @ (scale * a)).astype(np.float32)

    evals = 1
    loss0 = float(model.embed_loss(g, z0, target, maps))
    best_loss, best_z = loss0, z0.copy()
    curve = [loss0]
    stamps = [time.perf_counter() - start]
    counts = [evals]
    stopped = "steps"
    gen = 0
    for gen in range(1, int(steps) + 1):
        eigval, eigvec = np.linalg.eigh(C)
        eigval = np.maximum(eigval, 1e-20)
        sqrt_c = eigvec * np.sqrt(eigval)
        y = rng.standard_normal((lam, k)) @ sqrt_c.T
        cand = mean + sigma * y
        losses = np.array([float(model.embed_loss(g, decode(a), target, maps)) for a in cand])
        evals += lam
        order = np.argsort(losses)
        if losses[order[0]] < best_loss:
            best_loss, best_z = float(losses[order[0]]), decode(cand[order[0]])
        curve.append(best_loss)
        stamps.append(time.perf_counter() - start)
        counts.append(evals)
        y_sel = y[order[:mu]]
        y_w = weights @ y_sel
        mean = mean + sigma * y_w
        inv_sqrt = eigvec @ np.diag(1 / np.sqrt(eigval)) @ eigvec.T
        ps = (1 - cs) * ps + math.sqrt(cs * (2 - cs) * mueff) * (inv_sqrt @ y_w)
        hsig = np.linalg.norm(ps) / math.sqrt(1 - (1 - cs) ** (2 * gen)) / chi_n < 1.4 + 2 / (k + 1)
        pc = (1 - cc) * pc + hsig * math.sqrt(cc * (2 - cc) * mueff) * y_w
        C = (
            (1 - c1 - cmu) * C
            + c1 * (np.outer(pc, pc) + (1 - hsig) * cc * (2 - cc) * C)
            + cmu * (y_sel.T * weights) @ y_sel
        )
        sigma *= math.exp((cs / damps) * (np.linalg.norm(ps) / chi_n - 1))
        if time_budget is not None and time.perf_counter() - start > time_budget:
            stopped = "time budget"
            break
    report = EmbedReport(
        "gradient-free",
        loss0,
        best_loss,
        curve,
        stamps,
        counts,
        evals,
        time.perf_counter() - start,
        gen,
        stopped,
    )
    return best_z, report


def _pca_basis(model, z0):
    """(z_dim, k) orthonormal basis and per-axis standard deviations of the bundle's training codes."""
    pca = getattr(model, "pca", None)
    if pca is not None and len(pca.components):
        basis = np.asarray(pca.components, dtype=np.float64).T  # (z_dim, k)
        std = np.sqrt(np.maximum(np.asarray(pca.variance, dtype=np.float64), 1e-12))
        return basis, std
    # No PCA in the bundle: a random orthonormal subspace at the code's scale (documented fallback).
    log.warning("bundle has no PCA basis of training codes; searching a random 16-d subspace")
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.standard_normal((len(z0), 16)))
    return q, np.full(16, float(np.std(z0)) or 1.0)
