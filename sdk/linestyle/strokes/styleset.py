"""Style sets: the same lines drawn in several styles, their file format and amplification.

A style set pairs lines across styles: line ``L017`` drawn *generic* and line ``L017`` drawn
*brushy* are the same content in two styles (Freeman 2003, §2). Every style must have every line id.

File format (JSON, UTF-8)::

    {
      "format": "linestyle.styleset",
      "version": 1,
      "name": "default",
      "description": "...",
      "styles": {
        "generic": {
          "L000": {"points": [[x, y], ...], "thickness": [w, ...]},
          ...
        },
        "jaggy": {...}
      }
    }

``points`` are image pixels (x right, y down), ``thickness`` the full stroke width in pixels, one
per point (a single number means constant width). Each line's own position does not matter:
translation works on mean-subtracted lines. Ids are strings; a ``family`` key per line is optional.

Amplification (paper §4, Fig. 1): every line is replicated over 6 scales (0.3, 0.5, 0.7, 1, 1.4, 2;
positions *and* thickness scale), 4 rotations (0°, 90°, 180°, 270°) and a left/right mirror — 48
copies — and, because vectorised strokes have no drawing direction, each copy is also taken with its
points in reverse order: 96 copies in all. Copies of the same line in different styles get the same
transform, so they stay paired.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from itertools import product
from pathlib import Path

import numpy as np

from ..errors import StrokeError
from .bspline import Stroke

__all__ = [
    "AMPLIFY_ANGLES",
    "AMPLIFY_SCALES",
    "DEFAULT_STYLE_SET_PATH",
    "FORMAT",
    "StyleSet",
    "amplification_transforms",
    "amplify",
    "amplify_controls",
    "load_style_set",
    "save_style_set",
]

FORMAT = "linestyle.styleset"
VERSION = 1
AMPLIFY_SCALES = (0.3, 0.5, 0.7, 1.0, 1.4, 2.0)
AMPLIFY_ANGLES = (0.0, 90.0, 180.0, 270.0)
DEFAULT_STYLE_SET_PATH = Path(__file__).with_name("data") / "default_styles.json"


@dataclass(frozen=True, eq=False)
class StyleSet:
    """Lines drawn in several styles, paired by line id.

    Attributes
    ----------
    styles : mapping style name → tuple of :class:`Stroke`, all in the order of ``ids``
    ids : tuple of str, the line ids
    name, description : free text
    path : the file it was loaded from, if any
    """

    styles: Mapping[str, tuple[Stroke, ...]]
    ids: tuple[str, ...]
    name: str = "unnamed"
    description: str = ""
    path: str | None = None

    @classmethod
    def from_strokes(
        cls,
        styles: Mapping[str, Sequence[Stroke]],
        name: str = "unnamed",
        description: str = "",
        path: str | None = None,
    ) -> StyleSet:
        """Build a set from ``{style: [Stroke, ...]}``; strokes are paired by their ``id``."""
        where = path or name
        if not styles:
            raise StrokeError(f"style set {where}: no styles; add at least one style of lines")
        first = next(iter(styles))
        ids = tuple(str(s.id) for s in styles[first])
        if not ids:
            raise StrokeError(f"style set {where}: style {first!r} has no lines")
        if len(set(ids)) != len(ids):
            dup = next(i for i in ids if ids.count(i) > 1)
            raise StrokeError(f"style set {where}: line id {dup!r} appears twice in {first!r}")
        out = {}
        for style, strokes in styles.items():
            by_id = {str(s.id): s for s in strokes}
            missing = [i for i in ids if i not in by_id]
            if missing:
                raise StrokeError(
                    f"style set {where}: style {style!r} has no line {missing[0]!r}"
                    f" ({len(missing)} missing); every style must draw every line id"
                )
            extra = [i for i in by_id if i not in set(ids)]
            if extra:
                raise StrokeError(
                    f"style set {where}: style {style!r} has line {extra[0]!r} that style "
                    f"{first!r} lacks; every style must draw the same line ids"
                )
            out[str(style)] = tuple(by_id[i] for i in ids)
        return cls(out, ids, name, description, path)

    @property
    def style_names(self) -> tuple[str, ...]:
        return tuple(self.styles)

    def __len__(self) -> int:
        return len(self.ids)

    def style(self, name: str) -> tuple[Stroke, ...]:
        """The lines of one style, in ``ids`` order; unknown names raise :class:`StrokeError`."""
        try:
            return self.styles[name]
        except KeyError:
            known = ", ".join(self.styles)
            where = self.path or self.name
            raise StrokeError(
                f"style set {where}: unknown style {name!r}; choose one of: {known}"
            ) from None

    def subset(self, ids: Sequence[str]) -> StyleSet:
        """The same styles restricted to some line ids (e.g. a train / held-out split)."""
        index = {i: n for n, i in enumerate(self.ids)}
        bad = [i for i in ids if i not in index]
        if bad:
            raise StrokeError(f"style set {self.path or self.name}: no line {bad[0]!r}")
        sel = [index[i] for i in ids]
        styles = {k: tuple(v[n] for n in sel) for k, v in self.styles.items()}
        return StyleSet(styles, tuple(ids), self.name, self.description, self.path)

    def with_style(self, name: str, strokes: Sequence[Stroke]) -> StyleSet:
        """A copy with one more (or a replaced) style; the strokes are paired by ``id``."""
        styles = {k: list(v) for k, v in self.styles.items()}
        styles[name] = list(strokes)
        # Put the first existing style first so its ids (and their order) stay the reference.
        return StyleSet.from_strokes(styles, self.name, self.description, self.path)

    def amplify(self, style: str) -> list[Stroke]:
        """The 96 amplified copies of every line of ``style`` (see :func:`amplify`)."""
        return amplify(self.style(style))

    def to_json(self) -> dict:
        styles = {}
        for style, strokes in self.styles.items():
            lines = {}
            for s in strokes:
                entry = {
                    "points": np.round(s.points, 3).tolist(),
                    "thickness": np.round(s.thickness, 4).tolist(),
                }
                if s.family:
                    entry["family"] = s.family
                lines[str(s.id)] = entry
            styles[style] = lines
        return {
            "format": FORMAT,
            "version": VERSION,
            "name": self.name,
            "description": self.description,
            "styles": styles,
        }

    def save(self, path: str | os.PathLike) -> Path:
        return save_style_set(self, path)


def save_style_set(style_set: StyleSet, path: str | os.PathLike) -> Path:
    """Write a style set as JSON (atomically)."""
    from ..imaging import atomic_write

    path = Path(path)
    text = json.dumps(style_set.to_json(), separators=(",", ":"))
    with atomic_write(path, "w") as handle:
        handle.write(text)
    return path


def _parse_line(where: str, style: str, line_id: str, entry) -> Stroke:
    bad = f"style set {where}: line {line_id!r} of style {style!r}"
    if not isinstance(entry, dict) or "points" not in entry:
        raise StrokeError(f"{bad} is not an object with 'points'; see the format in styleset.py")
    try:
        pts = np.asarray(entry["points"], dtype=np.float64)
    except (TypeError, ValueError):
        raise StrokeError(f"{bad}: 'points' is not a list of [x, y] numbers") from None
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise StrokeError(
            f"{bad}: 'points' must be at least two [x, y] pairs; got shape {pts.shape}"
        )
    thick = entry.get("thickness", 1.0)
    try:
        thick = np.asarray(thick, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise StrokeError(f"{bad}: 'thickness' is not a number or a list of numbers") from None
    if thick.size == 1:
        thick = np.full(len(pts), float(thick[0]))
    if thick.size != len(pts):
        raise StrokeError(f"{bad}: {thick.size} thickness values for {len(pts)} points")
    if not (np.isfinite(pts).all() and np.isfinite(thick).all()) or (thick < 0).any():
        raise StrokeError(f"{bad}: points or thickness are not finite, or a thickness is negative")
    family = entry.get("family")
    return Stroke(pts, thick, id=line_id, family=str(family) if family is not None else None)


def _parse(data, where: str) -> StyleSet:
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise StrokeError(f'style set {where}: not a style set (expected "format": "{FORMAT}")')
    if data.get("version") != VERSION:
        raise StrokeError(
            f"style set {where}: format version {data.get('version')!r} is not {VERSION}; "
            "re-save it with this version of linestyle"
        )
    styles = data.get("styles")
    if not isinstance(styles, dict) or not styles:
        raise StrokeError(f"style set {where}: 'styles' must map style names to their lines")
    parsed = {}
    for style, lines in styles.items():
        if not isinstance(lines, dict) or not lines:
            raise StrokeError(f"style set {where}: style {style!r} must map line ids to lines")
        parsed[style] = [_parse_line(where, style, str(i), e) for i, e in lines.items()]
    return StyleSet.from_strokes(
        parsed, str(data.get("name", "unnamed")), str(data.get("description", "")), where
    )


@lru_cache(maxsize=8)
def _load_cached(path: str, mtime: float) -> StyleSet:
    from ..jsonio import read_json

    data = read_json(path, StrokeError, where=f"style set {path}", advice="fix or re-export it")
    return _parse(data, path)


def load_style_set(path: str | os.PathLike | None = None) -> StyleSet:
    """Load and validate a style set; ``None`` loads the shipped default (generic, jaggy, brushy).

    Raises :class:`StrokeError` naming the file and the first bad line id and style.
    Loaded sets are cached by path and modification time.
    """
    path = Path(path) if path is not None else DEFAULT_STYLE_SET_PATH
    if not path.is_file():
        raise StrokeError(f"style set {path}: file not found; give the path of a style-set JSON")
    return _load_cached(str(path), path.stat().st_mtime)


def amplification_transforms() -> list[tuple[float, float, bool, bool]]:
    """The 96 (scale, angle in degrees, mirrored, reversed) transforms, in amplification order."""
    return list(product(AMPLIFY_SCALES, AMPLIFY_ANGLES, (False, True), (False, True)))


def _matrices() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear maps (96, 2, 2), thickness scales (96,), reversal flags (96,)."""
    mats, scales, reverse = [], [], []
    for scale, angle, mirror, rev in amplification_transforms():
        a = np.radians(angle)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        flip = np.diag([-1.0, 1.0]) if mirror else np.eye(2)
        mats.append(scale * rot @ flip)
        scales.append(scale)
        reverse.append(rev)
    return np.array(mats), np.array(scales), np.array(reverse)


