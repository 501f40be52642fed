"""Does StyleNet's code say which line families a drawing has? (issue 22 diagnosis)

    python bench/probe_family.py CHECKPOINT DATA [--batches 40] [--seed 0]

Draws training pairs from DATA (a ``--keep-layers`` dataset) exactly as the training loop does
with the checkpoint's config (composed styles, hard negatives, crops), encodes both drawings of
each pair with the checkpoint's StyleNet, and fits one linear probe per line family (suggestive
contours, ridges+valleys, apparent ridges: on or off) on 70 % of the codes by L-BFGS logistic
regression; prints the held-out accuracy beside the base rate (always guessing the majority).
A probe at the base rate means the code does not hold that family linearly - what a generator
that reads the code through affine modulations cannot then use.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "training"))


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("data")
    p.add_argument("--batches", type=int, default=40, help="batches of 8 pairs (2 codes each)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)

    import torch
    from linestyle_training.configs import Config
    from linestyle_training.data.torch_dataset import DatasetSource
    from linestyle_training.networks import build_networks

    torch.set_num_threads(args.threads)
    ck = torch.load(args.checkpoint, map_location="cpu", weights_only=False)
    cfg = Config.from_dict(ck["config"])
    # the training loop's composed styles (with their family weights, so every item has them)
    composed = cfg.composed_labels or 0.8
    cfg = Config.from_dict({**cfg.to_dict(), "composed_labels": composed, "family_balance": True})
    nets = build_networks(cfg, seed=0)
    state = ck["state_dict"]["stylenet"]
    nets.stylenet.load_state_dict(
        {k: v for k, v in state.items() if not k.startswith("family_head.")}, strict=False
    )
    nets.eval()
    src = DatasetSource([args.data], cfg, seed=args.seed + 1)
    rng = np.random.default_rng(args.seed)
    codes, levels = [], []
    with torch.no_grad():
        for _ in range(args.batches):
            b = src.batch(8, rng, "cpu")
            for drawing, fam in (("drawing_a", "family_x"), ("drawing_a2", "family_y")):
                codes.append(nets.stylenet(b[drawing], b["maps_a"]))
                levels.append(b[fam])
    z = torch.cat(codes).numpy()
    y = torch.cat(levels).numpy()
    n = len(z)
    train = np.arange(n) < int(0.7 * n)
    zt = torch.tensor((z - z.mean(0)) / (z.std(0) + 1e-6), dtype=torch.float32)
    print(f"{args.checkpoint}: {n} codes, probe trained on {int(train.sum())}")
    print("| family | held-out accuracy (on/off) | base rate |")
    print("|---|---|---|")
    for f, name in enumerate(("suggestive", "ridges+valleys", "apparent")):
        keep = y[:, f] >= 0
        on = (y[:, f] < 4).astype(np.float32)
        lin = torch.nn.Linear(z.shape[1], 1)
        opt = torch.optim.LBFGS(lin.parameters(), max_iter=300)
        xt, yt = zt[torch.tensor(train & keep)], torch.tensor(on[train & keep])

        def closure(lin=lin, opt=opt, xt=xt, yt=yt):
            opt.zero_grad()
            loss = torch.nn.functional.binary_cross_entropy_with_logits(lin(xt)[:, 0], yt)
            loss = loss + 1e-2 * lin.weight.square().sum()
            loss.backward()
            return loss

        opt.step(closure)
        test = torch.tensor(~train & keep)
        with torch.no_grad():
            pred = (lin(zt[test])[:, 0] > 0).numpy()
        acc = float((pred == on[~train & keep].astype(bool)).mean())
        base = float(max(on[keep].mean(), 1 - on[keep].mean()))
        print(f"| {name} | {acc:.3f} | {base:.3f} |")


if __name__ == "__main__":
    main()
