"""The training loop: one process or ``torchrun`` data parallel, exact resume, atomic checkpoints.

Run it as ``linestyle-train fit DATA --config lite -o RUN`` or, on several GPUs / nodes::

    torchrun --nproc_per_node 4 -m linestyle_training.fit DATA --config lite -o RUN

Design decisions
----------------
* **Randomness is a function of (seed, step, rank).** Every step re-seeds torch, numpy and the batch
  sampler from these three numbers, so a resumed run repeats the exact batches, augmentations, noise and
  interpolation weights of an uninterrupted one (bit-identical subsequent steps on the CPU), and ranks
  draw disjoint random batches (the role a DistributedSampler plays for epoch-based loops).
* **Data parallel by gradient all-reduce.** The losses call E_G, E_S and G piecewise (several passes per
  step), which a ``DistributedDataParallel`` wrapper does not fit; after ``backward`` the gradients of
  every parameter are averaged across ranks with one bucketed ``all_reduce`` — the same arithmetic as DDP,
  equal to one process with the global batch up to floating-point order. BatchNorm configs use
  ``SyncBatchNorm``. Rank 0 alone logs, writes samples and checkpoints.
* **Checkpoints** are written atomically (temp file, fsync, rename) by
  :func:`linestyle_export.checkpoint.save_checkpoint`; the last ``keep`` and ``best.pt`` (lowest held-out
  reconstruction loss) are kept. A failed write (disk full) keeps the previous checkpoint and stops with
  one line.
* **CUDA** is used when present, with bfloat16 autocast; the CPU is the default elsewhere.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from linestyle.errors import ConfigError, LineStyleError
from linestyle.imaging import write_bytes

from .configs import Config, get_config
from .losses import discriminator_active, discriminator_losses, generator_losses
from .networks import build_networks

log = logging.getLogger(__name__)

__all__ = ["FitOptions", "FitResult", "SyntheticSource", "fit", "find_latest_checkpoint"]


@dataclass
class FitOptions:
    steps: int = 1000
    seed: int = 0
    log_every: int = 10
    sample_every: int = 250
    checkpoint_every: int = 250
    keep: int = 3
    device: str = "auto"  # "auto": CUDA when available, else CPU
    amp: bool = True  # bfloat16 autocast on CUDA
    d_every: int = 1  # run the discriminator step every N steps (CPU economics)
    time_budget: float | None = None  # seconds; stop (with a checkpoint) when exceeded
    threads: int | None = None
    quiet: bool = False


@dataclass
class FitResult:
    step: int
    seconds: float
    steps_per_hour: float
    last: dict = field(default_factory=dict)
    checkpoint: Path | None = None
    best: Path | None = None
    stopped_by: str | None = None  # "SIGTERM"/"SIGUSR1" when a signal ended the run early


class _StopSignals:
    """SIGTERM and SIGUSR1 (SLURM's ``--signal=USR1@300``, a scheduler's pre-emption) ask the loop to
    stop after the current step; the loop then writes a last checkpoint and returns normally, so the
    job exits 0 and ``--resume`` continues exactly. Installed only in the main thread (signals cannot
    be caught elsewhere); the previous handlers are restored on exit."""

    NAMES = ("SIGTERM", "SIGUSR1")

    def __init__(self):
        self.received: str | None = None
        self._previous: dict = {}

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is not threading.main_thread():
            return self
        for name in self.NAMES:
            sig = getattr(signal, name, None)
            if sig is None:  # Windows has no SIGUSR1
                continue
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        import signal

        self.received = signal.Signals(signum).name

    def __exit__(self, *exc) -> None:
        import signal

        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()


def _any_rank(flag: bool, world: int, device) -> bool:
    """Whether ``flag`` is set on any rank (every rank must stop at the same step)."""
    if world <= 1:
        return flag
    import torch.distributed as dist

    t = torch.tensor([1.0 if flag else 0.0], device=device)
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return bool(t.item() > 0)


# --------------------------------------------------------------------------------------------------
# data sources: anything with batch(batch_size, rng, device) -> dict in the losses' batch contract
# --------------------------------------------------------------------------------------------------


class SyntheticSource:
    """The learnability task of :mod:`linestyle_training.synthetic` as a training source."""

    def __init__(self, resolution: int, seed: int = 0, train_size: int = 128):
        from .synthetic import SyntheticLineTask

        self.task = SyntheticLineTask(resolution=resolution, train_size=train_size, seed=seed)
        self.resolution = resolution

    def batch(self, batch_size: int, rng: np.random.Generator, device) -> dict:
        self.task.rng = rng
        return self.task.batch(batch_size, device)

    def validation_batch(self, batch_size: int, device) -> dict:
        self.task.rng = np.random.default_rng(12345)
        saved, self.task.train = self.task.train, self.task.eval
        try:
            return self.task.batch(batch_size, device)
        finally:
            self.task.train = saved

    def provenance(self) -> dict:
        return {"data": "synthetic", "resolution": self.resolution}


def open_source(data: list[str | os.PathLike], config: Config, seed: int = 0):
    """A training source for dataset folders (``linestyle-train dataset`` output) or ``synthetic``."""
    if len(data) == 1 and str(data[0]) == "synthetic":
        return SyntheticSource(config.crop_size or config.resolution, seed=seed)
    from .data.source import DatasetSource

    return DatasetSource([Path(d) for d in data], config, seed=seed)


# --------------------------------------------------------------------------------------------------
# distributed helpers
# --------------------------------------------------------------------------------------------------


def _dist_env() -> tuple[int, int, int]:
    return (
        int(os.environ.get("RANK", 0)),
        int(os.environ.get("WORLD_SIZE", 1)),
        int(os.environ.get("LOCAL_RANK", 0)),
    )


def _init_distributed(device: torch.device) -> tuple[int, int]:
    rank, world, _ = _dist_env()
    if world > 1 and not torch.distributed.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        torch.distributed.init_process_group(backend=backend)
    return rank, world


def _all_reduce_gradients(params: list[torch.nn.Parameter], world: int) -> None:
    """Average gradients across ranks in one flat buffer (what DDP does, bucketed into one)."""
    if world <= 1:
        return
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return
    flat = torch.cat([g.reshape(-1) for g in grads])
    torch.distributed.all_reduce(flat)
    flat /= world
    offset = 0
    for g in grads:
        n = g.numel()
        g.copy_(flat[offset : offset + n].view_as(g))
        offset += n


def _step_seed(seed: int, step: int, rank: int) -> int:
    return int(
        np.random.SeedSequence([seed, step, rank]).generate_state(1, dtype=np.uint64)[0] >> 1
    )


# --------------------------------------------------------------------------------------------------
# checkpoints
# --------------------------------------------------------------------------------------------------


def find_latest_checkpoint(run: Path) -> Path | None:
    ckpts = sorted((run / "checkpoints").glob("step-*.pt"))
    return ckpts[-1] if ckpts else None


def _prune(run: Path, keep: int) -> None:
    ckpts = sorted((run / "checkpoints").glob("step-*.pt"))
    for old in ckpts[:-keep] if keep > 0 else []:
        old.unlink(missing_ok=True)


def _resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def _make_optimisers(nets, config: Config):
    g_opt = torch.optim.Adam(nets.generator_parameters(), lr=config.lr, betas=tuple(config.betas))
    # Lazy R1 (StyleGAN2): D's lr and betas are adjusted for the regularisation interval.
    c = config.r1_interval / (config.r1_interval + 1) if config.r1_gamma > 0 else 1.0
    betas = tuple(b**c for b in config.betas)
    d_opt = torch.optim.Adam(nets.discriminator.parameters(), lr=config.lr * c, betas=betas)
    return g_opt, d_opt


# --------------------------------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------------------------------


def fit(
    source,
    config: Config,
    run: str | os.PathLike,
    options: FitOptions | None = None,
    resume: bool = False,
    init_checkpoint: str | os.PathLike | None = None,
    provenance: dict | None = None,
    vgg_weights: str | None = None,
) -> FitResult:
    """Train ``config`` on ``source`` into the run folder ``run``.

    ``resume`` continues from the run's latest checkpoint (same config required); ``init_checkpoint``
    starts from another run's weights (fine-tuning) with fresh optimisers and step 0.
    """
    from linestyle_export.checkpoint import read_checkpoint, save_checkpoint

    options = options or FitOptions()
    run = Path(run)
    device = _resolve_device(options.device)
    if options.threads:
        torch.set_num_threads(options.threads)
    rank, world = _init_distributed(device)
    if device.type == "cuda":
        device = torch.device("cuda", _dist_env()[2])
        torch.cuda.set_device(device)
    is_main = rank == 0

    torch.manual_seed(options.seed)
    nets = build_networks(config, seed=options.seed).to(device)
    if config.geonet_norm == "batch" or config.stylenet_norm == "batch":
        if world > 1:
            nets = torch.nn.SyncBatchNorm.convert_sync_batchnorm(nets)
    g_opt, d_opt = _make_optimisers(nets, config)
    start_step = 0
    best_val = math.inf
    if resume:
        latest = find_latest_checkpoint(run)
        if latest is None:
            log.info("%s: no checkpoint to resume from; starting at step 0", run)
        else:
            ckpt = read_checkpoint(latest)
            if Config.from_dict(ckpt["config"]).to_dict() != config.to_dict():
                raise ConfigError(
                    f"{latest}: checkpoint from another config ({ckpt['config'].get('name')}); "
                    "resume with the same --config/--set, or use a new -o"
                )
            _load_states(nets, ckpt["state_dict"])
            g_opt.load_state_dict(ckpt["g_optimizer"])
            d_opt.load_state_dict(ckpt["d_optimizer"])
            start_step = int(ckpt["step"])
            best_val = float(ckpt.get("best_val", math.inf))
            if is_main:
                log.info("resumed %s at step %d", latest, start_step)
    elif init_checkpoint is not None:
        ckpt = read_checkpoint(init_checkpoint)
        theirs = Config.from_dict(ckpt["config"])
        if _architecture(theirs, gates=False) != _architecture(config, gates=False):
            raise ConfigError(
                f"{init_checkpoint}: checkpoint from another architecture ({theirs.name}); "
                "fine-tune with its config (omit --config)"
            )
        # a fine-tune may add the map gates (zero-initialised: the same generator to start with)
        added = config.map_gates and not theirs.map_gates
        _load_states(nets, ckpt["state_dict"], allow_missing=("map_gate.",) if added else ())
        provenance = {**(provenance or {}), "init": str(init_checkpoint), "init_step": ckpt["step"]}

    vgg = None
    if config.w_percep > 0 or config.w_interp > 0:
        from .vgg import load_vgg16, vgg_status

        vgg = load_vgg16(vgg_weights).to(device).eval()
        status = vgg_status(vgg)
        provenance = {**(provenance or {}), "vgg": status}
        if is_main and not status.get("pretrained", False):
            log.warning("perceptual loss uses the fallback VGG16 (%s)", status.get("note", status))

    provenance = {
        **(provenance or {}),
        **(source.provenance() if hasattr(source, "provenance") else {}),
    }
    if is_main:
        run.mkdir(parents=True, exist_ok=True)
        (run / "samples").mkdir(exist_ok=True)
        (run / "checkpoints").mkdir(exist_ok=True)
        write_bytes(run / "config.json", json.dumps(config.to_dict(), indent=2))
        write_bytes(run / "options.json", json.dumps(asdict(options), indent=2, default=str))
    val_batch = (
        source.validation_batch(min(4, config.batch_size), device)
        if hasattr(source, "validation_batch")
        else None
    )
    log_path = run / "log.csv"
    writer = None
    log_file = None
    tensorboard = None  # a SummaryWriter when the tensorboard package is installed, else False
    autocast = device.type == "cuda" and options.amp
    g_params = nets.generator_parameters()
    d_params = list(nets.discriminator.parameters())
    started = time.perf_counter()
    last: dict = {}
    checkpoint_path = None
    step = start_step
    bar = None
    lines = False  # farm logs: one "training: N/M" line per logged step instead of a redrawn bar
    if is_main and not options.quiet and not sys.stderr.isatty():
        lines = True
    elif is_main and not options.quiet:
        from tqdm import tqdm

        bar = tqdm(
            total=options.steps,
            initial=start_step,
            desc="training",
            unit="step",
            dynamic_ncols=True,
        )
    stop = _StopSignals()
    stopped_by = None
    try:
        stop.__enter__()
        for step in range(start_step, options.steps):
            seed = _step_seed(options.seed, step, rank)
            torch.manual_seed(seed)
            rng = np.random.default_rng(seed)
            gen = torch.Generator(device=device).manual_seed(seed)
            t0 = time.perf_counter()
            batch = source.batch(config.batch_size, rng, device)
            t_data = time.perf_counter() - t0
            nets.train()
            g_opt.zero_grad(set_to_none=True)
            with torch.autocast("cuda", dtype=torch.bfloat16, enabled=autocast):
                g_losses = generator_losses(nets, batch, config, step, vgg=vgg, generator=gen)
            g_losses["total"].backward()
            _all_reduce_gradients(g_params, world)
            g_opt.step()
            t_g = time.perf_counter() - t0 - t_data
            d_losses = {}
            if discriminator_active(config, step) and step % max(1, options.d_every) == 0:
                fakes = {k: v for k, v in g_losses.items() if k.startswith("fake/")}
                d_opt.zero_grad(set_to_none=True)
                d_losses = discriminator_losses(nets, batch, config, step, fakes=fakes)
                if d_losses["total"].requires_grad:
                    d_losses["total"].backward()
                    _all_reduce_gradients(d_params, world)
                    d_opt.step()
            t_step = time.perf_counter() - t0
            done = step + 1
            if is_main:
                last = {
                    "step": done,
                    **{
                        k: float(v.detach())
                        for k, v in g_losses.items()
                        if not k.startswith("fake/") and v.numel() == 1
                    },
                    **{f"d/{k}": float(v.detach()) for k, v in d_losses.items() if v.numel() == 1},
                    "sec_data": t_data,
                    "sec_g": t_g,
                    "sec_step": t_step,
                }
                if done % options.log_every == 0 or done == options.steps:
                    if writer is None:
                        new = not log_path.exists()
                        log_file = open(log_path, "a", newline="")
                        writer = csv.DictWriter(
                            log_file, fieldnames=list(last), extrasaction="ignore"
                        )
                        if new:
                            writer.writeheader()
                    writer.writerow(last)
                    log_file.flush()
                    if tensorboard is None:
                        tensorboard = _tensorboard(run)
                    if tensorboard:
                        for key, value in last.items():
                            if key != "step":
                                tensorboard.add_scalar(key, value, done)
                if lines and (done % options.log_every == 0 or done == options.steps):
                    shown = {k: f"{last[k]:.3g}" for k in list(last)[1:5]}
                    print(
                        f"training: {done}/{options.steps} "
                        + " ".join(f"{k}={v}" for k, v in shown.items()),
                        file=sys.stderr,
                        flush=True,
                    )
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix({k: f"{last[k]:.3g}" for k in list(last)[1:5]})
                if done % options.sample_every == 0 or done == options.steps:
                    _write_samples(run / "samples" / f"step-{done:06d}.png", nets, batch)
            budget_hit = (
                options.time_budget is not None
                and time.perf_counter() - started > options.time_budget
            )
            signalled = _any_rank(stop.received is not None, world, device)
            if signalled:
                stopped_by = stop.received or "signal"
                budget_hit = True  # checkpoint now and leave the loop
            if done % options.checkpoint_every == 0 or done == options.steps or budget_hit:
                val = _validation_loss(nets, val_batch, config) if val_batch else math.nan
                if is_main:
                    extra = {
                        "g_optimizer": g_opt.state_dict(),
                        "d_optimizer": d_opt.state_dict(),
                        "best_val": min(best_val, val) if math.isfinite(val) else best_val,
                        "val": val,
                    }
                    checkpoint_path = save_checkpoint(
                        run / "checkpoints" / f"step-{done:06d}.pt",
                        config,
                        nets,
                        done,
                        provenance,
                        **extra,
                    )
                    if math.isfinite(val) and val < best_val:
                        best_val = val
                        save_checkpoint(
                            run / "checkpoints" / "best.pt", config, nets, done, provenance, **extra
                        )
                    _prune(run, options.keep)
            if budget_hit:
                if is_main and stopped_by:
                    log.warning(
                        "%s at step %d: wrote %s; continue with --resume",
                        stopped_by,
                        done,
                        checkpoint_path,
                    )
                elif is_main:
                    log.info("time budget of %.0f s reached at step %d", options.time_budget, done)
                step = done
                break
        else:
            step = options.steps
    finally:
        stop.__exit__()
        if bar is not None:
            bar.close()
        if log_file is not None:
            log_file.close()
        if tensorboard:
            tensorboard.close()
    seconds = time.perf_counter() - started
    steps_done = max(step - start_step, 0)
    best_path = run / "checkpoints" / "best.pt"
    return FitResult(
        step=step,
        seconds=seconds,
        steps_per_hour=3600.0 * steps_done / seconds if seconds > 0 else 0.0,
        last=last,
        checkpoint=checkpoint_path,
        best=best_path if best_path.exists() else None,
        stopped_by=stopped_by,
    )


def _tensorboard(run: Path):
    """A TensorBoard writer into ``run/tb`` when tensorboard is installed (CSV logs always)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        log.debug("tensorboard is not installed; logging to CSV only")
        return False
    return SummaryWriter(str(run / "tb"))


