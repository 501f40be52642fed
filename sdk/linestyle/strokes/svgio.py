"""Reading strokes from SVG files, and the trace sheet an artist draws a new style on.

:func:`read_svg_strokes` flattens every stroked shape of an SVG file (parsed by ``svgelements``:
``<style>`` classes, all path commands, basic shapes, ``<use>``, transforms, units) into a
:class:`~linestyle.strokes.Stroke`, in CSS pixels (96/in) by default; ``stroke-width`` is scaled
by the transforms. A path with several sub-paths gives several strokes. Files declaring XML
entities are refused (XXE, entity expansion).
Limitations: a shape that is only *filled* (the outlines some brush tools produce) has no
centreline and is skipped with a warning; per-point width is not read (SVG has none).

:func:`trace_sheet` writes the lines of one style on a grid, faint, one cell per line id, with an
empty ``drawing`` layer on top. :func:`read_trace_sheet` reads the traced sheet back: each drawn
stroke is assigned to the cell that contains the centre of its bounding box, and a cell's strokes
are joined end to end (nearest ends first) into that line.
"""

from __future__ import annotations

import logging
import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import StrokeError
from .bspline import Stroke
from .styleset import StyleSet

__all__ = [
    "MAX_SVG_BYTES",
    "MAX_SVG_SIDE",
    "check_svg_size",
    "read_svg_strokes",
    "read_trace_sheet",
    "svg_size",
    "trace_sheet",
]

log = logging.getLogger(__name__)
SVG_NS = "http://www.w3.org/2000/svg"
_CURVE_STEPS = 16


def _tag(el: ET.Element) -> str:
    return el.tag.rsplit("}", 1)[-1]


#: limits of an SVG drawing read as strokes (file bytes, canvas pixels per side)
MAX_SVG_BYTES = 64 * 1024 * 1024
MAX_SVG_SIDE = 16384
_ENTITY = re.compile(rb"<!ENTITY", re.I)


def check_svg_size(width: float, height: float, path) -> tuple[int, int]:
    """The canvas ``(width, height)`` of an SVG as whole pixels, refused (StrokeError) when not
    finite, not positive or over :data:`MAX_SVG_SIDE` per side."""
    for name, value in (("width", width), ("height", height)):
        if not (math.isfinite(value) and value > 0):
            raise StrokeError(f"{path}: SVG {name} {value!r} is not a positive finite size; fix it")
        if value > MAX_SVG_SIDE:
            raise StrokeError(
                f"{path}: SVG {name} {value:.6g} px is over the {MAX_SVG_SIDE}-px limit; scale "
                "the drawing down"
            )
    return max(1, math.ceil(width)), max(1, math.ceil(height))


def _load(path: Path):
    """The parsed ``svgelements.SVG`` of ``path`` (StrokeError, one line, for anything unreadable).

    Entity declarations are refused before any parser sees them: an external entity (XXE) could read
    another file and nested internal ones expand exponentially (billion laughs). Neither occurs in
    drawings exported by Illustrator, Inkscape, Affinity or SVGO.
    """
    import io

    try:
        size = path.stat().st_size
        if size > MAX_SVG_BYTES:
            raise StrokeError(
                f"{path}: {size} bytes, over the {MAX_SVG_BYTES}-byte limit of an SVG drawing; "
                "simplify it"
            )
        data = path.read_bytes()
    except OSError as exc:
        raise StrokeError(f"{path}: cannot read the SVG ({exc.strerror})") from None
    if _ENTITY.search(data):
        raise StrokeError(
            f"{path}: the SVG declares XML entities (<!ENTITY>), which are refused (they can read "
            "other files or expand without bound); export it again without a DOCTYPE"
        )
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise StrokeError(f"{path}: not a readable SVG/XML file ({exc})") from None
    if _tag(root) != "svg":
        raise StrokeError(f"{path}: the root element is <{_tag(root)}>, not <svg>")
    _check_root(root, path)
    from svgelements import SVG

    try:
        return SVG.parse(io.BytesIO(data), reify=True, ppi=96.0), root
    except Exception as exc:  # svgelements raises plain ValueErrors for malformed values
        raise StrokeError(
            f"{path}: cannot interpret the SVG ({type(exc).__name__}: {exc})"
        ) from None


