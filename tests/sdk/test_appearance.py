"""Stroke appearance carried from a keyframe (issue 24): synthetic keyframes of known appearance
drawn over generated 2-D shapes; the shapes move and deform, and frames t0 + 6 and t0 + 12 are
restyled from the keyframe at t0 and measured."""

from __future__ import annotations

import json

import numpy as np
import pytest
from linestyle.errors import StrokeError
from linestyle.strokes.appearance import (
    Appearance,
    AppearanceStyler,
    _arc,
    dash_stroke,
    learn_appearance,
    pen_strokes,
)
from linestyle.strokes.bspline import Stroke, fit_bspline, resample
from linestyle.strokes.render import rasterise, render_svg
from linestyle.strokes.vectorise import vectorise

SIZE = (256, 256)
GENERIC = 1.0  # px: the generic (model) line width at 256²


def shapes(t: float = 0.0) -> list[np.ndarray]:
    """Polylines of a 2-D 'shot' at time t: an ellipse, four waves and two arcs that rotate
    (2°/frame), stretch and ripple with t."""
    c = np.array([128.0, 128.0])
    a = np.radians(2.0 * t)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    out = []
    u = np.linspace(0, 2 * np.pi, 200)
    out.append(np.column_stack([c[0] + 80 * np.cos(u) * (1 + 0.01 * t), c[1] + 60 * np.sin(u)]))
    v = np.linspace(-1, 1, 120)
    for k, y in enumerate([30, 50, 210, 230]):
        out.append(np.column_stack([c[0] + 90 * v, y + 8 * np.sin(3 * v + 0.1 * t + k)]))
    w = np.linspace(0, np.pi, 80)
    out.append(np.column_stack([c[0] - 30 + 25 * np.cos(w), c[1] - 10 - 25 * np.sin(w)]))
    out.append(np.column_stack([c[0] + 30 + 20 * np.cos(w), c[1] + 20 + 20 * np.sin(w)]))
    return [(p - c) @ rot.T + c for p in out]


def generic(t: float) -> np.ndarray:
    return rasterise([Stroke(p, GENERIC) for p in shapes(t)], SIZE)


def tapered(p: np.ndarray, width: float, ramp: float = 0.2) -> Stroke:
    s = _arc(p)
    u = s / s[-1]
    return Stroke(p, np.maximum(width * np.minimum(1.0, np.minimum(u, 1 - u) / ramp), 0.05))


def medial_width(drawing: np.ndarray) -> float:
    """Median distance-transform medial width of the strokes ≥ 20 px (the issue's measure)."""
    strokes = [s for s in vectorise(drawing) if s.length >= 20]
    return float(np.median(np.concatenate([s.thickness for s in strokes])))


def run(app: Appearance, times=(6, 12)) -> dict[float, list[Stroke]]:
    styler = AppearanceStyler({0.0: app}, SIZE)
    out = {}
    for t in range(0, max(times) + 1, 3):
        out[t] = styler.style(float(t), vectorise(generic(t)))
    return {t: out[t] for t in times}


@pytest.mark.parametrize("width", [1.0, 2.5, 4.0, 6.0])
def test_width_carries_to_later_frames(width):
    key = rasterise([Stroke(p, width) for p in shapes(0)], SIZE)
    app = learn_appearance(key, generic(0))
    assert app.width == pytest.approx(width, rel=0.1)
    want = medial_width(key)
    for t, strokes in run(app).items():
        got = medial_width(rasterise(strokes, SIZE))
        assert got == pytest.approx(want, rel=0.15), (width, t, got, want)


def test_taper_to_a_point_carries():
    key = rasterise([tapered(p, 5.0) for p in shapes(0)], SIZE)
    app = learn_appearance(key, generic(0))
    assert app.taper_start[2] < 0.4 and app.taper_end[2] < 0.4  # at 5 % of arc length
    for strokes in run(app).values():
        ratios = []
        for s in strokes:
            a = _arc(s.points)
            if a[-1] < 20 or np.allclose(s.points[0], s.points[-1]):
                continue
            med = np.median(s.thickness)
            ends = np.interp([0.05 * a[-1], 0.95 * a[-1]], a, s.thickness)
            ratios.append(ends.max() / med)
        assert len(ratios) >= 4
        assert np.median(ratios) <= 0.35, ratios


