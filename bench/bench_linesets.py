"""Line sets (#28) on the generated character-and-set shot (linestyle.testing.linesets), 256².

``--cost``: the per-frame cost of ``render_line_sets`` with two sets (character, background) against
``linestyle.render`` of the same frames as one set, on the rigid variant of the shot (camera dolly:
curvature computed once, the networks dominate) and the moving one (curvature every frame), 256²,
from a fresh sequence each repeat (visibility, curvature, maps, GeoNet and generator included; the
once-per-shot map normalisation before the clocks start). Measured in one process, one set and two
sets alternating after a warm-up of each, in CPU seconds (``time.process_time``, which a shared
machine's load does not inflate the way it does wall time) and wall seconds; medians, ratio
two / one. ``--profile N`` adds a cProfile (CPU seconds) of each case.

``--styles``: the acceptance of #28 — two sets with different keyframe styles. Each set gets one
keyframe at frame 0: the NPR drawing of that set (drawn with the rest of the scene occluding it) in
its own style, embedded on the set's maps only. On every frame 3..12 away from the keyframe, each
set's layer is compared (chamfer distance, linestyle.metrics.chamfer) with the NPR drawing of the
set in its own style and in the other set's style; a frame counts when the own style is nearer.
Run for both assignments (character silhouettes-only / set all families, and the reverse). The
same is measured for NPR line sets (each set drawn with its own families), the reference.

    .venv/bin/python bench/bench_linesets.py --cost                 # CPU s and wall s, both shots
    .venv/bin/python bench/bench_linesets.py --cost --threads 2 --profile 25
    .venv/bin/python bench/bench_linesets.py --styles [--bundle B] [--steps 50]

Exit status 0 when the measured acceptance holds (cost: CPU ratio <= 1.6 on every shot; styles:
every set >= 9/10 at the first --threshold), 1 otherwise.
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


def _one_run(shot: Path, model, keys, sets, times, size, profile=None):
    """(CPU seconds, wall seconds, stats) of one render of ``times`` from a fresh sequence; the
    once-per-shot map normalisation is computed before the clocks start."""
    import linestyle as ls
    from linestyle.linesets import render_line_sets
    from linestyle.maps import sequence_normalisation
    from linestyle.render import RenderStats

    seq = ls.open_stage(shot)
    sequence_normalisation(seq, size)
    stats = RenderStats()
    if sets is None:
        frames = ls.render(seq, model, keys, size=size, times=times, stats=stats)
    else:
        frames = render_line_sets(seq, model, sets, keys, size, times, stats=stats)
    if profile is not None:
        profile.enable()
    c0, w0 = time.process_time(), time.perf_counter()
    for _ in frames:
        pass
    c1, w1 = time.process_time(), time.perf_counter()
    if profile is not None:
        profile.disable()
    return c1 - c0, w1 - w0, stats


def cost(args, shots: dict) -> dict:
    """Per-frame cost of two sets against one, in CPU seconds (``time.process_time``: this
    process's CPU time, all its threads, so a loaded machine slows both but does not inflate the
    ratio) and in wall seconds, both measured in this one process, alternating one/two per repeat
    after a warm-up run of each (ONNX Runtime allocates its arenas on the first call of a shape)."""
    import cProfile
    import pstats

    import linestyle as ls
    from linestyle.linesets import LineSets

    model = ls.load_model(args.bundle, threads=args.threads)
    size = tuple(model.size)
    names = sorted(model.presets)
    one_key = ls.Keyframes({0: model.presets[names[0]]})
    two_keys = ls.Keyframes()
    two_keys.add(0, model.presets[names[0]])
    two_keys.add(0, model.presets[names[-1]], line_set="hero")
    sets = LineSets(HERO)
    times = list(range(args.frames))
    results = {}
    print(
        f"cost: {args.frames} frames at {size[0]}x{size[1]}, {args.repeats} alternating repeats, "
        f"ONNX Runtime threads {args.threads}; medians"
    )
    for label, shot in shots.items():
        cases = {"one": (one_key, None), "two": (two_keys, sets)}
        for keys, s in cases.values():  # warm-up (first-call allocations of each batch shape)
            _one_run(shot, model, keys, s, times[:2], size)
        runs = {k: [] for k in cases}
        for _ in range(args.repeats):
            for k, (keys, s) in cases.items():
                runs[k].append(_one_run(shot, model, keys, s, times, size))
        n = len(times)
        med = {
            k: (
                statistics.median(r[0] for r in v) / n,
                statistics.median(r[1] for r in v) / n,
            )
            for k, v in runs.items()
        }
        cpu_ratio = med["two"][0] / med["one"][0]
        wall_ratio = med["two"][1] / med["one"][1]
        # the fastest run of each: contention on a shared machine only ever adds time
        best = {k: min(r[0] for r in v) / n for k, v in runs.items()}
        print(f"\n{label}")
        print(f"  {'case':30s} {'CPU s/frame':>12s} {'wall s/frame':>13s}  CPU runs")
        for k, title in (
            ("one", "one set (linestyle.render)"),
            ("two", "two sets (render_line_sets)"),
        ):
            cpu = ", ".join(f"{r[0] / n:.3f}" for r in runs[k])
            print(f"  {title:30s} {med[k][0]:12.3f} {med[k][1]:13.3f}  {cpu}")
            st = runs[k][-1][2]
            print(
                "    stages (s/frame, last run): "
                + ", ".join(
                    f"{name} {getattr(st, name) / n:.3f}" for name in ("maps", "geonet", "generate")
                )
            )
        print(
            f"  ratio two / one: CPU {cpu_ratio:.2f} (fastest runs {best['two'] / best['one']:.2f}),"
            f" wall {wall_ratio:.2f}  (target <= 1.6)"
        )
        results[label] = {"runs": runs, "cpu_ratio": cpu_ratio, "wall_ratio": wall_ratio}
        if args.profile:
            for k, (keys, s) in cases.items():
                prof = cProfile.Profile(time.process_time)
                _one_run(shot, model, keys, s, times, size, profile=prof)
                print(f"\n  cProfile (CPU seconds), {label}, {k}: top functions by own time")
                pstats.Stats(prof).sort_stats("tottime").print_stats(args.profile)
    return results


def styles(args, shot: Path) -> bool:
    """The style acceptance of #28 at every ink threshold of ``--threshold`` (one embedding, all
    thresholds measured); True when every set of both assignments is nearer its own style on
    >= 90 % of the frames at the first threshold."""
    import linestyle as ls
    from linestyle.testing.linesets import style_separation

    seq = ls.open_stage(shot)
    model = ls.load_model(args.bundle, threads=args.threads)
    print(f"styles: model {model.path}")
    save = Path(args.save) if args.save else None
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)
    thresholds = [float(v) for v in args.threshold]
    verdict = dict.fromkeys(thresholds, True)
    summary = []
    for hero_style, set_style in (("silhouette", "all"), ("all", "silhouette")):
        own = {"hero": hero_style, "default": set_style}
        other = {"hero": set_style, "default": hero_style}
        t0 = time.perf_counter()
        r = style_separation(
            seq, model, own, HERO, steps=args.steps, threshold=thresholds[0], also=thresholds[1:]
        )
        took = time.perf_counter() - t0
        key = f"hero={hero_style}, set={set_style}"
        if save is not None:
            tag = f"hero-{hero_style}_set-{set_style}"
            r["keys"].save(save / f"{tag}.keyframes.json")
            _sheet(save / f"{tag}.png", r["layers"], r["npr"], own, other, [0.0, 3.0, 12.0])
        print(f"\n{key}  ({took:.0f} s incl. embedding both sets, {args.steps} L-BFGS steps)")
        for name, (a, b) in r["keyframe"].items():
            print(
                f"  at the keyframe (ink >= {thresholds[0]:g}), {name}: d(own) {a:.2f}  d(other) {b:.2f}"
            )
        for thr in thresholds:
            m = r["at"][thr]
            print(f"  ink >= {thr:g}")
            print(f"  {'frame':>5s} {'set':8s} {'d(own)':>8s} {'d(other)':>9s}")
            for t, name, a, b in m["rows"]:
                print(
                    f"  {t:5g} {name:8s} {a:8.2f} {b:9.2f}{'' if a < b else '   <- other nearer'}"
                )
            n = r["frames"]
            for name, wins in m["wins"].items():
                good = wins >= 0.9 * n
                verdict[thr] &= good
                line = (
                    f"{key:34s} {name:8s} ink>={thr:<5g} model {wins:2d}/{n} "
                    f"({'met' if good else 'NOT met'}), NPR line sets {m['npr_wins'][name]}/{n}"
                )
                summary.append(line)
    print("\nsummary (acceptance: each set nearer its own style on >= 90 % of frames 3..12)")
    for line in summary:
        print("  " + line)
    for thr in thresholds:
        print(
            f"  ink >= {thr:g}: "
            + ("MET (every set, both assignments)" if verdict[thr] else "NOT MET")
        )
    return verdict[thresholds[0]]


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
    p.add_argument("--threads", type=int, default=1, help="ONNX Runtime threads (cost: 1)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--frames", type=int, default=8, help="frames per cost run")
    p.add_argument("--steps", type=int, default=50, help="L-BFGS steps per keyframe embedding")
    p.add_argument("--cost", action="store_true")
    p.add_argument("--styles", action="store_true")
    p.add_argument("--save", default=None, help="folder for the codes and a comparison sheet")
    p.add_argument(
        "--shot",
        choices=("both", "rigid", "moving"),
        default="both",
        help="cost: the rigid variant (camera dolly, curvature once), the moving one, or both",
    )
    p.add_argument("--profile", type=int, default=0, metavar="N", help="cost: cProfile top N")
    p.add_argument(
        "--threshold",
        type=float,
        nargs="+",
        default=[0.25, 0.5],
        help="ink thresholds of the chamfer (styles)",
    )
    args = p.parse_args()
    from linestyle.testing.linesets import write_character_and_set

    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        if args.cost or not args.styles:
            shots = {}
            if args.shot in ("both", "rigid"):
                shots["rigid shot (camera dolly, curvature once)"] = write_character_and_set(
                    Path(tmp) / "rigid.usda", 24, moving=False
                )
            if args.shot in ("both", "moving"):
                shots["moving character (curvature every frame)"] = write_character_and_set(
                    Path(tmp) / "moving.usda", 24
                )
            res = cost(args, shots)
            ok &= all(r["cpu_ratio"] <= 1.6 for r in res.values())
        if args.styles:
            shot = write_character_and_set(Path(tmp) / "shot.usda", 24)
            ok &= styles(args, shot)
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
