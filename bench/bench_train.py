"""Network sizes and speeds per config: parameters, MACs per frame, torch forward time, ONNX Runtime
generator time (lite must be <= 35 ms at 256² on 2 cores), seconds per training step.

    .venv/bin/python bench/bench_train.py                      # tiny, lite, lite-vanilla, paper
    .venv/bin/python bench/bench_train.py --configs lite --steps 5 --threads 2

Prints median tables; the ORT line carries the ratio against torch eager measured in the same run.
CPU time is printed beside wall time because the machine may be shared.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from linestyle_training.configs import get_config
from linestyle_training.losses import (
    discriminator_active,
    discriminator_losses,
    generator_losses,
)
from linestyle_training.networks import build_networks, count_macs, count_parameters

ORT_BUDGET_MS = 35.0


def _median_time(fn, repeats: int) -> tuple[float, float]:
    """(median wall s, median CPU s) of fn() after one warm-up call."""
    fn()
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return statistics.median(walls), statistics.median(cpus)


def _inputs(cfg, b: int = 1, device: str = "cpu"):
    gen = torch.Generator().manual_seed(0)
    h = cfg.resolution
    maps = torch.rand(b, cfg.map_channels, h, h, generator=gen).to(device)
    drawing = (torch.rand(b, 1, h, h, generator=gen) > 0.95).float().to(device)
    return maps, drawing


class _GeneratorGraph(torch.nn.Module):
    """What generator.onnx holds: (g, z[, maps]) -> drawing, noise off."""

    def __init__(self, nets):
        super().__init__()
        self.nets = nets

    def forward(self, g, z, maps):
        return self.nets.generate(g, z, maps, noise_mode="off")


def ort_generator_ms(nets, cfg, threads: int, repeats: int) -> tuple[float, float, float, float]:
    """(ORT median wall ms, ORT median CPU ms, torch eager median wall ms, max |ORT - torch|) of
    the generator at 1 frame."""
    import onnxruntime as ort

    nets = nets.eval()
    maps, drawing = _inputs(cfg)
    with torch.no_grad():
        g = nets.geometry(maps)
        z = nets.stylenet(drawing, maps)
    if g is None:
        g = torch.zeros(1, 1)
    graph = _GeneratorGraph(nets)
    if not cfg.uses_geometry:

        class _NoG(torch.nn.Module):
            def __init__(self, nets):
                super().__init__()
                self.nets = nets

            def forward(self, g, z, maps):
                return self.nets.generate(None, z, maps, noise_mode="off")

        graph = _NoG(nets)
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path = str(Path(tmp) / "generator.onnx")
        torch.onnx.export(
            graph,
            (g, z, maps),
            path,
            input_names=["g", "z", "maps"],
            output_names=["drawing"],
            dynamo=False,
            opset_version=17,
        )
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        sess = ort.InferenceSession(path, opts, providers=["CPUExecutionProvider"])
        names = {i.name for i in sess.get_inputs()}
        feed = {k: v.numpy() for k, v in {"g": g, "z": z, "maps": maps}.items() if k in names}
        got = sess.run(None, feed)[0]
        ort_s, ort_cpu = _median_time(lambda: sess.run(None, feed), repeats)
    with torch.no_grad():
        expected = graph(g, z, maps).numpy()
        torch_s, _ = _median_time(lambda: graph(g, z, maps), repeats)
    return ort_s * 1e3, ort_cpu * 1e3, torch_s * 1e3, float(np.abs(got - expected).max())


def train_step_seconds(cfg, steps: int, device: str = "cpu") -> tuple[float, float]:
    """(median wall s, median CPU s) per full training step (G losses + D step, both active)."""
    cfg = cfg.replace(adv_start=0, sparsity_start=0)
    nets = build_networks(cfg, seed=0).to(device)
    opt_g = torch.optim.Adam(nets.generator_parameters(), lr=cfg.lr, betas=cfg.betas)
    opt_d = torch.optim.Adam(nets.discriminator.parameters(), lr=cfg.lr, betas=cfg.betas)
    b = cfg.batch_size
    maps, _ = _inputs(cfg, 2 * b, device)
    _, ink = _inputs(cfg, 3 * b, device)
    batch = {
        "maps_a": maps[:b],
        "maps_b": maps[b:],
        "drawing_a": ink[:b],
        "drawing_b": ink[b : 2 * b],
        "drawing_a2": ink[2 * b :],
    }
    counter = {"step": 1}

    def step():
        s = counter["step"]
        nets.discriminator.requires_grad_(False)
        out = generator_losses(nets, batch, cfg, s)
        opt_g.zero_grad(set_to_none=True)
        out["total"].backward()
        opt_g.step()
        nets.discriminator.requires_grad_(True)
        if discriminator_active(cfg, s):
            fakes = {k: v for k, v in out.items() if k.startswith("fake/")}
            d = discriminator_losses(nets, batch, cfg, s, fakes=fakes)
            opt_d.zero_grad(set_to_none=True)
            d["total"].backward()
            opt_d.step()
        if device == "cuda":
            torch.cuda.synchronize()
        counter["step"] += 1

    return _median_time(step, steps)


def size_row(name: str, repeats: int) -> str:
    """Markdown row: parameters, GMAC per frame and torch forward time of one config."""
    cfg = get_config(name)
    nets = build_networks(cfg, seed=0).eval()
    maps, drawing = _inputs(cfg)
    with torch.no_grad():
        g = nets.geometry(maps)
        z = nets.stylenet(drawing, maps)
        img = nets.generate(g, z, maps, noise_mode="off")
    dmaps = maps if cfg.d_condition else None
    macs = [
        count_macs(lambda: nets.geometry(maps)) if g is not None else 0,
        count_macs(lambda: nets.stylenet(drawing, maps)),
        count_macs(lambda: nets.generate(g, z, maps, noise_mode="off")),
        count_macs(lambda: nets.discriminator(img, dmaps)),
    ]
    mods = (nets.geonet, nets.stylenet, nets.generator, nets.discriminator)
    params = [count_parameters(m) for m in mods]

    def fwd():
        with torch.no_grad():
            nets.generate(nets.geometry(maps), z, maps, noise_mode="off")

    wall, cpu = _median_time(fwd, repeats)
    return (
        f"| {name} | {cfg.resolution} | "
        + " / ".join(f"{p / 1e6:.2f}M" for p in params)
        + " | "
        + " / ".join(f"{m / 1e9:.3f}" for m in macs)
        + f" | {wall * 1e3:.1f} ({cpu * 1e3:.0f}) |"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--configs", default="tiny,lite,lite-vanilla,paper")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=3, help="timed training steps per config")
    ap.add_argument("--step-configs", default="tiny,lite", help="configs timed per training step")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    names = [n for n in args.configs.split(",") if n]
    print(
        f"threads={args.threads}  load average={os.getloadavg()[0]:.1f}  torch={torch.__version__}"
    )

    print(
        "\n| config | res | params E_G / E_S / G / D | GMAC/frame E_G / E_S / G / D "
        "| torch fwd E_G+G ms (cpu ms) |"
    )
    print("|---|---|---|---|---|")
    for name in names:
        print(size_row(name, 1 if name == "paper" else args.repeats))

    print(
        f"\n| config | ORT generator ms (cpu ms) @ res, {args.threads} threads | torch eager ms "
        "| ORT / torch | max abs diff | budget |"
    )
    print("|---|---|---|---|---|---|")
    for name in [n for n in names if n != "paper"]:
        cfg = get_config(name)
        nets = build_networks(cfg, seed=0)
        ort_ms, ort_cpu, torch_ms, diff = ort_generator_ms(nets, cfg, args.threads, args.repeats)
        verdict = (
            ""
            if name == "tiny"
            else ("ok" if ort_ms <= ORT_BUDGET_MS else f"OVER {ORT_BUDGET_MS:.0f} ms")
        )
        print(
            f"| {name} | {ort_ms:.1f} ({ort_cpu:.1f}) @ {cfg.resolution} | {torch_ms:.1f} | "
            f"{ort_ms / torch_ms:.2f} | {diff:.1e} | {verdict} |"
        )

    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    print("\n| config | res | batch | device | s / training step (cpu s) | steps / s |")
    print("|---|---|---|---|---|---|")
    for name in [n for n in args.step_configs.split(",") if n]:
        for res_override in [None, 128] if name == "lite" else [None]:
            cfg = get_config(name, [f"resolution={res_override}"] if res_override else None)
            if res_override == 128:
                cfg = cfg.replace(percep_resolution=64)
            for device in devices:
                wall, cpu = train_step_seconds(cfg, args.steps, device)
                print(
                    f"| {name} | {cfg.resolution} | {cfg.batch_size} | {device} | "
                    f"{wall:.2f} ({cpu:.2f}) | {1 / wall:.2f} |"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
