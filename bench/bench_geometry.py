"""Benchmark: per-frame geometry (curvature + derivatives, per-view quantities) against libigl.

Prints tables of medians over repeats. Targets (DESIGN §7): curvature + derivatives on 20k vertices
<= 100 ms and >= 3x faster than ``igl.principal_curvature`` with no worse k1/k2 accuracy on the regular
torus; per-view quantities <= 15 ms.

Run: ``.venv/bin/python bench/bench_geometry.py [--repeats N]`` (``make bench`` runs every bench/*.py).

The file is a set of functions returning :class:`Table` s plus a printer, so other benchmarks
(rasterisation, geometry maps) can be added as more ``bench_*`` functions in :data:`BENCHES`.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHOTS = ROOT / "examples" / "shots"


# --------------------------------------------------------------------------------------------------
# Harness
# --------------------------------------------------------------------------------------------------


@dataclass
class Table:
    """A titled table: ``rows`` are lists of cells (str, int or float) under ``headers``."""

    title: str
    headers: list[str]
    rows: list[list] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


@dataclass
class Timing:
    """Medians over repeats of wall time and of this process's CPU time, in seconds."""

    wall: float
    cpu: float


def median_time(fn: Callable[[], object], repeats: int, warmup: int = 1) -> tuple[Timing, object]:
    """Median wall and CPU time of ``fn()`` over ``repeats`` calls, and the last result.

    CPU time (``time.process_time``) is reported next to wall time because the benchmark machine
    is shared: on a loaded machine wall time mostly measures the other jobs.
    """
    result = None
    for _ in range(warmup):
        result = fn()
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return Timing(statistics.median(wall), statistics.median(cpu)), result


def _cell(value) -> str:
    if isinstance(value, float):
        if value == 0 or 0.01 <= abs(value) < 1e5:
            return f"{value:.2f}" if abs(value) < 100 else f"{value:.1f}"
        return f"{value:.2e}"
    return str(value)


