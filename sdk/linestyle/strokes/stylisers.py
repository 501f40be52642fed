"""Procedural lines and stylisers that make the shipped *synthetic* default style set.

Freeman et al. had an artist draw 123 lines in three styles (generic, jaggy, brushy). We have no
artist-drawn set we may ship, so the default set is a **synthetic stand-in**: generic lines built
from random turtle programs, and two deterministic procedural stylisers that redraw each one. Anyone
with a tablet can replace it: ``linestyle strokes sheet`` prints the generic lines as a trace sheet,
``linestyle strokes import`` reads the traced sheet back as a new style.

Generic lines (:func:`generic_lines`)
    A turtle walks a program of straight runs (``line``), circular arcs (``arc``) and sharp turns
    (``turn``). The 16 families cover the paper's variety: straight runs, gentle bows, arcs up to
    300°, S-curves and waves, one to three sharp corners (L, V, Z, zigzag), U-turns and brackets,
    hairpins, loops that cross themselves, closed circles, spirals, hooks and corner-plus-curve
    mixes; curved families are squashed into elliptic shapes half of the time. Each line is scaled
    to an arc length of 60–160 px and given a random orientation. Thickness is a steady 2 px pen with slightly thinner
    ends.

Jaggy (:func:`jaggy`)
    The line is redrawn as a zigzag: ten half-jags per line, at evenly spaced arc lengths (±8 %),
    alternating sides of the generic line, each pushed out along the normal by 2.8–3.6 px, the first
    one to the outside of the line's bend. The fixed count and the bend-relative phase put the jags
    of similar lines in register — at any size, mirrored or reversed — which the paper notes is
    what lets an average keep a feature (§3, Fig. 7); random phases would cancel. Sharp corners of
    the generic line are kept as vertices. Thin constant pen (1.2 px).

Brushy (:func:`brushy`)
    A soft round brush: the path is smoothed (Gaussian, σ = 2.5 px of arc length, ends pinned), and
    the width follows a pressure profile — a quick swell at the start, a long taper at the end
    (brush lifting off), thinner where the line bends (the brush turns on its tip) and a slow
    ±12 % wobble. Peak width 5–8 px.

Every random choice draws from ``numpy.random.default_rng([seed, line_index, stage])``, so the set
is reproducible bit for bit (:func:`make_default_style_set` with the default seed rebuilds the
shipped file).
"""

from __future__ import annotations

import numpy as np

from .bspline import Stroke

__all__ = [
    "DEFAULT_SEED",
    "N_DEFAULT_LINES",
    "brushy",
    "generic_lines",
    "jaggy",
    "make_default_style_set",
]

DEFAULT_SEED = 2003
N_DEFAULT_LINES = 188
JAGGY_STEPS = 10
_STEP = 0.5  # turtle step in units of the unscaled program (≈ 0.5 % of a line)


def _turtle(program: list[tuple], step: float = _STEP) -> tuple[np.ndarray, np.ndarray]:
    """Walk a program; return dense points (n, 2) and a mask of the sharp-corner vertices."""
    heading = 0.0
    pos = np.zeros(2)
    pts = [pos.copy()]
    corner = [False]
    for cmd in program:
        if cmd[0] == "turn":
            heading += np.radians(cmd[1])
            corner[-1] = True
            continue
        length = cmd[1]
        sweep = np.radians(cmd[2]) if cmd[0] == "arc" else 0.0
        n = max(int(np.ceil(length / step)), 1)
        ds = length / n
        for _ in range(n):
            heading += sweep / n / 2
            pos = pos + ds * np.array([np.cos(heading), np.sin(heading)])
            heading += sweep / n / 2
            pts.append(pos.copy())
            corner.append(False)
    return np.array(pts), np.array(corner)


