"""Line sets (#28) on the generated character-and-set shot (linestyle.testing.linesets), 256².

``--cost``: seconds per frame of ``render_line_sets`` with two sets (character, background) against
``linestyle.render`` of the same frames as one set, from a fresh sequence each repeat (maps,
normalisation, GeoNet and generator all included); medians over repeats, ratio two/one.

``--styles``: the acceptance of #28 — two sets with different keyframe styles. Each set gets one
keyframe at frame 0: the NPR drawing of that set (drawn with the rest of the scene occluding it) in
its own style, embedded on the set's maps only. On every frame 3..12 away from the keyframe, each
set's layer is compared (chamfer distance, linestyle.metrics.chamfer) with the NPR drawing of the
set in its own style and in the other set's style; a frame counts when the own style is nearer.
Run for both assignments (character silhouettes-only / set all families, and the reverse). The
same is measured for NPR line sets (each set drawn with its own families), the reference.

    .venv/bin/python bench/bench_linesets.py --cost --repeats 3
    .venv/bin/python bench/bench_linesets.py --styles [--bundle B] [--steps 50]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
SILHOUETTE = {"contours": 0, "boundaries": 0}
ALL = {"contours": 0, "boundaries": 0, "suggestive": 0, "ridges": 0, "valleys": 0, "apparent": 0}
HERO = {"hero": ["/Root/Character"]}


def cost(args, shot: Path) -> dict:
    import linestyle as ls
    from linestyle.linesets import LineSets, render_line_sets

    model = ls.load_model(args.bundle, threads=args.threads)
    names = sorted(model.presets)
    one_key = ls.Keyframes({0: model.presets[names[0]]})
    two_keys = ls.Keyframes()
    two_keys.add(0, model.presets[names[0]])
    two_keys.add(0, model.presets[names[-1]], line_set="hero")
    times = list(range(args.frames))
    one, two = [], []
    for _ in range(args.repeats):
        # alternate so that machine load drifts hit both
        seq = ls.open_stage(shot)
        t0 = time.perf_counter()
        for _ in ls.render(seq, model, one_key, size=(256, 256), times=times):
            pass
        one.append((time.perf_counter() - t0) / len(times))
        seq = ls.open_stage(shot)
        t0 = time.perf_counter()
        for _ in render_line_sets(seq, model, LineSets(HERO), two_keys, (256, 256), times):
            pass
        two.append((time.perf_counter() - t0) / len(times))
    m1, m2 = statistics.median(one), statistics.median(two)
    print(f"{'case':34s} {'s/frame (median)':>18s}  runs")
    print(f"{'one set (linestyle.render)':34s} {m1:18.3f}  {', '.join(f'{v:.3f}' for v in one)}")
    print(f"{'two sets (render_line_sets)':34s} {m2:18.3f}  {', '.join(f'{v:.3f}' for v in two)}")
    print(f"ratio two / one: {m2 / m1:.2f}  (target <= 1.6; shared 2-core machine)")
    return {"one": one, "two": two, "ratio": m2 / m1}


def styles(args, shot: Path) -> dict:
    import linestyle as ls
    from linestyle.linesets import LineSets, embed_line_set, npr_line_sets, render_line_sets
    from linestyle.metrics import chamfer

    size = (256, 256)
    seq = ls.open_stage(shot)
    sets = LineSets(HERO)
    assignment = sets.assign(seq)
    model = ls.load_model(args.bundle, threads=args.threads)
    frames = [t for t in seq.time_codes if 3 <= t <= 12]
    npr = {}  # (style name, t) -> LineSetFrame with every set in that style
    for t in [0.0] + frames:
        for name, sel in (("silhouette", SILHOUETTE), ("all", ALL)):
            npr[(name, t)] = npr_line_sets(seq, t, size, sets, {"*": sel})[0]
    results = {}
    for hero_style, set_style in (("silhouette", "all"), ("all", "silhouette")):
        own = {"hero": hero_style, "default": set_style}
        other = {"hero": set_style, "default": hero_style}
        # the NPR reference: line sets drawn with their own families
        sel = {"hero": ALL if hero_style == "all" else SILHOUETTE}
        sel["default"] = ALL if set_style == "all" else SILHOUETTE
        keys = ls.Keyframes()
        maps = ls.geometry_maps(seq, 0, size=size)
        labels = assignment.pixel_labels(seq.frame(0), maps.visibility.face_id)
        t0 = time.perf_counter()
        for i, name in enumerate(assignment.names):
            drawing = npr[(own[name], 0.0)].layers[name]
            z, rep, ignored = embed_line_set(
                model, drawing, maps, labels, i, name, steps=args.steps
            )
            keys.add(0, z, line_set="" if name == "default" else name)
        embed_s = time.perf_counter() - t0
        out = {f.time: f for f in render_line_sets(seq, model, sets, keys, size, frames)}
        wins = {n: 0 for n in assignment.names}
        npr_wins = {n: 0 for n in assignment.names}
        rows = []
        for t in frames:
            ref = npr_line_sets(seq, t, size, sets, sel)[0]
            for name in assignment.names:
                layer = out[t].layers[name]
                d_own = chamfer(layer, npr[(own[name], t)].layers[name])
                d_other = chamfer(layer, npr[(other[name], t)].layers[name])
                wins[name] += d_own < d_other
                n_own = chamfer(ref.layers[name], npr[(own[name], t)].layers[name])
                n_other = chamfer(ref.layers[name], npr[(other[name], t)].layers[name])
                npr_wins[name] += n_own < n_other
                rows.append((t, name, d_own, d_other))
        key = f"hero={hero_style}, set={set_style}"
        results[key] = {"model": wins, "npr": npr_wins, "frames": len(frames), "rows": rows}
        print(f"\n{key}  (embedding {embed_s:.0f} s for both sets, {args.steps} L-BFGS steps)")
        print(f"{'frame':>5s} {'set':8s} {'d(own)':>8s} {'d(other)':>9s}")
        for t, name, a, b in rows:
            print(f"{t:5g} {name:8s} {a:8.2f} {b:9.2f}{'' if a < b else '   <- other nearer'}")
        for name in assignment.names:
            print(
                f"  {name:8s} model layer nearer its own style on {wins[name]}/{len(frames)} "
                f"frames ({100 * wins[name] / len(frames):.0f} %); NPR line sets "
                f"{npr_wins[name]}/{len(frames)}"
            )
    return results


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bundle", type=Path, default=None, help="default: the bundled model")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--frames", type=int, default=12, help="frames per cost run")
    p.add_argument("--steps", type=int, default=50, help="L-BFGS steps per keyframe embedding")
    p.add_argument("--cost", action="store_true")
    p.add_argument("--styles", action="store_true")
    args = p.parse_args()
    from linestyle.testing.linesets import write_character_and_set

    with tempfile.TemporaryDirectory() as tmp:
        shot = write_character_and_set(Path(tmp) / "shot.usda", 24)
        if args.cost or not args.styles:
            cost(args, shot)
        if args.styles:
            styles(args, shot)


if __name__ == "__main__":
    main()
