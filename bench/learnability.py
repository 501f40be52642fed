"""Learnability gate: can the ``lite`` networks and losses learn to draw on a CPU?

Trains on :class:`linestyle_training.synthetic.SyntheticLineTask` (targets are a known function of
the maps and one of two threshold styles; style references drawn on another geometry) and writes a
curve (PNG) and the evaluation history (CSV) under ``--out``, plus a sample sheet of held-out
predictions. Gate (issue 7): held-out ink IoU >= 0.5 for both styles within 15 minutes on 2 cores,
and the two styles differ (each prediction is closer to its own style's target than to the other's).

    .venv/bin/python bench/learnability.py --out out/learnability --minutes 15
    .venv/bin/python bench/learnability.py --out out/l1 --minutes 3 --set recon=l1 --set w_adv=0
"""

from __future__ import annotations

import argparse
import csv
import json
import signal
import sys
import time
from pathlib import Path

import numpy as np
import torch
from linestyle.imaging import write_png
from linestyle_training.configs import get_config
from linestyle_training.synthetic import (
    LEARNABILITY_OVERRIDES,
    SyntheticLineTask,
    train_synthetic,
)
from linestyle_training.vgg import vgg_status

GATE_IOU = 0.5


def gate(row: dict, n_styles: int = 2) -> bool:
    """IoU >= 0.5 for every style and every prediction closer to its own target than the other."""
    return all(
        row[f"iou_s{s}"] >= GATE_IOU and row[f"iou_s{s}"] > row[f"cross_s{s}"]
        for s in range(n_styles)
    )


def plot_curve(history: list[dict], path: Path, title: str) -> None:
    """Held-out IoU of both styles (solid) and cross-style IoU (thin) against training minutes."""
    from PIL import Image, ImageDraw

    w, h, m = 720, 420, 50
    img = Image.new("RGB", (w, h), "white")
    d = ImageDraw.Draw(img)
    xkey = next(k for k in ("cpu_seconds", "core_seconds", "seconds") if k in history[0])
    t_max = max(max(r[xkey] for r in history) / 60.0, 1e-3)
    to_xy = lambda t, v: (m + (w - 2 * m) * t / t_max, h - m - (h - 2 * m) * v)  # noqa: E731
    d.rectangle([m, m, w - m, h - m], outline="black")
    for v in (0.0, 0.25, 0.5, 0.75, 1.0):
        y = to_xy(0, v)[1]
        d.line([m, y, w - m, y], fill=(255, 170, 170) if v == GATE_IOU else (225, 225, 225))
        d.text((8, y - 6), f"{v:.2f}", fill="black")
    for t in np.linspace(0, t_max, 6):
        x = to_xy(t, 0)[0]
        d.text((x - 10, h - m + 8), f"{t:.1f}", fill="black")
    d.text(
        (w / 2 - 220, h - 20),
        "CPU minutes in training, all threads (gate: 15 min x 2 cores = 30)",
        fill="black",
    )
    d.text((m, 12), title, fill="black")
    colours = [(30, 90, 200), (220, 110, 20)]
    for s, col in enumerate(colours):
        for key, width in ((f"iou_s{s}", 3), (f"cross_s{s}", 1)):
            pts = [to_xy(r[xkey] / 60.0, r[key]) for r in history]
            if len(pts) > 1:
                d.line(pts, fill=col, width=width)
        d.text((w - m - 200, m + 8 + 14 * s), f"style {s}: IoU (thick), cross (thin)", fill=col)
    img.save(path)


