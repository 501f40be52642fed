"""Per-frame latency of the exported networks in ONNX Runtime vs torch eager (same weights, threads).

For each config (``tiny``, ``lite``): GeoNet, StyleNet, the generator and the embedding loss+gradient
at batch 1, median of ``--repeats`` runs after warm-up, and the ratio torch / ORT (> 1: ORT faster).
The generator's achieved GFLOP/s (2 x MACs of its convolutions and matmuls / time) is compared with
the fp32 peak of the machine (``--peak``, default 330 GFLOP/s: 2 AVX-512 cores).

    .venv/bin/python bench/bench_runtime.py                       # tiny and lite, 2 threads
    .venv/bin/python bench/bench_runtime.py --configs lite --threads 1 --repeats 30
    .venv/bin/python bench/bench_runtime.py --configs lite --embed   # + keyframe embedding

Both peers run without busy-waiting threads (ORT ``allow_spinning=0``, the runtime's default, and
``OMP_WAIT_POLICY=PASSIVE`` for torch, set before torch is imported): on a shared machine a spinning
OpenMP pool made torch eager 10-70x slower than its CPU time. ``--spin`` measures ORT spinning.

Bundles are exported once into ``--cache`` (default ``out/bench_runtime``) from an untrained
checkpoint of each config (latency does not depend on the weights' values) and reused.
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
import time
from pathlib import Path


def _paired_ms(fns, repeats: int, warmup: int = 3) -> list[tuple[float, float]]:
    """Median wall and CPU (process, all threads) ms per call of each function, run alternately.

    Alternating the peers spreads the load of a shared machine evenly over them; the CPU time does
    not count the time the process waits for a core (it still grows with cache and SMT contention).
    """
    for _ in range(warmup):
        for fn in fns:
            fn()
    wall = [[] for _ in fns]
    cpu = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            wall[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    return [
        (1000.0 * statistics.median(w), 1000.0 * statistics.median(c)) for w, c in zip(wall, cpu)
    ]


def _bundle(config_name: str, cache: Path, fresh: bool) -> tuple[Path, Path]:
    from linestyle_export.bundle import export_checkpoint
    from linestyle_export.checkpoint import save_checkpoint
    from linestyle_export.testing import source_key
    from linestyle_training.configs import get_config
    from linestyle_training.networks import build_networks

    root = cache / f"{config_name}-{source_key()}"  # re-exported when networks or export change
    ckpt, bundle = root / "checkpoint.pt", root / "bundle"
    if fresh or not (bundle / "manifest.json").is_file() or not ckpt.is_file():
        config = get_config(config_name)
        save_checkpoint(ckpt, config, build_networks(config, seed=0), 0, {"data": "untrained"})
        t0 = time.perf_counter()
        export_checkpoint(ckpt, bundle)
        print(f"# exported {config_name} in {time.perf_counter() - t0:.0f} s -> {bundle}")
    return ckpt, bundle


def bench_config(
    config_name: str,
    threads: int,
    repeats: int,
    cache: Path,
    fresh: bool,
    peak: float,
    spin: bool = False,
) -> list[dict]:
    import linestyle
    import torch
    from linestyle_export import graphs
    from linestyle_export.checkpoint import load_checkpoint
    from linestyle_training.networks import count_macs

    ckpt, bundle = _bundle(config_name, cache, fresh)
    config, nets = load_checkpoint(ckpt)
    nets.generator.set_noise_mode(linestyle.load_model(bundle).manifest["generator"]["noise_mode"])
    model = linestyle.load_model(bundle, threads=threads, spin=spin)
    torch.set_num_threads(threads)

    ex = graphs.example_inputs(nets, config, 1, seed=0)
    maps_t, drawing_t, target_t, z_t = ex["maps"], ex["drawing"], ex["target"], ex["z"]
    g_t = ex["g"]
    maps, drawing = maps_t[0].numpy(), drawing_t[0, 0].numpy()
    target = target_t[0, 0].numpy()
    g, z = g_t[0].numpy(), z_t[0].numpy()
    gen_maps_t = maps_t if config.generator_needs_maps else None
    loss_module = graphs.embed_loss_module(nets, config, fast=False)

    def torch_grad():
        zz = z_t.clone().requires_grad_(True)
        loss = loss_module(g_t, zz, target_t, gen_maps_t)
        torch.autograd.grad(loss, zz)

    rows = []
    cases = [
        ("geonet", lambda: model.encode_geometry(maps), lambda: nets.geonet(maps_t)),
        (
            "stylenet",
            lambda: model.encode_style(drawing, maps),
            lambda: nets.stylenet(drawing_t, maps_t),
        ),
        (
            "generator",
            lambda: model.generate(g, z, maps),
            lambda: nets.generator(g_t, z_t, gen_maps_t),
        ),
        ("embed loss+grad", lambda: model.embed_loss_and_grad(g, z, target, maps), torch_grad),
    ]
    for name, ort_fn, torch_fn in cases:
        if name == "embed loss+grad":
            torch_call = torch_fn
        else:

            def torch_call(fn=torch_fn):
                with torch.no_grad():
                    fn()

        (ort_ms, ort_cpu), (torch_ms, torch_cpu) = _paired_ms([ort_fn, torch_call], repeats)
        rows.append(
            {
                "config": config_name,
                "network": name,
                "ort_ms": ort_ms,
                "torch_ms": torch_ms,
                "ratio": torch_ms / ort_ms,
                "ort_cpu": ort_cpu,
                "torch_cpu": torch_cpu,
            }
        )
    macs = count_macs(lambda: nets.generator(g_t, z_t, gen_maps_t))
    gen = next(r for r in rows if r["network"] == "generator")
    gen["gflops"] = 2 * macs / (gen["ort_ms"] * 1e-3) / 1e9
    gen["gflops_torch"] = 2 * macs / (gen["torch_ms"] * 1e-3) / 1e9
    gen["gflops_cpu"] = 2 * macs / (gen["ort_cpu"] / threads * 1e-3) / 1e9
    gen["gmacs"] = macs / 1e9
    # the peak of the cores in use (``peak`` is the whole machine's)
    gen["peak_fraction"] = gen["gflops"] / (
        peak * min(threads, os.cpu_count() or 1) / (os.cpu_count() or 1)
    )
    size = sum(p.stat().st_size for p in bundle.iterdir() if p.is_file())
    for r in rows:
        r["bundle_mb"] = size / 1e6
        r["resolution"] = config.resolution
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--configs", nargs="+", default=["tiny", "lite"])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--cache", type=Path, default=Path("out/bench_runtime"))
    parser.add_argument("--fresh", action="store_true", help="re-export the bundles")
    parser.add_argument("--peak", type=float, default=330.0, help="fp32 peak GFLOP/s")
    parser.add_argument("--spin", action="store_true", help="let ORT threads busy-wait")
    parser.add_argument(
        "--embed",
        action="store_true",
        help="also run bench/bench_embed.py on the default model (keyframe embedding: time to "
        "convergence, ORT vs torch autograd vs gradient-free)",
    )
    args = parser.parse_args(argv)
    if "torch" not in sys.modules:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    logging.basicConfig(level=logging.WARNING)

    rows = []
    for name in args.configs:
        rows += bench_config(
            name, args.threads, args.repeats, args.cache, args.fresh, args.peak, args.spin
        )

    print(f"\n# per-frame latency, batch 1, {args.threads} threads, median of {args.repeats}")
    print(
        f"{'config':<7}{'res':>5}  {'network':<17}{'ORT ms':>9}{'torch ms':>10}{'torch/ORT':>11}"
        f"{'ORT cpu':>10}{'torch cpu':>11}{'ratio':>8}"
    )
    for r in rows:
        print(
            f"{r['config']:<7}{r['resolution']:>5}  {r['network']:<17}{r['ort_ms']:>9.2f}"
            f"{r['torch_ms']:>10.2f}{r['ratio']:>10.2f}x{r['ort_cpu']:>10.2f}"
            f"{r['torch_cpu']:>11.2f}{r['torch_cpu'] / r['ort_cpu']:>7.2f}x"
        )
    print(
        "(cpu: process CPU ms per frame summed over threads; steadier than wall time on a shared "
        "machine)"
    )
    cores = min(args.threads, os.cpu_count() or 1)
    print(
        f"\n# generator throughput (2 x MACs / time) vs fp32 peak {args.peak:.0f} GFLOP/s of "
        f"{os.cpu_count()} cores ({cores} in use)"
    )
    for r in rows:
        if "gflops" in r:
            print(
                f"{r['config']:<7} {r['gmacs']:.3f} GMAC/frame  ORT {r['gflops']:.1f} GFLOP/s "
                f"({100 * r['peak_fraction']:.1f} % of peak; {r['gflops_cpu']:.1f} from CPU "
                f"time)  torch {r['gflops_torch']:.1f} GFLOP/s  bundle {r['bundle_mb']:.1f} MB"
            )
    lite = [r for r in rows if r["config"] == "lite" and r["network"] == "generator"]
    if lite:
        r = lite[0]
        ok = r["ort_ms"] <= 35.0 and r["ratio"] > 1.0
        print(
            f"\ntarget: lite generator <= 35 ms at 256^2 in ORT and faster than torch eager: "
            f"{r['ort_ms']:.1f} ms wall ({r['ort_cpu'] / args.threads:.1f} ms CPU per thread), "
            f"{r['ratio']:.2f}x -> {'met' if ok else 'NOT met'}"
        )
    if args.embed:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import bench_embed

        print("\n# keyframe embedding (bench/bench_embed.py, the default model)")
        bench_embed.main(["--threads", str(args.threads)])
    return 0


if __name__ == "__main__":
    sys.exit(main())
