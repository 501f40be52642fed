"""Benchmark: the training set — 68 drawings (+ maps) per frame, against the paper's 15 s at 512².

For the teapot (rigid, 40k faces) and Cesium Man (skinned), at 256² and 512², with 1 and 2 worker
processes: seconds per frame in steady state (the interval between frame completions, after the
workers started and the per-sequence normalisation was measured), the whole run's wall time per
frame, and bytes per frame on disk. A second table splits one worker's frame into its stages
(maps, the 13 NPR layers, composing 64 drawings, 4 Canny maps, writing the file).

Targets (issue 6): ≤ 1.5 s per frame at 512² and ≤ 0.5 s at 256² on 2 cores (paper: 15 s at 512²).

Run: ``.venv/bin/python bench/bench_dataset.py [--frames N] [--sizes 256,512] [--workers 1,2]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
SHOTS = ROOT / "examples" / "shots"
PAPER_S_PER_FRAME_512 = 15.0
SHOT_FILES = {"teapot": "teapot_turntable.usdc", "cesiumman": "cesiumman_walk_skel.usdc"}


def run_generate(stage: Path, size: int, frames: int, workers: int) -> dict:
    from linestyle_training.data import make

    with tempfile.TemporaryDirectory() as tmp:
        plan = make.plan_dataset([stage], size=(size, size))
        plan.frames = plan.frames[:frames]
        stamps: list[float] = []
        start = time.perf_counter()
        manifest = make.generate(
            plan,
            Path(tmp) / "data",
            workers=workers,
            progress=lambda n: stamps.append(time.perf_counter()),
        )
        wall = time.perf_counter() - start
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    steady = (stamps[-1] - stamps[0]) / (len(stamps) - 1) if len(stamps) > 1 else wall
    return {
        "steady": steady,
        "median_gap": statistics.median(gaps) if gaps else wall,
        "wall": wall / frames,
        "bytes": manifest["bytes_per_frame"],
        "worker_s": manifest["seconds_per_frame"],
    }


def stage_split(stage: Path, size: int, frames: int) -> dict:
    import linestyle as ls
    import numpy as np
    from linestyle.dataset import LABELS, compose_all, write_frame_file
    from linestyle.imaging import to_uint8
    from linestyle_training.data.canny import canny_drawings, shaded_image
    from linestyle_training.data.make import NPRSource

    seq = ls.open_stage(stage)
    source = NPRSource(seq, (size, size))
    source.sequence_info()
    times = seq.time_codes[:frames]
    parts: dict[str, list[float]] = {k: [] for k in ("maps", "layers", "compose", "canny", "write")}
    with tempfile.TemporaryDirectory() as tmp:
        from linestyle import npr

        for t in times:
            t0 = time.perf_counter()
            maps = source.maker.maps(t)
            t1 = time.perf_counter()
            layers = npr.layers(seq, t, (size, size), buffer=maps.visibility)
            t2 = time.perf_counter()
            npr64 = compose_all({k: to_uint8(v) for k, v in layers.items()})
            t3 = time.perf_counter()
            canny = to_uint8(canny_drawings(shaded_image(maps.data, maps.mask)))
            t4 = time.perf_counter()
            write_frame_file(
                Path(tmp) / "f.npz", maps.data, maps.mask, np.concatenate([npr64, canny]), LABELS
            )
            t5 = time.perf_counter()
            for key, a, b in (
                ("maps", t0, t1),
                ("layers", t1, t2),
                ("compose", t2, t3),
                ("canny", t3, t4),
                ("write", t4, t5),
            ):
                parts[key].append(b - a)
    source.close()
    # the first frame carries one-off costs (curvature caches of a rigid shot are shared after it)
    return {k: statistics.median(v[1:] if len(v) > 2 else v) for k, v in parts.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--sizes", default="256,512")
    parser.add_argument("--workers", default="1,2")
    parser.add_argument("--shots", default="teapot,cesiumman")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    workers = [int(w) for w in args.workers.split(",")]
    shots = args.shots.split(",")

    print(f"## 68 drawings + maps per frame ({args.frames} frames; medians; 2 cores)")
    print(
        "| shot | size | workers | s/frame steady | median gap | wall s/frame (incl. start) "
        "| worker s/frame | KiB/frame | vs paper 15 s | target |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for shot in shots:
        stage = SHOTS / SHOT_FILES[shot]
        for size in sizes:
            target = 0.5 if size <= 256 else 1.5
            for w in workers:
                r = run_generate(stage, size, args.frames, w)
                ok = "ok" if r["steady"] <= target else "MISSED"
                print(
                    f"| {shot} | {size}² | {w} | {r['steady']:.3f} | {r['median_gap']:.3f} | "
                    f"{r['wall']:.3f} | {r['worker_s']:.3f} | {r['bytes'] / 1024:.0f} | "
                    f"{PAPER_S_PER_FRAME_512 / r['steady']:.1f}× | ≤ {target} {ok} |",
                    flush=True,
                )
    print()
    print("## one worker's frame, by stage (median s)")
    print("| shot | size | maps | 13 layers | compose 64 | 4 Canny | write | total |")
    print("|---|---|---|---|---|---|---|---|")
    for shot in shots:
        for size in sizes:
            p = stage_split(SHOTS / SHOT_FILES[shot], size, min(args.frames, 5))
            total = sum(p.values())
            print(
                f"| {shot} | {size}² | {p['maps']:.3f} | {p['layers']:.3f} | {p['compose']:.3f} | "
                f"{p['canny']:.3f} | {p['write']:.3f} | {total:.3f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
