"""Delivery-size cost: ``render`` and ``npr`` at 1920×1080 against their own peers at the model's size
(256²) and 512², on the same shot in the same run (issue #25 targets: render ≤ 0.5 s/frame,
npr ≤ 0.3 s/frame at 1080p on 2 cores; Spot, 48 frames, 2 threads).

    .venv/bin/python bench/bench_delivery.py                     # Spot, 48 frames, 2 threads
    .venv/bin/python bench/bench_delivery.py --frames 8 --size 1920x1080

Every peer opens the stage afresh (no shared caches) and reports the median wall and process-CPU
seconds per frame (CPU time does not count waiting for a core on a shared machine) and the ratio to
its peer; the 1080p render is broken down into maps, GeoNet, generator, vectorise, mesh lines
(NPR at delivery size for the snap) and drawing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _per_frame(fn, times):
    walls, cpus = [], []
    for t in times:
        w0, c0 = time.perf_counter(), time.process_time()
        fn(t)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    # the first frame pays for the shot's one-off work (normalisation, topology): reported apart
    return walls[0], statistics.median(walls[1:] or walls), statistics.median(cpus[1:] or cpus)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--shot", default=str(ROOT / "examples/shots/spot_turntable.usdc"))
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--size", default="1920x1080")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    import linestyle as ls
    from linestyle.imaging import parse_size
    from linestyle.render import RenderStats

    size = parse_size(args.size)
    model = ls.load_model(threads=args.threads)
    rows = []

    def render_peer(sz):
        seq = ls.open_stage(args.shot)
        times = seq.time_codes[: args.frames]
        stats = RenderStats()
        it = ls.render(seq, model, size=sz, times=times, batch=1, stats=stats)
        first, wall, cpu = _per_frame(lambda t: next(it), times)
        return first, wall, cpu, stats

    def npr_peer(sz):
        seq = ls.open_stage(args.shot)
        times = seq.time_codes[: args.frames]

        def one(t):
            lines = ls.npr.extract(seq, t, sz)
            ls.npr.draw(lines.select({f: 0 for f in lines.families}))

        return (*_per_frame(one, times), None)

    for name, fn, sz in [
        ("render", render_peer, model.size),
        ("render", render_peer, size),
        ("npr", npr_peer, (512, 512)),
        ("npr", npr_peer, size),
    ]:
        first, wall, cpu, stats = fn(sz)
        rows.append((name, sz, first, wall, cpu, stats))
    print(f"shot {Path(args.shot).name}, {args.frames} frames, {args.threads} threads")
    print(
        f"{'step':8} {'size':>10} {'first s':>8} {'median s/frame':>15} {'cpu s/frame':>12} {'x peer':>7}"
    )
    peers = {}
    for name, sz, first, wall, cpu, stats in rows:
        ratio = wall / peers[name] if name in peers else 1.0
        peers.setdefault(name, wall)
        print(f"{name:8} {sz[0]:>4}x{sz[1]:<5} {first:8.3f} {wall:15.3f} {cpu:12.3f} {ratio:7.2f}")
        if stats is not None and stats.extra:
            n = max(stats.frames, 1)
            parts = {
                "maps": stats.maps,
                "geonet": stats.geonet,
                "generate": stats.generate,
                **{
                    k[:-2]: v
                    for k, v in stats.extra.items()
                    if k.endswith("_s") and k != "deliver_s"
                },
            }
            print(
                "         per frame: " + ", ".join(f"{k} {v / n:.3f} s" for k, v in parts.items())
            )


if __name__ == "__main__":
    main()
