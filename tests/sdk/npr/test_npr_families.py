"""Acceptance of the line families on analytic shapes (issue 5): contours, suggestive contours,
ridges, valleys, apparent ridges, creases, visibility, levels, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from linestyle import npr
from linestyle.npr.context import FrameContext
from linestyle.npr.curves import segment_starts
from linestyle.npr.extract import curve_levels, family_curves
from linestyle.npr.levels import for_sequence
from linestyle.testing import shapes
from linestyle.testing.frames import FrameSequence, look_at, mesh_frame

SIZE = (256, 256)
FOCAL_PX = 50.0 / 36.0 * 256  # focal length 50, aperture 36 over 256 px


def _seq(vertices, faces, eye, target=(0, 0, 0), up=(0, 1, 0), ranges=None):
    cam = look_at(eye, target=target, up=up)
    return FrameSequence([mesh_frame(vertices, faces, cam, ranges=ranges)])


def _drawn_points(seq, family, level=0):
    """World positions of the start points of the segments of ``family`` drawn at ``level``
    (before visibility)."""
    frame = seq.frame(0)
    ctx = FrameContext(frame, for_sequence(seq), seq.cache)
    (curves,) = [c for c in family_curves(ctx, [family]) if c.family == family]
    (seg_level,) = curve_levels(ctx, [curves])
    starts = segment_starts(curves.offsets, len(curves.points))
    return curves.points[starts[seg_level >= level]]


@pytest.fixture(scope="module")
def sphere():
    s = shapes.icosphere(1.0, 5)
    seq = _seq(s.vertices, s.faces, (0.0, 0.0, 4.0))
    return seq, npr.extract(seq, 0, SIZE, lines=npr.DEFAULT_LINES)


def test_sphere_contour_is_the_projected_circle(sphere):
    _, lines = sphere
    contour = lines.of("contours")
    assert len(contour) == 1 and contour.closed[0]
    radius = FOCAL_PX * 1.0 / np.sqrt(4.0**2 - 1.0**2)
    r = np.linalg.norm(contour.points - 128.0, axis=1)
    assert np.abs(r - radius).max() < 1.0
    assert abs(contour.length()[0] - 2 * np.pi * radius) < 2.0


def test_sphere_has_no_suggestive_contours_ridges_or_valleys(sphere):
    _, lines = sphere
    for family in ("suggestive", "ridges", "valleys"):
        assert len(lines.at_level(family, 0)) == 0, family


def test_sphere_apparent_ridges_coincide_with_contour(sphere):
    _, lines = sphere
    radius = FOCAL_PX / np.sqrt(15.0)
    apparent = lines.at_level("apparent", 0)
    assert len(apparent) > 0
    r = np.linalg.norm(apparent.points - 128.0, axis=1)
    assert np.abs(r - radius).max() < 1.5
    assert apparent.length().sum() > 0.8 * 2 * np.pi * radius


def test_torus_oblique_has_suggestive_contours_on_its_inner_side():
    t = shapes.torus(1.0, 0.35, 160, 80)
    seq = _seq(t.vertices, t.faces, (0.0, 6.0, 3.0), up=(0, 0, 1))
    lines = npr.extract(seq, 0, SIZE, lines=("contours", "suggestive"))
    sc = lines.at_level("suggestive", 0)
    assert len(sc) >= 1 and sc.length().sum() > 10.0
    points = _drawn_points(seq, "suggestive")
    # inner side: closer to the axis than the tube's centre circle (negative Gaussian curvature)
    rho = np.linalg.norm(points[:, :2], axis=1)
    assert len(points) and (rho < 1.0).all()


def test_torus_from_straight_above_has_no_suggestive_contours():
    t = shapes.torus(1.0, 0.35, 160, 80)
    seq = _seq(t.vertices, t.faces, (0.0, 0.0, 7.0))
    lines = npr.extract(seq, 0, SIZE, lines=("contours", "suggestive"))
    assert len(lines.of("suggestive")) == 0
    assert len(lines.of("contours")) == 2  # outer and inner circle


@pytest.fixture(scope="module")
def superellipsoid():
    s = shapes.superellipsoid((1.0, 1.0, 1.0), 0.3, 0.3, 64, 128)
    seq = _seq(s.vertices, s.faces, (3.0, 2.4, 4.2))
    return s, seq, npr.extract(seq, 0, SIZE, lines=("contours", "ridges", "valleys"))


def test_superellipsoid_ridges_along_rounded_edges_not_on_flat_faces(superellipsoid):
    s, seq, lines = superellipsoid
    ridges = lines.at_level("ridges", 0)
    assert ridges.length().sum() > 200.0  # the visible rounded edges, in pixels
    seg_points = _drawn_points(seq, "ridges")
    assert len(seg_points) > 0
    # points of drawn segments: at least two coordinates far from 0 (an edge or a corner), never
    # the middle of a face (one coordinate near ±1, the two others small)
    big = (np.abs(seg_points) > 0.75).sum(axis=1)
    assert (big >= 2).all()
    assert len(lines.at_level("valleys", 0)) == 0


def test_concave_crease_has_valleys_and_creases():
    # a V-shaped sheet z = 0.6 |x| seen from above at an angle: the fold is concave
    n = 41
    faces = shapes.grid_faces(n, n, wrap_u=False, wrap_v=False)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x, y = i.ravel() / (n - 1) * 2 - 1, j.ravel() / (n - 1) * 2 - 1
    vertices = np.stack([x, y, 0.6 * np.abs(x)], axis=1)
    seq = _seq(vertices, faces, (0.0, -3.0, 4.0), up=(0, 0, 1))
    lines = npr.extract(seq, 0, SIZE, lines=("contours", "valleys", "ridges", "creases"))
    valleys = lines.at_level("valleys", 0)
    assert valleys.length().sum() > 60.0
    points = _drawn_points(seq, "valleys")
    assert np.abs(points[:, 0]).max() < 0.1  # along the fold x = 0
    assert len(lines.at_level("ridges", 0)) == 0
    creases = lines.at_level("creases", 0)
    assert creases.length().sum() > 60.0
    assert len(lines.of("boundaries")) >= 1  # the open sheet's border


def test_lines_behind_an_occluder_are_removed():
    back = shapes.icosphere(1.0, 4)
    front = shapes.icosphere(0.5, 4)
    fv = front.vertices + np.array([-0.45, 0.0, 1.6])
    vertices = np.concatenate([back.vertices, fv])
    faces = np.concatenate([back.faces, front.faces + len(back.vertices)])
    seq = _seq(vertices, faces, (0.0, 0.0, 5.0))
    lines = npr.extract(seq, 0, SIZE, lines=("contours",))
    contour = lines.of("contours")
    xy, _ = seq.frame(0).camera.project(np.array([[0.0, 0.0, 0.0], [-0.45, 0.0, 1.6]]), SIZE)
    r_back = FOCAL_PX / np.sqrt(5.0**2 - 1.0)
    d_front = 5.0 - 1.6
    r_front = FOCAL_PX * 0.5 / np.sqrt(d_front**2 - 0.25)
    on_back = np.abs(np.linalg.norm(contour.points - xy[0], axis=1) - r_back) < 1.0
    inside_front = np.linalg.norm(contour.points - xy[1], axis=1) < r_front - 1.5
    assert on_back.sum() > 100  # the back sphere's contour is drawn where it is not hidden
    assert not (on_back & inside_front).any()
    # the hidden arc really existed before visibility
    assert lines.length().sum() < 2 * np.pi * (r_back + r_front)


def test_outputs_are_deterministic(superellipsoid):
    s, _, _ = superellipsoid
    runs = []
    for _ in range(2):
        seq = _seq(s.vertices, s.faces, (3.0, 2.4, 4.2))
        lines = npr.extract(seq, 0, SIZE, lines=npr.DEFAULT_LINES)
        runs.append((lines, npr.draw(lines), npr.to_svg(lines)))
    (a, da, sa), (b, db, sb) = runs
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.level, b.level)
    np.testing.assert_array_equal(da, db)
    assert sa == sb
    # the SVG of a real extraction parses, with one path per polyline in one group per family
    import xml.etree.ElementTree as ET

    root = ET.fromstring(sa)
    paths = root.findall(".//{http://www.w3.org/2000/svg}path")
    assert len(paths) == len(a) > 0
    groups = [g.get("id") for g in root.iter("{http://www.w3.org/2000/svg}g") if g.get("id")]
    assert groups == a.families


def test_levels_are_the_same_at_any_model_scale(superellipsoid):
    s, _, lines = superellipsoid
    big = _seq(s.vertices * 10.0, s.faces, (30.0, 24.0, 42.0))
    big_lines = npr.extract(big, 0, SIZE, lines=("contours", "ridges", "valleys"))
    for lev in range(4):
        a = npr.draw(lines.at_level("ridges", lev))
        b = npr.draw(big_lines.at_level("ridges", lev))
        assert np.abs(a - b).max() < 1e-3, lev


def test_levels_are_nested_and_fixed_per_sequence(superellipsoid):
    _, seq, lines = superellipsoid
    lengths = [lines.at_level("ridges", lev).length().sum() for lev in range(4)]
    assert all(a >= b for a, b in zip(lengths, lengths[1:]))
    levels = seq.cache[("linestyle.npr", "levels")]
    assert levels is for_sequence(seq) and levels.kappa > 0


def test_layers_are_thirteen_masks_of_one_extraction(superellipsoid):
    _, seq, _ = superellipsoid
    layers = npr.layers(seq, 0, SIZE)
    assert list(layers) == list(npr.LAYERS) and len(layers) == 13
    for name, ink in layers.items():
        assert ink.shape == (256, 256) and ink.dtype == np.float32, name
    lines = npr.extract(seq, 0, SIZE)
    np.testing.assert_allclose(layers["rv1"], npr.draw(lines.select({"ridges": 1, "valleys": 1})))
    np.testing.assert_allclose(layers["contours"], npr.draw(lines.of(["contours", "boundaries"])))
    np.testing.assert_array_equal(layers[("suggestive", 2)], layers["sc2"])
    # nested: fewer lines at higher levels
    ink = [layers[f"rv{lev}"].sum() for lev in range(4)]
    assert all(a >= b - 1e-3 for a, b in zip(ink, ink[1:]))


def test_unknown_family_and_level_raise_config_errors(sphere):
    from linestyle.errors import ConfigError

    seq, lines = sphere
    with pytest.raises(ConfigError, match="unknown line family 'edges'"):
        npr.extract(seq, 0, SIZE, lines=("contours", "edges"))
    with pytest.raises(ConfigError, match="unknown level 4"):
        npr.extract(seq, 0, SIZE, levels={"ridges": 4})
    with pytest.raises(ConfigError, match="unknown level"):
        lines.at_level("ridges", "high")


def test_degenerate_faces_and_isolated_vertices_do_not_break_extraction():
    s = shapes.icosphere(1.0, 3)
    vertices = np.concatenate([s.vertices, [[5.0, 5.0, 5.0]]])  # an isolated vertex
    faces = np.concatenate([s.faces, [[0, 0, 1], [2, 3, 3]]])  # zero-area faces
    seq = _seq(vertices, faces, (0.0, 0.0, 4.0))
    lines = npr.extract(seq, 0, SIZE, lines=("contours", "suggestive", "ridges", "apparent"))
    assert np.isfinite(lines.points).all()
    assert len(lines.of("contours")) >= 1
    ink = npr.draw(lines)
    assert np.isfinite(ink).all() and ink.max() <= 1.0


def test_drawing_ignores_non_finite_points():
    from linestyle.npr.draw import stamp

    start = np.array([[1.0, 1.0], [np.nan, 2.0], [3.0, 3.0]])
    end = np.array([[10.0, 1.0], [5.0, 5.0], [np.inf, 3.0]])
    st = stamp(start, end, (16, 16), 1.0)
    assert set(st.segment.tolist()) == {0}
    assert st.render().sum() > 8.0


def test_orthographic_sphere_contour_radius():
    s = shapes.icosphere(1.0, 4)
    cam = look_at((0.0, 0.0, 5.0), orthographic=True)
    seq = FrameSequence([mesh_frame(s.vertices, s.faces, cam)])
    lines = npr.extract(seq, 0, SIZE, lines=("contours", "apparent"))
    contour = lines.of("contours")
    radius = 1.0 / (0.1 * 36.0) * 256  # USD orthographic apertures are in tenths of a unit
    r = np.linalg.norm(contour.points - 128.0, axis=1)
    assert len(contour) == 1 and contour.closed[0]
    assert np.abs(r - radius).max() < 1.0
