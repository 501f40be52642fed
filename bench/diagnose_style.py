"""Where is the style lost? (issue 22 item 2) — on training frames with their own NPR layers.

    python bench/diagnose_style.py DATA [--model BUNDLE] [--frames 6] [--embed-frames 2] [--steps 10]

DATA is a training dataset made with ``--keep-layers`` (the five issue-22 styles are composed from
its layers at each frame). For each frame f and style i it measures, with the bundle (ONNX Runtime):

* **StyleNet separation**: z_{f,i} = StyleNet(S_i(f), M_f); nearest-neighbour label accuracy of z
  across frames (the nearest code among the *other* frames' codes has the same style), and the ratio
  of mean same-style to mean different-style code distance.
* **G given StyleNet's code**: G(g_f; z_{f',i}) with the code of another frame f', classified by the
  nearest NPR style at f (symmetric chamfer, ink ≥ 0.5): accuracy (chance 0.2).
* **G given an optimised code**: the same with z* = Model.embed(S_i(f'), M_f') (L-BFGS, --steps).
* **Sensitivity of G to z**: per-pixel standard deviation of G(g_f; z) over the five styles' codes,
  on contour pixels (within 2 px of the contour layer) and interior pixels (≥ 3 px inside the
  mask, farther from contours), beside the same for the five NPR drawings.

Prints a table and writes ``--json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "training"))

from linestyle_training.eval.style_accuracy import STYLES, chamfer  # noqa: E402


def _styles(layers: dict) -> np.ndarray:
    out = []
    for _, added in STYLES:
        d = layers["contours"].copy()
        for name in added:
            np.maximum(d, layers[name], out=d)
        out.append(d)
    return np.stack(out)


def _classify(img: np.ndarray, styles: np.ndarray) -> int:
    return int(np.argmin([chamfer(img, s) for s in styles]))


class TorchModel:
    """The few ``Model`` methods used here, on a training checkpoint's torch networks (noise const,
    as exported)."""

    def __init__(self, checkpoint, threads: int = 1):
        import torch
        from linestyle_export.checkpoint import load_checkpoint

        torch.set_num_threads(threads)
        self.torch = torch
        self.config, self.nets = load_checkpoint(checkpoint)
        self.nets.generator.set_noise_mode("const")
        self.path = Path(checkpoint)
        self.size = (self.config.resolution, self.config.resolution)

    def _t(self, a, dims):
        a = np.asarray(a, np.float32)
        while a.ndim < dims:
            a = a[None]
        return self.torch.from_numpy(np.ascontiguousarray(a))

    def encode_geometry(self, maps):
        with self.torch.no_grad():
            return self.nets.geonet(self._t(maps, 4)).numpy()

    def encode_style(self, drawing, maps):
        with self.torch.no_grad():
            return self.nets.stylenet(self._t(drawing, 4), self._t(maps, 4)).numpy()

    def generate(self, g, z, maps):
        with self.torch.no_grad():
            return self.nets.generator(self._t(g, 4), self._t(z, 2), self._t(maps, 4)).numpy()


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data")
    p.add_argument("--model", default=None)
    p.add_argument("--frames", type=int, default=6)
    p.add_argument("--embed-frames", type=int, default=2)
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--json", default=None)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument(
        "--checkpoint",
        default=None,
        help="evaluate a training checkpoint in torch instead of a bundle (no --embed-frames)",
    )
    args = p.parse_args(argv)

    import linestyle as ls
    from linestyle.dataset import open as open_dataset

    if args.checkpoint:
        model = TorchModel(args.checkpoint, args.threads)
        args.embed_frames = 0
    elif args.model:
        model = ls.load_model(args.model, threads=args.threads)
    else:
        model = ls.load_model(threads=args.threads)
    if getattr(model, "selection", None) is not None:
        # this tool diagnoses the generator: its codes are z alone, drawn by G alone
        print("line selection of the bundle is off here: diagnosing the generator alone")
        model.selection, model.z_dim = None, model.net_z_dim
    data = open_dataset(args.data)
    shots = data.shots
    per_shot = max(1, args.frames // len(shots))
    frames = []
    for shot in shots:
        ids = data.shot_frames(shot)
        frames += [ids[int(k)] for k in np.linspace(0, len(ids) - 1, per_shot + 2)[1:-1]]
    frames = frames[: args.frames]
    n = len(STYLES)
    maps, masks, styles, gs, zs = {}, {}, {}, {}, {}
    for f in frames:
        m = data.maps(f)
        maps[f], masks[f] = m.data, m.mask
        styles[f] = _styles(data.layers(f))
        gs[f] = model.encode_geometry(m.data)
        zs[f] = np.stack(
            [np.asarray(model.encode_style(styles[f][i], m.data)).reshape(-1) for i in range(n)]
        )
    # StyleNet separation
    codes = np.concatenate([zs[f] for f in frames])
    labels = np.tile(np.arange(n), len(frames))
    owner = np.repeat(np.arange(len(frames)), n)
    dist = np.linalg.norm(codes[:, None] - codes[None], axis=-1)
    nn_hits = []
    for k in range(len(codes)):
        other = owner != owner[k]
        j = np.flatnonzero(other)[np.argmin(dist[k, other])]
        nn_hits.append(labels[j] == labels[k])
    same = dist[(labels[:, None] == labels[None]) & (owner[:, None] != owner[None])].mean()
    diff = dist[labels[:, None] != labels[None]].mean()
    out: dict = {
        "model": str(model.path),
        "frames": [list(data.frames[f]) for f in frames],
        "stylenet_nn_label_accuracy": float(np.mean(nn_hits)),
        "stylenet_same_over_different_distance": float(same / diff),
        "stylenet_code_norms": [float(np.linalg.norm(c)) for c in codes[:n]],
    }

    def draw(f, z):
        w, h = model.size
        return np.asarray(model.generate(gs[f], z, maps[f]), np.float32).reshape(h, w)

    # G given StyleNet's code of another frame (the next frame in the list, same shot if possible)
    hits, sens = [], {"contour": [], "interior": [], "npr_contour": [], "npr_interior": []}
    for a, f in enumerate(frames):
        src = frames[(a + 1) % len(frames)]
        imgs = np.stack([draw(f, zs[src][i]) for i in range(n)])
        hits += [_classify(imgs[i], styles[f]) == i for i in range(n)]
        contour = ndimage.distance_transform_edt(styles[f][0] < 0.5) <= 2
        inner = ndimage.binary_erosion(masks[f], iterations=3) & ~contour
        sd, sd_npr = imgs.std(0), styles[f].std(0)
        sens["contour"].append(float(sd[contour].mean()))
        sens["interior"].append(float(sd[inner].mean()))
        sens["npr_contour"].append(float(sd_npr[contour].mean()))
        sens["npr_interior"].append(float(sd_npr[inner].mean()))
    out["G_stylenet_code_accuracy"] = float(np.mean(hits))
    out["sensitivity"] = {k: float(np.mean(v)) for k, v in sens.items()}
    # G given an optimised code of another frame
    hits, norms, pair_d, seconds = [], [], [], []
    opt_sens = []
    for a, f in enumerate(frames[: args.embed_frames]):
        src = frames[(a + 1) % len(frames)]
        zstar = []
        for i in range(n):
            t0 = time.perf_counter()
            z, _ = model.embed(styles[src][i], maps[src], steps=args.steps)
            seconds.append(time.perf_counter() - t0)
            zstar.append(np.asarray(z).reshape(-1))
        zstar = np.stack(zstar)
        norms += [float(np.linalg.norm(z)) for z in zstar]
        pair_d += [
            float(np.linalg.norm(zstar[i] - zstar[j])) for i in range(n) for j in range(i + 1, n)
        ]
        imgs = np.stack([draw(f, zstar[i]) for i in range(n)])
        hits += [_classify(imgs[i], styles[f]) == i for i in range(n)]
        contour = ndimage.distance_transform_edt(styles[f][0] < 0.5) <= 2
        inner = ndimage.binary_erosion(masks[f], iterations=3) & ~contour
        sd = imgs.std(0)
        opt_sens.append((float(sd[contour].mean()), float(sd[inner].mean())))
    out["G_optimised_code_accuracy"] = float(np.mean(hits)) if hits else None
    out["optimised_code_norms"] = [min(norms), max(norms)] if norms else None
    out["optimised_pairwise_l2"] = [min(pair_d), max(pair_d)] if pair_d else None
    out["optimised_sensitivity"] = (
        {
            "contour": float(np.mean([s[0] for s in opt_sens])),
            "interior": float(np.mean([s[1] for s in opt_sens])),
        }
        if opt_sens
        else None
    )
    out["embed_steps"] = args.steps
    out["embed_seconds_median"] = float(np.median(seconds)) if seconds else None
    print(json.dumps(out, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