def _program(kind: str, rng: np.random.Generator) -> list[tuple]:
    """A random turtle program of one family of lines (unscaled; lengths in arbitrary units)."""
    u = rng.uniform
    sign = rng.choice([-1.0, 1.0])
    if kind == "straight":
        return [("line", 100.0)]
    if kind == "bow":
        return [("arc", 100.0, sign * u(15, 45))]
    if kind == "arc":
        return [("arc", 100.0, sign * u(60, 300))]
    if kind == "s_curve":
        a = u(60, 160)
        return [("arc", 50.0, sign * a), ("arc", 50.0 * u(0.7, 1.3), -sign * a * u(0.7, 1.3))]
    if kind == "wave":
        n = int(rng.integers(2, 4))
        a = u(60, 120)
        prog = [("arc", 25.0, sign * a / 2)]
        for i in range(n):
            prog.append(("arc", 50.0, (-1) ** (i + 1) * sign * a))
        prog.append(("arc", 25.0, (-1) ** n * sign * a / 2))
        return prog
    if kind == "corner":
        return [("line", u(30, 70)), ("turn", sign * u(40, 150)), ("line", u(30, 70))]
    if kind == "zigzag":
        n = int(rng.integers(2, 4))
        prog = [("line", u(20, 40))]
        for i in range(n):
            prog += [("turn", (-1) ** i * sign * u(60, 140)), ("line", u(20, 40))]
        return prog
    if kind == "u_turn":
        return [
            ("line", u(30, 60)),
            ("turn", sign * 90),
            ("line", u(10, 25)),
            ("turn", sign * 90),
            ("line", u(30, 60)),
        ]
    if kind == "bracket":
        # Two corners turning the same way, any proportions: brackets, trapezoids, table legs.
        return [
            ("line", u(10, 50)),
            ("turn", sign * u(60, 120)),
            ("line", u(30, 100)),
            ("turn", sign * u(60, 120)),
            ("line", u(10, 50)),
        ]
    if kind == "closed":
        return [("arc", 100.0, sign * u(330, 365))]
    if kind == "hairpin":
        return [("line", u(30, 60)), ("arc", u(15, 30), sign * 180), ("line", u(30, 60))]
    if kind == "loop":
        return [("line", u(20, 40)), ("arc", u(45, 70), sign * u(330, 400)), ("line", u(20, 40))]
    if kind == "spiral":
        turns = u(1.0, 1.6)
        n = 6
        return [("arc", 40.0 * 0.75**i, sign * 360 * turns / n) for i in range(n)]
    if kind == "hook":
        return [("line", u(50, 80)), ("arc", u(20, 35), sign * u(150, 240))]
    if kind == "corner_curve":
        return [
            ("arc", u(40, 60), sign * u(40, 120)),
            ("turn", -sign * u(50, 130)),
            ("line", u(30, 50)),
        ]
    if kind == "curve_corner_curve":
        return [
            ("arc", u(30, 50), sign * u(30, 90)),
            ("turn", sign * u(60, 120)),
            ("arc", u(30, 50), -sign * u(30, 90)),
        ]
    raise ValueError(kind)


_FAMILIES = (
    "straight",
    "bow",
    "arc",
    "s_curve",
    "wave",
    "corner",
    "zigzag",
    "u_turn",
    "hairpin",
    "loop",
    "spiral",
    "hook",
    "corner_curve",
    "curve_corner_curve",
    "bracket",
    "closed",
)
# Families that are also drawn squashed (elliptic arcs, flattened waves) half of the time.
_SQUASHABLE = ("bow", "arc", "s_curve", "wave", "closed", "hook")