def amplify(strokes: Sequence[Stroke]) -> list[Stroke]:
    """Replicate strokes over the 96 transforms about each stroke's mean point.

    Returns ``96 * len(strokes)`` strokes ordered line-major (all copies of line 0 first); ids get
    a ``#<transform index>`` suffix.
    """
    mats, scales, reverse = _matrices()
    out = []
    for s in strokes:
        centre = s.points.mean(axis=0)
        local = s.points - centre
        for j in range(len(mats)):
            pts = local @ mats[j].T + centre
            thick = s.thickness * scales[j]
            if reverse[j]:
                pts, thick = pts[::-1], thick[::-1]
            out.append(Stroke(pts, thick, id=f"{s.id}#{j}", family=s.family))
    return out


def amplify_controls(control: np.ndarray) -> np.ndarray:
    """Amplify fitted B-spline control points (k, N, 3) → (96 k, N, 3), in :func:`amplify`'s order.

    Fitting commutes with similarity transforms and reversal (see :mod:`.bspline`), so this equals
    fitting the amplified strokes — up to each copy's position, which translation subtracts anyway.
    Transforms act about each line's mean control point.
    """
    control = np.asarray(control, dtype=np.float64)
    mats, scales, reverse = _matrices()
    centre = control[:, :, :2].mean(axis=1, keepdims=True)
    local = control[:, :, :2] - centre
    xy = np.einsum("tij,knj->ktni", mats, local) + centre[:, None]
    thick = control[:, None, :, 2] * scales[None, :, None]
    out = np.concatenate([xy, thick[..., None]], axis=-1)  # (k, 96, N, 3)
    out[:, reverse] = out[:, reverse, ::-1]
    return out.reshape(-1, control.shape[1], 3)