_FAR = MAX_SVG_SIDE * 16  # coordinates beyond this (px from the origin) are refused
_MAX_SEGMENT_POINTS = 4096


def _check_point(x: float, y: float, what: str) -> None:
    if not (math.isfinite(x) and math.isfinite(y)):
        raise StrokeError(f"{what} has coordinates that are not finite numbers; fix the SVG")
    if max(abs(x), abs(y)) > _FAR:
        raise StrokeError(
            f"{what} lies {max(abs(x), abs(y)):.3g} px from the origin; an SVG drawing must fit "
            f"in {MAX_SVG_SIDE} px — fix its coordinates"
        )


def _number(text: str) -> float | None:
    """The number of an SVG length (``"100mm"`` → 100.0); None for percentages or no number."""
    text = text.strip()
    if text.endswith("%"):
        return None
    match = re.match(
        r"^([-+]?(?:inf(?:inity)?|nan|\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?))",
        text,
        re.I,
    )
    return float(match.group(1)) if match else None


def _check_root(root, path) -> None:
    """Refuse a canvas that is not a positive finite size, or far over the size limit."""
    for name in ("width", "height"):
        raw = root.get(name)
        value = _number(raw) if raw is not None else None
        if value is not None and not (math.isfinite(value) and value > 0):
            raise StrokeError(f"{path}: SVG {name} {raw!r} is not a positive finite size; fix it")
    box = root.get("viewBox")
    if box:
        try:
            vals = [float(v) for v in box.replace(",", " ").split()]
        except ValueError:
            raise StrokeError(f"{path}: SVG viewBox {box!r} is not four numbers; fix it") from None
        if len(vals) != 4 or not all(math.isfinite(v) for v in vals) or min(vals[2:]) <= 0:
            raise StrokeError(f"{path}: SVG viewBox {box!r} is not a positive finite box; fix it")
        if max(abs(v) for v in vals) > _FAR:
            raise StrokeError(
                f"{path}: SVG viewBox {box!r} is over the {MAX_SVG_SIDE}-px limit; scale the "
                "drawing down"
            )


def _polylines(shape, what: str) -> list[np.ndarray]:
    """Sub-paths of a (reified) svgelements shape as (n, 2) point arrays; curves sampled every
    ~1 px (at least _CURVE_STEPS points per segment). StrokeError (naming ``what``) for
    coordinates that are not finite or lie far outside any drawing."""
    from svgelements import Close, Line, Move, Path

    path = shape if isinstance(shape, Path) else Path(shape)
    out: list[np.ndarray] = []
    for sub in path.as_subpaths():
        pts: list[np.ndarray] = []
        for seg in sub:
            for p in (seg.start, seg.end, *getattr(seg, "control_points", ())):
                if p is not None:
                    _check_point(float(p.x), float(p.y), what)
            if isinstance(seg, Move):
                if len(pts) > 1:
                    out.append(np.array(pts))
                pts = [np.array([seg.end.x, seg.end.y])]
                continue
            if seg.start is None or seg.end is None:
                continue
            if not pts:
                pts = [np.array([seg.start.x, seg.start.y])]
            if isinstance(seg, (Line, Close)):
                pts.append(np.array([seg.end.x, seg.end.y]))
                continue
            length = float(seg.length(error=1e-4))
            if not math.isfinite(length):
                raise StrokeError(f"{what} has a curve that is not a finite length; fix the SVG")
            n = min(max(_CURVE_STEPS, int(math.ceil(length))), _MAX_SEGMENT_POINTS)
            sampled = np.asarray(seg.npoint(np.linspace(0.0, 1.0, n + 1)[1:]), dtype=np.float64)
            pts.extend(sampled.reshape(-1, 2))
        if len(pts) > 1:
            out.append(np.array(pts))
    return out


