"""NPR line drawings: seconds per frame for extraction + visibility + drawing.

Measures, per model and size, the median over several frames (after one warm-up frame that pays for
the GL context, the rest-pose curvature and the per-sequence levels):

- ``layers``: all 13 layers (contours, sc0..3, rv0..3, ar0..3) with :func:`linestyle.npr.layers`;
- ``one drawing``: one level of each of the five families (contours, suggestive, ridges, valleys,
  apparent) — extract + draw;
- the in-run peer: the 13 layers made the naive way, one extraction per level (13 × extract + draw),
  which is what re-running an NPR tool per threshold costs (``ratio`` = peer / ours, wall).

Wall and CPU time (of this process, all threads — the GL rasteriser's included) are both printed: on
a shared, loaded machine the wall time holds everybody else's work too.

Reference numbers quoted from DESIGN §6 (Blender 5.3 Freestyle, same five edge types, Cycles CPU, this
machine class): teapot 0.66–0.72 s/frame, bunny 1.2–1.4 s, Cesium Man 0.15–0.2 s; the paper: 15 s per
frame for its 68 drawings at 512².

    python bench/bench_npr.py                   # teapot, bunny, Cesium Man at 256² and 512²
    python bench/bench_npr.py --models teapot --sizes 512 --frames 8
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

MODELS = {
    "teapot": "examples/shots/teapot_turntable.usdc",
    "bunny": "tests/data/bunny_turntable.usdc",
    "cesiumman": "examples/shots/cesiumman_walk_baked.usdc",
    "spot": "examples/shots/spot_turntable.usdc",
}
FREESTYLE = {"teapot": (0.66, 0.72), "bunny": (1.2, 1.4), "cesiumman": (0.15, 0.2)}
FIVE = ("contours", "suggestive", "ridges", "valleys", "apparent")


def _median_time(fn, times) -> tuple[float, float]:
    """(median wall, median CPU) seconds of ``fn(t)`` over ``times``.

    The CPU time of this process (all its threads, GL included) is what the frame costs on an
    otherwise idle machine; the wall time also holds whatever else the machine is running.
    """
    wall, cpu = [], []
    for t in times:
        start, start_cpu = time.perf_counter(), time.process_time()
        fn(t)
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(wall), statistics.median(cpu)


def bench_model(name: str, sizes: list[int], n_frames: int, naive: bool) -> list[dict]:
    import linestyle as ls
    from linestyle import npr

    rows = []
    for size in sizes:
        seq = ls.open_stage(MODELS[name])
        codes = seq.time_codes
        step = max(1, len(codes) // (n_frames + 1))
        times = codes[step::step][:n_frames]
        wh = (size, size)
        start = time.perf_counter()
        npr.layers(seq, codes[0], wh)
        cold = time.perf_counter() - start

        layers_s = _median_time(lambda t, seq=seq, wh=wh: npr.layers(seq, t, wh), times)

        def one_drawing(t, seq=seq, wh=wh):
            lines = npr.extract(seq, t, wh, lines=FIVE, levels={f: 1 for f in FIVE})
            return npr.draw(lines)

        one_s = _median_time(one_drawing, times)
        naive_s = (float("nan"), float("nan"))
        if naive:
            groups = [("contours",)] + [(f,) for f in ("suggestive",) for _ in range(4)]
            groups += [("ridges", "valleys")] * 4 + [("apparent",)] * 4

            def per_level(t, seq=seq, wh=wh, groups=groups):
                for i, fams in enumerate(groups):
                    lev = 0 if i == 0 else (i - 1) % 4
                    lines = npr.extract(seq, t, wh, lines=fams, levels={f: lev for f in fams})
                    npr.draw(lines)

            naive_s = _median_time(per_level, times[:3])
        frame = seq.frame(times[0])
        rows.append(
            dict(
                model=name,
                size=size,
                faces=frame.face_count,
                cold=cold,
                layers=layers_s,
                one=one_s,
                naive=naive_s,
                rigid=frame.rigid is not None,
            )
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--models", nargs="+", default=["teapot", "bunny", "cesiumman"], choices=sorted(MODELS)
    )
    parser.add_argument("--sizes", nargs="+", type=int, default=[256, 512])
    parser.add_argument("--frames", type=int, default=6, help="Timed frames per case.")
    parser.add_argument("--no-naive", action="store_true", help="Skip the per-level peer.")
    args = parser.parse_args()

    rows = []
    for name in args.models:
        rows += bench_model(name, args.sizes, args.frames, not args.no_naive)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"NPR seconds per frame, medians over {args.frames} frames: wall (CPU time of this "
        f"process); load average {load:.1f} on {os.cpu_count()} cores"
    )
    header = (
        f"{'model':<10} {'size':>5} {'faces':>6} {'cold':>6} {'13 layers (cpu)':>16} "
        f"{'target':>6} {'1 drawing (cpu)':>16} {'per-level':>9} {'ratio':>6} "
        f"{'Freestyle':>10}"
    )
    print(header)
    print("-" * len(header))
    for r in rows:
        target = 1.0 if r["size"] >= 512 else 0.4
        fs = FREESTYLE.get(r["model"])
        fs_text = f"{fs[0]:.2f}-{fs[1]:.2f}" if fs and r["size"] == 512 else "-"
        ratio = r["naive"][0] / r["layers"][0]
        layers = f"{r['layers'][0]:.3f} ({r['layers'][1]:.3f})"
        one = f"{r['one'][0]:.3f} ({r['one'][1]:.3f})"
        print(
            f"{r['model']:<10} {r['size']:>5} {r['faces']:>6} {r['cold']:>6.2f} "
            f"{layers:>16} {target:>6.2f} {one:>16} {r['naive'][0]:>9.3f} "
            f"{ratio:>5.1f}x {fs_text:>10}"
        )
    for r in rows:
        if r["model"] == "teapot" and r["size"] == 512:
            print(
                f"\none drawing (five families, one level) at 512² on the teapot: "
                f"{r['one'][0]:.3f} s wall, {r['one'][1]:.3f} s CPU (target 0.15 s; "
                f"Freestyle 0.66-0.72 s: {0.69 / r['one'][0]:.1f}x faster in wall time)"
            )


if __name__ == "__main__":
    main()
