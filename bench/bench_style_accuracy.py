"""Style accuracy of a bundle (issue 22): does the keyframe's line-selection style carry to every frame?

    python bench/bench_style_accuracy.py [--model BUNDLE] [--peer BUNDLE] [-o OUT] [--steps 50]

Runs ``linestyle-train eval --style-accuracy`` (training/linestyle_training/eval/style_accuracy.py)
on the unseen Spot turntable and the committed procedural shot (linestyle.testing.procedural,
fixed seed) for the model and, with ``--peer``, for a second bundle in the same run, then prints
the pooled accuracy, Δ = 0 accuracy and diagonal / off-diagonal chamfer ratio of both side by side
(with the baselines: copy-the-keyframe, StyleNet z0, default preset, NPR oracle). The full reports
(confusion matrices, per-style chamfer, interior lines-not-bands share, contact sheet) are written
to OUT/<name>/.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "training"))

from linestyle_training.eval.style_accuracy import (  # noqa: E402
    StyleAccuracyOptions,
    run_style_accuracy,
)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default=str(ROOT / "sdk" / "linestyle" / "models" / "default"))
    p.add_argument("--peer", default=None, help="a second bundle evaluated in the same run")
    p.add_argument("-o", "--out", default="out/style_accuracy")
    p.add_argument("--steps", type=int, default=50, help="L-BFGS iterations (Model.embed default)")
    p.add_argument("--spot", default=str(ROOT / "examples" / "shots" / "spot_turntable.usdc"))
    p.add_argument("--t0", default="0,16,32")
    p.add_argument(
        "--code-prior",
        type=float,
        default=None,
        help="Model.embed's code-manifold prior weight (default: the bundle's own setting)",
    )
    args = p.parse_args(argv)
    t0 = tuple(float(v) for v in args.t0.split(","))
    options = StyleAccuracyOptions(
        steps=args.steps, spot_t0=t0, procedural_t0=t0, code_prior=args.code_prior
    )
    runs = {"model": args.model} if args.peer is None else {"model": args.model, "peer": args.peer}
    results = {}
    for name, bundle in runs.items():
        results[name] = run_style_accuracy(
            bundle, Path(args.out) / name, args.spot, options, progress=print
        )
    print()
    print("| bundle | shot | method | pooled Δ>0 | Δ=0 | diag/off chamfer Δ>0 |")
    print("|---|---|---|---|---|---|")
    for name, res in results.items():
        for shot, r in res["shots"].items():
            for method, m in r["methods"].items():
                print(
                    f"| {name} | {shot} | {method} | {m.get('accuracy_pooled', float('nan')):.2f} | "
                    f"{m['accuracy'].get('0', float('nan')):.2f} | "
                    f"{m.get('diag_off_ratio', float('nan')):.2f} |"
                )


if __name__ == "__main__":
    main()
