"""Raster → styled vector strokes: vectorisation and restyling speed, coherence, and the figures.

Speed (medians over repeats, one thread): ``vectorise`` on 256² NPR drawings of three shots (all
line families), against ``skimage.morphology.thin`` alone as the peer for the thinning step (our
lookup-table thinning must equal it; the rest of vectorise — tracing, chaining, widths — comes
on top); translation of the vectorised strokes (warm translator) and a coherent restyled frame.

Coherence: NPR contours of a turntable rendered to raster, vectorised and restyled over N frames,
with stroke identity (motion vectors from the visibility buffer) and with ``boil=True``; reports
the fraction of line length that keeps its identity from frame to frame, neighbour changes, and
motion-compensated flicker (linestyle.metrics) of input, coherent and boiling output.

    .venv/bin/python bench/bench_restyle.py                 # numbers only
    .venv/bin/python bench/bench_restyle.py --figures       # also docs/images/restyle_*.png/.gif
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import linestyle as ls  # noqa: E402
import numpy as np  # noqa: E402
from linestyle.metrics import flicker  # noqa: E402
from linestyle.npr import draw, extract  # noqa: E402
from linestyle.strokes import rasterise, translate  # noqa: E402
from linestyle.strokes.pipeline import Restyler, SequenceMotion, strokes_from_lines  # noqa: E402
from linestyle.strokes.vectorise import thin, vectorise  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
IMAGES = ROOT / "docs" / "images"
LEVELS = {"suggestive": 1, "ridges": 3, "valleys": 3, "apparent": 3}


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def speed(repeats: int) -> None:
    shots = [
        ROOT / "tests/data/bunny_turntable.usdc",
        ROOT / "examples/shots/spot_turntable.usdc",
        ROOT / "examples/shots/cesiumman_walk_baked.usdc",
    ]
    inks = []
    for path in shots:
        seq = ls.open_stage(path)
        for t in seq.time_codes[:: max(1, len(seq) // 3)][:3]:
            inks.append(draw(extract(seq, t, (256, 256), levels=LEVELS)))
    try:
        from skimage.morphology import thin as sk_thin
    except ImportError:  # scikit-image is a test/bench extra only
        sk_thin = None
    ours_thin = [median_time(lambda i=i: thin(i >= 0.5), repeats) for i in inks]
    ours_vec = [median_time(lambda i=i: vectorise(i), repeats) for i in inks]
    n_strokes = [len(vectorise(i)) for i in inks]
    print(f"256² NPR drawings: {len(inks)} frames, {np.mean(n_strokes):.0f} strokes on average")
    print(f"{'step':<34}{'median ms':>12}")
    print(f"{'thin (ours, LUT)':<34}{1e3 * np.median(ours_thin):>12.1f}")
    if sk_thin is not None:
        ref = [median_time(lambda i=i: sk_thin(i >= 0.5), repeats) for i in inks]
        same = all((thin(i >= 0.5) == sk_thin(i >= 0.5)).all() for i in inks)
        print(f"{'thin (skimage.morphology.thin)':<34}{1e3 * np.median(ref):>12.1f}")
        print(f"  ratio ours / skimage: {np.median(ours_thin) / np.median(ref):.2f}, equal: {same}")
    print(f"{'vectorise (whole)':<34}{1e3 * np.median(ours_vec):>12.1f}")
    strokes = [vectorise(i) for i in inks]
    translate(strokes[0], "generic", "brushy")  # build the translator once
    tr = [median_time(lambda s=s: translate(s, "generic", "brushy"), repeats) for s in strokes]
    print(f"{'translate to brushy (warm)':<34}{1e3 * np.median(tr):>12.1f}")
    r = Restyler("brushy")
    rs = [median_time(lambda i=i: r.drawing(i), repeats) for i in inks]
    print(f"{'restyled frame (vectorise+track+translate)':<34}{1e3 * np.median(rs):>8.1f}")


def turntable(n_frames: int, shot: Path, size=(256, 256)):
    seq = ls.open_stage(shot)
    times = seq.time_codes[:n_frames]
    inks = [draw(extract(seq, t, size, lines=("contours",))) for t in times]
    motion = SequenceMotion(seq, size)
    fwd = [motion(times[i - 1], times[i]) for i in range(1, len(times))]
    back = [motion(times[i], times[i - 1]) for i in range(1, len(times))]
    motion.close()
    return inks, fwd, back


def coherence(n_frames: int, figures: bool) -> None:
    shots = [ROOT / "tests/data/bunny_turntable.usdc", ROOT / "examples/shots/spot_turntable.usdc"]
    for shot in shots:
        inks, fwd, back = turntable(n_frames, shot)
        size = (inks[0].shape[1], inks[0].shape[0])
        print(f"\n{shot.name}: contours, {len(inks)} frames, 256², restyled")
        print(f"{'':<18}{'kept length':>12}{'nbr changes':>12}{'flicker':>10}")
        fl = np.mean([flicker(inks[i - 1], inks[i], back[i - 1]) for i in range(1, len(inks))])
        print(f"{'input':<18}{'':>12}{'':>12}{fl:>10.3f}")
        rows = {"NPR contours": inks}
        for style in ("brushy", "jaggy"):
            for name, boil in (("coherent", False), ("boil", True)):
                r = Restyler(style, boil=boil)
                out, kept, prev = [], [], None
                for i, ink in enumerate(inks):
                    s = r.drawing(ink, fwd[i - 1] if i else None)
                    if prev is not None:
                        total = sum(x.length for x in s)
                        kept.append(sum(x.length for x in s if x.id in prev) / total)
                    prev = {x.id for x in s}
                    out.append(rasterise(s, size) if s else np.zeros_like(ink))
                fl = np.mean([flicker(out[i - 1], out[i], back[i - 1]) for i in range(1, len(out))])
                label = f"{style} {name}"
                print(f"{label:<18}{np.mean(kept):>12.2f}{r.neighbour_changes:>12d}{fl:>10.3f}")
                if style == "brushy":
                    rows[f"brushy, {name}"] = out


def turntable_gif(n_frames: int, shot: Path, size=(384, 384)) -> None:
    """The GIF: NPR contours | restyled with stroke identity | restyled afresh every frame."""
    inks, fwd, _ = turntable(n_frames, shot, size)
    rows = {"NPR contours": inks}
    for name, boil in (("coherent", False), ("boil", True)):
        r = Restyler("brushy", boil=boil)
        out = []
        for i, ink in enumerate(inks):
            s = r.drawing(ink, fwd[i - 1] if i else None)
            out.append(rasterise(s, size) if s else np.zeros_like(ink))
        rows[f"brushy, {name}"] = out
    write_gif(IMAGES / "restyle_turntable.gif", rows)


def _crop_box(images, pad=12):
    ink = np.max([im.max(axis=0) if im.ndim == 3 else im for im in images], axis=0) > 0.05
    rows, cols = np.flatnonzero(ink.any(1)), np.flatnonzero(ink.any(0))
    h, w = ink.shape
    return (
        max(rows[0] - pad, 0),
        min(rows[-1] + pad + 1, h),
        max(cols[0] - pad, 0),
        min(cols[-1] + pad + 1, w),
    )


def _labelled(panels, labels, box=None):
    from PIL import Image, ImageDraw

    r0, r1, c0, c1 = _crop_box(panels) if box is None else box
    tiles = []
    for im, label in zip(panels, labels):
        tile = np.full((r1 - r0 + 18, c1 - c0), 255, np.uint8)
        tile[18:] = (255 * (1 - np.clip(im[r0:r1, c0:c1], 0, 1))).astype(np.uint8)
        pil = Image.fromarray(tile)
        ImageDraw.Draw(pil).text((4, 3), label, fill=90)
        tiles.append(np.asarray(pil))
    sep = np.full((tiles[0].shape[0], 6), 255, np.uint8)
    out = []
    for t in tiles:
        out += [t, sep]
    return np.concatenate(out[:-1], axis=1)


def write_gif(path: Path, rows: dict) -> None:
    import imageio.v3 as iio
    from linestyle.imaging import atomic_write

    names = list(rows)
    box = _crop_box([im for n in names for im in rows[n]])
    n = len(rows[names[0]])
    frames = [_labelled([rows[k][i] for k in names], names, box) for i in range(n)]
    with atomic_write(path) as f:
        iio.imwrite(f, np.stack(frames), extension=".gif", duration=1000.0 / 12, loop=0)
    print(f"wrote {path}")


def figure(name: str, shot: Path, t: float, size=(512, 512)) -> None:
    from linestyle.imaging import write_png

    seq = ls.open_stage(shot)
    lines = extract(seq, t, size, levels=LEVELS)
    ink = draw(lines)
    direct = strokes_from_lines(lines)
    traced = vectorise(ink)
    panels = {}
    for label, strokes in (("NPR polylines", direct), ("vectorised raster", traced)):
        panels[label] = [ink] + [
            rasterise(translate(strokes, "generic", style), size) for style in ("jaggy", "brushy")
        ]
    box = _crop_box([im for row in panels.values() for im in row])
    rows = [
        _labelled(row, [f"{label}: generic", "jaggy", "brushy"], box)
        for label, row in panels.items()
    ]
    sheet = np.concatenate([rows[0], np.full((8, rows[0].shape[1]), 255, np.uint8), rows[1]])
    out = write_png(IMAGES / f"restyle_{name}.png", sheet)
    print(f"wrote {out} ({len(direct)} NPR polylines, {len(traced)} vectorised strokes)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figures", action="store_true", help="write docs/images/restyle_*")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--frames", type=int, default=24)
    args = parser.parse_args()
    speed(args.repeats)
    coherence(args.frames, args.figures)
    if args.figures:
        turntable_gif(args.frames, ROOT / "tests/data/bunny_turntable.usdc")
        figure("bunny", ROOT / "tests/data/bunny_turntable.usdc", 6.0)
        figure("cesium", ROOT / "examples/shots/cesiumman_walk_baked.usdc", 10.0)


if __name__ == "__main__":
    main()
