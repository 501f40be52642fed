"""Stroke identity across frames: warping, matching, tracking, sticky style neighbours."""

from __future__ import annotations

import numpy as np
import pytest
from linestyle.strokes import Stroke
from linestyle.strokes.coherence import StrokeTracker, match_strokes, warp_points
from linestyle.strokes.pipeline import Restyler


def arc(cx, cy, r, a0, a1, n=80):
    t = np.linspace(a0, a1, n)
    return np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])


def test_warp_points_samples_motion_and_fills_background():
    motion = np.full((32, 32, 2), np.nan, np.float32)
    motion[:, :16] = (3.0, -1.0)  # only the left half has surface motion
    pts = np.array([[4.5, 10.5], [20.5, 10.5]])  # second point is on background
    np.testing.assert_allclose(warp_points(pts, motion), pts + [3.0, -1.0], atol=1e-5)
    np.testing.assert_allclose(warp_points(pts, None), pts)


def test_match_follows_motion_direction_and_order():
    prev = [
        Stroke(arc(60, 60, 30, 0, 2.5)),
        Stroke(np.array([[10.0, 120], [120, 120]])),
        Stroke(arc(150, 60, 20, 0, 6.0)),
    ]
    shift = np.array([6.0, 2.0])  # more than the matching radius
    motion = np.zeros((200, 200, 2), np.float32)
    motion[...] = shift
    cur = [
        Stroke(prev[2].points + shift),
        Stroke((prev[0].points + shift)[::-1]),  # drawn the other way
        Stroke(prev[1].points + shift),
        Stroke(np.array([[10.0, 180], [90, 190]])),  # new
    ]
    m = match_strokes(prev, cur, motion)
    got = dict(zip(m.current.tolist(), m.previous.tolist()))
    assert got == {0: 2, 1: 0, 2: 1}
    rev = dict(zip(m.current.tolist(), m.reversed.tolist()))
    assert rev == {0: False, 1: True, 2: False}
    assert (m.overlap > 0.9).all()
    # Without the motion the shifted strokes are too far to match.
    assert len(match_strokes(prev, cur, None).current) == 0


def test_tracker_keeps_identity_direction_seed_and_boil_drops_it():
    frames = [
        [
            Stroke(arc(100, 100, 40 + f, 0.2, 2.8), family="arc"),
            Stroke(np.array([[20.0, 20], [180, 30]]), family="line"),
        ]
        for f in range(4)
    ]
    frames[2] = [frames[2][1], frames[2][0].replace(points=frames[2][0].points[::-1])]
    tracker = StrokeTracker()
    names, seeds = [], []
    for strokes in frames:
        out, tracks = tracker.update(strokes)
        names.append(sorted(s.id for s in out))
        seeds.append({s.id: t.seed for s, t in zip(out, tracks)})
        (arc_out,) = [s for s in out if s.family == "arc"]
        assert arc_out.points[0, 0] > arc_out.points[-1, 0]  # kept running the same way
    assert all(n == names[0] for n in names)
    assert all(s == seeds[0] for s in seeds)
    boiled = StrokeTracker(boil=True)
    ids = [sorted(s.id for s in boiled.update(f)[0]) for f in frames]
    assert len({i for frame in ids for i in frame}) == 2 * len(frames)


def test_restyler_keeps_style_neighbours_of_a_slowly_changing_stroke():
    def frames():
        for f in range(8):
            yield [Stroke(arc(128, 128, 50 + 0.4 * f, 0.3, 2.2 + 0.01 * f), 2.0)]

    def neighbours(boil):
        r = Restyler("jaggy", boil=boil)
        out = []
        for strokes in frames():
            styled = r.strokes(strokes)
            out.append(r.tracker._previous_tracks[0].state["neighbours"].copy())
            assert len(styled) == 1 and styled[0].length > 50
        return out, r

    kept, r = neighbours(False)
    assert all(np.array_equal(kept[0], n) for n in kept)
    assert r.neighbour_changes == 0
    fresh, _ = neighbours(True)
    # Translated afresh, the nearest sets of the same shapes change along the way.
    assert any(not np.array_equal(fresh[0], n) for n in fresh)


@pytest.fixture(scope="module")
def turntable(shots):
    import linestyle as ls
    from linestyle.npr import draw, extract
    from linestyle.strokes.pipeline import SequenceMotion

    seq = ls.open_stage(shots / "spot_turntable.usdc")
    size = (256, 256)
    times = seq.time_codes[:4]
    inks = [draw(extract(seq, t, size, lines=("contours",))) for t in times]
    motion = SequenceMotion(seq, size)
    mvs = [motion(times[i - 1], times[i]) for i in range(1, len(times))]
    back = [motion(times[i], times[i - 1]) for i in range(1, len(times))]
    motion.close()
    return inks, mvs, back


def test_matched_strokes_keep_identity_over_a_turntable(turntable):
    from linestyle.strokes.vectorise import vectorise

    inks, mvs, _ = turntable
    assert all(np.isfinite(mv).any() and np.nanmax(np.abs(mv)) > 0.5 for mv in mvs)
    strokes = [vectorise(ink) for ink in inks]

    def kept_fractions(use_motion):
        tracker, prev, fractions, lives = StrokeTracker(), None, [], {}
        for i, frame in enumerate(strokes):
            out, _ = tracker.update(frame, mvs[i - 1] if (i and use_motion) else None)
            if prev is not None:
                total = sum(s.length for s in out)
                fractions.append(sum(s.length for s in out if s.id in prev) / total)
            prev = {s.id for s in out}
            for s in out:
                lives.setdefault(s.id, []).append(s.length)
        return np.array(fractions), lives

    kept, lives = kept_fractions(True)
    # Most of the drawn line length keeps its identity from frame to frame, although the
    # vectorised contours split and merge as the cow turns ...
    assert kept.mean() > 0.8 and kept.min() > 0.6, kept
    # ... the longest stroke keeps it over every frame ...
    longest = max(lives, key=lambda k: max(lives[k]))
    assert len(lives[longest]) == len(inks)
    # ... and it is the motion vectors that make it: without them much less is matched.
    unwarped, _ = kept_fractions(False)
    assert kept.mean() > 1.5 * unwarped.mean()


def test_coherent_restyle_flickers_less_than_boiling(turntable):
    from linestyle.metrics import flicker
    from linestyle.strokes import rasterise

    inks, mvs, back = turntable
    size = (inks[0].shape[1], inks[0].shape[0])
    scores = {}
    for boil in (False, True):
        r = Restyler("brushy", boil=boil)
        out = [
            rasterise(r.drawing(ink, mvs[i - 1] if i else None), size) for i, ink in enumerate(inks)
        ]
        scores[boil] = np.mean(
            [flicker(out[i - 1], out[i], back[i - 1]) for i in range(1, len(out))]
        )
    assert scores[False] < 0.9 * scores[True], scores