def sample_sheet(task: SyntheticLineTask, nets, path: Path, count: int = 4) -> None:
    """Rows: held-out geometries; columns per style: target, prediction (black ink on white)."""
    with torch.no_grad():
        nets.eval()
        n = len(task.eval)
        maps = torch.from_numpy(np.stack([g.maps for g in task.eval[:count]]))
        refs_geo = [task.eval[(i + 1) % n] for i in range(count)]
        maps_b = torch.from_numpy(np.stack([g.maps for g in refs_geo]))
        g = nets.geometry(maps)
        cols = []
        for th in task.thresholds:
            ref = torch.from_numpy(np.stack([r.drawing(th) for r in refs_geo])[:, None])
            pred = nets.generate(g, nets.stylenet(ref, maps_b), maps, noise_mode="off")[:, 0]
            target = np.stack([x.drawing(th) for x in task.eval[:count]])
            cols += [target, pred.numpy()]
    rows = [np.concatenate([c[i] for c in cols], axis=1) for i in range(count)]
    sheet = np.concatenate(rows, axis=0)
    write_png(path, (255 * (1.0 - np.clip(sheet, 0, 1))).astype(np.uint8))


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", required=True, type=Path, help="folder for curve.png, history.csv")
    ap.add_argument("--config", default="lite")
    ap.add_argument("--minutes", type=float, default=15.0)
    ap.add_argument("--eval-every", type=float, default=30.0, help="seconds between evaluations")
    ap.add_argument("--threads", type=int, default=2, help="torch threads")
    ap.add_argument(
        "--cores",
        type=int,
        default=None,
        help="cores the budget is for (default: --threads); CPU budget = minutes*60*cores. On an "
        "oversubscribed machine one thread wastes less than two: --threads 1 --cores 2",
    )
    ap.add_argument(
        "--wall",
        action="store_true",
        help="budget wall time only (default: also stop at minutes*60*threads CPU-seconds, which "
        "is what the run takes on dedicated cores when the machine is shared)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", action="append", default=[], help="config override field=value")
    args = ap.parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)  # `kill PID` ends training and still writes results

    torch.set_num_threads(args.threads)
    cfg = get_config(args.config, [*LEARNABILITY_OVERRIDES, *args.set])
    args.out.mkdir(parents=True, exist_ok=True)
    task = SyntheticLineTask(cfg.resolution, seed=args.seed)
    started = time.time()

    def log(row):
        print(
            f"step {row['step']:5d}  {row['seconds'] / 60:5.2f} min  "
            f"core {row['core_seconds'] / 60:5.2f} min  "
            f"IoU {row['iou_s0']:.3f} / {row['iou_s1']:.3f}  "
            f"cross {row['cross_s0']:.3f} / {row['cross_s1']:.3f}  "
            f"ink {row['ink_pred_s0']:.3f} / {row['ink_pred_s1']:.3f} "
            f"(target {row['ink_target_s0']:.3f} / {row['ink_target_s1']:.3f})",
            flush=True,
        )

    history, nets = train_synthetic(
        cfg,
        task,
        args.minutes * 60.0 * (1 if args.wall else 8),
        eval_every=args.eval_every,
        seed=args.seed,
        log=log,
        cpu_seconds=None if args.wall else args.minutes * 60.0 * (args.cores or args.threads),
    )
    keys = sorted({k for r in history for k in r}, key=lambda k: (k not in ("step", "seconds"), k))
    with open(args.out / "history.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=keys)
        wr.writeheader()
        wr.writerows(history)
    first_pass = next((r for r in history if gate(r)), None)
    final = history[-1]
    summary = {
        "config": cfg.to_dict(),
        "vgg": vgg_status(),
        "threads": args.threads,
        "budget_cores": args.cores or args.threads,
        "budget_minutes": args.minutes,
        "steps": final["step"],
        "train_seconds": final["seconds"],
        "train_cpu_seconds": final["cpu_seconds"],
        "wall_seconds": round(time.time() - started, 1),
        "steps_per_second": round(final["step"] / max(final["seconds"], 1e-9), 3),
        "final": {
            k: v
            for k, v in final.items()
            if k.startswith(("iou", "cross", "ink", "pred", "target"))
        },
        "gate_passed_final": gate(final),
        "first_pass": None
        if first_pass is None
        else {
            "step": first_pass["step"],
            "seconds": first_pass["seconds"],
            "core_seconds": first_pass["core_seconds"],
            "iou_s0": first_pass["iou_s0"],
            "iou_s1": first_pass["iou_s1"],
        },
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    title = (
        f"{cfg.name} @ {cfg.resolution}^2, {args.threads} threads, recon={cfg.recon}, "
        f"VGG {summary['vgg']['weights']}"
    )
    plot_curve(history, args.out / "curve.png", title)
    sample_sheet(task, nets, args.out / "samples.png")
    print(json.dumps({k: summary[k] for k in summary if k != "config"}, indent=2))
    return 0 if summary["gate_passed_final"] else 1


if __name__ == "__main__":
    sys.exit(main())