def test_untapered_keyframe_keeps_full_ends():
    key = rasterise([Stroke(p, 4.0) for p in shapes(0)], SIZE)
    app = learn_appearance(key, generic(0))
    assert app.taper_start[2] > 0.8 and app.taper_end[2] > 0.8


def _dash_pattern(drawing: np.ndarray, t: float) -> Appearance:
    return learn_appearance(drawing, generic(t))


def test_dashes_carry_with_period_and_duty():
    dashes = []
    for p in shapes(0):
        dashes += dash_stroke(Stroke(p, 2.0), 8.0, 5.0)
    key = rasterise(dashes, SIZE)
    app = learn_appearance(key, generic(0))
    assert app.dashed
    assert app.dash_on == pytest.approx(8.0, abs=1.0) and app.dash_off == pytest.approx(5, abs=1)
    for t, strokes in run(app).items():
        # Measured on the raster drawn from the vectors, like the keyframe.
        back = _dash_pattern(rasterise(strokes, SIZE), t)
        assert back.dashed, t
        period = back.dash_on + back.dash_off
        assert period == pytest.approx(13.0, rel=0.2)
        assert back.dash_on / period == pytest.approx(8 / 13, abs=0.1)
        # Dashes are separate sub-strokes (SVG sub-paths), not a dash array on an outline.
        assert len(strokes) > 5 * len(shapes(t))
        assert "stroke-dasharray" not in render_svg(strokes, SIZE)


def test_solid_keyframe_is_not_dashed():
    app = learn_appearance(rasterise([Stroke(p, 2.0) for p in shapes(0)], SIZE), generic(0))
    assert not app.dashed
    for strokes in run(app).values():
        assert len(strokes) <= len(shapes(0)) + 3


def _centred(strokes):
    c = fit_bspline(resample(strokes), 20)
    c[:, :, :2] -= c[:, :, :2].mean(axis=1, keepdims=True)
    return c


def test_unpaired_ink_is_reported():
    lines = [Stroke(p, 2.0) for p in shapes(0)]
    hatching = [Stroke([[20 + 6 * i, 100], [30 + 6 * i, 150]], 2.0) for i in range(4)]
    app = learn_appearance(rasterise(lines + hatching, SIZE), generic(0))
    alone = learn_appearance(rasterise(lines, SIZE), generic(0))
    assert alone.unpaired_ink < 0.03
    assert 0.04 < app.unpaired_ink < 0.3
    assert "unpaired ink" in app.summary()


def test_json_round_trip_keeps_the_appearance():
    key = rasterise([tapered(p, 4.0) for p in shapes(0)], SIZE)
    app = learn_appearance(key, generic(0))
    text = json.dumps(app.to_dict())
    back = Appearance.from_dict(json.loads(text))
    assert back.width == pytest.approx(app.width, abs=1e-3)
    assert back.amplification == app.amplification
    assert back.source_controls.shape == app.source_controls.shape
    a = AppearanceStyler({0: app}, SIZE).style(6.0, vectorise(generic(6)))
    b = AppearanceStyler({0: back}, SIZE).style(6.0, vectorise(generic(6)))
    assert len(a) == len(b)
    assert medial_width(rasterise(a, SIZE)) == pytest.approx(
        medial_width(rasterise(b, SIZE)), rel=0.05
    )


def test_bad_appearance_json_is_one_clear_error():
    with pytest.raises(StrokeError, match="keyframe at frame 3: not a readable stroke appearance"):
        Appearance.from_dict(
            {"format": "linestyle.appearance", "version": 1}, "keyframe at frame 3"
        )


def test_amplification_is_measured():
    key = rasterise([tapered(p, 4.0) for p in shapes(0)], SIZE)
    app = learn_appearance(key, generic(0))
    errs = app.amplification_errors
    assert set(errs) == {"none", "rotate", "rotate+mirror", "rotate+mirror+reverse"}
    assert all(np.isfinite(v) and v >= 0 for v in errs.values())
    assert errs[app.amplification] == min(errs.values())


