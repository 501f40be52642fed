"""Edit-to-preview inside Blender: a new keyframe → the first frame and all 48 frames with Grease
Pencil strokes, with the USD export cached (only the keyframe changed).

    make bench-blender          (Python 3.13 with bpy 5.3; PYTHONPATH=sdk)

The scene is the tests' procedural character (armature + mesh, 9.6k vertices, 48 frames at 320x240,
drawn at the model's 256 px). Warm-up: export, one keyframe, one full render (geometry maps and
GeoNet features cached, as after an artist's first preview). Then, ``--repeats`` times: a new
keyframe from the NPR preview (embedding, not timed here) and a render through the operator, timed
until the first frame and until all 48 frames are in the Grease Pencil object (the main thread's
timer applies them). The peer, in the same run: the SDK's own ``linestyle.render`` of the same 48
frames with the same cache and keyframe (no vectorising, no Blender data).
Targets (issue 27, 2 cores): first frame ≤ 1 s after the embedding, 48 frames with strokes ≤ 8 s.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    if importlib.util.find_spec("bpy") is None:
        print("bench_blender: skipped, needs the bpy module on Python 3.13 (make bench-blender)")
        return 0
    import bpy

    sys.path.insert(0, str(ROOT / "integrations" / "blender"))
    import demo_scene
    import linestyle_blender as addon
    from linestyle_blender import jobs, ops, prefs
    from linestyle_blender.shot import SESSION

    addon.register()
    prefs.override(sdk_path=str(ROOT / "sdk"), embed_seconds=3.0, embed_steps=25)
    scene, body, _ = demo_scene.build_scene(frames=48, resolution=(320, 240))
    s = scene.linestyle
    s.write_images = False  # the preview is the Grease Pencil object
    s.write_gp = True
    key = 21
    t0 = time.perf_counter()
    bpy.ops.linestyle.export_shot()
    export_s = time.perf_counter() - t0

    def add_keyframe(families, level):
        scene.frame_set(key)
        for name in ("contours", "suggestive", "ridges", "valleys", "apparent"):
            setattr(s, f"npr_{name}", name in families)
        s.npr_level = level
        bpy.ops.linestyle.npr_preview()
        bpy.ops.linestyle.add_keyframe()
        job = jobs.current()
        job.wait()
        assert job.error is None, job.error_text

    def render():
        c = time.process_time()
        t = time.perf_counter()
        bpy.ops.linestyle.render()
        job = jobs.current()
        first = None
        while job.poll() is not None:
            if first is None and job.count >= 1:
                first = time.perf_counter() - t
            time.sleep(0.002)
        assert job.error is None, job.error_text
        total = time.perf_counter() - t
        cpu.append(time.process_time() - c)
        frames = bpy.data.objects[ops.RESULT].data.layers[ops.RESULT_LAYER].frames
        assert len(frames) == 48 and all(len(f.drawing.curve_offsets) > 1 for f in frames)
        return first if first is not None else total, total, dict(ops.last_render_stats)

    cpu: list[float] = []
    add_keyframe(["contours"], 1)
    t0 = time.perf_counter()
    render()  # warm-up: geometry of all 48 frames
    warm_s = time.perf_counter() - t0
    exports = SESSION.exports
    styles = [
        (["contours", "suggestive", "ridges", "valleys", "apparent"], 0),
        (["contours"], 1),
        (["contours", "suggestive"], 1),
    ]
    cpu.clear()
    firsts, totals, peers, vec, peer_cpu = [], [], [], [], []
    import linestyle as ls
    from linestyle_blender import engine

    for i in range(args.repeats):
        add_keyframe(*styles[i % len(styles)])
        first, total, stats = render()
        firsts.append(first)
        totals.append(total)
        vec.append(stats.get("vectorise_s", 0.0))
        keys = engine.keyframes_from(s)
        t, c = time.perf_counter(), time.process_time()
        for _ in ls.render(SESSION.seq, SESSION.model, keys, renderer=engine.RENDERER, batch=1):
            pass
        peers.append(time.perf_counter() - t)
        peer_cpu.append(time.process_time() - c)
    assert SESSION.exports == exports, "the shot was re-exported although only keyframes changed"
    med = statistics.median
    print(f"scene: {len(body.data.vertices)} vertices, 48 frames, model {SESSION.model.size}")
    print(
        f"export (Blender USD exporter + override layer, cold): {export_s:.2f} s; "
        f"first full render (cold geometry): {warm_s:.1f} s; re-exports after: 0"
    )
    print(
        f"{'step (median of ' + str(args.repeats) + ')':44s} {'wall s':>8s} {'CPU s':>8s} "
        f"{'target':>8s}"
    )
    print(
        f"{'first frame in Blender after the embedding':44s} {med(firsts):8.2f} {'':>8s} {1.0:8.2f}"
    )
    print(
        f"{'48 frames with Grease Pencil strokes':44s} {med(totals):8.2f} {med(cpu):8.2f} "
        f"{8.0:8.2f}"
    )
    print(f"{'  of which strokes (vectorise + appearance)':44s} {med(vec):8.2f}")
    print(
        f"{'peer: linestyle.render 48 frames (no GP)':44s} {med(peers):8.2f} {med(peer_cpu):8.2f}"
    )
    print(
        f"ratio add-on / peer: {med(totals) / med(peers):.2f}  "
        "(shared 2-core machine; see the load average)"
    )
    import os

    print(
        f"load average: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (CPU s = this "
        "process's CPU time, all threads: on an idle machine the wall time is at least CPU/cores)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
