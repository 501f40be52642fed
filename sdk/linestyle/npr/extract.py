"""``extract`` (visible polylines of the requested families) and ``layers`` (the 13 training layers).

Per frame: the families' object-space curves are extracted once, each segment gets the highest level
it is drawn at (thresholds fixed per sequence, :mod:`linestyle.npr.levels`), the curves are projected,
hidden against the visibility buffer and split where visibility changes
(:mod:`linestyle.npr.visibility`). Levels are masks over the result, never a second extraction.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping

import numpy as np

from ..errors import ConfigError
from . import apparent, contours, creases, ridges, suggestive
from .context import FrameContext
from .curves import Curves, assign_levels
from .draw import default_width, stamp
from .levels import for_sequence
from .lineset import FAMILIES, LEVELED, LineSet, check_level, family_code
from .visibility import visible_lines

log = logging.getLogger(__name__)

__all__ = ["DEFAULT_LINES", "LAYERS", "LINE_CHOICES", "Layers", "extract", "layers", "min_length"]

#: What ``lines=`` accepts; "contours" brings the mesh boundaries with it.
LINE_CHOICES = (
    "contours",
    "boundaries",
    "suggestive",
    "ridges",
    "valleys",
    "apparent",
    "creases",
    "materials",
)
DEFAULT_LINES = ("contours", "suggestive", "ridges", "valleys", "apparent")
#: The 13 per-frame layers of the training data: contours (+ boundaries) and 4 levels of suggestive
#: contours (sc), ridges + valleys (rv) and apparent ridges (ar).
LAYERS = ("contours",) + tuple(f"{p}{lev}" for p in ("sc", "rv", "ar") for lev in range(4))
_LAYER_FAMILIES = {"sc": ("suggestive",), "rv": ("ridges", "valleys"), "ar": ("apparent",)}
_LAYER_ALIASES = {
    "suggestive": "sc",
    "rv": "rv",
    "ridges": "rv",
    "valleys": "rv",
    "apparent": "ar",
    "sc": "sc",
    "ar": "ar",
}
RASTER_CACHE = "linestyle.npr.raster"
MIN_LENGTH_256 = 3.0  # px at 256 px of image height: shorter visible pieces are speckle


def min_length(size: tuple[int, int]) -> float:
    """Shortest visible piece kept, in pixels (scales with the image height)."""
    return MIN_LENGTH_256 * size[1] / 256.0


def check_lines(lines: Iterable[str]) -> tuple[str, ...]:
    if isinstance(lines, str):
        lines = [p.strip() for p in lines.split(",") if p.strip()]
    out: list[str] = []
    for name in lines:
        if name not in LINE_CHOICES:
            raise ConfigError(
                f"unknown line family {name!r}; choose from {', '.join(LINE_CHOICES)}"
            )
        for fam in (name, "boundaries") if name == "contours" else (name,):
            if fam not in out:
                out.append(fam)
    if not out:
        raise ConfigError(f"no line family given; choose from {', '.join(LINE_CHOICES)}")
    return tuple(out)


def family_curves(ctx: FrameContext, families: Iterable[str]) -> list[Curves]:
    """The object-space curves of the given families, in :data:`FAMILIES` order."""
    families = set(families)
    out: list[Curves] = []
    if "contours" in families:
        out.append(contours.contours(ctx))
    if "boundaries" in families:
        out.append(contours.boundaries(ctx))
    if "suggestive" in families:
        out.append(suggestive.suggestive_contours(ctx))
    if "ridges" in families and "valleys" in families:
        out.extend(ridges.ridges_and_valleys(ctx))
    elif "ridges" in families:
        out.append(ridges.ridges(ctx))
    elif "valleys" in families:
        out.append(ridges.valleys(ctx))
    if "apparent" in families:
        out.append(apparent.apparent_ridges(ctx))
    if "creases" in families:
        out.append(creases.creases(ctx))
    if "materials" in families:
        out.append(creases.material_boundaries(ctx))
    return out


def curve_levels(ctx: FrameContext, curves: list[Curves]) -> list[np.ndarray]:
    """Per-segment levels of every curve set (3 for families without levels)."""
    out = []
    for c in curves:
        if c.family in LEVELED:
            out.append(
                assign_levels(
                    c,
                    ctx.levels.thresholds(c.family),
                    ctx.levels.run_minimum(c.family),
                    ctx.levels.segment_length_minimum(c.family, ctx.frame, c.face),
                )
            )
        else:
            out.append(np.full(c.segment_count, 3, np.int8))
    return out


def rasterizer(seq, size: tuple[int, int], renderer: str = "auto"):
    """A :class:`linestyle.raster.Rasterizer` for ``size``, kept in ``seq.cache``."""
    key = (RASTER_CACHE, tuple(size), renderer)
    raster = seq.cache.get(key)
    if raster is None:
        from ..raster import Rasterizer

        raster = Rasterizer(tuple(size), renderer)
        seq.cache[key] = raster
    return raster


def extract(
    seq,
    t: float,
    size: tuple[int, int] = (256, 256),
    lines: Iterable[str] = DEFAULT_LINES,
    levels: Mapping[str, int] | None = None,
    renderer: str = "auto",
    buffer=None,
) -> LineSet:
    """Visible NPR polylines of frame ``t`` in pixel coordinates, labelled by family and level.

    Parameters
    ----------
    seq : Sequence (or anything with ``frame(t)`` and a ``cache`` dict)
    t : time code
    size : (width, height) of the image
    lines : families (see :data:`LINE_CHOICES`); "contours" includes the mesh boundaries
    levels : ``{family: 0..3}``: keep only those families' lines of that level (0 = most lines);
        ``None`` keeps every line with its per-segment level so :meth:`LineSet.at_level` can mask
        it later
    renderer : visibility backend, "auto" | "gl" | "embree"
    buffer : a ready :class:`linestyle.raster.VisibilityBuffer` of this frame and size, or its
        ``(H, W)`` face-id image (optional; otherwise only face ids are rendered)
    """
    from ..imaging import parse_size

    try:
        size = parse_size(size)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    families = check_lines(lines)
    if levels is not None:
        levels = {name: check_level(name, lev) for name, lev in levels.items()}
        for name in levels:
            if name not in FAMILIES:
                raise ConfigError(
                    f"unknown line family {name!r} in levels; choose from {', '.join(FAMILIES)}"
                )
    frame = seq.frame(t)
    if len(frame.faces) == 0:
        return LineSet.empty(size, min_length(size))
    ctx = FrameContext(frame, for_sequence(seq), seq.cache)
    curves = family_curves(ctx, families)
    seg_levels = curve_levels(ctx, curves)
    if buffer is None:
        buffer = rasterizer(seq, size, renderer).face_ids(frame)
    result = visible_lines(curves, seg_levels, frame, size, buffer, min_length(size), seq.cache)
    if levels:
        selection = {name: 0 for name in result.families}
        selection.update(levels)
        result = result.select(selection)
    return result


class Layers(dict):
    """The 13 layer drawings by name (``"contours"``, ``"sc0"`` … ``"ar3"``); also indexable by
    ``(family, level)`` such as ``("suggestive", 2)``, ``("rv", 0)`` or ``("contours", None)``."""

    def __getitem__(self, key):
        if isinstance(key, tuple):
            family, level = key
            if family in ("contours", "boundaries"):
                key = "contours"
            else:
                key = f"{_LAYER_ALIASES.get(family, family)}{level}"
        return super().__getitem__(key)


def layers(
    seq,
    t: float,
    size: tuple[int, int] = (256, 256),
    renderer: str = "auto",
    width: float | None = None,
    buffer=None,
    groups: Iterable[str] | None = None,
) -> Layers:
    """The 13 layer drawings of frame ``t``: ``(H, W)`` float32 each, ink = 1.

    Every family is extracted once; each level is a mask over its segments, drawn from one shared
    set of stroke candidates per family. The drawing of a union of layers is their pixelwise maximum.
    ``groups`` (a subset of ``"contours"``, ``"sc"``, ``"rv"``, ``"ar"``; default all) extracts
    only those; the other layers are blank.
    """
    wanted = set(groups) if groups is not None else {"contours", "sc", "rv", "ar"}
    unknown = wanted - {"contours", "sc", "rv", "ar"}
    if unknown:
        raise ConfigError(f"unknown layer group(s) {sorted(unknown)}; use contours, sc, rv, ar")
    families = [f for g in ("contours", "sc", "rv", "ar") if g in wanted
                for f in (("contours",) if g == "contours" else _LAYER_FAMILIES[g])]  # fmt: skip
    lines = extract(
        seq,
        t,
        size,
        lines=tuple(families) or ("contours",),
        renderer=renderer,
        buffer=buffer,
    )
    size = lines.size
    width = default_width(size) if width is None else width
    out = Layers()
    starts = lines.segment_starts()
    a, b = lines.points[starts], lines.points[starts + 1]
    poly_of_seg = lines.segment_polyline()
    seg_family = lines.family[poly_of_seg]
    group_families = {"contours": ("contours", "boundaries"), **_LAYER_FAMILIES}
    for prefix, fams in group_families.items():
        if prefix not in wanted:
            blank = np.zeros((size[1], size[0]), np.float32)
            for name in (
                ("contours",) if prefix == "contours" else [f"{prefix}{v}" for v in range(4)]
            ):
                out[name] = blank
            continue
        idx = np.flatnonzero(np.isin(seg_family, [family_code(f) for f in fams]))
        st = stamp(a[idx], b[idx], size, width)
        if prefix == "contours":
            out["contours"] = st.render()
            continue
        for lev in range(4):
            mask = lines.select_mask({f: lev for f in fams})
            out[f"{prefix}{lev}"] = st.render(mask[idx])
    return out
