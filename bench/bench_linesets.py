"""Line sets (#28) on the generated character-and-set shot (linestyle.testing.linesets), 256².

``--cost``: seconds per frame of ``render_line_sets`` with two sets (character, background) against
``linestyle.render`` of the same frames as one set, from a fresh sequence each repeat (visibility,
curvature, maps, GeoNet and generator included; the once-per-shot map normalisation is measured
before the clock starts, in both cases); medians over repeats, ratio two/one.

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

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HERO = {"hero": ["/Root/Character"]}


def cost(args, shot: Path) -> dict:
    import linestyle as ls
    from linestyle.linesets import LineSets, render_line_sets
    from linestyle.maps import sequence_normalisation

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
        sequence_normalisation(seq, (256, 256))  # once per shot, not per frame: outside the clock
        t0 = time.perf_counter()
        for _ in ls.render(seq, model, one_key, size=(256, 256), times=times):
            pass
        one.append((time.perf_counter() - t0) / len(times))
        seq = ls.open_stage(shot)
        sequence_normalisation(seq, (256, 256))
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
    from linestyle.testing.linesets import style_separation

    seq = ls.open_stage(shot)
    model = ls.load_model(args.bundle, threads=args.threads)
    save = Path(args.save) if args.save else None
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)
    results = {}
    for hero_style, set_style in (("silhouette", "all"), ("all", "silhouette")):
        own = {"hero": hero_style, "default": set_style}
        other = {"hero": set_style, "default": hero_style}
        t0 = time.perf_counter()
        r = style_separation(seq, model, own, HERO, steps=args.steps, threshold=args.threshold)
        took = time.perf_counter() - t0
        key = f"hero={hero_style}, set={set_style}"
        results[key] = r
        if save is not None:
            tag = f"hero-{hero_style}_set-{set_style}"
            r["keys"].save(save / f"{tag}.keyframes.json")
            _sheet(save / f"{tag}.png", r["layers"], r["npr"], own, other, [0.0, 3.0, 12.0])
        print(f"\n{key}  ({took:.0f} s incl. embedding both sets, {args.steps} L-BFGS steps)")
        for name, (a, b) in r["keyframe"].items():
            print(f"  at the keyframe, {name}: d(own) {a:.2f}  d(other) {b:.2f}")
        print(f"{'frame':>5s} {'set':8s} {'d(own)':>8s} {'d(other)':>9s}")
        for t, name, a, b in r["rows"]:
            print(f"{t:5g} {name:8s} {a:8.2f} {b:9.2f}{'' if a < b else '   <- other nearer'}")
        n = r["frames"]
        for name in r["wins"]:
            print(
                f"  {name:8s} model layer nearer its own style on {r['wins'][name]}/{n} frames "
                f"({100 * r['wins'][name] / n:.0f} %); NPR line sets {r['npr_wins'][name]}/{n}"
            )
    return results


def _sheet(path: Path, out, npr, own, other, times) -> None:
    """Rows: frames; columns per set: model layer, NPR own style, NPR other style."""
    from linestyle.imaging import write_drawing

    rows = []
    for t in times:
        tiles = []
        for name in ("hero", "default"):
            tiles += [out[t].layers[name], npr[(own[name], t)].layers[name]]
            tiles.append(npr[(other[name], t)].layers[name])
        sep = np.full((tiles[0].shape[0], 4), 0.35, np.float32)
        rows.append(np.concatenate([x for tile in tiles for x in (tile, sep)][:-1], axis=1))
    write_drawing(path, np.concatenate(rows, axis=0))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bundle", type=Path, default=None, help="default: the bundled model")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--frames", type=int, default=12, help="frames per cost run")
    p.add_argument("--steps", type=int, default=50, help="L-BFGS steps per keyframe embedding")
    p.add_argument("--cost", action="store_true")
    p.add_argument("--styles", action="store_true")
    p.add_argument("--save", default=None, help="folder for the codes and a comparison sheet")
    p.add_argument("--rigid", action="store_true", help="cost on the rigid variant of the shot")
    p.add_argument("--threshold", type=float, default=0.5, help="ink threshold of the chamfer")
    args = p.parse_args()
    from linestyle.testing.linesets import write_character_and_set

    with tempfile.TemporaryDirectory() as tmp:
        shot = write_character_and_set(Path(tmp) / "shot.usda", 24)
        if args.cost or not args.styles:
            if args.rigid:
                shot = write_character_and_set(Path(tmp) / "rigid.usda", 24, moving=False)
            cost(args, shot)
        if args.styles:
            styles(args, shot)


if __name__ == "__main__":
    main()
