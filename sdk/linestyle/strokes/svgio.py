"""Reading strokes from SVG files, and the trace sheet an artist draws a new style on.

:func:`read_svg_strokes` flattens every stroked ``<path>``, ``<polyline>``, ``<polygon>`` and
``<line>`` of an SVG file into a :class:`~linestyle.strokes.Stroke` in the document's user units
(the viewBox): path commands M L H V C S Q T A Z (absolute and relative), ``transform`` on any
element or group (matrix, translate, scale, rotate, skewX, skewY), ``stroke-width`` from attributes
or ``style`` (scaled by the transform). A path with several sub-paths gives several strokes.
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

__all__ = ["read_svg_strokes", "read_trace_sheet", "trace_sheet"]

log = logging.getLogger(__name__)
SVG_NS = "http://www.w3.org/2000/svg"
_CURVE_STEPS = 16
_NUM = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_CMD = re.compile(r"([MmLlHhVvCcSsQqTtAaZz])([^MmLlHhVvCcSsQqTtAaZz]*)")


def _tag(el: ET.Element) -> str:
    return el.tag.rsplit("}", 1)[-1]


def _parse_transform(text: str | None) -> np.ndarray:
    m = np.eye(3)
    if not text:
        return m
    for name, args in re.findall(r"(\w+)\s*\(([^)]*)\)", text):
        v = [float(x) for x in _NUM.findall(args)]
        t = np.eye(3)
        if name == "matrix" and len(v) == 6:
            t[:2] = [[v[0], v[2], v[4]], [v[1], v[3], v[5]]]
        elif name == "translate" and v:
            t[:2, 2] = [v[0], v[1] if len(v) > 1 else 0.0]
        elif name == "scale" and v:
            t[0, 0], t[1, 1] = v[0], v[1] if len(v) > 1 else v[0]
        elif name == "rotate" and v:
            a = math.radians(v[0])
            r = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
            if len(v) == 3:
                c1, c2 = np.eye(3), np.eye(3)
                c1[:2, 2], c2[:2, 2] = [v[1], v[2]], [-v[1], -v[2]]
                r = c1 @ r @ c2
            t = r
        elif name == "skewX" and v:
            t[0, 1] = math.tan(math.radians(v[0]))
        elif name == "skewY" and v:
            t[1, 0] = math.tan(math.radians(v[0]))
        m = m @ t
    return m


def _style(el: ET.Element, inherited: dict) -> dict:
    style = dict(inherited)
    for key in ("stroke", "stroke-width", "fill", "display", "visibility"):
        if el.get(key) is not None:
            style[key] = el.get(key).strip()
    for item in (el.get("style") or "").split(";"):
        if ":" in item:
            k, v = item.split(":", 1)
            style[k.strip()] = v.strip()
    return style


def _arc(p0, rx, ry, phi, large, sweep, p1) -> list[np.ndarray]:
    """Points of an SVG elliptical arc (endpoint parameterisation, SVG 1.1 F.6.5)."""
    if rx == 0 or ry == 0 or np.allclose(p0, p1):
        return [p1]
    rx, ry = abs(rx), abs(ry)
    c, s = math.cos(math.radians(phi)), math.sin(math.radians(phi))
    dx, dy = (p0 - p1) / 2
    x1, y1 = c * dx + s * dy, -s * dx + c * dy
    lam = (x1 / rx) ** 2 + (y1 / ry) ** 2
    if lam > 1:
        rx, ry = rx * math.sqrt(lam), ry * math.sqrt(lam)
    num = rx**2 * ry**2 - rx**2 * y1**2 - ry**2 * x1**2
    den = rx**2 * y1**2 + ry**2 * x1**2
    coef = math.sqrt(max(num / den, 0.0)) * (-1 if large == sweep else 1)
    cx1, cy1 = coef * rx * y1 / ry, -coef * ry * x1 / rx
    cx = c * cx1 - s * cy1 + (p0[0] + p1[0]) / 2
    cy = s * cx1 + c * cy1 + (p0[1] + p1[1]) / 2
    a0 = math.atan2((y1 - cy1) / ry, (x1 - cx1) / rx)
    a1 = math.atan2((-y1 - cy1) / ry, (-x1 - cx1) / rx)
    da = a1 - a0
    if sweep and da < 0:
        da += 2 * math.pi
    elif not sweep and da > 0:
        da -= 2 * math.pi
    n = max(int(abs(da) / (math.pi / 16)), 2)
    out = []
    for a in np.linspace(a0 + da / n, a0 + da, n):
        x, y = rx * math.cos(a), ry * math.sin(a)
        out.append(np.array([c * x - s * y + cx, s * x + c * y + cy]))
    out[-1] = np.asarray(p1, dtype=np.float64)
    return out


def _bezier(points: Sequence[np.ndarray]) -> list[np.ndarray]:
    u = np.linspace(0.0, 1.0, _CURVE_STEPS + 1)[1:, None]
    if len(points) == 3:
        p0, p1, p2 = points
        return list((1 - u) ** 2 * p0 + 2 * u * (1 - u) * p1 + u**2 * p2)
    p0, p1, p2, p3 = points
    return list((1 - u) ** 3 * p0 + 3 * u * (1 - u) ** 2 * p1 + 3 * u**2 * (1 - u) * p2 + u**3 * p3)


def _path_polylines(d: str) -> list[np.ndarray]:
    """Flatten SVG path data into polylines (one per sub-path)."""
    subpaths: list[list[np.ndarray]] = []
    cur = np.zeros(2)
    start = np.zeros(2)
    last_ctrl = None
    last_cmd = ""
    for cmd, args in _CMD.findall(d):
        v = [float(x) for x in _NUM.findall(args)]
        rel = cmd.islower()
        up = cmd.upper()
        if up == "Z":
            if subpaths:
                subpaths[-1].append(start.copy())
            cur = start.copy()
            last_cmd, last_ctrl = "Z", None
            continue
        size = {"M": 2, "L": 2, "H": 1, "V": 1, "C": 6, "S": 4, "Q": 4, "T": 2, "A": 7}[up]
        if len(v) < size or len(v) % size:
            raise ValueError(f"path command {cmd} needs numbers in groups of {size}")
        for j in range(0, len(v), size):
            a = v[j : j + size]
            base = cur if rel else np.zeros(2)
            if up == "M":
                cur = base + a[:2]
                start = cur.copy()
                subpaths.append([cur.copy()])
                up = "L"  # further pairs are line-tos
                last_ctrl = None
                continue
            if not subpaths:
                subpaths.append([cur.copy()])
            pts = subpaths[-1]
            if up == "L":
                cur = base + a[:2]
                pts.append(cur.copy())
                last_ctrl = None
            elif up == "H":
                cur = np.array([a[0] + (cur[0] if rel else 0.0), cur[1]])
                pts.append(cur.copy())
                last_ctrl = None
            elif up == "V":
                cur = np.array([cur[0], a[0] + (cur[1] if rel else 0.0)])
                pts.append(cur.copy())
                last_ctrl = None
            elif up in "CS":
                if up == "C":
                    c1 = base + a[0:2]
                    c2, end = base + a[2:4], base + a[4:6]
                else:
                    reflect = last_cmd in "CS" and last_ctrl is not None
                    c1 = 2 * cur - last_ctrl if reflect else cur.copy()
                    c2, end = base + a[0:2], base + a[2:4]
                pts.extend(_bezier([cur, c1, c2, end]))
                last_ctrl, cur = c2, end
            elif up in "QT":
                if up == "Q":
                    c1, end = base + a[0:2], base + a[2:4]
                else:
                    reflect = last_cmd in "QT" and last_ctrl is not None
                    c1 = 2 * cur - last_ctrl if reflect else cur.copy()
                    end = base + a[0:2]
                pts.extend(_bezier([cur, c1, end]))
                last_ctrl, cur = c1, end
            elif up == "A":
                end = base + a[5:7]
                pts.extend(_arc(cur, a[0], a[1], a[2], bool(a[3]), bool(a[4]), end))
                cur = end
                last_ctrl = None
            last_cmd = up
        last_cmd = up
    return [np.array(p) for p in subpaths if len(p) >= 2]


def _points_attr(text: str) -> np.ndarray:
    v = [float(x) for x in _NUM.findall(text or "")]
    return np.array(v[: len(v) // 2 * 2]).reshape(-1, 2)


def _width(value: str | None) -> float:
    if value is None:
        return 1.0
    found = _NUM.findall(value)
    return float(found[0]) if found else 1.0


#: limits of an SVG drawing read as strokes (file bytes, canvas pixels per side)
MAX_SVG_BYTES = 64 * 1024 * 1024
MAX_SVG_SIDE = 16384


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


def read_svg_strokes(
    path: str | os.PathLike, skip_ids: Sequence[str] = (), with_groups: bool = False
):
    """Read the stroked lines of an SVG file as :class:`Stroke` objects (see module docstring).

    Elements inside a group whose ``id`` is in ``skip_ids`` are ignored. With ``with_groups``
    returns ``(strokes, group_ids)`` where ``group_ids[i]`` is the tuple of ancestor group ids.
    """
    path = Path(path)
    if not path.is_file():
        raise StrokeError(f"{path}: SVG file not found")
    if path.stat().st_size > MAX_SVG_BYTES:
        raise StrokeError(
            f"{path}: {path.stat().st_size} bytes, over the {MAX_SVG_BYTES}-byte limit of an SVG "
            "drawing; simplify it"
        )
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise StrokeError(f"{path}: not a readable SVG/XML file ({exc})") from None
    if _tag(root) != "svg":
        raise StrokeError(f"{path}: the root element is <{_tag(root)}>, not <svg>")
    strokes: list[Stroke] = []
    groups: list[tuple[str, ...]] = []
    skipped_fill = 0

    def visit(el, matrix, style, ancestors):
        nonlocal skipped_fill
        tag = _tag(el)
        if tag in ("defs", "metadata", "title", "desc", "clipPath", "mask", "symbol", "text"):
            return
        if el.get("id") in skip_ids:
            return
        matrix = matrix @ _parse_transform(el.get("transform"))
        style = _style(el, style)
        if style.get("display") == "none":
            return
        if tag in ("svg", "g", "a"):
            anc = ancestors + ((el.get("id") or ""),) if tag == "g" else ancestors
            for child in el:
                visit(child, matrix, style, anc)
            return
        try:
            if tag == "path":
                polys = _path_polylines(el.get("d") or "")
            elif tag in ("polyline", "polygon"):
                p = _points_attr(el.get("points"))
                polys = [np.vstack([p, p[:1]]) if tag == "polygon" and len(p) else p]
            elif tag == "line":
                coords = [float(el.get(k, "0")) for k in ("x1", "y1", "x2", "y2")]
                polys = [np.array(coords).reshape(2, 2)]
            else:
                return
        except ValueError as exc:
            raise StrokeError(f"{path}: element {el.get('id') or tag!r}: {exc}") from None
        stroke = style.get("stroke", "none")
        if stroke in ("none", "transparent", ""):
            if style.get("fill", "black") not in ("none", ""):
                skipped_fill += 1
            return
        # Width scales by the transform's mean linear scale.
        scale = math.sqrt(abs(np.linalg.det(matrix[:2, :2])))
        width = _width(style.get("stroke-width")) * scale
        for poly in polys:
            if len(poly) < 2:
                continue
            pts = poly @ matrix[:2, :2].T + matrix[:2, 2]
            try:
                strokes.append(Stroke(pts, width, id=el.get("id")))
            except StrokeError as exc:
                raise StrokeError(f"{path}: element {el.get('id') or tag!r}: {exc}") from None
            groups.append(ancestors)

    visit(root, np.eye(3), {}, ())
    for stroke in strokes:
        if not (np.all(np.isfinite(stroke.points)) and np.all(np.isfinite(stroke.thickness))):
            raise StrokeError(
                f"{path}: element {stroke.id or 'a path'!r} has coordinates or a stroke width "
                "that are not finite numbers; fix the SVG"
            )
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
    strokes = read_svg_strokes(path, skip_ids=("guides",))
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