def read_svg_strokes(
    path: str | os.PathLike,
    skip_ids: Sequence[str] = (),
    with_groups: bool = False,
    units: str = "px",
):
    """Read the stroked lines of an SVG file as :class:`Stroke` objects (see module docstring).

    Parsing is svgelements' (pinned): CSS ``<style>`` classes and ``style`` attributes, every path
    command (packed arc flags included), ``<rect>``, ``<circle>``, ``<ellipse>``, ``<line>``,
    ``<polyline>``, ``<polygon>``, ``<use>``, transforms, and units (mm, cm, in, pt at 96 px/in).
    ``units="px"`` gives coordinates and widths in CSS pixels of the document's width × height (an
    ``width="100mm"`` drawing is 377.95 px wide); ``units="user"`` in the viewBox's user units.

    Elements inside a group whose ``id`` is in ``skip_ids`` are ignored. With ``with_groups``
    returns ``(strokes, group_ids)`` where ``group_ids[i]`` is the tuple of ancestor group ids.
    """
    from svgelements import Group, Matrix, Shape, Use

    if units not in ("px", "user"):
        raise StrokeError(f"units={units!r}: choose 'px' or 'user'")
    path = Path(path)
    if not path.is_file():
        raise StrokeError(f"{path}: SVG file not found")
    svg, _ = _load(path)
    to_user = None
    if units == "user" and getattr(svg, "viewbox_transform", None):
        to_user = ~Matrix(svg.viewbox_transform)
    strokes: list[Stroke] = []
    groups: list[tuple[str, ...]] = []
    skipped_fill = 0

    def visit(container, ancestors):
        nonlocal skipped_fill
        for el in container:
            eid = getattr(el, "id", None)
            if eid is not None and eid in skip_ids:
                continue
            values = getattr(el, "values", {}) or {}
            if values.get("display") == "none" or values.get("visibility") == "hidden":
                continue
            if isinstance(el, (Group, Use)):
                anc = ancestors + ((eid or ""),) if isinstance(el, Group) else ancestors
                visit(el, anc)
                continue
            if not isinstance(el, Shape):
                continue  # text, images
            stroke = el.stroke
            if stroke is None or stroke.value is None or (stroke.alpha == 0):
                fill = el.fill
                if fill is not None and fill.value is not None:
                    skipped_fill += 1
                continue
            width = float(el.implicit_stroke_width or el.stroke_width or 1.0)
            for poly in _polylines(el, f"{path}: element {eid or type(el).__name__!r}"):
                if to_user is not None:
                    a, b, c, d, e, f = (
                        to_user.a,
                        to_user.b,
                        to_user.c,
                        to_user.d,
                        to_user.e,
                        to_user.f,
                    )
                    poly = np.column_stack(
                        [a * poly[:, 0] + c * poly[:, 1] + e, b * poly[:, 0] + d * poly[:, 1] + f]
                    )
                w = width * (
                    math.sqrt(abs(to_user.a * to_user.d - to_user.b * to_user.c))
                    if to_user is not None
                    else 1.0
                )
                try:
                    strokes.append(Stroke(poly, w, id=eid))
                except StrokeError as exc:
                    raise StrokeError(
                        f"{path}: element {eid or type(el).__name__!r}: {exc}"
                    ) from None
                groups.append(ancestors)

    visit(svg, ())
    for stroke in strokes:
        extent = float(np.abs(stroke.points).max(initial=0.0))
        if extent > MAX_SVG_SIDE * 16:
            raise StrokeError(
                f"{path}: element {stroke.id or 'a path'!r} lies {extent:.3g} px from the origin; "
                f"an SVG drawing must fit in {MAX_SVG_SIDE} px — fix its coordinates"
            )
    if skipped_fill:
        log.warning(
            "%s: skipped %d filled shape(s) without a stroke; draw lines as stroked paths",
            path,
            skipped_fill,
        )
    return (strokes, groups) if with_groups else strokes