def _architecture(config: Config, gates: bool = True) -> dict:
    """The config fields that decide the networks' parameter shapes (``gates``: with map_gates)."""
    keys = (
        "map_channels",
        "geonet_channels",
        "geonet_extra_convs",
        "stylenet_channels",
        "stylenet_extra_channels",
        "z_dim",
        "generator_input",
        "mapping_layers",
        "widths",
        "architecture",
        "geometry_skips",
        "d_channel_base",
        "d_channel_max",
        "d_condition",
    ) + (("map_gates",) if gates else ())
    d = config.to_dict()
    return {k: d.get(k) for k in keys}


def _load_states(nets, states: dict, allow_missing: tuple[str, ...] = ()) -> None:
    """Load each network's state; keys starting with ``allow_missing`` may be absent. StyleNet's
    training-only family probe is dropped when this config has none, and may be absent when the
    checkpoint had none (it starts untrained)."""
    probe = "family_head."
    for name, state in states.items():
        module = getattr(nets, name, None)
        if module is None:
            continue
        allowed = allow_missing
        if hasattr(module, "family_head"):
            if module.family_head is None:
                state = {k: v for k, v in state.items() if not k.startswith(probe)}
            elif not any(k.startswith(probe) for k in state):
                allowed = (*allowed, probe)
        if not allowed:
            module.load_state_dict(state)
            continue
        result = module.load_state_dict(state, strict=False)
        missing = [k for k in result.missing_keys if not k.startswith(allowed)]
        if missing or result.unexpected_keys:
            raise RuntimeError(
                f"{name}: checkpoint does not match (missing {missing}, "
                f"unexpected {result.unexpected_keys})"
            )


