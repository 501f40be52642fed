"""Anti-aliased drawing and SVG output of line sets."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
from linestyle import npr
from linestyle.npr.lineset import LineSet, family_code


def _lines(polylines, families, size=(64, 48), closed=None):
    points = np.concatenate([np.asarray(p, float) for p in polylines])
    counts = [len(p) for p in polylines]
    offsets = np.concatenate([[0], np.cumsum(counts)])
    return LineSet(
        size=size,
        points=points,
        offsets=offsets,
        family=np.array([family_code(f) for f in families], np.int8),
        closed=np.array(closed or [False] * len(polylines)),
        level=np.full(len(points) - len(polylines), 3, np.int8),
        depth=np.ones(len(points), np.float32),
    )


def test_draw_deposits_width_units_of_ink_per_pixel_of_length():
    lines = _lines([[[10.3, 20.0], [50.3, 20.0]]], ["ridges"], size=(64, 48))
    for width in (1.0, 2.0, 3.0):
        ink = npr.draw(lines, width=width)
        assert ink.shape == (48, 64) and ink.dtype == np.float32
        assert ink.max() <= 1.0 and ink.min() >= 0.0
        # away from the round caps, every column carries `width` units of ink
        np.testing.assert_allclose(ink[:, 20:40].sum(axis=0), width, atol=0.02)


def test_default_width_scales_with_height():
    assert npr.default_width((256, 256)) == 1.0
    assert npr.default_width((512, 512)) == 2.0
    lines = _lines([[[0, 30], [60, 30]]], ["contours"], size=(64, 64))
    assert np.isclose(npr.draw(lines)[:, 10:50].sum(0).mean(), 1.0, atol=0.02)


def test_union_equals_pixelwise_maximum_of_parts():
    a = _lines([[[5, 5], [60, 40]], [[10, 40], [30, 2]]], ["ridges", "ridges"])
    b = _lines([[[2, 20], [62, 22], [40, 45]]], ["suggestive"])
    union = LineSet.concat([a, b])
    np.testing.assert_array_equal(npr.draw(union), np.maximum(npr.draw(a), npr.draw(b)))
    # the same polyline drawn as one family or inside a union looks identical where alone
    np.testing.assert_array_equal(npr.draw(union.of("suggestive")), npr.draw(b))


def test_joints_do_not_darken_or_bead():
    straight = _lines([[[5, 20], [55, 20]]], ["contours"])
    split = _lines([[[5, 20], [17.3, 20], [30.1, 20], [55, 20]]], ["contours"])
    np.testing.assert_allclose(npr.draw(straight), npr.draw(split), atol=1e-6)


def test_off_image_segments_are_clipped():
    lines = _lines([[[-50, -50], [-10, -10]], [[-10, 10.5], [100, 10.5]]], ["contours", "contours"])
    ink = npr.draw(lines)
    assert ink[10].sum() > 60 and ink[:5].sum() == 0


def test_svg_one_path_per_polyline_grouped_by_family():
    lines = _lines(
        [[[1, 1], [10, 10]], [[5, 5], [20, 5], [20, 20], [5, 5]], [[3, 40], [60, 40]]],
        ["contours", "ridges", "ridges"],
        closed=[False, True, False],
    )
    svg = npr.to_svg(lines)
    root = ET.fromstring(svg)
    ns = {"s": "http://www.w3.org/2000/svg"}
    assert root.get("width") == "64" and root.get("height") == "48"
    paths = root.findall(".//s:path", ns)
    assert len(paths) == len(lines)
    groups = {g.get("id"): g for g in root.iter("{http://www.w3.org/2000/svg}g") if g.get("id")}
    assert set(groups) == {"contours", "ridges"}
    assert len(groups["ridges"].findall("s:path", ns)) == 2
    closed = [
        p.get("d") for p in groups["ridges"].findall("s:path", ns) if p.get("d").endswith("Z")
    ]
    assert closed == ["M5 5 L20 5 L20 20 Z"]


def test_empty_lineset_draws_blank_and_valid_svg():
    empty = LineSet.empty((32, 16))
    ink = npr.draw(empty)
    assert ink.shape == (16, 32) and not ink.any()
    root = ET.fromstring(npr.to_svg(empty))
    assert root.findall(".//{http://www.w3.org/2000/svg}path") == []
