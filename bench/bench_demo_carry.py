"""Does each `make demo` keyframe carry to its neighbouring frames? (issue 22 "no regression")

    python bench/bench_demo_carry.py [--model BUNDLE] [--peer BUNDLE] [--window 6]

Renders the demo shot (Cesium Man walk) exactly as ``examples/demo.py`` does — its two keyframe
drawings embedded with ``Model.embed``, codes interpolated, every frame generated — and, for each
keyframe k and each frame t with 0 < |t - t_k| <= window, asks whether the generated frame is
nearer (symmetric chamfer of ink >= 0.5) to keyframe k's drawing than to the other keyframe's.
Prints the share per keyframe and the frames that fail; ``--peer`` measures a second bundle in
the same run. Runtime only (no torch).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "training"))
SHOT = ROOT / "examples" / "shots" / "cesiumman_walk_skel.usdc"
KEYS = ROOT / "examples" / "keyframes"


def measure(bundle: str | None, window: int) -> dict:
    import linestyle as ls
    from linestyle.cli.render import embed_keyframe_drawings
    from linestyle.imaging import read_drawing
    from linestyle_training.eval.style_accuracy import chamfer

    seq = ls.open_stage(SHOT)
    model = ls.load_model(bundle) if bundle else ls.load_model()
    pairs = sorted((float(p.stem.rsplit("_", 1)[1]), p) for p in KEYS.glob(f"{SHOT.stem}_*.png"))
    keys = embed_keyframe_drawings(seq, model, pairs, model.size, "auto", None, None)
    frames = dict(ls.render(seq, model, keys, size=model.size))
    drawings = {t: read_drawing(p, size=model.size) for t, p in pairs}
    result = {"bundle": str(model.path), "keyframes": {}}
    for t_k, own in drawings.items():
        other = next(d for t, d in drawings.items() if t != t_k)
        near = [t for t in frames if 0 < abs(t - t_k) <= window]
        wins, fails = 0, []
        for t in near:
            a, b = chamfer(frames[t], own), chamfer(frames[t], other)
            if a < b:
                wins += 1
            else:
                fails.append((t, round(a, 2), round(b, 2)))
        result["keyframes"][t_k] = {"frames": len(near), "nearer_own": wins, "fails": fails}
    return result


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default=None, help="bundle (default: the shipped default model)")
    p.add_argument("--peer", default=None, help="a second bundle measured in the same run")
    p.add_argument("--window", type=int, default=6)
    args = p.parse_args(argv)
    bundles = [args.model] + ([args.peer] if args.peer else [])
    print(
        "| bundle | keyframe | frames within window | nearer own keyframe | failing (t, own, other) |"
    )
    print("|---|---|---|---|---|")
    for b in bundles:
        r = measure(b, args.window)
        for t_k, k in r["keyframes"].items():
            print(
                f"| {r['bundle']} | {t_k:g} | {k['frames']} | {k['nearer_own']} | "
                f"{k['fails'] or '—'} |"
            )


if __name__ == "__main__":
    main()