def svg_size(path: str | os.PathLike, strokes: Sequence[Stroke] = ()) -> tuple[int, int]:
    """The drawing size (width, height) in CSS px (96/in) of an SVG file, as :func:`read_svg_strokes`
    measures coordinates; from the strokes' extent when the file gives no size."""
    svg, root = _load(Path(path))
    if root.get("width") is not None or root.get("viewBox") is not None:
        w, h = float(getattr(svg, "width", 0) or 0), float(getattr(svg, "height", 0) or 0)
        if w > 0 and h > 0 or not math.isfinite(w) or not math.isfinite(h):
            return check_svg_size(w - 1e-6, h - 1e-6, path)
    if strokes:
        hi = np.max([s.points.max(axis=0) + s.thickness.max() for s in strokes], axis=0)
        return check_svg_size(float(hi[0]) + 1, float(hi[1]) + 1, path)
    return 256, 256


# --------------------------------------------------------------------------- trace sheet

_SHEET_ATTR = "data-linestyle-sheet"


def _layout(lines: Sequence[Stroke], columns: int, margin: float) -> tuple[float, np.ndarray]:
    ext = max(float(np.ptp(s.points, axis=0).max() + s.thickness.max()) for s in lines)
    cell = math.ceil(ext + 2 * margin)
    index = np.arange(len(lines))
    centres = np.column_stack([(index % columns + 0.5) * cell, (index // columns + 0.5) * cell])
    return cell, centres


def trace_sheet(
    style_set: StyleSet, style: str = "generic", columns: int = 8, margin: float = 24.0
) -> str:
    """An SVG trace sheet of one style's lines: faint guides in cells, an empty ``drawing`` layer.

    Lines keep their pixel size (so stroke widths mean the same); each is centred in its cell.
    """
    lines = style_set.style(style)
    cell, centres = _layout(lines, columns, margin)
    rows = math.ceil(len(lines) / columns)
    width, height = columns * cell, rows * cell + 40
    ids = ",".join(style_set.ids)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="{SVG_NS}" xmlns:inkscape="http://www.inkscape.org/namespaces/inkscape" '
        'xmlns:sodipodi="http://sodipodi.sourceforge.net/DTD/sodipodi-0.dtd" '
        f'width="{width}" height="{height}" viewBox="0 0 {width} {height}" '
        f'{_SHEET_ATTR}="1" data-cell="{cell}" data-columns="{columns}" data-ids="{ids}">',
        f"<title>linestyle trace sheet: {len(lines)} lines of style {style!r}</title>",
        f'<rect width="{width}" height="{height}" fill="white"/>',
        '<g id="guides" inkscape:groupmode="layer" inkscape:label="guides (do not edit)" '
        'sodipodi:insensitive="true">',
        f'<text x="8" y="{height - 14}" font-family="sans-serif" font-size="14" fill="#666">'
        "Trace each grey line in your style on the 'drawing' layer, one line per cell, in the same "
        "direction (start at the dot). Then: linestyle strokes import sheet.svg --name STYLE"
        "</text>",
    ]
    for line, centre, line_id in zip(lines, centres, style_set.ids):
        x0, y0 = centre - cell / 2
        offset = centre - line.points.mean(axis=0)
        pts = line.points + offset
        d = "M" + " L".join(f"{x:.2f} {y:.2f}" for x, y in pts)
        out.append(
            f'<g id="cell-{line_id}" data-line-id="{line_id}">'
            f'<rect x="{x0:.1f}" y="{y0:.1f}" width="{cell}" height="{cell}" fill="none" '
            f'stroke="#dde" stroke-width="1"/>'
            f'<text x="{x0 + 4:.1f}" y="{y0 + 14:.1f}" font-family="sans-serif" font-size="11" '
            f'fill="#99a">{line_id}</text>'
            f'<path d="{d}" fill="none" stroke="#b8c4d8" stroke-width="{line.thickness.mean():.2f}" '
            f'stroke-linecap="round" stroke-linejoin="round"/>'
            f'<circle cx="{pts[0, 0]:.2f}" cy="{pts[0, 1]:.2f}" r="3" fill="#e99"/></g>'
        )
    out.append("</g>")
    out.append('<g id="drawing" inkscape:groupmode="layer" inkscape:label="drawing"></g>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def _join(parts: list[Stroke]) -> Stroke:
    """Join a cell's strokes end to end, greedily by nearest end points."""
    parts = sorted(parts, key=lambda s: -s.length)
    chain = parts.pop(0)
    while parts:
        best = None
        for i, p in enumerate(parts):
            for flip_chain in (False, True):
                for flip_part in (False, True):
                    a = chain.points[0] if flip_chain else chain.points[-1]
                    b = p.points[-1] if flip_part else p.points[0]
                    d = float(np.linalg.norm(a - b))
                    if best is None or d < best[0]:
                        best = (d, i, flip_chain, flip_part)
        _, i, flip_chain, flip_part = best
        p = parts.pop(i)
        cp, ct = chain.points, chain.thickness
        if flip_chain:
            cp, ct = cp[::-1], ct[::-1]
        pp, pt = (p.points[::-1], p.thickness[::-1]) if flip_part else (p.points, p.thickness)
        chain = Stroke(np.vstack([cp, pp]), np.concatenate([ct, pt]))
    return chain


def read_trace_sheet(
    path: str | os.PathLike, style_set: StyleSet, name: str, reference: str = "generic"
) -> StyleSet:
    """Read a traced sheet (see :func:`trace_sheet`) and return ``style_set`` plus style ``name``.

    The drawn strokes are moved back into each line's own coordinates (cell centre ↦ the
    reference line's mean point). Drawing direction: a traced line is reversed if that brings its
    start nearer the reference line's start.
    """
    path = Path(path)
    if not path.is_file():
        raise StrokeError(f"{path}: trace sheet not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise StrokeError(f"{path}: not a readable SVG file ({exc})") from None
    if root.get(_SHEET_ATTR) is None:
        raise StrokeError(
            f"{path}: not a linestyle trace sheet; make one with 'linestyle strokes sheet'"
        )
    sheet_ids = (root.get("data-ids") or "").split(",")
    if list(sheet_ids) != list(style_set.ids):
        raise StrokeError(
            f"{path}: the sheet's line ids differ from style set {style_set.path or style_set.name};"
            " import it against the set it was made from (--style-set)"
        )
    cell = float(root.get("data-cell"))
    columns = int(root.get("data-columns"))
    strokes = read_svg_strokes(path, skip_ids=("guides",), units="user")
    if not strokes:
        raise StrokeError(f"{path}: nothing is drawn on the sheet (stroked paths outside 'guides')")
    lines = style_set.style(reference)
    per_cell: dict[int, list[Stroke]] = {}
    for s in strokes:
        lo, hi = s.points.min(axis=0), s.points.max(axis=0)
        cx, cy = (lo + hi) / 2
        col, row = int(cx // cell), int(cy // cell)
        index = row * columns + col
        if 0 <= col < columns and 0 <= index < len(lines):
            per_cell.setdefault(index, []).append(s)
    missing = [style_set.ids[i] for i in range(len(lines)) if i not in per_cell]
    if missing:
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        raise StrokeError(
            f"{path}: no stroke drawn in cell {missing[0]}{more}; every line needs a traced version"
        )
    out = []
    for i, ref in enumerate(lines):
        joined = _join(per_cell[i])
        cell_centre = np.array([(i % columns + 0.5) * cell, (i // columns + 0.5) * cell])
        pts = joined.points - cell_centre + ref.points.mean(axis=0)
        thick = joined.thickness
        if np.linalg.norm(pts[-1] - ref.points[0]) < np.linalg.norm(pts[0] - ref.points[0]):
            pts, thick = pts[::-1], thick[::-1]
        out.append(Stroke(pts, thick, id=style_set.ids[i], family=ref.family))
    return style_set.with_style(name, out)
