"""NPR line families from 3D: contours, boundaries, suggestive contours, ridges, valleys, apparent
ridges, creases and material boundaries — object-space lines with hidden-line removal, drawn as
anti-aliased strokes or written as SVG.

>>> import linestyle as ls
>>> seq = ls.open_stage("examples/shots/teapot_turntable.usdc")               # doctest: +SKIP
>>> lines = ls.npr.extract(seq, 0, (512, 512))                                # doctest: +SKIP
>>> ink = ls.npr.draw(lines.select({"contours": 0, "ridges": 1}))             # doctest: +SKIP
>>> svg = ls.npr.to_svg(lines)                                                # doctest: +SKIP
>>> layers = ls.npr.layers(seq, 0, (512, 512))   # "contours", "sc0".."sc3", "rv0".., "ar0"..  # doctest: +SKIP

Levels: 0 = most lines … 3 = fewest, fixed once per sequence (:mod:`linestyle.npr.levels`).
"""

from __future__ import annotations

from .draw import default_width, draw, to_svg
from .extract import DEFAULT_LINES, LAYERS, LINE_CHOICES, Layers, extract, layers
from .levels import Levels
from .lineset import FAMILIES, LEVELS, LineSet

__all__ = [
    "DEFAULT_LINES",
    "FAMILIES",
    "LAYERS",
    "LEVELS",
    "LINE_CHOICES",
    "Layers",
    "Levels",
    "LineSet",
    "default_width",
    "draw",
    "extract",
    "layers",
    "to_svg",
]
