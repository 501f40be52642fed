"""Delivery frames at any size and aspect from a model trained at one square resolution.

The learned model works at its bundle's resolution ``R`` (256²). A delivery frame of ``W × H`` is made
in three steps:

1. **Working resolution** (:func:`working_size`): the delivery frame at the pixel density the model
   was trained at. Training frames film-fit the shot camera's aperture into the model's square, so
   the larger authored aperture spans ``R`` pixels; the working frame is the delivery window (the
   aperture film-fitted to ``W × H``) at that density — a 36×24 camera delivered at 384×256 works
   at 256×171; one up to 1/:data:`DENSITY_SLACK` of a tile is shrunk into one tile (1920×1080 from
   a 36×24 camera: 303×171 → 256×144, 0.84 of the density, one generator call instead of two). The maps are made at that size through the shot camera
   (USD's film fit) with the shot-wide normalisation (DESIGN §4).
2. **Tiles** (:func:`tile_origins`, :func:`generate_tiled`): the working maps are padded with
   background to at least ``R`` a side and the model runs on ``R × R`` tiles that overlap by at
   least :data:`OVERLAP` px, cross-faded with linear ramps over the overlap (measured on Spot at
   1080p: 57 px overlaps, mean |A − B| 0.09 on ink of 0.57, < 1 % of the ink pixels decided
   differently by the two tiles).
3. **Delivery** (:func:`deliver`): the working drawing is vectorised (the model selects the lines)
   and its strokes are scaled to ``W × H``, each point snapped to the nearest line computed from the
   mesh *at delivery resolution* (:func:`linestyle.npr.extract`: contours, suggestive contours,
   ridges, valleys, apparent ridges, creases — the geometry places them) within
   :data:`SNAP_RADIUS` working pixels, then drawn anti-aliased by the stroke renderer
   (:func:`linestyle.strokes.render.rasterise`) with the pen width the model drew in its own pixels.
   No upscaled blur.

Keyframe drawings go through the same transform as the training frames: conformed to the model's
square with the camera's fit rule (what ``linestyle embed`` does), so they are embedded at the same
density as the frames are generated.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "MAX_SIZE",
    "OVERLAP",
    "SNAP_RADIUS",
    "check_size",
    "deliver",
    "pad_to_tiles",
    "generate_tiled",
    "snap_points",
    "tile_origins",
    "working_size",
]

MAX_SIZE = 4096  # px on a side
DENSITY_SLACK = 0.8  # a working frame up to 1/0.8 of a tile is shrunk into one tile
OVERLAP = 48  # px of the working frame (at least) shared by neighbouring tiles
SNAP_RADIUS = 2.0  # working px: how far a stroke point may move onto a mesh line
SNAP_FAMILIES = ("contours", "suggestive", "ridges", "valleys", "apparent", "creases")


def check_size(size: tuple[int, int], where: str = "") -> tuple[int, int]:
    from .errors import ConfigError

    width, height = (int(v) for v in size)
    if not (16 <= width <= MAX_SIZE and 16 <= height <= MAX_SIZE):
        raise ConfigError(
            f"{where}size {width}x{height} is outside 16..{MAX_SIZE} pixels a side; pick a size in "
            "that range (e.g. --size 1920x1080)"
        )
    return width, height


def working_size(
    size: tuple[int, int], model_size: tuple[int, int], camera=None
) -> tuple[int, int]:
    """The delivery frame at the pixel density the model was trained at.

    Training frames are the shot camera's aperture film-fitted into the model's square, so the
    larger authored aperture spans ``R`` pixels: ``ρ = R / max(aperture)`` pixels per aperture unit.
    The delivery frame's window (the aperture film-fitted to ``size``'s aspect) at that density is
    the working frame: a 36×24 camera delivered at 384×256 works at 256×171, one delivered at
    256×256 at exactly the model's frame; a frame up to ``1 / DENSITY_SLACK`` of a tile is shrunk
    into one tile (1920×1080: 303×171 → 256×144). Without a camera: the short side at ``R``.
    """
    width, height = (int(v) for v in size)
    res = int(min(model_size))
    if camera is None:
        scale = res / min(width, height)
        return max(16, int(round(width * scale))), max(16, int(round(height * scale)))
    hap, vap = float(camera.horizontal_aperture), float(camera.vertical_aperture)
    aspect = width / height
    if hap / vap > aspect:  # CameraUtil fit: the smaller side grows
        win_h, win_v = hap, hap / aspect
    else:
        win_h, win_v = vap * aspect, vap
    density = res / max(hap, vap)
    w, h = win_h * density, win_v * density
    # Within DENSITY_SLACK of one tile, the frame is drawn a little less dense in one tile rather
    # than in two (half the generator's cost; training subjects vary in size by far more).
    over = max(w, h) / res
    if 1.0 < over <= 1.0 / DENSITY_SLACK:
        w, h = w / over, h / over
    return max(16, int(round(w))), max(16, int(round(h)))


def pad_to_tiles(maps: np.ndarray, tile: int) -> np.ndarray:
    """Working maps (C, h, w) padded with background (zeros) to at least ``tile`` a side."""
    c, h, w = maps.shape
    if h >= tile and w >= tile:
        return maps
    out = np.zeros((c, max(h, tile), max(w, tile)), maps.dtype)
    out[:, :h, :w] = maps
    return out


def tile_origins(work: tuple[int, int], tile: int, overlap: int = OVERLAP) -> list[tuple[int, int]]:
    """Top-left corners (x, y) of ``tile²`` tiles covering ``work`` with at least ``overlap`` px
    shared by neighbours (evenly spread, the last tile flush with the far edge)."""

    def axis(n: int) -> list[int]:
        if n <= tile:
            return [0]
        count = math.ceil((n - overlap) / (tile - overlap))
        return [int(round(i * (n - tile) / (count - 1))) for i in range(count)]

    return [(x, y) for y in axis(work[1]) for x in axis(work[0])]


def _ramp(n: int, lo_overlap: int, hi_overlap: int) -> np.ndarray:
    w = np.ones(n, np.float32)
    if lo_overlap > 0:
        w[:lo_overlap] = (np.arange(lo_overlap) + 0.5) / lo_overlap
    if hi_overlap > 0:
        w[n - hi_overlap :] = np.minimum(
            w[n - hi_overlap :], (np.arange(hi_overlap)[::-1] + 0.5) / hi_overlap
        )
    return w


def tile_weights(origins, work: tuple[int, int], tile: int) -> list[np.ndarray]:
    """Cross-fade weights (tile, tile) of each tile; they sum to 1 over the working frame."""
    width, height = work
    xs = sorted({x for x, _ in origins})
    ys = sorted({y for _, y in origins})

    def overlaps(values, start):
        i = values.index(start)
        lo = values[i - 1] + tile - start if i > 0 else 0
        hi = start + tile - values[i + 1] if i + 1 < len(values) else 0
        return max(lo, 0), max(hi, 0)

    raw = []
    for x, y in origins:
        wx = _ramp(tile, *overlaps(xs, x))
        wy = _ramp(tile, *overlaps(ys, y))
        raw.append(wy[:, None] * wx[None, :])
    total = np.zeros((height, width), np.float32)
    for (x, y), w in zip(origins, raw, strict=True):
        total[y : y + tile, x : x + tile] += w
    return [w / total[y : y + tile, x : x + tile] for (x, y), w in zip(origins, raw, strict=True)]


def crop_tiles(maps: np.ndarray, origins, tile: int) -> np.ndarray:
    """(T, C, tile, tile) crops of (C, h, w) maps."""
    return np.stack([maps[:, y : y + tile, x : x + tile] for x, y in origins])


def blend_tiles(drawings: np.ndarray, origins, weights, work: tuple[int, int]) -> np.ndarray:
    width, height = work
    tile = drawings.shape[-1]
    out = np.zeros((height, width), np.float32)
    for d, (x, y), w in zip(drawings, origins, weights, strict=True):
        out[y : y + tile, x : x + tile] += d * w
    return out


def generate_tiled(model, maps: np.ndarray, z: np.ndarray, g_tiles=None) -> np.ndarray:
    """One drawing ``(h, w)`` of working-size maps ``(6, h, w)`` with code ``z``, tile by tile."""
    tile = int(model.resolution)
    h, w = maps.shape[1:]
    maps = pad_to_tiles(maps, tile)
    work = (maps.shape[2], maps.shape[1])
    origins = tile_origins(work, tile)
    crops = crop_tiles(maps, origins, tile)
    if g_tiles is None and getattr(model, "uses_geometry", True):
        g_tiles = model.encode_geometry(crops)
    # the generator's part of the code: line selection is drawn on the whole frame by the caller
    z = np.asarray(z, np.float32).reshape(-1)
    z = z[: getattr(model, "net_z_dim", z.size)]
    zz = np.repeat(z[None], len(origins), 0)
    out = model.generate(g_tiles, zz, crops if getattr(model, "needs_maps", True) else None)
    out = np.asarray(out, np.float32).reshape(len(origins), tile, tile)
    return blend_tiles(out, origins, tile_weights(origins, work, tile), work)[:h, :w]


# -- delivery size -----------------------------------------------------------------------------


def _densify(lines) -> np.ndarray:
    """Points every ≤ 1 px along a LineSet's polylines, (k, 2)."""
    start, end, _ = lines.segments()
    if not len(start):
        return np.zeros((0, 2))
    length = np.linalg.norm(end - start, axis=1)
    n = np.maximum(1, np.ceil(length).astype(np.int64))
    seg = np.repeat(np.arange(len(start)), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    u = (np.arange(int(n.sum())) - first[seg] + 0.5) / n[seg]
    return start[seg] + u[:, None] * (end[seg] - start[seg])


def snap_points(
    points: np.ndarray, targets: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Move each point onto its nearest target within ``radius``; (points, snapped mask)."""
    if not len(targets) or not len(points):
        return points, np.zeros(len(points), bool)
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(targets).query(points, distance_upper_bound=radius)
    hit = np.isfinite(dist)
    out = points.copy()
    out[hit] = targets[idx[hit]]
    return out, hit


def mesh_lines(seq, t: float, size: tuple[int, int], renderer: str = "auto"):
    """The visible lines computed from the mesh at delivery ``size`` (level 0 of every family)."""
    from . import npr

    lines = npr.extract(seq, t, size, lines=SNAP_FAMILIES, renderer=renderer)
    return lines.select({f: 0 for f in lines.families})


def deliver(
    drawing: np.ndarray,
    size: tuple[int, int],
    seq=None,
    t: float | None = None,
    renderer: str = "auto",
    threshold: float = 0.5,
    stats: dict | None = None,
    lines=None,
) -> np.ndarray:
    """The working-size ``drawing`` redrawn at delivery ``size`` from its vectorised strokes,
    snapped to the mesh's lines at ``size`` when ``seq`` and ``t`` are given: (H, W) float32.
    ``lines``: the lines to snap to, when already computed (a :class:`linestyle.npr.LineSet` at
    ``size``; line sets pass each set's own lines), instead of :func:`mesh_lines`."""
    import time

    from .errors import DrawingError
    from .strokes.bspline import Stroke
    from .strokes.render import rasterise
    from .strokes.vectorise import vectorise

    width, height = size
    h, w = drawing.shape
    t0 = time.perf_counter()
    try:
        strokes = vectorise(drawing, threshold=threshold)
    except DrawingError:  # a blank frame stays blank
        return np.zeros((height, width), np.float32)
    t1 = time.perf_counter()
    scale = np.array([width / w, height / h])
    groups = []  # silhouettes first: a point near one goes there, not onto an inner line
    if lines is None and seq is not None and t is not None:
        lines = mesh_lines(seq, t, size, renderer)
    if lines is not None:
        outer = [f for f in ("contours", "boundaries") if f in lines.families]
        inner = [f for f in lines.families if f not in outer]
        groups = [_densify(lines.of(fams)) for fams in (outer, inner) if fams]
    t2 = time.perf_counter()
    radius = SNAP_RADIUS * float(scale.max())
    # all strokes' points at once (one KD-tree query per target group)
    counts = [len(s.points) for s in strokes]
    pts = np.concatenate([s.points for s in strokes]) * scale  # pixel coordinates scale
    hit = np.zeros(len(pts), bool)
    for targets in groups:
        moved, more = snap_points(pts[~hit], targets, radius)
        pts[~hit] = moved
        hit[~hit] = more
    snapped, total = int(hit.sum()), len(hit)
    out = []
    for s, p in zip(strokes, np.split(pts, np.cumsum(counts)[:-1]), strict=True):
        # the pen width the model drew, in pixels (a 1-2 px line stays 1-2 px at delivery size)
        thickness = np.clip(np.asarray(s.thickness, np.float64), 1.0, None)
        out.append(Stroke(p, thickness, s.id, s.family))
    image = rasterise(out, size)
    if stats is not None:
        stats["vectorise_s"] = stats.get("vectorise_s", 0.0) + (t1 - t0)
        stats["mesh_lines_s"] = stats.get("mesh_lines_s", 0.0) + (t2 - t1)
        stats["draw_s"] = stats.get("draw_s", 0.0) + (time.perf_counter() - t2)
        stats["snapped"] = stats.get("snapped", 0) + snapped
        stats["points"] = stats.get("points", 0) + total
    return image