def _arclength(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _decimate(points: np.ndarray, corner: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """About ``n`` points evenly spaced in arc length, keeping the ends and every sharp corner."""
    s = _arclength(points)
    grid = np.linspace(0.0, s[-1], n)
    keep = np.unique(
        np.concatenate(
            [np.searchsorted(s, grid).clip(0, len(s) - 1), np.flatnonzero(corner), [0, len(s) - 1]]
        )
    )
    return points[keep], corner[keep]


def _systematic_programs() -> list[tuple[str, list[tuple], float, float, float]]:
    """The common primitives on a grid: (family, program, squash, chord angle, length px).

    Arcs (the commonest contour lines) by sweep × aspect × orientation, and corners by angle ×
    orientation, so that every drawing has some near neighbours; the amplification's 90° turns and
    mirror complete the orientations.
    """
    grid = []
    lengths = (70.0, 100.0, 130.0)
    n = 0
    for sweep in (30, 60, 90, 120, 150, 180, 210, 240, 270, 300):
        for squash in (1.0, 0.55):
            for orient in (0.0, 45.0):
                grid.append(("arc", [("arc", 100.0, sweep)], squash, orient, lengths[n % 3]))
                n += 1
    for angle in (30, 60, 90, 120, 150):
        for ratio in (1.0, 0.5):
            for orient in (0.0, 45.0):
                prog = [("line", 50.0), ("turn", 180 - angle), ("line", 50.0 * ratio)]
                grid.append(("corner", prog, 1.0, orient, lengths[n % 3]))
                n += 1
    return grid


N_SYSTEMATIC = 60


def generic_lines(n_lines: int = N_DEFAULT_LINES, seed: int = DEFAULT_SEED) -> list[Stroke]:
    """``n_lines`` varied generic lines, centred on the origin, arc length 60–160 px.

    The first :data:`N_SYSTEMATIC` are the grid of :func:`_systematic_programs`; the rest cycle
    through the random families.
    """
    lines = []
    grid = _systematic_programs()
    for i in range(n_lines):
        rng = np.random.default_rng([seed, i, 0])
        if i < len(grid):
            kind, program, squash, orient, length = grid[i]
            dense, corner = _turtle(program)
            dense = dense * [1.0, squash]
            # Turn the chord (first to last point) to the grid orientation.
            chord = dense[-1] - dense[0]
            angle = np.radians(orient) - np.arctan2(chord[1], chord[0])
        else:
            kind = _FAMILIES[(i - len(grid)) % len(_FAMILIES)]
            dense, corner = _turtle(_program(kind, rng))
            if kind in _SQUASHABLE and rng.random() < 0.5:
                dense = dense * [1.0, rng.uniform(0.3, 0.8)]
            length = rng.uniform(60.0, 160.0)
            angle = rng.uniform(0.0, 2 * np.pi)
        dense = dense * (length / _arclength(dense)[-1])
        rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        dense = (dense - dense.mean(axis=0)) @ rot.T
        pts, _ = _decimate(dense, corner, 64)
        s = _arclength(pts) / max(_arclength(pts)[-1], 1e-9)
        thickness = 2.0 - 0.6 * (np.clip(1 - s / 0.08, 0, 1) + np.clip(1 - (1 - s) / 0.08, 0, 1))
        lines.append(Stroke(np.round(pts, 2), np.round(thickness, 3), id=f"L{i:03d}", family=kind))
    return lines


def _dense(stroke: Stroke, step: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Resample a polyline at ``step`` px keeping its vertices; returns points, s, corner mask."""
    pts = stroke.points
    s = _arclength(pts)
    grid = np.union1d(np.arange(0.0, s[-1], step), s)
    dense = np.column_stack([np.interp(grid, s, pts[:, 0]), np.interp(grid, s, pts[:, 1])])
    # Sharp corners of the source polyline: vertices where the direction turns by > 25°.
    d = np.diff(pts, axis=0)
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    ang = np.abs(np.degrees(np.arctan2(cross, (d[:-1] * d[1:]).sum(1))))
    corner_s = s[1:-1][ang > 25.0]
    corner = np.isin(grid, corner_s)
    return dense, grid, corner


def _normals(points: np.ndarray, smooth: float, s: np.ndarray) -> np.ndarray:
    """Unit normals of a gently smoothed copy of the polyline (so corners get a mean normal)."""
    sm = _smooth(points, s, smooth)
    tangent = np.gradient(sm, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    return np.column_stack([-tangent[:, 1], tangent[:, 0]])


def _smooth(points: np.ndarray, s: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing in arc length with the end points pinned (dense, ≈ even spacing)."""
    if sigma <= 0:
        return points.copy()
    step = max(s[-1] / max(len(s) - 1, 1), 1e-9)
    radius = int(np.ceil(3 * sigma / step))
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) * step / sigma) ** 2)
    k /= k.sum()
    # Reflect through the end points (odd extension) so the ends stay put.
    pad = min(radius, len(points) - 1)
    head = 2 * points[0] - points[1 : pad + 1][::-1]
    tail = 2 * points[-1] - points[-pad - 1 : -1][::-1]
    ext = np.vstack([head, points, tail])
    if pad < radius:
        ext = np.vstack(
            [np.repeat(ext[:1], radius - pad, 0), ext, np.repeat(ext[-1:], radius - pad, 0)]
        )
    out = np.column_stack([np.convolve(ext[:, c], k, mode="valid") for c in range(2)])
    out[0], out[-1] = points[0], points[-1]
    return out


