"""Benchmark: visibility buffers (GL vs embree) and the six-channel geometry maps per frame.

Cases: the teapot turntable (20k vertices, 40k faces, rigid), Cesium Man (2.3k vertices, skinned) and
a 20k-vertex deforming blob (every frame a new shape: curvature is re-estimated each frame). Frames
are read before timing (reading is the stage's cost); each timed call takes the next frame of the
shot, so rigid reuse and buffer updates are measured as they happen in a render.

Targets (DESIGN §7): maps 512² rigid <= 100 ms/frame, 20k deforming <= 160 ms; 256² <= 60 ms.

Run: ``.venv/bin/python bench/bench_maps.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_geometry import Table, _load, median_time, print_table  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHOTS = ROOT / "examples" / "shots"
SIZES = ((256, 256), (512, 512))
TARGETS = {
    ((256, 256), "rigid"): 60,
    ((512, 512), "rigid"): 100,
    ((256, 256), "deforming"): 60,
    ((512, 512), "deforming"): 160,
}


def blob_sequence(frames: int = 12):
    """A 20k-vertex sphere with travelling bumps, as a FrameSequence (one topology)."""
    from linestyle.testing.frames import FrameSequence, look_at, mesh_frame
    from linestyle.testing.shapes import uv_sphere

    shape = uv_sphere(1.0, 100, 200)
    polar, lon = shape.params["polar"], shape.params["lon"]
    # Framed like a character (the paper centres it): the blob covers about a third of the image.
    camera = look_at((3.9, 2.1, 5.3), aperture=(24.0, 24.0), clipping_range=(0.5, 20.0))
    out = []
    for t in range(frames):
        phase = 2 * np.pi * t / frames
        r = 1.0 + 0.12 * np.sin(3 * polar + phase) * np.cos(4 * lon - phase)
        out.append(mesh_frame(shape.vertices * r[:, None], shape.faces, camera, time=t))
    return FrameSequence(out, path="<blob>")


def cases():
    import linestyle as ls

    out = []
    for name, file, kind in (
        ("teapot", "teapot_turntable.usdc", "rigid"),
        ("cesium man", "cesiumman_walk_skel.usdc", "deforming"),
    ):
        path = SHOTS / file
        if path.exists():
            out.append((name, ls.open_stage(path), kind))
        else:
            print(f"(skipping {name}: {path} not found)")
    out.append(("blob 20k", blob_sequence(), "deforming"))
    return out


def _cycle(seq, count: int = 12):
    times = seq.time_codes[:: max(1, len(seq.time_codes) // count)][:count]
    for t in times:
        seq.frame(t)  # read before timing
    return itertools.cycle(times)


def bench_visibility(repeats: int) -> list[Table]:
    from linestyle.raster import Rasterizer

    table = Table(
        "visibility buffer per frame (ms, median wall / cpu)",
        [
            "mesh",
            "faces",
            "size",
            "gl ids",
            "gl buffer",
            "embree ids",
            "embree buffer",
            "embree/gl",
            "agree",
        ],
    )
    for name, seq, _ in cases():
        frame0 = seq.frame(seq.time_codes[0])
        for size in SIZES:
            row = [name, len(frame0.faces), f"{size[0]}²"]
            buffers = {}
            cells = {}
            for backend in ("gl", "embree"):
                try:
                    r = Rasterizer(size, backend)
                except Exception as exc:  # no GL here
                    print(f"({backend} unavailable: {exc})")
                    cells[backend] = (float("nan"), float("nan"))
                    continue
                times = _cycle(seq)
                ids, _ = median_time(
                    lambda r=r, s=seq, ts=times: r.face_ids(s.frame(next(ts))), repeats
                )
                times = _cycle(seq)
                full, _ = median_time(
                    lambda r=r, s=seq, ts=times: r.render(s.frame(next(ts))), repeats
                )
                buffers[backend] = r.render(frame0)
                cells[backend] = (ids.wall * 1e3, full.wall * 1e3, full.cpu * 1e3)
                r.close()
            gl, em = cells.get("gl"), cells.get("embree")
            row += [gl[0], f"{gl[1]:.1f} / {gl[2]:.1f}" if len(gl) > 2 else "-"]
            row += [em[0], f"{em[1]:.1f} / {em[2]:.1f}" if len(em) > 2 else "-"]
            row.append(em[0] / gl[0] if gl[0] == gl[0] else float("nan"))
            if len(buffers) == 2:
                a, b = buffers["gl"], buffers["embree"]
                covered = a.mask | b.mask
                row.append(f"{100 * (a.face_id == b.face_id)[covered].mean():.3f} %")
            else:
                row.append("-")
            table.rows.append(row)
    table.notes.append("ids: the backend's face ids only; buffer: + exact barycentrics and depth")
    table.notes.append("agree: GL and embree face ids on covered pixels (acceptance >= 99.9 %)")
    return [table]


def _median_over(fn, items) -> float:
    """Median CPU-independent wall time (ms) of ``fn(item)`` over ``items``."""
    import time

    times = []
    for item in items:
        start = time.perf_counter()
        fn(item)
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def bench_maps(repeats: int) -> list[Table]:
    from linestyle import curvature, view
    from linestyle.maps import MapMaker, _assemble, _raw_channels

    table = Table(
        "geometry maps per frame (ms, median; curvature and per-view quantities included)",
        [
            "mesh",
            "kind",
            "size",
            "cover",
            "backend",
            "maps wall",
            "maps cpu",
            "target",
            "wall/target",
            "raster",
            "curvature",
            "view",
            "channels",
            "normalise",
        ],
    )
    for name, seq, kind in cases():
        for size in SIZES:
            with MapMaker(seq, size) as maker:
                norm = maker.normalisation  # measured once per sequence, not per frame
                times = _cycle(seq)
                total, _ = median_time(lambda m=maker, ts=times: m.maps(next(ts)), repeats)
                # Breakdown on the same frames, stage by stage.
                times = _cycle(seq)
                frames = [seq.frame(next(times)) for _ in range(repeats)]
                raster = maker.rasterizer
                ras = _median_over(raster.render, frames)
                cur = _median_over(lambda f, c=seq.cache: curvature.of_frame(f, c), frames)
                curvs = [curvature.of_frame(f, seq.cache) for f in frames]
                vqt = _median_over(lambda fc: view.quantities(*fc), list(zip(frames, curvs)))
                vqs = [view.quantities(f, c) for f, c in zip(frames, curvs)]
                vbufs = [raster.render(f) for f in frames]
                inputs = list(zip(frames, vbufs, curvs, vqs))
                chan = _median_over(
                    lambda x, c=seq.cache: _raw_channels(x[0], x[1], c, *x[2:]), inputs
                )
                raws = [_raw_channels(f, v, seq.cache, c, q) for f, v, c, q in inputs]
                asm = _median_over(
                    lambda x, n=norm: _assemble(x[0], x[1], n), list(zip(vbufs, raws))
                )
                target = TARGETS[(size, kind)]
                table.rows.append(
                    [
                        name,
                        kind,
                        f"{size[0]}²",
                        f"{100 * vbufs[0].coverage:.0f} %",
                        raster.backend,
                        total.wall * 1e3,
                        total.cpu * 1e3,
                        target,
                        total.wall * 1e3 / target,
                        ras,
                        cur,
                        vqt,
                        chan,
                        asm,
                    ]
                )
    table.notes.append("wall/target < 1 meets the target; raster = face ids + barycentrics + depth")
    table.notes.append(
        "curvature of a rigid frame is the cached rest pose, transformed; channels ="
        " interpolation + per-pixel N·V; normalise = scales, clip, image"
    )
    table.notes.append("maps cpu counts this process only (wall on a loaded machine counts others)")
    return [table]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="timed calls per measurement")
    args = parser.parse_args(argv)
    print(f"load average {_load()}")
    for bench in (bench_visibility, bench_maps):
        for table in bench(args.repeats):
            print_table(table)


if __name__ == "__main__":
    main()
