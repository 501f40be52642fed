"""`make demo`: the out-of-the-box tour of a bundled shot, with the runtime only (no torch).

It prints a summary of the shot and writes what the installed SDK can make of it into ``out/demo/``:
geometry-map previews, NPR drawings, and — once a default model ships — the rendered line animation
with a GIF. Each step says where its files are.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
OUT = ROOT.parent / "out" / "demo"
SHOT = ROOT / "shots" / "cesiumman_walk_skel.usdc"


def main() -> int:
    import linestyle as ls

    seq = ls.open_stage(SHOT)
    s = seq.summary()
    print(
        f"shot    {SHOT.relative_to(ROOT.parent)}: {s['frames']} frames at {s['fps']:g} fps, "
        f"{s['vertices']} vertices, camera {s['camera']}"
    )
    OUT.mkdir(parents=True, exist_ok=True)
    if importlib.util.find_spec("linestyle.demo") is not None:
        from linestyle import demo

        return demo.run(seq, OUT)
    print("(this build has no renderer yet: only the shot summary is shown)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
