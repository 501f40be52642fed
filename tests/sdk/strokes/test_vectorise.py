"""Vectorisation: thinning, skeleton tracing, chaining through junctions, spurs, widths."""

from __future__ import annotations

import numpy as np
import pytest
from linestyle.errors import DrawingError
from linestyle.npr.draw import stamp
from linestyle.strokes.vectorise import skeleton_graph, thin, vectorise
from scipy.spatial import cKDTree

SIZE = (256, 256)


def draw_polylines(polylines, width=2.0, size=SIZE):
    a = np.concatenate([p[:-1] for p in polylines])
    b = np.concatenate([p[1:] for p in polylines])
    return stamp(a, b, size, width).render()


def dense(polylines, step=0.25):
    out = []
    for p in polylines:
        s = np.r_[0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
        g = np.arange(0, s[-1] + 1e-9, step)
        out.append(np.column_stack([np.interp(g, s, p[:, 0]), np.interp(g, s, p[:, 1])]))
    return np.vstack(out)


def hausdorff(a, b):
    a, b = dense(a), dense(b)
    return max(cKDTree(a).query(b)[0].max(), cKDTree(b).query(a)[0].max())


def make_polylines():
    """Twenty well separated polylines: straight, curved, cornered, closed, zigzag."""
    t = np.linspace(0, 1, 60)
    lines = []
    for i in range(4):  # straight runs at several angles
        a = np.radians(15 + 40 * i)
        c = np.array([40 + 55 * i, 30.0])
        lines.append(c + np.outer(t - 0.5, [np.cos(a), np.sin(a)]) * 40)
    for i in range(4):  # arcs
        ang = np.pi * (0.2 + 0.9 * t)
        lines.append(np.column_stack([30 + 60 * i + 22 * np.cos(ang), 70 + 22 * np.sin(ang)]))
    for i in range(4):  # corners
        lines.append(np.array([[15 + 60 * i, 120], [45 + 60 * i, 125], [30 + 60 * i, 150.0]]))
    for i in range(4):  # closed loops
        ang = 2 * np.pi * t
        lines.append(np.column_stack([35 + 60 * i + 16 * np.cos(ang), 185 + 11 * np.sin(ang)]))
    for i in range(4):  # zigzags and waves
        x = 12 + 60 * i + 45 * t
        lines.append(np.column_stack([x, 232 + 8 * np.sin(4 * np.pi * t + i)]))
    return lines


def test_thinning_matches_reference_lookup_table():
    morphology = pytest.importorskip("skimage.morphology")
    rng = np.random.default_rng(3)
    blobs = np.zeros((96, 96), bool)
    yy, xx = np.mgrid[:96, :96]
    for _ in range(12):
        cy, cx, r = rng.uniform(8, 88), rng.uniform(8, 88), rng.uniform(2, 9)
        blobs |= (yy - cy) ** 2 + (xx - cx) ** 2 < r * r
    blobs |= draw_polylines(make_polylines(), 5.0)[:96, :96] > 0.5
    np.testing.assert_array_equal(thin(blobs), morphology.thin(blobs))


def test_thinning_gives_one_pixel_lines():
    ink = draw_polylines(make_polylines(), 6.0) >= 0.5
    skel = thin(ink)
    assert skel.sum() > 0 and (skel <= ink).all()
    # No 2×2 block of skeleton pixels survives.
    block = skel[:-1, :-1] & skel[1:, :-1] & skel[:-1, 1:] & skel[1:, 1:]
    assert not block.any()


def test_vectorise_recovers_rendered_polylines():
    lines = make_polylines()
    strokes = vectorise(draw_polylines(lines, 2.0))
    assert abs(len(strokes) - len(lines)) <= 0.1 * len(lines)
    assert hausdorff(lines, [s.points for s in strokes]) <= 1.5
    # Each source polyline is covered by one stroke (no breaks along it).
    tree_ids = np.concatenate([np.full(len(dense([s.points])), i) for i, s in enumerate(strokes)])
    tree = cKDTree(dense([s.points for s in strokes]))
    for line in lines:
        _, hit = tree.query(dense([line]))
        assert len(np.unique(tree_ids[hit])) == 1
    widths = np.concatenate([s.thickness for s in strokes])
    assert abs(np.median(widths) - 2.0) < 0.4


def test_t_junction_continues_the_straighter_branch():
    # A bar bent by 10° at the junction and a stem leaving it at 80°: the bar chains through.
    j = np.array([128.0, 100.0])
    left = j + 70 * np.array([-1.0, 0.0])
    right = j + 70 * np.array([np.cos(np.radians(10)), np.sin(np.radians(10))])
    stem = j + 70 * np.array([np.cos(np.radians(80)), np.sin(np.radians(80))])
    ink = draw_polylines([np.array([left, j, right]), np.array([j, stem])], 2.0)
    strokes = vectorise(ink)
    assert len(strokes) == 2
    ends = [np.array([s.points[0], s.points[-1]]) for s in strokes]
    bar = [i for i, e in enumerate(ends) if min(np.linalg.norm(e - left, axis=1)) < 2.5]
    assert len(bar) == 1
    bar_ends = ends[bar[0]]
    assert min(np.linalg.norm(bar_ends - right, axis=1)) < 2.5
    stem_ends = ends[1 - bar[0]]
    assert min(np.linalg.norm(stem_ends - stem, axis=1)) < 2.5
    # The stem reaches the bar: one of its ends is at the junction.
    assert min(np.linalg.norm(stem_ends - j, axis=1)) < 2.0


def test_crossing_gives_two_straight_strokes():
    a, b = np.array([[40.0, 40], [210, 200]]), np.array([[40.0, 200], [210, 40]])
    strokes = vectorise(draw_polylines([a, b], 2.0))
    assert len(strokes) == 2
    for s in strokes:
        chord = s.points[-1] - s.points[0]
        assert np.linalg.norm(chord) > 220  # each runs corner to corner
        d = np.abs(np.cross(chord / np.linalg.norm(chord), s.points - s.points[0]))
        assert d.max() < 1.5


def test_thick_corner_has_no_spur_and_widths_follow_the_ink():
    corner = np.array([[40.0, 60], [180, 60], [180, 200]])
    for width in (1.5, 3.0, 7.0):
        strokes = vectorise(draw_polylines([corner], width))
        assert len(strokes) == 1, width
        med = np.median(strokes[0].thickness)
        assert abs(med - width) < 0.6, (width, med)


def test_closed_loop_is_one_closed_stroke():
    ang = np.linspace(0, 2 * np.pi, 200)
    circle = np.column_stack([128 + 60 * np.cos(ang), 128 + 60 * np.sin(ang)])
    strokes = vectorise(draw_polylines([circle], 2.0))
    assert len(strokes) == 1
    np.testing.assert_allclose(strokes[0].points[0], strokes[0].points[-1])
    r = np.linalg.norm(strokes[0].points - 128, axis=1)
    assert np.abs(r - 60).max() < 1.0


def test_skeleton_graph_branches_and_junctions():
    skel = np.zeros((9, 9), bool)
    skel[4, 1:8] = True  # bar
    skel[1:4, 4] = True  # stem up
    g = skeleton_graph(skel)
    assert len(g.junctions) == 1
    np.testing.assert_allclose(g.junctions[0], [4, 4])
    assert sorted(len(b) for b in g.branches) == [3, 3, 3]
    assert (g.ends >= 0).sum() == 3  # each branch touches the junction once


def test_empty_drawing_is_a_one_line_error():
    with pytest.raises(DrawingError, match="no ink") as err:
        vectorise(np.zeros((32, 32), np.float32))
    assert "\n" not in str(err.value)
    with pytest.raises(DrawingError, match=r"\(H, W\)"):
        vectorise(np.zeros((3, 32, 32), np.float32))


# --- the batched hot paths give the same bits as the one-at-a-time code they replace ----------
def test_batched_tangents_equal_one_call_each():
    from linestyle.strokes.vectorise import _tangent, _tangents

    rng = np.random.default_rng(3)
    polylines = []
    for i in range(400):
        n = int(rng.integers(1, 30))
        p = np.cumsum(rng.choice([-1.0, 0.0, 1.0], size=(n, 2)), axis=0) + rng.uniform(0, 50, 2)
        if i % 5 == 0:  # a junction centre off the pixel grid, or on the first pixel
            p = np.vstack([p[:1] + rng.uniform(-1, 1, 2) * (i % 2), p])
        polylines.append(p)
    got = _tangents(polylines, 2.0, 8.0)
    want = np.array([_tangent(p, 2.0, 8.0) for p in polylines])
    np.testing.assert_array_equal(got, want)
    assert np.allclose(np.linalg.norm(got[np.abs(got).sum(1) > 0], axis=1), 1.0)


def test_same_point_is_allclose_for_points():
    from linestyle.strokes.bspline import same_point

    rng = np.random.default_rng(1)
    p = rng.uniform(-500, 500, (2000, 2))
    q = p + rng.normal(0, 1, (2000, 2)) * 10.0 ** rng.integers(-12, 1, (2000, 1))
    q[::7] = p[::7]
    got = [same_point(a, b) for a, b in zip(p, q)]
    want = [bool(np.allclose(a, b)) for a, b in zip(p, q)]
    assert got == want and any(got) and not all(got)
