"""Stroke style translation (Freeman et al. 2003): accuracy versus K, and speed.

Accuracy (the paper's Fig. 5, on the shipped synthetic set): 5-fold cross-validation over the
set's lines. Each held-out generic line, under 2 random similarity transforms (scale 0.5–1.5, any
angle, mirrored or not), is fitted in the generic style by the K nearest training lines of the other
folds (fitting error: RMS control-point distance to the input, px) and translated to jaggy and
brushy (translation error: RMS control-point distance to the held-out line's own jaggy / brushy
version under the same transform, px). Because L2 error rewards a smooth average over a jaggy line
with misplaced jags, we also report *style retention*: for jaggy, the mean turning per sample of
the output relative to the true jaggy line; for brushy, the output's width variation (std / mean
along the line) relative to the true brushy line (1.0 = as stylised as the target, lower = washed
out). K = "near" is the unscaled nearest neighbour, K = "all" the plain linear combination.

Speed: translate() on 100 and 1000 strokes (medians over repeats), against a reference that
handles one stroke at a time with the same maths (loop over strokes: fit, brute-force search,
pinv), and the paper's 4 s per drawing (Matlab, 1 GHz).

    .venv/bin/python bench/bench_strokes.py            # prints tables, writes the PNGs
    .venv/bin/python bench/bench_strokes.py --quick    # fewer repeats

Writes docs/images/strokes_error_vs_k.png and docs/images/strokes_styles.png.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import linestyle.strokes as st  # noqa: E402
import numpy as np  # noqa: E402
from linestyle.imaging import write_png  # noqa: E402
from linestyle.strokes.bspline import resample, turning_angles  # noqa: E402
from linestyle.strokes.translation import StyleTranslator, line_vectors  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
IMAGES = ROOT / "docs" / "images"
KS = [1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48]


# ----------------------------------------------------------------------------- accuracy


def _transforms(n: int, rng: np.random.Generator) -> list[tuple[np.ndarray, float]]:
    out = []
    for _ in range(n):
        scale = rng.uniform(0.5, 1.5)
        a = rng.uniform(0, 2 * np.pi)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        mirror = np.diag([-1.0, 1.0]) if rng.random() < 0.5 else np.eye(2)
        out.append((scale * rot @ mirror, scale))
    return out


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    va, _ = line_vectors(a)
    vb, _ = line_vectors(b)
    d = (va - vb).reshape(len(a), -1, 3)
    return float(np.sqrt((d**2).sum(-1).mean()))


def _roughness(control: np.ndarray) -> np.ndarray:
    curves = st.evaluate_bspline(control, 256)
    samples = resample([st.Stroke(c[:, :2], np.maximum(c[:, 2], 0)) for c in curves], 128)
    return turning_angles(samples, span=1).mean(axis=1)


def _width_variation(control: np.ndarray) -> np.ndarray:
    w = np.maximum(st.evaluate_bspline(control, 128)[..., 2], 0.0)
    return w.std(axis=1) / np.maximum(w.mean(axis=1), 1e-9)


def accuracy(rcond: float = st.DEFAULT_RCOND, folds: int = 5, per_line: int = 2, seed: int = 5):
    ss = st.load_style_set()
    ids = np.array(ss.ids)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(ids))
    columns = [str(k) for k in KS] + ["near", "all"]
    sums = {m: {c: [] for c in columns} for m in ("fit", "jaggy", "brushy", "keep_j", "keep_b")}
    for f in range(folds):
        held = ids[order[f::folds]]
        train = ss.subset([i for i in ids if i not in set(held)])
        test = ss.subset(list(held))
        tfs = _transforms(per_line, rng)
        gen = [
            st.Stroke(s.points @ m.T + 200.0, s.thickness * k)
            for s in test.style("generic")
            for m, k in tfs
        ]
        c_in = st.fit_bspline(gen)
        truth = {}
        for style in ("jaggy", "brushy"):
            truth[style] = st.fit_bspline(
                [
                    st.Stroke(s.points @ m.T + 200.0, s.thickness * k)
                    for s in test.style(style)
                    for m, k in tfs
                ]
            )
        translators = {
            s: StyleTranslator.from_style_set(train, "generic", s)
            for s in ("generic", "jaggy", "brushy")
        }
        rough_true = _roughness(truth["jaggy"])
        width_true = _width_variation(truth["brushy"])
        for col in columns:
            mode = {"near": "nearest", "all": "all"}.get(col, "knn")
            k = int(col) if mode == "knn" else 1
            out = {
                s: t.translate_controls(c_in, k, mode, rcond=rcond) for s, t in translators.items()
            }
            sums["fit"][col].append(_rms(out["generic"], c_in))
            sums["jaggy"][col].append(_rms(out["jaggy"], truth["jaggy"]))
            sums["brushy"][col].append(_rms(out["brushy"], truth["brushy"]))
            sums["keep_j"][col].append(float(np.mean(_roughness(out["jaggy"]) / rough_true)))
            sums["keep_b"][col].append(float(np.mean(_width_variation(out["brushy"]) / width_true)))
    return columns, {m: {c: float(np.mean(v)) for c, v in d.items()} for m, d in sums.items()}


# ----------------------------------------------------------------------------- speed


def _reference_translate(strokes, tr: StyleTranslator, k: int = 6):
    """One stroke at a time, same maths: per-stroke fit, brute-force search, pinv."""
    out = []
    for s in strokes:
        c = st.fit_bspline([s])
        v, mean = line_vectors(c)
        d2 = ((tr.source_vectors - v) ** 2).sum(1)
        idx = np.argsort(d2)[:k]
        x = np.linalg.pinv(tr.source_vectors[idx].T, rcond=st.DEFAULT_RCOND) @ v[0]
        res = (x @ tr.target_vectors[idx]).reshape(c.shape[1:])
        res[:, :2] += mean
        curve = st.evaluate_bspline(res, 96)
        out.append(st.Stroke(curve[:, :2], np.maximum(curve[:, 2], 0)))
    return out


def _median_time(fn, repeats: int, clock=time.perf_counter) -> float:
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return float(np.median(times))


def speed(quick: bool = False):
    ss = st.load_style_set()
    rng = np.random.default_rng(0)
    base = list(ss.style("generic"))
    tfs = _transforms(1000, rng)
    inputs = [
        st.Stroke(base[i % len(base)].points @ m.T + 256.0, base[i % len(base)].thickness * k)
        for i, (m, k) in enumerate(tfs)
    ]
    t0 = time.perf_counter()
    tr = StyleTranslator.from_style_set(ss, "generic", "brushy")
    tr._index()
    prep = time.perf_counter() - t0
    st.get_translator("generic", "brushy", ss)
    st.translate(inputs[:10], "generic", "brushy", style_set=ss)  # warm caches
    rows = []
    for n, reps in ((100, 11 if quick else 31), (1000, 3 if quick else 9)):

        def run(n=n):
            return st.translate(inputs[:n], "generic", "brushy", style_set=ss)

        ours = _median_time(run, reps)
        ours_cpu = _median_time(run, reps, time.process_time)
        ref = _median_time(lambda n=n: _reference_translate(inputs[:n], tr), max(3, reps // 3))
        rows.append((n, ours, ours_cpu, ref))
    # Stage breakdown at 1000 strokes.
    c = st.fit_bspline(inputs)
    v, _ = line_vectors(c)
    stages = {
        "resample+fit": _median_time(lambda: st.fit_bspline(inputs), 5),
        "knn search": _median_time(lambda: tr.neighbours(v, 6), 5),
        "pinv weights": _median_time(lambda: tr.weights(v, 6), 5),
        "evaluate": _median_time(lambda: st.evaluate_bspline(c, 96), 5),
    }
    return prep, rows, stages


# ----------------------------------------------------------------------------- figures


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def plot_error_vs_k(columns, res, path: Path) -> None:
    """Two panels like Fig. 5: RMS error vs K, and style retention vs K (PIL, no matplotlib)."""
    from PIL import Image, ImageDraw

    ks = [c for c in columns if c not in ("near", "all")]
    w, h, pad = 1200, 600, 70
    img = Image.new("RGB", (w, h), "white")
    dr = ImageDraw.Draw(img)
    font, small = _font(18), _font(14)
    panels = [
        (
            "RMS error (px) vs K",
            [
                ("fit (generic)", res["fit"], (40, 40, 40)),
                ("translation -> jaggy", res["jaggy"], (200, 60, 40)),
                ("translation -> brushy", res["brushy"], (40, 90, 200)),
            ],
        ),
        (
            "style retention vs K (1 = as stylised as the target)",
            [
                ("jaggy: turning", res["keep_j"], (200, 60, 40)),
                ("brushy: width variation", res["keep_b"], (40, 90, 200)),
            ],
        ),
    ]
    xs = np.log2([int(k) for k in ks])
    for p, (title, series) in enumerate(panels):
        x0, x1 = pad + p * (w // 2), (p + 1) * (w // 2) - 30
        y0, y1 = 50, h - 150
        vals = [v[c] for _, v, _ in series for c in ks]
        lo, hi = 0.0, max(vals) * 1.1
        dr.text((x0, 15), title, fill="black", font=font)
        dr.rectangle([x0, y0, x1, y1], outline="black")

        def X(x, x0=x0, x1=x1):
            return x0 + (x - xs[0]) / (xs[-1] - xs[0]) * (x1 - x0 - 20) + 10

        def Y(y, y0=y0, y1=y1, lo=lo, hi=hi):
            return y1 - (y - lo) / (hi - lo) * (y1 - y0)

        for k, x in zip(ks, xs):
            dr.line([X(x), y1, X(x), y1 + 5], fill="black")
            dr.text((X(x) - 6, y1 + 8), k, fill="black", font=small)
        dr.text(((x0 + x1) / 2 - 10, y1 + 30), "K", fill="black", font=font)
        for t in np.linspace(lo, hi, 6):
            dr.line([x0 - 5, Y(t), x0, Y(t)], fill="black")
            dr.text(
                (x0 - 45, Y(t) - 8), f"{t:.2f}" if hi < 5 else f"{t:.1f}", fill="black", font=small
            )
        for j, (name, v, colour) in enumerate(series):
            pts = [(X(x), Y(v[k])) for k, x in zip(ks, xs)]
            dr.line(pts, fill=colour, width=3)
            for px, py in pts:
                dr.ellipse([px - 4, py - 4, px + 4, py + 4], fill=colour)
            # 'all' as a dashed reference level.
            ya = Y(min(v["all"], hi))
            for xa in np.arange(x0 + 5, x1 - 5, 14):
                dr.line([xa, ya, xa + 7, ya], fill=colour, width=1)
            dr.line([x0 + 10, y1 + 70 + 20 * j, x0 + 40, y1 + 70 + 20 * j], fill=colour, width=3)
            dr.text((x0 + 48, y1 + 62 + 20 * j), name, fill=colour, font=small)
        dr.text(
            (x0 + 10, y1 + 62 + 20 * len(series)),
            "dashed: K = all (plain linear combination, paper Fig. 4)",
            fill=(90, 90, 90),
            font=small,
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    write_png(path, np.asarray(img))


def example_drawing() -> list[st.Stroke]:
    """A teapot-ish line drawing (image pixels, 320×260): arcs, corners, a loop, straight runs."""

    def arc(cx, cy, rx, ry, a0, a1, n=60):
        a = np.radians(np.linspace(a0, a1, n))
        return np.column_stack([cx + rx * np.cos(a), cy + ry * np.sin(a)])

    s = np.linspace(0, 1, 60)
    lines = [
        arc(160, 150, 90, 70, 200, 340),  # body, upper
        arc(160, 150, 90, 70, 20, 160),  # body, lower
        arc(160, 84, 45, 12, 180, 360),  # lid
        arc(160, 66, 10, 10, 0, 330),  # knob (a loop)
        np.column_stack([250 + 55 * s, 150 - 60 * s + 25 * np.sin(np.pi * s)]),  # spout
        arc(62, 140, 28, 36, 95, 265),  # handle
        np.array([[40.0, 238.0], [290.0, 238.0]]),  # table line (straight run)
        np.array([[100.0, 205.0], [92.0, 232.0], [228.0, 232.0], [220.0, 205.0]]),  # base (corners)
        np.column_stack([290 + 6 * np.sin(s * 4 * np.pi), 70 - 50 * s]),  # steam (a wave)
    ]
    return [st.Stroke(p, 2.0, id=f"teapot{i}") for i, p in enumerate(lines)]


def plot_styles(path: Path) -> None:
    """The example drawing: input, its generic fit, and translations to jaggy and brushy."""
    from PIL import Image, ImageDraw

    drawing = example_drawing()
    size = (330, 260)
    panels = [("input", drawing)]
    panels.append(("generic fit (6-NN)", st.translate(drawing, "generic", "generic")))
    panels.append(("-> jaggy (6-NN)", st.translate(drawing, "generic", "jaggy")))
    panels.append(("-> brushy (6-NN)", st.translate(drawing, "generic", "brushy")))
    panels.append(
        ("-> jaggy (nearest neighbour)", st.translate(drawing, "generic", "jaggy", mode="nearest"))
    )
    panels.append(
        ("-> jaggy (K = all: linear comb.)", st.translate(drawing, "generic", "jaggy", mode="all"))
    )
    tiles = []
    for title, strokes in panels:
        ink = st.rasterise(strokes, size)
        tile = Image.fromarray(np.uint8(np.clip(255 * (1 - ink), 0, 255))).convert("RGB")
        canvas = Image.new("RGB", (size[0], size[1] + 28), "white")
        canvas.paste(tile, (0, 28))
        ImageDraw.Draw(canvas).text((8, 4), title, fill="black", font=_font(18))
        tiles.append(np.asarray(canvas))
    top = np.concatenate(tiles[:3], axis=1)
    bottom = np.concatenate(tiles[3:], axis=1)
    write_png(path, np.concatenate([top, bottom], axis=0))


# ----------------------------------------------------------------------------- main


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args()

    columns, res = accuracy()
    print("Held-out accuracy, 5-fold CV on the synthetic default set (RMS control-point px):")
    print(f"{'K':>6} " + " ".join(f"{c:>6}" for c in columns))
    for name, label in (
        ("fit", "fit"),
        ("jaggy", "->jag"),
        ("brushy", "->brsh"),
        ("keep_j", "keepJ"),
        ("keep_b", "keepB"),
    ):
        print(f"{label:>6} " + " ".join(f"{res[name][c]:6.2f}" for c in columns))

    _, res_tight = accuracy(rcond=1e-8)
    print("\nSame with Matlab-like pinv tolerance (rcond 1e-8) instead of 1e-2:")
    for name, label in (("fit", "fit"), ("jaggy", "->jag"), ("brushy", "->brsh")):
        print(f"{label:>6} " + " ".join(f"{res_tight[name][c]:6.1f}" for c in columns))

    prep, rows, stages = speed(args.quick)
    print(
        f"\nTranslation speed (generic → brushy, K = 6; {len(st.load_style_set())} lines × 96 = "
        f"{96 * len(st.load_style_set())} training lines; one-off preparation {prep * 1e3:.0f} ms)"
    )
    print(
        f"{'strokes':>8} {'ours ms':>9} {'ours CPU ms':>12} {'per-stroke ref ms':>18} "
        f"{'speed-up':>9} {'target ms':>10} {'vs paper 4 s':>13}"
    )
    for n, ours, ours_cpu, ref in rows:
        target = 20 if n == 100 else 200
        print(
            f"{n:>8} {ours * 1e3:9.1f} {ours_cpu * 1e3:12.1f} {ref * 1e3:18.1f} "
            f"{ref / ours:8.1f}x {target:>10} {4.0 / ours:12.0f}x"
        )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"(wall-clock medians; CPU = process time, less sensitive to other jobs; "
        f"1-min load average {load:.1f} on {os.cpu_count()} cores)"
    )
    print(
        "stages at 1000 strokes (ms): " + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in stages.items())
    )

    if not args.no_figures:
        plot_error_vs_k(columns, res, IMAGES / "strokes_error_vs_k.png")
        plot_styles(IMAGES / "strokes_styles.png")
        print(f"\nwrote {IMAGES / 'strokes_error_vs_k.png'} and {IMAGES / 'strokes_styles.png'}")


if __name__ == "__main__":
    main()
