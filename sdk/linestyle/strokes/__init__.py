"""Stroke appearance by example (Freeman, Tenenbaum & Pasztor 2003, "Learning style translation
for the lines of a drawing").

Lines are fitted as curvature-adaptive cubic B-splines of (x, y, thickness)
(:mod:`.bspline`); a style set holds the same lines in several styles (:mod:`.styleset`); a line is
translated into another style by fitting it as a least-squares combination of its K nearest
training lines in its own style and applying the same weights to those lines in the target style
(:mod:`.translation`); :mod:`.render` draws variable-width strokes to SVG and anti-aliased rasters.

>>> import linestyle.strokes as st
>>> out = st.translate(strokes, source="generic", target="brushy", k=6)   # doctest: +SKIP
>>> svg = st.render_svg(out, size=(512, 512))                             # doctest: +SKIP
>>> strokes = st.vectorise(drawing)            # raster (H, W) ink → strokes  # doctest: +SKIP

The shipped default style set (``generic``, ``jaggy``, ``brushy``) is a synthetic stand-in for an
artist-drawn set (:mod:`.stylisers`); see docs/strokes.md.
"""

from __future__ import annotations

from .bspline import (
    DEFAULT_N_CONTROL,
    Stroke,
    curvature_parameter,
    evaluate_bspline,
    fit_bspline,
    resample,
    strokes_from_controls,
    to_beziers,
    turning_angles,
)
from .render import bezier_path_data, outline, rasterise, render_png, render_svg
from .styleset import (
    AMPLIFY_ANGLES,
    AMPLIFY_SCALES,
    DEFAULT_STYLE_SET_PATH,
    StyleSet,
    amplification_transforms,
    amplify,
    amplify_controls,
    load_style_set,
    save_style_set,
)
from .translation import (
    DEFAULT_RCOND,
    MODES,
    StyleTranslator,
    get_translator,
    line_vectors,
    translate,
    translate_controls,
)
from .vectorise import vectorise

__all__ = [
    "AMPLIFY_ANGLES",
    "AMPLIFY_SCALES",
    "DEFAULT_N_CONTROL",
    "DEFAULT_RCOND",
    "MODES",
    "StyleTranslator",
    "get_translator",
    "line_vectors",
    "translate",
    "translate_controls",
    "DEFAULT_STYLE_SET_PATH",
    "Stroke",
    "StyleSet",
    "amplification_transforms",
    "amplify",
    "amplify_controls",
    "bezier_path_data",
    "curvature_parameter",
    "evaluate_bspline",
    "fit_bspline",
    "load_style_set",
    "outline",
    "rasterise",
    "render_png",
    "render_svg",
    "resample",
    "save_style_set",
    "strokes_from_controls",
    "to_beziers",
    "turning_angles",
    "vectorise",
]
