"""Edit-to-preview inside Blender: a new keyframe → the first frame and all 48 frames with Grease
Pencil strokes, with the USD export cached (only the keyframe changed).

    PYTHONPATH=sdk python3.13 bench/bench_blender.py      (bpy 5.3; or: make bench-blender)
    PYTHONPATH=sdk python3.13 bench/bench_blender.py --against main~3   (and a baseline, same run)

The scene is the tests' procedural character (armature + mesh, 9.6k vertices, 48 frames at 320x240,
generated at the SDK's working frame 256x192). Warm-up: export, one keyframe, one full render
(geometry maps, GeoNet features and motion vectors cached, as after an artist's first preview).
Then, ``--repeats`` times: a new keyframe from the NPR preview (embedding, not timed) and a render
through the operator with the keyframe appearance on (the default), timed until the first frame and
until all 48 frames are in the Grease Pencil object (the main thread's timer applies them), in wall
seconds and this process's CPU seconds (all threads), with each thread's CPU seconds (the model's
generator thread; the stroke thread: vectorise + appearance restyle). The peer, in the same run: the
model alone on the same 48 frames (same cache and keyframe; no strokes, no Blender data).
Targets (issue 27, 2 cores): first frame ≤ 1 s after the embedding, 48 frames with strokes ≤ 8 s.

``--against REF`` runs the same bench on the git revision REF (its sdk/, integrations/ and bench/,
from ``git archive``) in a second process right after this one, and prints the two side by side
with the ratios (wall and CPU seconds): the before/after of a change measured in the same run.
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
    ap.add_argument(
        "--threads",
        type=int,
        default=0,
        help="ONNX Runtime threads (0: the add-on's default; the embedding every core, a render "
        "the cores beside its stroke work)",
    )
    ap.add_argument("--against", metavar="REF", help="also bench git revision REF (same run)")
    args = ap.parse_args(argv)
    if args.against:
        return against(args)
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
    prefs.override(
        sdk_path=str(ROOT / "sdk"), embed_seconds=3.0, embed_steps=25, threads=args.threads
    )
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
        main_cpu = time.thread_time()
        bpy.ops.linestyle.render()
        main_cpu = time.thread_time() - main_cpu  # the operator itself (fingerprint, job start)
        job = jobs.current()
        first = None
        while job.poll() is not None:  # as Blender's timer does, every POLL_SECONDS (50 ms)
            if first is None and job.count >= 1:
                first = time.perf_counter() - t
            time.sleep(jobs.POLL_SECONDS)
        assert job.error is None, job.error_text
        total, cpu = time.perf_counter() - t, time.process_time() - c
        frames = bpy.data.objects[ops.RESULT].data.layers[ops.RESULT_LAYER].frames
        assert len(frames) == 48 and all(len(f.drawing.curve_offsets) > 1 for f in frames)
        stats = dict(ops.last_render_stats)
        assert stats["appearance"], "the keyframe appearance was not used"
        if first is None:
            first = total
        # The first frame's critical path in CPU s: the operator on the main thread, then its
        # generation, then its strokes (the other threads work on later frames meanwhile).
        path = main_cpu + stats["first_generate_cpu_s"] + stats["first_strokes_cpu_s"]
        return first, path, total, cpu + stats["worker_cpu_s"], stats

    add_keyframe(["contours"], 1)
    t0 = time.perf_counter()
    render()  # warm-up: geometry and motion of all 48 frames
    warm_s = time.perf_counter() - t0
    exports = SESSION.exports
    styles = [
        (["contours", "suggestive", "ridges", "valleys", "apparent"], 0),
        (["contours"], 1),
        (["contours", "suggestive"], 1),
    ]
    keys_ = ("first", "first_cpu", "total", "cpu", "gen", "str", "worker", "wframes")
    rows: dict[str, list] = {k: [] for k in keys_}
    peers, peer_cpu = [], []
    from linestyle_blender import engine

    for i in range(args.repeats):
        add_keyframe(*styles[i % len(styles)])
        first, first_cpu, total, cpu, stats = render()
        for k, v in zip(
            rows,
            (
                first,
                first_cpu,
                total,
                cpu,
                stats["generate_cpu_s"],
                stats["strokes_cpu_s"],
                stats["worker_cpu_s"],
                stats["worker_frames"],
            ),
            strict=True,
        ):
            rows[k].append(v)
        keys = engine.keyframes_from(s)
        model = getattr(SESSION, "render_model", None) or SESSION.model  # the one renders use
        work = engine.working_size(SESSION.seq, model, ops._frame_size(scene))
        t, c = time.perf_counter(), time.process_time()
        for _ in engine.working_drawings(
            SESSION.seq, model, keys, work, list(SESSION.seq.time_codes)
        ):
            pass
        peers.append(time.perf_counter() - t)
        peer_cpu.append(time.process_time() - c)
    assert SESSION.exports == exports, "the shot was re-exported although only keyframes changed"
    med = {k: statistics.median(v) for k, v in rows.items()}
    import os

    print(
        f"scene: {len(body.data.vertices)} vertices, 48 frames at 320x240, working frame "
        f"{stats['work'][0]}x{stats['work'][1]} (model {model.size[0]}), ONNX Runtime "
        f"threads: render {model.threads}, embedding {SESSION.model.threads}; "
        f"{os.cpu_count()} cores"
    )
    print(
        f"export (Blender USD exporter + override layer, cold): {export_s:.2f} s; "
        f"first full render (cold geometry): {warm_s:.1f} s; re-exports after: 0"
    )
    hdr = f"step (median of {args.repeats})"
    print(f"{hdr:52s} {'wall s':>8s} {'CPU s':>8s} {'target':>8s}")
    print(
        f"{'first frame in Blender after the embedding':52s} {med['first']:8.2f} "
        f"{med['first_cpu']:8.2f} {1.0:8.2f}"
    )
    print(
        f"{'48 frames with Grease Pencil strokes':52s} {med['total']:8.2f} {med['cpu']:8.2f} "
        f"{8.0:8.2f}"
    )
    print(f"{'  generator thread (model + shot)':52s} {'':>8s} {med['gen']:8.2f}")
    print(f"{'  stroke thread (vectorise + restyle, run forward)':52s} {'':>8s} {med['str']:8.2f}")
    label = f"  stroke worker process ({med['wframes']:.0f} frames, run backward)"
    print(f"{label:52s} {'':>8s} {med['worker']:8.2f}")
    print(
        f"{'peer: the model alone, same 48 frames (no strokes)':52s} "
        f"{statistics.median(peers):8.2f} {statistics.median(peer_cpu):8.2f}"
    )
    cores = os.cpu_count() or 1
    print(
        f"ratio add-on / peer (wall): {med['total'] / statistics.median(peers):.2f}; "
        f"load average {os.getloadavg()[0]:.1f} on {cores} cores"
    )
    bound = max(med["cpu"] / cores, med["gen"], med["str"], med["worker"])
    print(
        "CPU s: first frame = its critical path (operator on the main thread + its generation + "
        "its strokes); 48 frames = this process (all threads) + the stroke worker. On an idle "
        f"{cores}-core machine the 48 frames need at least max(CPU / cores, busiest thread) = "
        f"{bound:.2f} s."
    )
    return 0


ROWS = (
    "first frame in Blender after the embedding",
    "48 frames with Grease Pencil strokes",
)


def _table(text: str) -> dict[str, tuple[float, float]]:
    """(wall s, CPU s) of the two timed rows of a bench's printout."""
    out = {}
    for line in text.splitlines():
        for row in ROWS:
            if line.startswith(row):
                wall, cpu = line[len(row) :].split()[:2]
                out[row] = (float(wall), float(cpu))
    return out


