"""Regenerate the example keyframe drawings used by ``make demo`` (runtime only, deterministic):

* ``keyframes/<shot>_<a>.png`` — the NPR drawing of one training label at frame a (contours with
  suggestive contours, ridges/valleys and apparent ridges at chosen levels), as an artist would start;
* ``keyframes/<shot>_<b>.png`` — another label at frame b, edited: a fifth of its strokes erased and a
  few freehand-like strokes added, as an artist would correct it.

    python examples/make_keyframes.py [--shot examples/shots/cesiumman_walk_skel.usdc] [--size 256]
"""

from __future__ import annotations

import argparse
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> None:
    import linestyle as ls
    from linestyle.imaging import write_drawing
    from linestyle.testing.edits import edit_drawing, edit_lines, label_lines

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--shot", type=Path, default=HERE / "shots" / "cesiumman_walk_skel.usdc")
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--first", default="sc0-rv0-ar0")
    p.add_argument("--second", default="sc3-rv1-ar3")
    args = p.parse_args()
    seq = ls.open_stage(args.shot)
    size = (args.size, args.size)
    t_a = seq.time_codes[len(seq) // 8]
    t_b = seq.time_codes[(7 * len(seq)) // 8]
    out = HERE / "keyframes"
    lines_a = label_lines(ls.npr.extract(seq, t_a, size), args.first)
    write_drawing(out / f"{args.shot.stem}_{t_a:g}.png", ls.npr.draw(lines_a, size))
    lines_b = edit_lines(label_lines(ls.npr.extract(seq, t_b, size), args.second), 0.2, seed=3)
    edited = edit_drawing(ls.npr.draw(lines_b, size), remove=0.0, add=0.1, seed=3)
    write_drawing(out / f"{args.shot.stem}_{t_b:g}.png", edited)
    print(
        f"wrote {out}/{args.shot.stem}_{t_a:g}.png ({args.first}) and "
        f"{args.shot.stem}_{t_b:g}.png ({args.second}, edited)"
    )


if __name__ == "__main__":
    main()
