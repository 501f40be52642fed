"""Steps per hour of the training loop on this machine, with the split of a step between data loading,
the generator side (E_G, E_S, G, losses, backward, Adam) and the discriminator side — for `tiny` and
`lite` (128² crops of the synthetic task, or a dataset folder), medians over the measured steps.

    .venv/bin/python bench/bench_fit.py [--data DATA] [--steps 12] [--configs tiny,lite]
"""

from __future__ import annotations

import argparse
import csv
import statistics
import tempfile
from pathlib import Path


def main() -> None:
    import torch
    from linestyle_training.configs import get_config
    from linestyle_training.fit import FitOptions, fit, open_source

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default="synthetic")
    p.add_argument("--steps", type=int, default=12)
    p.add_argument("--configs", default="tiny,lite")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        help="config override for every config, e.g. w_percep=0",
    )
    args = p.parse_args()
    print(
        f"device {'cuda' if torch.cuda.is_available() else 'cpu'}, threads {args.threads}, "
        f"data {args.data}, {args.steps} steps (first 2 discarded as warm-up)"
    )
    print(f"{'config':<10}{'steps/h':>9}{'data s':>9}{'G s':>9}{'D+rest s':>10}{'step s':>9}")
    for name in args.configs.split(","):
        overrides = [f"crop_size={128 if name != 'tiny' else 0}", "adv_start=0", *args.overrides]
        config = get_config(name, overrides)
        source = open_source([args.data], config)
        with tempfile.TemporaryDirectory() as run:
            fit(
                source,
                config,
                run,
                FitOptions(
                    steps=args.steps,
                    log_every=1,
                    quiet=True,
                    sample_every=10**6,
                    checkpoint_every=10**6,
                    threads=args.threads,
                    d_every=1,
                ),
            )
            with open(Path(run) / "log.csv") as f:
                rows = list(csv.DictReader(f))[2:]
        data = statistics.median(float(r["sec_data"]) for r in rows)
        g = statistics.median(float(r["sec_g"]) for r in rows)
        step = statistics.median(float(r["sec_step"]) for r in rows)
        print(
            f"{name:<10}{3600 / step:>9.0f}{data:>9.3f}{g:>9.3f}{step - data - g:>10.3f}"
            f"{step:>9.3f}"
        )


if __name__ == "__main__":
    main()