@torch.no_grad()
def _validation_loss(nets, batch, config: Config) -> float:
    """Held-out reconstruction L1 of I'_a = G(E_G(M_a); E_S(I_b, M_b)) with noise off."""
    was = nets.training
    nets.eval()
    try:
        z = nets.stylenet(batch["drawing_b"], batch["maps_b"])
        g = nets.geometry(batch["maps_a"])
        pred = nets.generate(g, z, batch["maps_a"], noise_mode="off")
        return float((pred - batch["drawing_a"]).abs().mean())
    finally:
        nets.train(was)


@torch.no_grad()
def _write_samples(path: Path, nets, batch) -> None:
    """A grid per sample row: ndotv map, target, style reference, reconstruction, interpolation strip
    from the target's style to the second style (5 steps)."""
    from linestyle.imaging import to_uint8, write_png

    was = nets.training
    nets.eval()
    try:
        n = min(4, batch["maps_a"].shape[0])
        maps_a, maps_b = batch["maps_a"][:n], batch["maps_b"][:n]
        g = nets.geometry(maps_a)
        z1 = nets.stylenet(batch["drawing_b"][:n], maps_b)
        recon = nets.generate(g, z1, maps_a, noise_mode="off")
        cols = [
            (maps_a[:, 0:1].clamp(0, 1)),
            1 - batch["drawing_a"][:n],
            1 - batch["drawing_b"][:n],
            1 - recon,
        ]
        if "drawing_a2" in batch:
            z2 = nets.stylenet(batch["drawing_a2"][:n], maps_a)
            for t in np.linspace(0, 1, 5):
                zt = (1 - t) * z1 + t * z2
                cols.append(1 - nets.generate(g, zt, maps_a, noise_mode="off"))
        rows = [torch.cat([c[i, 0] for c in cols], dim=1) for i in range(n)]
        grid = torch.cat(rows, dim=0).float().cpu().numpy()
        write_png(path, to_uint8(grid))
    finally:
        nets.train(was)


def config_from_options(name: str, overrides) -> Config:
    return get_config(name, list(overrides or []))


def main(argv=None) -> None:
    """``python -m linestyle_training.fit`` (what torchrun runs): the same options as
    ``linestyle-train fit``."""
    import sys

    import click

    from .cli.fit import command

    try:
        command.main(args=argv if argv is not None else sys.argv[1:], standalone_mode=False)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except LineStyleError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    finally:
        if torch.distributed.is_initialized():
            torch.distributed.destroy_process_group()


if __name__ == "__main__":
    main()
