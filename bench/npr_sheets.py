"""Contact sheets of every NPR line family at every level: ``docs/images/npr_<model>.png``.

Rows: suggestive contours, ridges + valleys, apparent ridges, creases — each at levels 0..3 (black)
over the contours (grey) — and a last row with the contours alone and the union of all families at
each level. The view is cropped to the model.

    python bench/npr_sheets.py                 # all four models, 768 px renders
    python bench/npr_sheets.py --model bunny --size 512 --frame 6
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

MODELS = {
    "teapot": ("examples/shots/teapot_turntable.usdc", 15.0),
    "bunny": ("tests/data/bunny_turntable.usdc", 6.0),
    "spot": ("examples/shots/spot_turntable.usdc", 14.0),
    "cesiumman": ("examples/shots/cesiumman_walk_baked.usdc", 12.0),
    "robot": ("examples/shots/robot_dance_skel.usdc", 20.0),
}
ROWS = (
    ("suggestive", ("suggestive",)),
    ("ridges + valleys", ("ridges", "valleys")),
    ("apparent ridges", ("apparent",)),
    ("creases", ("creases",)),
)


def _crop_box(ink: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    rows = np.flatnonzero(ink.max(axis=1) > 0)
    cols = np.flatnonzero(ink.max(axis=0) > 0)
    if len(rows) == 0:
        return 0, ink.shape[0], 0, ink.shape[1]
    r0, r1 = max(rows[0] - margin, 0), min(rows[-1] + margin + 1, ink.shape[0])
    c0, c1 = max(cols[0] - margin, 0), min(cols[-1] + margin + 1, ink.shape[1])
    return r0, r1, c0, c1


def sheet(path: str, frame: float, size: int, lines=None):
    import linestyle as ls
    from linestyle import npr

    seq = ls.open_stage(path)
    lines = lines or npr.extract(
        seq,
        frame,
        (size, size),
        lines=("contours", "suggestive", "ridges", "valleys", "apparent", "creases"),
    )
    contours = npr.draw(lines.of(["contours", "boundaries"]))
    r0, r1, c0, c1 = _crop_box(contours, margin=size // 40)
    cells, labels = [], []
    for name, fams in ROWS:
        row = []
        for lev in range(4):
            ink = npr.draw(lines.select({f: lev for f in fams}))
            row.append(np.maximum(0.22 * contours, ink)[r0:r1, c0:c1])
            labels.append(f"{name}  level {lev}")
        cells.append(row)
    row = [contours[r0:r1, c0:c1]]
    labels.append("contours + boundaries")
    for lev in (0, 1, 3):
        sel = {f: lev for f in lines.families}
        row.append(npr.draw(lines.select(sel))[r0:r1, c0:c1])
        labels.append(f"all families  level {lev}")
    cells.append(row)
    return cells, labels, lines


def compose(cells, labels, title: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    h, w = cells[0][0].shape
    pad, head = 6, 16
    n_rows, n_cols = len(cells), max(len(r) for r in cells)
    canvas = Image.new("L", (n_cols * (w + pad) + pad, n_rows * (h + head + pad) + pad + 20), 255)
    draw = ImageDraw.Draw(canvas)
    draw.text((pad, 4), title, fill=0)
    k = 0
    for i, row in enumerate(cells):
        for j, ink in enumerate(row):
            x = pad + j * (w + pad)
            y = 20 + pad + i * (h + head + pad)
            draw.text((x, y), labels[k], fill=90)
            k += 1
            tile = Image.fromarray((255 - np.clip(ink, 0, 1) * 255).astype(np.uint8))
            canvas.paste(tile, (x, y + head))
            draw.rectangle([x - 1, y + head - 1, x + w, y + head + h], outline=200)
    return np.asarray(canvas)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=sorted(MODELS), action="append")
    parser.add_argument("--size", type=int, default=768)
    parser.add_argument("--frame", type=float, default=None)
    parser.add_argument("--out", default="docs/images")
    args = parser.parse_args()
    from linestyle.imaging import write_png

    for name in args.model or ["teapot", "bunny", "spot", "cesiumman", "robot"]:
        path, frame = MODELS[name]
        frame = frame if args.frame is None else args.frame
        cells, labels, lines = sheet(path, frame, args.size)
        title = f"{name}: {Path(path).name} frame {frame:g}, {args.size}px (cropped)"
        out = Path(args.out) / f"npr_{name}.png"
        write_png(out, compose(cells, labels, title))
        print(out, lines)


if __name__ == "__main__":
    main()
