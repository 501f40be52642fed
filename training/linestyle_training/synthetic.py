"""A synthetic task where the target drawing is a known function of the maps and the style.

The learnability gate (issue 7): before any real data is tuned, the ``lite`` networks and losses
must learn to draw here on a CPU. Each "geometry" is a set of six 2-D maps in the real channel order
(``ndotv, depth, dwkr, k1_pos, k1_neg, q1``):

* ``k1_pos`` holds thin ridge curves (circle arcs and wavy curves, one pixel wide) whose value on the
  curve is a *ridge strength* in [0, 1] that varies smoothly along it, with a weaker halo around the
  curve (curvature maps are smooth across a ridge);
* ``k1_neg`` holds valley curves built the same way that no style ever draws (a distractor);
* ``ndotv``, ``depth``, ``dwkr``, ``q1`` are smooth random fields (more distractors).

Style ``s`` draws exactly the ridge pixels whose strength exceeds ``thresholds[s]`` (like an NPR ridge
threshold), so the two styles draw nested but clearly different line sets. A training sample follows
the batch contract of :mod:`linestyle_training.losses`: the target and the style reference share the
style but not the geometry, and the second style is drawn on the target's geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.ndimage import gaussian_filter, zoom

__all__ = [
    "SyntheticGeometry",
    "SyntheticLineTask",
    "ink_iou",
    "make_geometry",
    "train_synthetic",
    "LEARNABILITY_OVERRIDES",
]

#: the gate's setting: ``lite`` at 128², VGG at half the image size as ``lite`` has at 256²
LEARNABILITY_OVERRIDES: tuple[str, ...] = ("resolution=128", "percep_resolution=64")


@dataclass(frozen=True)
class SyntheticGeometry:
    """One synthetic frame: ``maps`` (6, H, W) float32 and the ridge ``strength`` (H, W) (0 off the
    ridge curves), from which every style's drawing follows."""

    maps: np.ndarray
    strength: np.ndarray

    def drawing(self, threshold: float) -> np.ndarray:
        """(H, W) float32 drawing of the style with this threshold (ink = 1)."""
        return (self.strength > threshold).astype(np.float32)


