"""`linestyle render` end to end: seconds per frame at 256² for a 48-frame shot, split into reading the
stage, geometry maps, GeoNet, generation and writing PNGs; then the studio's case — one keyframe
replaced, the whole shot re-rendered with g cached. Medians over repeats; the per-frame NPR drawing of
the same shot is measured in the same run as the peer.

    .venv/bin/python bench/bench_render.py [--bundle B] [--shot S] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    import linestyle as ls
    from linestyle.imaging import write_drawing
    from linestyle.render import RenderStats, frame_filename

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bundle", type=Path, default=None)
    p.add_argument("--shot", type=Path, default=ROOT / "examples/shots/cesiumman_walk_skel.usdc")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    bundle = args.bundle
    if bundle is None:
        default = ROOT / "sdk/linestyle/models/default"
        bundle = (
            default if (default / "manifest.json").is_file() else ROOT / "tests/data/tiny_model"
        )
    model = ls.load_model(bundle, threads=args.threads)
    size = model.size
    rows = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        seq = ls.open_stage(args.shot)
        for t in seq.time_codes:
            seq.frame(t)
        t_read = time.perf_counter() - t0
        names = sorted(model.presets)
        keys = ls.Keyframes(
            {
                seq.time_codes[0]: model.presets[names[0]],
                seq.time_codes[-1]: model.presets[names[-1]],
            }
        )
        stats = RenderStats()
        t_write = 0.0
        with tempfile.TemporaryDirectory() as out:
            t1 = time.perf_counter()
            for t, d in ls.render(seq, model, keys, size=size, stats=stats):
                w0 = time.perf_counter()
                write_drawing(Path(out) / frame_filename(t), d)
                t_write += time.perf_counter() - w0
            total = time.perf_counter() - t1 + t_read
        # replace a keyframe: g is cached on the sequence, only generation runs again
        keys.add(seq.time_codes[len(seq) // 2], model.presets[names[len(names) // 2]])
        r0 = time.perf_counter()
        frames = list(ls.render(seq, model, keys, size=size))
        t_replace = time.perf_counter() - r0
        n = len(seq)
        rows.append(
            {
                "read": t_read / n,
                "maps": stats.maps / n,
                "geonet": stats.geonet / n,
                "generate": stats.generate / n,
                # the NPR bands of the families the codes select (bundles with line selection)
                "selection": stats.extra.get("selection_s", 0.0) / n,
                "write": t_write / n,
                "total": total / n,
                "replace_shot": t_replace,
                "frames": n,
            }
        )
        assert len(frames) == n
    # peer: per-frame NPR drawing (contours + suggestive + ridges/valleys + apparent) of the same shot
    seq = ls.open_stage(args.shot)
    npr_times = []
    for t in seq.time_codes[:12]:
        a = time.perf_counter()
        ls.npr.draw(ls.npr.extract(seq, t, size), size)
        npr_times.append(time.perf_counter() - a)
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    print(
        f"bundle {bundle.name} ({size[0]}x{size[1]}), shot {args.shot.name}, {med['frames']:.0f} "
        f"frames, {args.repeats} repeats, threads {args.threads}"
    )
    print(f"{'stage':<28}{'s / frame':>12}")
    if model.selection is not None:
        w = [model.selection_weights(keys.at(t)) for t in (seq.time_codes[0], seq.time_codes[-1])]
        print(f"line selection: keyframe codes draw {model.selection.groups(w) or 'no'} bands")
    for k in ("read", "maps", "geonet", "generate", "selection", "write", "total"):
        print(f"{k:<28}{med[k]:>12.4f}")
    print(f"{'replace a keyframe: shot':<28}{med['replace_shot']:>12.3f}  (whole shot, g cached)")
    npr = statistics.median(npr_times)
    print(f"{'peer: per-frame NPR':<28}{npr:>12.4f}  ratio render/NPR {med['total'] / npr:.2f}")


if __name__ == "__main__":
    main()
