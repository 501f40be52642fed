"""The studio's edit-to-preview latency (issue 17): add a keyframe through the HTTP API and time

* **first frames** — POST of the drawing until the first regenerated frame's PNG is in the client's
  hands (target ≤ 0.5 s),
* **shot z0** — until every frame of the shot shows the StyleNet code z0 (48 frames, ≤ 3 s),
* **refined** — until every frame shows the L-BFGS-refined code (≤ 15 s on 2 cores),

against the peer a non-progressive tool would be: embed the drawing fully (the same L-BFGS budget),
then render the shot with :func:`linestyle.render` (g cached, as in the studio). The ratio says how
much sooner the artist sees something.

Each repeat starts from a shot without keyframes (so the first keyframe changes all 48 frames) and
adds an edited NPR drawing (20 % of the strokes removed, 20 % more added) at another frame. The client is Starlette's
TestClient in the same process, so HTTP parsing and PNG encoding are included, sockets are not.

    .venv/bin/python bench/bench_studio.py [--model B] [--shot S] [--repeats 3] [--budget 10]

Model: ``--model``, else the bundled default (``sdk/linestyle/models/default``) if it exists, else
``tests/data/tiny_model``; the table says which, and at what resolution and config.
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TARGETS = {"first_frames_s": 0.5, "shot_z0_s": 3.0, "refined_s": 15.0}


def pick_model(path: str | None) -> Path:
    if path:
        return Path(path)
    from linestyle.model import DEFAULT_MODEL_DIR

    if (DEFAULT_MODEL_DIR / "manifest.json").is_file():
        return DEFAULT_MODEL_DIR
    return ROOT / "tests" / "data" / "tiny_model"


def edited_npr_png(seq, t, size, seed) -> tuple[bytes, np.ndarray]:
    import linestyle as ls
    from linestyle.dataset import compose
    from linestyle.imaging import to_uint8
    from linestyle.testing.edits import edit_drawing
    from PIL import Image

    npr = compose(ls.npr.layers(seq, t, size), "sc1-rv1-ar1")
    ink = edit_drawing(npr, remove=0.2, add=0.2, seed=seed)
    if ink.max() < 0.5:  # a small frame can be one connected stroke: add strokes instead
        ink = edit_drawing(npr, remove=0.0, add=0.3, seed=seed)
    buf = io.BytesIO()
    Image.fromarray(to_uint8(1.0 - ink)).save(buf, "PNG")
    return buf.getvalue(), ink


def one_edit(client, headers, session, t, png) -> dict:
    """POST a keyframe; follow the long poll until the shot is z0, then refined."""
    times = session.times
    before = session.version
    start = time.perf_counter()
    cpu0 = time.process_time()
    r = client.post(
        "/api/keyframes",
        headers=headers,
        files={"drawing": ("key.png", png, "image/png")},
        data={"frame": f"{t:g}"},
    )
    assert r.status_code == 202, r.text
    job = r.json()["job"]["id"]
    accepted = time.perf_counter() - start
    first = shot_z0 = refined = None
    seen_z0: set[float] = set()
    since = before
    while refined is None:
        status = client.get(f"/api/frames/status?since={since}&wait=5", headers=headers).json()
        now_frames = status["frames"]
        since = status["version"]
        if now_frames and first is None:
            f = min(now_frames, key=lambda f: abs(f["frame"] - t))
            png_r = client.get(f"/api/frame/{f['frame']:g}/drawing.png", headers=headers)
            assert png_r.status_code == 200
            first = time.perf_counter() - start
            first_cpu = time.process_time() - cpu0
        seen_z0.update(f["frame"] for f in now_frames)
        if shot_z0 is None and len(seen_z0) == len(times):
            shot_z0 = time.perf_counter() - start
            z0_cpu = time.process_time() - cpu0
        if status["stages"]["refined"] == len(times) and not status["jobs"]:
            refined = time.perf_counter() - start
            refined_cpu = time.process_time() - cpu0
        if time.perf_counter() - start > 120:
            raise RuntimeError("the edit did not finish in 120 s")
    info = client.get(f"/api/jobs/{job}", headers=headers).json()
    report = session.records[float(t)].report or {}
    return {
        "accepted_s": accepted,
        "first_frames_s": first,
        "shot_z0_s": shot_z0,
        "refined_s": refined,
        "first_frames_cpu": first_cpu,
        "shot_z0_cpu": z0_cpu,
        "refined_cpu": refined_cpu,
        "job_first_frame_s": info["timings"].get("first_frame"),
        "embed_s": report.get("seconds"),
        "z0_loss": report.get("z0_loss"),
        "final_loss": report.get("final_loss"),
    }


def peer(seq, model, ink, t, budget) -> dict:
    """A blocking tool: full embedding, then the whole shot rendered (g cached)."""
    import linestyle as ls
    from linestyle.keyframes import Keyframes
    from linestyle.render import GeometryCache

    cache = GeometryCache.of(seq, model, model.size)
    start = time.perf_counter()
    cpu0 = time.process_time()
    kw = {"bands": cache.bands([t])[0]} if model.selection is not None else {}
    z, _ = model.embed(ink, cache.maps(t), time_budget=budget, steps=100, **kw)
    first = first_cpu = None
    for _frame in ls.render(seq, model, Keyframes({t: z}), size=model.size):
        if first is None:
            first, first_cpu = time.perf_counter() - start, time.process_time() - cpu0
    return {
        "first_frames_s": first,
        "first_frames_cpu": first_cpu,
        "refined_s": time.perf_counter() - start,
        "refined_cpu": time.process_time() - cpu0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=None)
    parser.add_argument("--shot", default=str(ROOT / "examples/shots/spot_turntable.usdc"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--budget", type=float, default=10.0, help="L-BFGS seconds per keyframe")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()

    import tempfile

    import linestyle as ls
    from linestyle.studio.app import create_app

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from starlette.testclient import TestClient

    model_path = pick_model(args.model)
    model = ls.load_model(model_path, threads=args.threads)
    config = (model.manifest.get("provenance") or {}).get("config_name")
    with tempfile.TemporaryDirectory() as tmp:
        shot = Path(tmp) / Path(args.shot).name  # a copy: nothing is written beside the original
        shot.write_bytes(Path(args.shot).read_bytes())
        seq = ls.open_stage(shot)
        token = "bench"
        app = create_app(seq, model, Path(tmp) / "out", token=token, port=8765,
                         embed_budget=args.budget)  # fmt: skip
        session = app.state.session
        client = TestClient(app, base_url="http://127.0.0.1:8765")
        headers = {"X-LineStyle-Token": token}
        warm = time.perf_counter()
        session.jobs.wait_idle(300)
        warm = time.perf_counter() - warm
        n = len(session.times)
        picks = [session.times[int(round(f * (n - 1)))] for f in (0.25, 0.6, 0.4, 0.75, 0.5)]
        rows, peers = [], []
        for i in range(args.repeats):
            t = picks[i % len(picks)]
            png, ink = edited_npr_png(seq, t, model.size, seed=i)
            rows.append(one_edit(client, headers, session, t, png))
            job = client.delete(f"/api/keyframes/{t:g}", headers=headers).json()["job"]["id"]
            session.jobs.get(job).wait(60)
            peers.append(peer(seq, model, ink, t, args.budget))
        session.close()

    def med(key, data):
        values = [r[key] for r in data if r.get(key) is not None]
        return statistics.median(values) if values else float("nan")

    print(f"# bench_studio: {Path(args.shot).name} ({n} frames), model {model_path} "
          f"(config {config}, {model.resolution}², z_dim {model.z_dim}), "
          f"{args.threads} ORT threads, {os.cpu_count()} cores, L-BFGS budget {args.budget:g} s, "
          f"{args.repeats} repeats, start-up (every frame drawn) {warm:.2f} s")  # fmt: skip
    print(f"load average at the end: {os.getloadavg()[0]:.1f} (wall times grow with it; CPU s is "
          "the process's CPU time over the same span — on an idle 2-core machine the wall time "
          "lies between CPU/2 and CPU)")  # fmt: skip
    print(f"{'step':<28}{'studio wall s':>14}{'CPU s':>8}{'peer wall s':>13}{'CPU s':>8}"
          f"{'peer/studio':>13}{'target':>8}{'ok':>5}")  # fmt: skip
    for key, label in (
        ("first_frames_s", "add → first frame PNG"),
        ("shot_z0_s", "add → whole shot (z0)"),
        ("refined_s", "add → whole shot refined"),
    ):
        cpu = key.replace("_s", "_cpu")
        s, p = med(key, rows), med(key, peers)
        sc, pc = med(cpu, rows), med(cpu, peers)
        ratio = p / s if s and p == p else float("nan")
        ok = "yes" if s <= TARGETS[key] else "NO"

        def text(v, fmt):
            return f"{v:{fmt}}" if v == v else "—"

        print(f"{label:<28}{s:>14.3f}{sc:>8.2f}{text(p, '.3f'):>13}{text(pc, '.2f'):>8}"
              f"{text(ratio, '.1f') + 'x' if ratio == ratio else '—':>13}{TARGETS[key]:>8.1f}"
              f"{ok:>5}")  # fmt: skip
    print(f"{'POST accepted (202)':<28}{med('accepted_s', rows):>14.3f}")
    print(f"{'job: first frame published':<28}{med('job_first_frame_s', rows):>14.3f}")
    print(f"{'L-BFGS seconds':<28}{med('embed_s', rows):>14.3f}")
    z0l, fl = med("z0_loss", rows), med("final_loss", rows)
    print(f"{'loss z0 → refined':<28}{z0l:>10.4f} → {fl:.4f} ({100 * (1 - fl / z0l):.0f} % lower)")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