def test_pen_pressure_becomes_width_and_direction_is_kept():
    # Pen strokes drawn right to left, heavy at the start and light at the end.
    polys = [p[::-1] if p[-1, 0] > p[0, 0] else p for p in shapes(0)[1:5]]
    pressure = [np.linspace(1.0, 0.3, len(p)) for p in polys]
    pen = pen_strokes(polys, pressure, max_width=5.0)
    app = learn_appearance(pen, generic(0), size=SIZE)
    assert app.direction_known and app.direction[0] < -0.9
    assert (
        "reverse" not in app.amplification
        and "rotate+mirror+reverse" not in app.amplification_errors
    )
    assert app.width == pytest.approx(5.0 * 0.65, rel=0.15)
    for strokes in run(app).values():
        for s in strokes:
            if s.length < 100 or abs(s.points[0, 0] - s.points[-1, 0]) < 50:  # closed / arcs
                continue
            # Runs right to left like the pen, heavier at its start.
            assert s.points[0, 0] > s.points[-1, 0]
            n = len(s.thickness)
            assert s.thickness[: n // 5].mean() > s.thickness[-n // 5 :].mean()


def test_two_keyframes_interpolate_width():
    thin = learn_appearance(rasterise([Stroke(p, 2.0) for p in shapes(0)], SIZE), generic(0))
    thick = learn_appearance(rasterise([Stroke(p, 6.0) for p in shapes(12)], SIZE), generic(12))
    styler = AppearanceStyler({0.0: thin, 12.0: thick}, SIZE)
    widths = {}
    for t in (0, 3, 6, 9, 12):
        widths[t] = np.median(
            np.concatenate([s.thickness for s in styler.style(float(t), vectorise(generic(t)))])
        )
    assert widths[0] == pytest.approx(2.0, rel=0.15)
    assert widths[12] == pytest.approx(6.0, rel=0.15)
    assert widths[6] == pytest.approx(4.0, rel=0.2)
    assert widths[0] < widths[3] < widths[6] < widths[9] < widths[12]


def test_output_size_scales_the_appearance():
    key = rasterise([Stroke(p, 4.0) for p in shapes(0)], SIZE)
    app = learn_appearance(key, generic(0))
    styler = AppearanceStyler({0.0: app}, (512, 512))
    big = [Stroke(p * 2, 2.0) for p in shapes(6)]
    out = styler.style(6.0, vectorise(rasterise(big, (512, 512))))
    assert np.median(np.concatenate([s.thickness for s in out])) == pytest.approx(8.0, rel=0.15)


def test_embedding_input_is_the_keyframe_redrawn_at_training_width():
    from linestyle.embed import prepare_drawing, stroke_width

    # Overlapping thick (4.6 px) strokes: a grey erosion broke them into fragments.
    lines = [Stroke(p, 4.6) for p in shapes(0)] + [Stroke([[40, 60], [220, 200]], 4.6)]
    key = rasterise(lines, SIZE)
    out = prepare_drawing(key, 1.0)
    assert stroke_width(out) == pytest.approx(1.0, abs=0.5)
    # A faithful copy: every stroke is still there, in one piece, where it was.
    ref = rasterise([s.replace(thickness=np.full(len(s), 1.0)) for s in lines], SIZE)
    from scipy import ndimage

    near_ref = ndimage.distance_transform_edt(ref < 0.5)
    near_out = ndimage.distance_transform_edt(out < 0.5)
    assert np.mean(near_out[ref >= 0.5] <= 1.5) >= 0.97  # nothing lost or broken
    assert np.percentile(near_ref[out >= 0.5], 99) <= 1.5  # nothing invented


def test_keyframes_and_sidecar_carry_the_appearance(tmp_path):
    from linestyle.keyframes import Keyframes
    from linestyle.strokes.appearance import appearances_of

    app = learn_appearance(rasterise([Stroke(p, 4.0) for p in shapes(0)], SIZE), generic(0))
    keys = Keyframes()
    keys.add(0.0, np.zeros(4, np.float32), appearance=app)
    keys.add(10.0, np.ones(4, np.float32))
    back = Keyframes.from_json(keys.to_json())
    assert back == keys
    got = appearances_of(back)
    assert list(got) == [0.0] and got[0.0].width == pytest.approx(app.width, abs=1e-3)

    from linestyle import usd as lsu
    from linestyle.testing.stages import write_turntable

    shot = write_turntable(tmp_path / "shot.usda", frames=12)
    lsu.save_keyframes(shot, keys)
    stored = lsu.load_keyframes(shot)
    assert appearances_of(stored)[0.0].to_dict() == app.to_dict()
    assert stored[10.0].appearance is None


@pytest.mark.parametrize("style,other", [("jaggy", "brushy"), ("brushy", "jaggy")])
def test_wobble_of_a_restyled_keyframe_carries(style, other):
    from linestyle.strokes.translation import translate

    key = rasterise(translate(vectorise(generic(0)), target=style), SIZE)
    app = learn_appearance(key, generic(0))
    styler = AppearanceStyler({0.0: app}, SIZE)
    for t in (0, 3, 6):
        out = styler.style(float(t), vectorise(generic(t)))
    lines = styler.last_input  # this frame's generic lines, as tracked (same order as out)
    mine = _centred(out)
    near_own = np.linalg.norm(mine - _centred(translate(lines, target=style)), axis=-1).mean(1)
    near_other = np.linalg.norm(mine - _centred(translate(lines, target=other)), axis=-1).mean(1)
    long_ = np.array([s.length for s in lines]) >= 20
    assert np.mean((near_own < near_other)[long_]) >= 0.8


def _rotating(t: float) -> np.ndarray:
    c = np.array([128.0, 128.0])
    a = np.radians(1.5 * t)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return rasterise([Stroke((p - c) @ rot.T + c, GENERIC) for p in shapes(0)], SIZE)


def _rotation_field(degrees: float) -> np.ndarray:
    a = np.radians(degrees)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    ys, xs = np.mgrid[0:256, 0:256] + 0.5
    p = np.stack([xs - 128, ys - 128], -1)
    return (p @ rot.T - p).astype(np.float32)


@pytest.mark.parametrize("kind", ["jaggy", "dashed"])
def test_restyled_sequence_flickers_no_more_than_the_generic_one(kind):
    from linestyle.metrics import flicker_sequence
    from linestyle.strokes.translation import translate

    frames = [_rotating(t) for t in range(13)]
    back = [_rotation_field(-1.5)] * 12  # frame t+1 → t
    if kind == "jaggy":
        key = rasterise(translate(vectorise(frames[0]), target="jaggy"), SIZE)
    else:
        key = rasterise(sum((dash_stroke(Stroke(p, 2.0), 8, 5) for p in shapes(0)), []), SIZE)
    styler = AppearanceStyler({0.0: learn_appearance(key, frames[0])}, SIZE)
    forward = _rotation_field(1.5)
    out = [
        rasterise(styler.style(float(t), vectorise(f), None if t == 0 else forward), SIZE)
        for t, f in enumerate(frames)
    ]
    unstyled = flicker_sequence(frames, back)
    assert flicker_sequence(out, back) <= 1.2 * unstyled


def test_faint_generated_drawings_are_vectorised_whole():
    # A model's drawing is often grey along whole lines: a fixed ½ threshold loses them.
    key = rasterise([Stroke(p, 4.0) for p in shapes(0)], SIZE)
    app = learn_appearance(key, generic(0) * 0.45)
    assert app.paired_strokes >= len(shapes(0)) and app.unpaired_ink < 0.05
    styler = AppearanceStyler({0.0: app}, SIZE)
    out = styler.drawing(generic(6) * 0.45, None, 6.0)
    assert sum(s.length for s in out) >= 0.9 * sum(s.length for s in vectorise(generic(6)))
    assert medial_width(rasterise(out, SIZE)) == pytest.approx(medial_width(key), rel=0.15)


def test_a_line_fading_along_its_length_is_one_stroke():
    # The model's lines are often crisp on one side of a shape and grey on the other: each line
    # is cut at half its own ink level, not at one level for the whole frame.
    from linestyle.strokes.appearance import generated_strokes, line_ink

    x = np.linspace(30.0, 226.0, 200)
    line = Stroke(np.column_stack([x, 128 + 20 * np.sin(x / 30.0)]), 1.5)
    fade = np.clip((x - 30.0) / 196.0, 0, 1)  # ink 1 at the left end, 0.3 at the right
    drawing = rasterise([line], SIZE) * np.interp(
        np.arange(256) + 0.5, x, 1.0 - 0.7 * fade, left=1.0, right=0.3
    )[None, :].astype(np.float32)
    assert len([s for s in vectorise(drawing, threshold=0.5) if s.length >= 20]) != 1 or (
        max(s.length for s in vectorise(drawing, threshold=0.5)) < 0.8 * line.length
    )  # a fixed ½ loses the grey half
    strokes = generated_strokes(drawing)
    assert max(s.length for s in strokes) >= 0.95 * line.length
    # A drawing at full ink is cut exactly as at ½ ...
    crisp = rasterise([Stroke(p, 2.5) for p in shapes(0)], SIZE)
    assert np.array_equal(line_ink(crisp) >= 0.5, crisp >= 0.5)
    # ... and two 1-px lines 3 px apart stay two lines.
    pair = rasterise([Stroke(np.column_stack([x, y + 0.0 * x]), 1.0) for y in (100.3, 103.3)], SIZE)
    assert len([s for s in generated_strokes(pair) if s.length >= 100]) == 2


def test_registration_offset_of_the_keyframe_is_not_style():
    # A keyframe traced 3 px beside the generic lines (a hand, or other lines than the model
    # draws): the later frames' lines stay about as near their generic lines as with a keyframe
    # traced on them, not bent by the offset (before: +0.95 px, mean over the line).
    def deviation(offset):
        key_strokes = []
        for p in shapes(0):
            t = np.gradient(p, axis=0)
            n = np.column_stack([-t[:, 1], t[:, 0]]) / np.linalg.norm(t, axis=1, keepdims=True)
            key_strokes.append(Stroke(p + offset * n, 2.0))
        app = learn_appearance(rasterise(key_strokes, SIZE), generic(0))
        styler = AppearanceStyler({0.0: app}, SIZE)
        for t in (0, 3, 6):
            out = styler.style(float(t), vectorise(generic(t)))
        lines = styler.last_input
        dev = np.linalg.norm(_centred(out)[..., :2] - _centred(lines)[..., :2], axis=-1).mean(1)
        return float(np.median(dev[np.array([s.length for s in lines]) >= 20]))

    assert deviation(3.0) <= deviation(0.0) + 0.5


def test_dashes_on_a_closed_line_move_with_it():
    # A dashed closed loop whose length is no multiple of the period: its start is rolled to
    # where the last start went, and the dashes must not jump by (length mod period).
    from linestyle.strokes.coherence import warp_points

    frames = [_rotating(t) for t in range(7)]
    key = rasterise(sum((dash_stroke(Stroke(p, 2.0), 8, 5.5) for p in shapes(0)), []), SIZE)
    app = learn_appearance(key, frames[0])
    assert app.dashed
    styler = AppearanceStyler({0.0: app}, SIZE)
    forward = _rotation_field(1.5)
    previous, moved = None, []
    for t, f in enumerate(frames):
        out = styler.style(float(t), vectorise(f), None if t == 0 else forward)
        centres = {}  # stroke id → its dashes' middle points
        for s in out:
            centres.setdefault(s.id.split(".")[0], []).append(s.points[len(s.points) // 2])
        if previous is not None:
            for sid, pts in centres.items():
                if sid in previous:  # each last dash, moved, against the nearest dash now
                    p = warp_points(np.array(previous[sid]), forward)
                    d = np.linalg.norm(p[:, None] - np.array(pts)[None], axis=-1).min(axis=1)
                    moved.append(d)
        previous = centres
    moved = np.concatenate(moved[len(centres) :])  # frame 1 takes up the keyframe's phase
    assert np.quantile(moved, 0.95) <= 1.5


def test_a_keyframe_drawn_without_wobble_adds_none():
    # A plain 4-px keyframe's K-NN offsets are tracing noise (≈ 0.4 px RMS between two traced
    # rasters): they are left out, so later lines lie on their generic lines (which is what
    # kept a 1-px keyframe's Spot frames at 1.69× the model's flicker); a jaggy keyframe's
    # wobble stays.
    from linestyle.strokes.translation import translate

    plain = learn_appearance(rasterise([Stroke(p, 4.0) for p in shapes(0)], SIZE), generic(0))
    jaggy = learn_appearance(
        rasterise(translate(vectorise(generic(0)), target="jaggy"), SIZE), generic(0)
    )
    assert plain.wobble_gain == 0.0 and jaggy.wobble_gain >= 0.8

    def deviation(app):
        styler = AppearanceStyler({0.0: app}, SIZE)
        for t in (0, 3, 6):
            out = styler.style(float(t), vectorise(generic(t)))
        lines = styler.last_input
        d = np.linalg.norm(_centred(out)[..., :2] - _centred(lines)[..., :2], axis=-1).mean(1)
        return float(np.median(d[np.array([s.length for s in lines]) >= 20]))

    assert deviation(plain) <= 0.15
    assert deviation(jaggy) >= 0.5


def test_traced_lines_follow_the_drawing_below_a_pixel():
    # A 1-px line moving down 0.1 px per frame: the trace of the raster alone sits on the pixel
    # grid (moves in ½-px steps); centred on the ink it follows the line.
    from linestyle.strokes.appearance import generated_strokes

    x = np.linspace(20.0, 236.0, 100)
    errors, raw = [], []
    for k in range(10):
        y = 100.2 + 0.1 * k + 6 * np.sin(x / 40.0)
        drawing = rasterise([Stroke(np.column_stack([x, y]), 1.0)], SIZE)
        for strokes, into in (
            (generated_strokes(drawing, centre=True), errors),
            (vectorise(drawing), raw),
        ):
            s = max(strokes, key=lambda s: s.length)
            inner = (s.points[:, 0] > 30) & (s.points[:, 0] < 226)
            want = np.interp(s.points[inner, 0], x, y)
            into.append(np.abs(s.points[inner, 1] - want).mean())
    assert np.mean(errors) <= 0.1 < np.mean(raw)


def test_dashes_stay_on_the_surface_when_stroke_identity_breaks():
    # The vectoriser splits lines at other places from frame to frame (on a turntable about
    # half of the strokes get a new track): a new track must take up the dashes where the last
    # frame had them (moved with the surface), not start the pattern afresh from its new start.
    from linestyle.strokes.coherence import warp_points

    frames = [_rotating(t) for t in range(7)]
    key = rasterise(sum((dash_stroke(Stroke(p, 2.0), 8, 5) for p in shapes(0)), []), SIZE)
    app = learn_appearance(key, frames[0])
    assert app.dashed
    styler = AppearanceStyler({0.0: app}, SIZE)
    forward = _rotation_field(1.5)
    rng = np.random.default_rng(0)
    previous, moved = None, []
    for t, f in enumerate(frames):
        strokes = []
        for s in vectorise(f):  # each line cut in two at a new place every frame
            k = int(rng.integers(len(s.points) // 4, 3 * len(s.points) // 4 + 1))
            strokes += [s.replace(points=s.points[: k + 1], thickness=s.thickness[: k + 1])]
            strokes += [s.replace(points=s.points[k:], thickness=s.thickness[k:])]
        out = styler.style(float(t), strokes, None if t == 0 else forward)
        mids = np.array([s.points[len(s.points) // 2] for s in out if s.length >= 4])
        if previous is not None and t >= 2:  # frame 1 takes up the keyframe's phase
            d = np.linalg.norm(warp_points(previous, forward)[:, None] - mids[None], axis=-1)
            moved.append(d.min(axis=1))
        previous = mids
    assert np.quantile(np.concatenate(moved), 0.9) <= 1.5