def _bend_sign(points: np.ndarray) -> float:
    """Sign of the line's total signed turning (+1 for a straight line)."""
    d = np.diff(points, axis=0)
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    total = np.degrees(np.arctan2(cross, (d[:-1] * d[1:]).sum(axis=1))).sum()
    return 1.0 if abs(total) < 5.0 or total > 0 else -1.0


def jaggy(stroke: Stroke, index: int, seed: int = DEFAULT_SEED) -> Stroke:
    """Redraw a line as a zigzag of short straight strokes (see module docstring)."""
    rng = np.random.default_rng([seed, index, 1])
    dense, s, corner = _dense(stroke)
    length = s[-1]
    # A fixed number of half-jags per line, evenly spaced (±8 %), first one to the outside of the
    # bend: similar lines then have their jags in register, at any size, mirrored or reversed.
    steps = rng.uniform(0.92, 1.08, JAGGY_STEPS)
    jag_s = np.concatenate([[0.0], np.cumsum(steps) / steps.sum() * length])
    side = np.where(np.arange(len(jag_s)) % 2 == 1, 1.0, -1.0) * -_bend_sign(stroke.points)
    offset = side * rng.uniform(2.8, 3.6, len(jag_s))
    offset[0] = offset[-1] = 0.0
    # Sharp corners of the generic line stay where they are, as extra vertices.
    corner_s = np.setdiff1d(s[corner], jag_s)
    vertex_s = np.concatenate([jag_s, corner_s])
    offset = np.concatenate([offset, np.zeros(len(corner_s))])
    order = np.argsort(vertex_s, kind="stable")
    vertex_s, offset = vertex_s[order], offset[order]
    normals = _normals(dense, 3.0, s)
    base = np.column_stack([np.interp(vertex_s, s, dense[:, c]) for c in range(2)])
    nrm = np.column_stack([np.interp(vertex_s, s, normals[:, c]) for c in range(2)])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    pts = base + offset[:, None] * nrm
    thickness = np.full(len(pts), 1.2)
    return Stroke(np.round(pts, 2), thickness, id=stroke.id, family=stroke.family)


def brushy(stroke: Stroke, index: int, seed: int = DEFAULT_SEED) -> Stroke:
    """Redraw a line with a soft round brush (see module docstring)."""
    rng = np.random.default_rng([seed, index, 2])
    dense, s, _ = _dense(stroke)
    path = _smooth(dense, s, 2.5)
    u = s / max(s[-1], 1e-9)
    # Bend: turning per unit length of the smoothed path, normalised to [0, 1].
    d = np.gradient(path, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    bend = np.abs(np.gradient(heading)) / np.maximum(np.gradient(s), 1e-9)
    bend = np.clip(_smooth(np.column_stack([bend, bend]), s, 3.0)[:, 0] / 0.15, 0.0, 1.0)
    width = rng.uniform(5.0, 8.0)
    rise = np.clip(u / 0.12, 0.0, 1.0) ** 0.6
    fall = np.clip((1.0 - u) / 0.35, 0.0, 1.0) ** 0.8
    phase = rng.uniform(0, 2 * np.pi)
    wobble = 1.0 + 0.12 * np.sin(2 * np.pi * rng.uniform(1.0, 2.5) * u + phase)
    thick = np.maximum(width * rise * fall * (1.0 - 0.5 * bend) * wobble, 0.6)
    idx = np.unique(np.linspace(0, len(path) - 1, 64).round().astype(int))
    return Stroke(
        np.round(path[idx], 2), np.round(thick[idx], 3), id=stroke.id, family=stroke.family
    )


def make_default_style_set(n_lines: int = N_DEFAULT_LINES, seed: int = DEFAULT_SEED):
    """Build the default :class:`~linestyle.strokes.styleset.StyleSet` (generic, jaggy, brushy)."""
    from .styleset import StyleSet

    generic = generic_lines(n_lines, seed)
    styles = {
        "generic": generic,
        "jaggy": [jaggy(line, i, seed) for i, line in enumerate(generic)],
        "brushy": [brushy(line, i, seed) for i, line in enumerate(generic)],
    }
    return StyleSet.from_strokes(
        styles,
        name="default",
        description=(
            "SYNTHETIC stand-in for an artist-drawn training set: procedural generic lines and "
            "procedurally stylised jaggy and brushy versions (linestyle.strokes.stylisers, "
            f"seed {seed}). Replace or extend it with lines drawn by an artist "
            "(linestyle strokes sheet / import)."
        ),
    )
