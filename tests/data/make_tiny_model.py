"""Rebuild ``tests/data/tiny_model/``: a `tiny` bundle trained briefly on NPR drawings of the Spot
turntable at 64² (frames 0-31; 32-47 are held out), used by the runtime tests (embedding, render, studio) that need a model which draws.

    .venv/bin/python tests/data/make_tiny_model.py [--steps 300]

It runs the same commands a user would: ``linestyle-train dataset``, ``fit``, ``codes`` and
``linestyle-export``. Training is deterministic (seeded), so the bundle is reproducible on one machine.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"


def run(*args: str) -> None:
    print("+", " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", *args], check=True, cwd=ROOT)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--out", type=Path, default=HERE / "tiny_model")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run(
            "linestyle_training.cli",
            "-q",
            "dataset",
            str(SHOT),
            "-o",
            str(tmp / "data"),
            "--size",
            "64",
            "--frames",
            "0:31",
        )  # frames 32-47 stay unseen
        run(
            "linestyle_training.cli",
            "-q",
            "fit",
            str(tmp / "data"),
            "--config",
            "tiny",
            "-o",
            str(tmp / "run"),
            "--steps",
            str(args.steps),
            "--checkpoint-every",
            str(args.steps),
            "--threads",
            "1",
        )
        ckpt = tmp / "run" / "checkpoints" / f"step-{args.steps:06d}.pt"
        run(
            "linestyle_training.cli",
            "-q",
            "codes",
            str(ckpt),
            str(tmp / "data"),
            "-o",
            str(tmp / "codes.npz"),
        )
        if args.out.exists():
            shutil.rmtree(args.out)
        run(
            "linestyle_export.cli",
            str(ckpt),
            "-o",
            str(args.out),
            "--presets",
            str(tmp / "codes.npz"),
            "--noise",
            "off",
        )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
