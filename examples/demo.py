"""`make demo`: render a bundled shot out of the box, with the runtime only (no torch).

The artist's side of the paper's workflow: two keyframe drawings (an NPR drawing, and an edited one)
are embedded into the default model's style space, the codes are interpolated between the keyframes,
and every frame of the walk is generated from its own geometry. Frames and a GIF go to ``out/demo/``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = ROOT / "out" / "demo"
SHOT = HERE / "shots" / "cesiumman_walk_skel.usdc"
KEYS = HERE / "keyframes"


def main() -> int:
    import linestyle as ls
    from linestyle.cli.render import _write_preview, embed_keyframe_drawings
    from linestyle.imaging import write_drawing
    from linestyle.render import frame_filename

    started = time.perf_counter()
    seq = ls.open_stage(SHOT)
    s = seq.summary()
    print(
        f"shot      {SHOT.relative_to(ROOT)}: {s['frames']} frames at {s['fps']:g} fps, "
        f"{s['vertices']} vertices, camera {s['camera']}"
    )
    try:
        model = ls.load_model()
    except ls.BundleError as exc:
        print(f"no default model in this build ({exc}); nothing rendered")
        return 1
    print(
        f"model     {model.path.relative_to(ROOT) if model.path.is_relative_to(ROOT) else model.path}"
        f" ({model.size[0]}x{model.size[1]}, z {model.z_dim})"
    )
    pairs = sorted((float(p.stem.rsplit("_", 1)[1]), p) for p in KEYS.glob(f"{SHOT.stem}_*.png"))
    frames_dir = OUT / "frames"
    frames_dir.mkdir(parents=True, exist_ok=True)

    def report(t, path, rep):
        print(
            f"keyframe  {path.relative_to(ROOT)} at frame {t:g}: embedded in {rep.seconds:.1f} s "
            f"(loss {rep.z0_loss:.3f} from StyleNet -> {rep.final_loss:.3f})"
        )

    keys = embed_keyframe_drawings(seq, model, pairs, model.size, "auto", None, report)
    drawings = []
    for t, drawing in ls.render(seq, model, keys, size=model.size):
        write_drawing(frames_dir / frame_filename(t), drawing)
        drawings.append(drawing)
    gif = OUT / "cesiumman_walk.gif"
    _write_preview(gif, drawings, seq.fps)
    took = time.perf_counter() - started
    print(f"frames    {frames_dir.relative_to(ROOT)}/ ({len(drawings)} PNGs)")
    print(f"preview   {gif.relative_to(ROOT)}")
    print(f"done in {took:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
