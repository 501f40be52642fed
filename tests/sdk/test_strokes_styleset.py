"""Style sets: file format, validation errors, amplification (Freeman 2003 §4) and the default set."""

from __future__ import annotations

import json

import numpy as np
import pytest
from linestyle.errors import LineStyleError, StrokeError
from linestyle.strokes import (
    DEFAULT_STYLE_SET_PATH,
    Stroke,
    StyleSet,
    amplification_transforms,
    amplify,
    amplify_controls,
    fit_bspline,
    load_style_set,
)
from linestyle.strokes.stylisers import make_default_style_set
from linestyle.strokes.translation import line_vectors


def _tiny_set() -> StyleSet:
    a = Stroke([[0, 0], [10, 0], [20, 5]], 2.0, id="a")
    b = Stroke([[0, 0], [0, 10], [5, 20], [9, 22]], [1, 2, 3, 2], id="b")
    a2 = a.replace(thickness=np.full(3, 5.0))
    b2 = b.replace(points=b.points * 1.1)
    return StyleSet.from_strokes({"plain": [a, b], "bold": [b2, a2]}, name="tiny")


def test_default_set_has_three_styles_of_the_same_lines():
    ss = load_style_set()
    assert ss.style_names == ("generic", "jaggy", "brushy")
    assert len(ss) >= 100
    assert "SYNTHETIC" in ss.description
    for name in ss.style_names:
        assert [s.id for s in ss.style(name)] == list(ss.ids)
    families = {s.family for s in ss.style("generic")}
    assert {"straight", "arc", "corner", "loop", "wave", "zigzag"} <= families


def test_default_set_file_is_reproducible_from_the_stylisers():
    shipped = json.loads(DEFAULT_STYLE_SET_PATH.read_text())
    rebuilt = json.loads(json.dumps(make_default_style_set().to_json()))
    assert rebuilt == shipped


def test_save_load_round_trip(tmp_path):
    ss = _tiny_set()
    path = ss.save(tmp_path / "tiny.json")
    back = load_style_set(path)
    assert back.style_names == ("plain", "bold") and back.ids == ("a", "b")
    np.testing.assert_allclose(back.style("bold")[0].points, ss.style("bold")[0].points)
    np.testing.assert_allclose(back.style("plain")[1].thickness, [1, 2, 3, 2])


def _write(tmp_path, data) -> str:
    path = tmp_path / "set.json"
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return str(path)


def _valid():
    line = {"points": [[0, 0], [1, 1], [2, 0]], "thickness": [1, 1, 1]}
    data = {
        "format": "linestyle.styleset",
        "version": 1,
        "styles": {"generic": {"L1": line, "L2": line}, "ink": {"L1": line, "L2": line}},
    }
    return json.loads(json.dumps(data))  # no shared sub-objects


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d["styles"]["ink"].pop("L2"), "style 'ink' has no line 'L2'"),
        (lambda d: d["styles"]["ink"].update(L9=d["styles"]["ink"]["L1"]), "line 'L9' that style"),
        (lambda d: d["styles"]["ink"]["L2"].update(points=[[0, 0]]), "line 'L2' of style 'ink'"),
        (
            lambda d: d["styles"]["ink"].update(
                L2={"points": [[0, 0], [1, 1]], "thickness": [1, 2, 3]}
            ),
            "line 'L2' of style 'ink': 3 thickness values for 2 points",
        ),
        (
            lambda d: d["styles"]["generic"].update(L1={"points": "abc"}),
            "line 'L1' of style 'generic'",
        ),
        (lambda d: d["styles"]["generic"].update(L1=[1, 2]), "line 'L1' of style 'generic' is not"),
        (lambda d: d.update(format="svg"), "not a style set"),
        (lambda d: d.update(version=7), "format version 7"),
        (lambda d: d.update(styles={}), "'styles' must map"),
    ],
)
def test_malformed_files_name_the_bad_line(tmp_path, mutate, message):
    data = _valid()
    mutate(data)
    with pytest.raises(StrokeError, match=message) as err:
        load_style_set(_write(tmp_path, data))
    assert "\n" not in str(err.value) and "set.json" in str(err.value)
    assert isinstance(err.value, LineStyleError)


def test_unreadable_files(tmp_path):
    with pytest.raises(StrokeError, match="not valid JSON"):
        load_style_set(_write(tmp_path, "{oops"))
    with pytest.raises(StrokeError, match="file not found"):
        load_style_set(tmp_path / "missing.json")


def test_unknown_style_lists_the_known_ones():
    with pytest.raises(StrokeError, match="unknown style 'wobbly'; choose one of: plain, bold"):
        _tiny_set().style("wobbly")


def test_amplification_yields_96_copies():
    """Acceptance: 6 scales × 4 rotations × mirror × 2 directions = 96 copies per line."""
    ss = _tiny_set()
    assert len(amplification_transforms()) == 96
    out = ss.amplify("plain")
    assert len(out) == 96 * len(ss)
    copies = out[:96]
    scales = sorted({round(float(c.thickness[0] / 2.0), 3) for c in copies})
    assert scales == [0.3, 0.5, 0.7, 1.0, 1.4, 2.0]
    # Each copy is a similarity of the original (lengths scale with the thickness).
    base = ss.style("plain")[0]
    for c in copies:
        assert c.length == pytest.approx(base.length * c.thickness[0] / 2.0)
    # Both directions are present: half the copies start where the original ends (up to transform).
    ends = np.array([np.linalg.norm(c.points[0] - c.points.mean(0)) for c in copies])
    d_start = np.linalg.norm(base.points[0] - base.points.mean(0))
    d_end = np.linalg.norm(base.points[-1] - base.points.mean(0))
    scale = np.array([c.thickness[0] / 2.0 for c in copies])
    assert np.isclose(ends, d_start * scale).sum() == 48
    assert np.isclose(ends, d_end * scale).sum() == 48
    # All 96 copies are distinct lines.
    vec, _ = line_vectors(fit_bspline(copies))
    dist = np.linalg.norm(vec[:, None] - vec[None], axis=-1)
    assert (dist + np.eye(96) * 1e9).min() > 1e-3


def test_amplify_controls_equals_fitting_amplified_strokes():
    ss = _tiny_set()
    strokes = ss.style("plain")
    fast, _ = line_vectors(amplify_controls(fit_bspline(strokes)))
    ref, _ = line_vectors(fit_bspline(amplify(strokes)))
    np.testing.assert_allclose(fast, ref, atol=1e-6)


def test_subset_and_with_style():
    ss = _tiny_set()
    sub = ss.subset(["b"])
    assert sub.ids == ("b",) and sub.style("bold")[0].id == "b"
    more = ss.with_style("third", [s.replace(points=s.points + 1) for s in ss.style("plain")])
    assert more.style_names == ("plain", "bold", "third")
    with pytest.raises(StrokeError, match="style 'third' has no line 'b'"):
        ss.with_style("third", [ss.style("plain")[0]])
    with pytest.raises(StrokeError, match="line id 'a' appears twice"):
        StyleSet.from_strokes({"x": [ss.style("plain")[0]] * 2})