def against(args) -> int:
    """This checkout's bench, then REF's in a fresh process, then the two side by side."""
    import os
    import subprocess
    import tarfile
    import tempfile
    from io import BytesIO

    def run(root: Path) -> str:
        cmd = [sys.executable, str(root / "bench" / "bench_blender.py")]
        cmd += ["--repeats", str(args.repeats), "--threads", str(args.threads)]
        env = dict(os.environ, PYTHONPATH=str(root / "sdk"))
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=root)
        if done.returncode != 0:
            sys.stderr.write(done.stdout[-3000:] + done.stderr[-3000:])
            raise SystemExit(f"bench_blender: the bench of {root} failed (exit {done.returncode})")
        return done.stdout

    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", args.against, "sdk", "integrations", "bench"],
        capture_output=True,
    )
    if archive.returncode != 0:
        raise SystemExit(f"bench_blender: git archive {args.against}: {archive.stderr.decode()}")
    with tempfile.TemporaryDirectory(prefix="bench-blender-") as tmp:
        with tarfile.open(fileobj=BytesIO(archive.stdout)) as tar:
            tar.extractall(tmp, filter="data")
        mine = run(ROOT)
        print(f"== this checkout ({ROOT})\n{mine}")
        theirs = run(Path(tmp))
        print(f"== {args.against}\n{theirs}")
    a, b = _table(mine), _table(theirs)
    print(
        f"{'median of ' + str(args.repeats):52s} {'this':>13s} {args.against:>13s} {'ratio':>11s}"
    )
    print(f"{'':52s} {'wall':>6s} {'CPU':>6s} {'wall':>6s} {'CPU':>6s} {'wall':>5s} {'CPU':>5s}")
    for row in ROWS:
        (wa, ca), (wb, cb) = a[row], b[row]
        print(f"{row:52s} {wa:6.2f} {ca:6.2f} {wb:6.2f} {cb:6.2f} {wa / wb:5.2f} {ca / cb:5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