def _smooth_field(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Smooth random field in [0, 1]: a ``cells``² grid of uniforms, cubic-spline up-sampled."""
    grid = rng.random((cells, cells))
    f = zoom(grid, size / cells, order=3, mode="reflect")[:size, :size]
    f = f - f.min()
    return (f / max(f.max(), 1e-6)).astype(np.float32)


def _curves(rng: np.random.Generator, size: int, count: int) -> np.ndarray:
    """(count, T, 2) points (row, col) along random arcs and wavy curves, < 0.5 px apart."""
    t = np.linspace(0.0, 1.0, 4 * size)[None, :]
    kind = rng.random((count, 1)) < 0.5
    # circle arcs
    cy, cx = rng.uniform(0.15, 0.85, (2, count, 1)) * size
    radius = rng.uniform(0.08, 0.35, (count, 1)) * size
    a0 = rng.uniform(0, 2 * np.pi, (count, 1))
    span = rng.uniform(0.6, 1.6, (count, 1)) * np.pi
    ang = a0 + span * t
    arc = np.stack([cy + radius * np.sin(ang), cx + radius * np.cos(ang)], axis=-1)
    # wavy lines: a straight segment plus a sinusoidal offset along its normal
    p0 = rng.uniform(0.1, 0.9, (count, 1, 2)) * size
    theta = rng.uniform(0, np.pi, (count, 1))
    length = rng.uniform(0.4, 0.8, (count, 1)) * size
    d = np.stack([np.sin(theta), np.cos(theta)], axis=-1)
    nrm = np.stack([np.cos(theta), -np.sin(theta)], axis=-1)
    amp = rng.uniform(0.02, 0.08, (count, 1)) * size
    freq = rng.uniform(0.5, 2.0, (count, 1))
    off = (amp * np.sin(2 * np.pi * freq * t))[..., None]
    wave = p0 + (length * (t - 0.5))[..., None] * d + off * nrm
    return np.where(kind[..., None], arc, wave)


def _rasterise(points: np.ndarray, values: np.ndarray, size: int) -> np.ndarray:
    """Max of ``values`` per pixel over the (n, 2) points (row, col) inside the image."""
    ij = np.floor(points).astype(np.int64)
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < size) & (ij[:, 1] >= 0) & (ij[:, 1] < size)
    img = np.zeros((size, size), dtype=np.float32)
    np.maximum.at(img, (ij[ok, 0], ij[ok, 1]), values[ok].astype(np.float32))
    return img


def _line_channel(
    rng: np.random.Generator, size: int, count: int, strength_field: np.ndarray
) -> np.ndarray:
    """Strength on one-pixel curves (0 elsewhere); strengths in [0.02, 1] sampled from the field."""
    pts = _curves(rng, size, count).reshape(-1, 2)
    ij = np.clip(np.floor(pts).astype(np.int64), 0, size - 1)
    vals = np.clip(strength_field[ij[:, 0], ij[:, 1]], 0.02, 1.0)
    return _rasterise(pts, vals, size)


def make_geometry(rng: np.random.Generator, size: int, ridges: int = 7) -> SyntheticGeometry:
    """One random synthetic frame (see the module doc)."""
    strength = _line_channel(rng, size, ridges, _smooth_field(rng, size, 4))
    valleys = _line_channel(rng, size, max(2, ridges // 2), _smooth_field(rng, size, 4))
    # a halo across each curve (≈ 0.24 x strength beside it): the ridge is a local maximum
    k1_pos = np.maximum(strength, gaussian_filter(strength, 1.0))
    k1_neg = np.maximum(valleys, gaussian_filter(valleys, 1.0))
    ndotv = _smooth_field(rng, size, 6)
    depth = 0.1 + 0.9 * _smooth_field(rng, size, 3)
    dwkr = 2.0 * _smooth_field(rng, size, 8) - 1.0
    q1 = _smooth_field(rng, size, 10)
    maps = np.stack([ndotv, depth, dwkr, k1_pos, k1_neg, q1]).astype(np.float32)
    return SyntheticGeometry(maps=maps, strength=strength)


def ink_iou(
    pred: np.ndarray | torch.Tensor, target: np.ndarray | torch.Tensor, threshold=0.5
) -> float:
    """Intersection over union of ink (``> threshold``) between two drawings; 1.0 if both blank."""
    p = np.asarray(pred.detach().cpu() if isinstance(pred, torch.Tensor) else pred) > threshold
    t = (
        np.asarray(target.detach().cpu() if isinstance(target, torch.Tensor) else target)
        > threshold
    )
    union = np.logical_or(p, t).sum()
    return 1.0 if union == 0 else float(np.logical_and(p, t).sum() / union)


class SyntheticLineTask:
    """A pool of synthetic geometries and two threshold styles.

    Parameters
    ----------
    resolution : H = W.
    train_size, eval_size : geometries in the training pool and the held-out pool.
    thresholds : ridge-strength threshold of each style.
    seed : makes the pools and the batch stream deterministic.
    """

    def __init__(
        self,
        resolution: int = 128,
        train_size: int = 256,
        eval_size: int = 16,
        thresholds: tuple[float, ...] = (0.2, 0.65),
        seed: int = 0,
    ):
        self.resolution = resolution
        self.thresholds = tuple(thresholds)
        rng = np.random.default_rng(seed)
        self.train = [make_geometry(rng, resolution) for _ in range(train_size)]
        self.eval = [make_geometry(rng, resolution) for _ in range(eval_size)]
        self.rng = np.random.default_rng(seed + 1)

    def batch(self, batch_size: int, device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
        """One training batch in the :mod:`linestyle_training.losses` contract."""
        n, rng = len(self.train), self.rng
        a = rng.integers(0, n, batch_size)
        b = (a + rng.integers(1, n, batch_size)) % n  # another geometry
        x = rng.integers(0, len(self.thresholds), batch_size)
        y = (x + rng.integers(1, len(self.thresholds), batch_size)) % len(self.thresholds)
        return self._pack(a, b, x, y, self.train, device)

    def _pack(self, a, b, x, y, pool, device) -> dict[str, torch.Tensor]:
        th = self.thresholds
        arrays = {
            "maps_a": np.stack([pool[i].maps for i in a]),
            "maps_b": np.stack([pool[i].maps for i in b]),
            "drawing_a": np.stack([pool[i].drawing(th[s]) for i, s in zip(a, x)])[:, None],
            "drawing_b": np.stack([pool[i].drawing(th[s]) for i, s in zip(b, x)])[:, None],
            "drawing_a2": np.stack([pool[i].drawing(th[s]) for i, s in zip(a, y)])[:, None],
        }
        return {k: torch.from_numpy(v).to(device) for k, v in arrays.items()}

    @torch.no_grad()
    def evaluate(self, nets, noise_mode: str = "off") -> dict[str, float]:
        """Held-out ink IoU per style, with the style code taken from a reference drawn on another
        held-out geometry. Returns ``iou_s<k>`` (prediction vs own target), ``cross_s<k>``
        (prediction vs the other style's target), ``pred_iou_between_styles`` and ink fractions."""
        was_training = nets.training
        nets.eval()
        device = next(nets.parameters()).device
        n = len(self.eval)
        a = np.arange(n)
        b = (a + 1) % n
        maps_a = torch.from_numpy(np.stack([g.maps for g in self.eval])).to(device)
        maps_b = maps_a[torch.from_numpy(b).to(device)]
        g = nets.geometry(maps_a)
        preds, targets, out = [], [], {}
        for s, th in enumerate(self.thresholds):
            ref = torch.from_numpy(np.stack([self.eval[i].drawing(th) for i in b])[:, None])
            z = nets.stylenet(ref.to(device), maps_b)
            pred = nets.generate(g, z, maps_a, noise_mode=noise_mode).cpu().numpy()[:, 0]
            target = np.stack([self.eval[i].drawing(th) for i in a])
            preds.append(pred)
            targets.append(target)
            out[f"iou_s{s}"] = float(np.mean([ink_iou(p, t) for p, t in zip(pred, target)]))
            out[f"ink_pred_s{s}"] = float((pred > 0.5).mean())
            out[f"ink_target_s{s}"] = float(target.mean())
        k = len(self.thresholds)
        for s in range(k):
            other = targets[(s + 1) % k]
            out[f"cross_s{s}"] = float(np.mean([ink_iou(p, t) for p, t in zip(preds[s], other)]))
        out["pred_iou_between_styles"] = float(
            np.mean([ink_iou(p, q) for p, q in zip(preds[0], preds[1 % k])])
        )
        out["target_iou_between_styles"] = float(
            np.mean([ink_iou(p, q) for p, q in zip(targets[0], targets[1 % k])])
        )
        nets.train(was_training)
        return out


def train_synthetic(
    config,
    task: SyntheticLineTask,
    seconds: float,
    eval_every: float = 30.0,  # seconds of training between evaluations
    seed: int = 0,
    max_steps: int | None = None,
    log=None,  # callable(dict) per evaluation row
    cpu_seconds: float | None = None,  # also stop after this much process CPU time in training
) -> tuple[list[dict], object]:
    """Train ``config``'s networks with its losses on ``task`` for ``seconds`` of wall time (or
    ``cpu_seconds`` of process CPU time, all threads, whichever comes first: on a shared machine,
    ``cpu_seconds = minutes * 60 * threads`` is what the run would take on its own cores).

    A minimal stand-in for the real training loop (issue 8), with the same per-step calls:
    :func:`~linestyle_training.losses.generator_losses` then, when active,
    :func:`~linestyle_training.losses.discriminator_losses`, Adam with ``config.lr`` / ``betas``.
    Ctrl-C (KeyboardInterrupt) ends training early and still returns. Returns the evaluation
    history (one dict per evaluation: step, seconds, losses, metrics of
    :meth:`SyntheticLineTask.evaluate`) and the trained networks. Evaluation time is not counted.
    """
    import time

    from .losses import discriminator_active, discriminator_losses, generator_losses
    from .networks import build_networks

    torch.manual_seed(seed)
    nets = build_networks(config, seed=seed)
    opt_g = torch.optim.Adam(nets.generator_parameters(), lr=config.lr, betas=config.betas)
    opt_d = torch.optim.Adam(nets.discriminator.parameters(), lr=config.lr, betas=config.betas)
    history: list[dict] = []
    train_time, cpu_time, next_eval, step = 0.0, 0.0, 0.0, 0
    threads = torch.get_num_threads()
    running: dict[str, float] = {}

    def evaluate():
        row = {
            "step": step,
            "seconds": round(train_time, 2),  # wall time in training steps
            "cpu_seconds": round(cpu_time, 2),  # process CPU time (all threads)
            "core_seconds": round(cpu_time / threads, 2),  # = wall time on dedicated cores
        }
        row.update(
            {k: round(v / max(running.get("_n", 1), 1), 5) for k, v in running.items() if k != "_n"}
        )
        row.update(task.evaluate(nets))
        history.append(row)
        running.clear()
        if log is not None:
            log(row)

    try:
        while True:
            progress = train_time if cpu_seconds is None else cpu_time / threads
            if progress >= next_eval:
                evaluate()
                next_eval += eval_every
            if (
                train_time >= seconds
                or (cpu_seconds is not None and cpu_time >= cpu_seconds)
                or (max_steps is not None and step >= max_steps)
            ):
                break
            t0, c0 = time.perf_counter(), time.process_time()
            batch = task.batch(config.batch_size)
            nets.discriminator.requires_grad_(False)
            losses = generator_losses(nets, batch, config, step)
            opt_g.zero_grad(set_to_none=True)
            losses["total"].backward()
            opt_g.step()
            nets.discriminator.requires_grad_(True)
            if discriminator_active(config, step):
                fakes = {k: v for k, v in losses.items() if k.startswith("fake/")}
                d_losses = discriminator_losses(nets, batch, config, step, fakes=fakes)
                opt_d.zero_grad(set_to_none=True)
                d_losses["total"].backward()
                opt_d.step()
                for k in ("adv_d", "r1"):
                    running[k] = running.get(k, 0.0) + float(d_losses[k].detach())
            for k, v in losses.items():
                if not k.startswith("fake/"):
                    running[k] = running.get(k, 0.0) + float(v.detach())
            running["_n"] = running.get("_n", 0) + 1
            step += 1
            train_time += time.perf_counter() - t0
            cpu_time += time.process_time() - c0
    except KeyboardInterrupt:  # an interrupted run still returns its history
        pass
    if history[-1]["step"] != step:
        evaluate()
    return history, nets