def print_table(table: Table) -> None:
    """Print a table in aligned Markdown-like columns."""
    cells = [[_cell(c) for c in row] for row in table.rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(table.headers)]
    print(f"\n## {table.title}")
    print("| " + " | ".join(h.ljust(w) for h, w in zip(table.headers, widths)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for row in cells:
        print("| " + " | ".join(c.rjust(w) for c, w in zip(row, widths)) + " |")
    for note in table.notes:
        print(f"  {note}")


# --------------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------------


@dataclass
class Case:
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    eye: np.ndarray
    frame: object = None  # a stage Frame where the case comes from a shot
    cache: dict | None = None


def cases() -> list[Case]:
    """The 20k-vertex analytic torus and the bundled teapot and Cesium Man shots."""
    from linestyle.testing import shapes

    torus = shapes.torus(1.0, 0.3, 200, 100)
    out = [Case("torus 200x100", torus.vertices, torus.faces, np.array([2.5, 1.5, 2.0]))]
    import linestyle as ls

    for name, file in (
        ("teapot", "teapot_turntable.usdc"),
        ("cesium man", "cesiumman_walk_baked.usdc"),
    ):
        path = SHOTS / file
        if not path.exists():
            print(f"(skipping {name}: {path} not found)")
            continue
        seq = ls.open_stage(path)
        frame = seq.frame(seq.time_codes[len(seq.time_codes) // 3])
        out.append(Case(name, frame.vertices, frame.faces, frame.camera.position, frame, seq.cache))
    return out


def torus_errors(k1: np.ndarray, k2: np.ndarray, theta: np.ndarray) -> tuple[float, float]:
    """Median |Δk1|/|k1| and |Δk2|/max|k2| on the R = 1, r = 0.3 torus."""
    from linestyle.testing import shapes

    ref = shapes.torus_curvature(theta, np.zeros_like(theta), 1.0, 0.3)
    e1 = float(np.median(np.abs(k1 - ref["k1"]) / np.abs(ref["k1"])))
    e2 = float(np.median(np.abs(k2 - ref["k2"])) / np.abs(ref["k2"]).max())
    return e1, e2


def igl_curvature(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """libigl's quadric-fit principal curvatures, ordered like ours (k1 = larger magnitude)."""
    import igl

    _, _, pv1, pv2, _ = igl.principal_curvature(vertices, faces)
    swap = np.abs(pv2) > np.abs(pv1)
    return np.where(swap, pv2, pv1), np.where(swap, pv1, pv2)


# --------------------------------------------------------------------------------------------------
# Benchmarks
# --------------------------------------------------------------------------------------------------


def bench_curvature(repeats: int) -> list[Table]:
    """Curvature + derivatives (ours) vs igl.principal_curvature (no derivatives)."""
    from linestyle import curvature
    from linestyle.testing import shapes

    speed = Table(
        "curvature + derivatives (ms, median; wall / cpu)",
        [
            "mesh",
            "vertices",
            "ours",
            "igl",
            "igl / ours",
            "ours cpu",
            "igl cpu",
            "cpu ratio",
            "rigid reuse",
        ],
    )
    for case in cases():
        ours, _ = median_time(lambda c=case: curvature.estimate(c.vertices, c.faces), repeats)
        peer, _ = median_time(
            lambda c=case: igl_curvature(c.vertices, c.faces), max(3, repeats // 3)
        )
        reuse = "-"
        if case.frame is not None and case.frame.rigid is not None:
            curvature.of_frame(case.frame, case.cache)  # fill the cache with the rest pose
            t_reuse, _ = median_time(lambda c=case: curvature.of_frame(c.frame, c.cache), repeats)
            reuse = t_reuse.wall * 1e3
        speed.rows.append(
            [
                case.name,
                len(case.vertices),
                ours.wall * 1e3,
                peer.wall * 1e3,
                peer.wall / ours.wall,
                ours.cpu * 1e3,
                peer.cpu * 1e3,
                peer.cpu / ours.cpu,
                reuse,
            ]
        )
    speed.notes.append(
        "target: torus/teapot (20k) <= 100 ms and igl/ours >= 3; 'rigid reuse' = of_frame on a "
        "turntable frame with the rest pose cached (transform only)"
    )
    speed.notes.append(f"machine load average at the end: {_load()}")

    pct = lambda x: f"{100 * x:.3f} %"  # noqa: E731
    accuracy = Table(
        "accuracy on the R=1, r=0.3 torus (medians, 200x100 grid)",
        [
            "mesh",
            "method",
            "|dk1|/|k1|",
            "|dk2|/max|k2|",
            "|dc|/|c| (|c|>=.25max)",
            "|a,b,d|/max|c|",
        ],
    )
    for label, jitter in (("regular", 0.0), ("jittered 10%", 0.1)):
        s = shapes.torus(1.0, 0.3, 200, 100, jitter=jitter, seed=3)
        theta = s.params["theta"]
        ref = shapes.torus_curvature(theta, s.params["phi"], 1.0, 0.3)
        big = np.abs(ref["c"]) >= 0.25 * np.abs(ref["c"]).max()
        for method, smooth in (("ours", 0), ("ours smooth=2", 2)):
            est = curvature.estimate(s.vertices, s.faces, smooth=smooth)
            sign = np.sign(np.sum(est.d1 * ref["d1"], axis=1))
            c_err = np.median(
                np.abs(est.dcurv[big, 2] * sign[big] - ref["c"][big]) / np.abs(ref["c"][big])
            )
            abd = np.median(np.abs(est.dcurv[:, [0, 1, 3]]), axis=0).max() / np.abs(ref["c"]).max()
            e1, e2 = torus_errors(est.k1, est.k2, theta)
            accuracy.rows.append([label, method, pct(e1), pct(e2), pct(c_err), pct(abd)])
        e1, e2 = torus_errors(*igl_curvature(s.vertices, s.faces), theta)
        accuracy.rows.append([label, "igl", pct(e1), pct(e2), "-", "-"])
    accuracy.notes.append(
        "target: ours no worse than igl on the regular grid; tests require <= 2 %, 2 %, 10 %, 30 %"
    )
    return [speed, accuracy]


def bench_view(repeats: int) -> list[Table]:
    """Per-view quantities (ndotv, kr, dwkr, q1, t1, Dt1q1) for one camera."""
    from linestyle import curvature, view

    table = Table(
        "per-view quantities (ms, median)", ["mesh", "vertices", "quantities_from", "cpu"]
    )
    for case in cases():
        est = curvature.estimate(case.vertices, case.faces)
        vv = view.view_vectors_from_eye(case.vertices, case.eye)
        t, _ = median_time(
            lambda c=case, e=est, v=vv: view.quantities_from(c.vertices, e, v), repeats
        )
        table.rows.append([case.name, len(case.vertices), t.wall * 1e3, t.cpu * 1e3])
    table.notes.append("target: <= 15 ms at 20k vertices")
    return [table]


def _load() -> str:
    try:
        import os

        return " ".join(f"{x:.1f}" for x in os.getloadavg())
    except (OSError, AttributeError):
        return "unknown"


BENCHES: list[Callable[[int], list[Table]]] = [bench_curvature, bench_view]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="timed calls per measurement")
    args = parser.parse_args(argv)
    for bench in BENCHES:
        for table in bench(args.repeats):
            print_table(table)


if __name__ == "__main__":
    main()
