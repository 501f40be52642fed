"""Zero crossings, per-face orientation, chaining, level runs and visible-run splitting."""

from __future__ import annotations

import numpy as np
import pytest
from linestyle import mesh
from linestyle.npr.chain import chain_segments
from linestyle.npr.curves import Curves, assign_levels
from linestyle.npr.lineset import LineSet, run_labels, split_runs
from linestyle.npr.zero_crossings import (
    corner_values,
    face_gradients,
    find_segments,
    orient_corners,
)
from linestyle.testing import shapes


def _grid(n: int = 12):
    """A flat (n × n) grid in z = 0 over [0, 1]², CCW from +z."""
    faces = shapes.grid_faces(n, n, wrap_u=False, wrap_v=False)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    vertices = np.stack([i.ravel() / (n - 1), j.ravel() / (n - 1), np.zeros(n * n)], axis=1)
    # grid_faces is CCW in (u, v) = (x, y): normals +z
    return vertices, faces


def test_linear_field_crossings_lie_on_the_exact_zero_line():
    vertices, faces = _grid()
    topo = mesh.edge_topology(faces)
    x, y = vertices[:, 0], vertices[:, 1]
    field = x + 0.5 * y - 0.61  # zero line x + y/2 = 0.61
    segs = find_segments(corner_values(field, faces), topo.face_edges)
    assert len(segs) > 0
    ends = segs.points(vertices, faces)
    np.testing.assert_allclose(ends[..., 0] + 0.5 * ends[..., 1], 0.61, atol=1e-12)
    # every crossed face holds exactly one segment, and only crossed faces do
    values = field[faces]
    crossed = (values > 0).any(1) & (values <= 0).any(1)
    assert set(segs.face.tolist()) == set(np.flatnonzero(crossed).tolist())
    # interpolated values at the ends are zero
    np.testing.assert_allclose(segs.interpolate(corner_values(field, faces)), 0.0, atol=1e-12)
    # the chain through shared edges is one open polyline covering every segment
    chains = chain_segments(segs.edge)
    assert len(chains) == 1 and not chains.closed[0]
    assert sorted(chains.segment.tolist()) == list(range(len(segs)))


def test_face_mask_restricts_segments():
    vertices, faces = _grid()
    topo = mesh.edge_topology(faces)
    field = vertices[:, 0] - 0.5
    mask = np.zeros(len(faces), bool)
    mask[: len(faces) // 2] = True
    segs = find_segments(corner_values(field, faces), topo.face_edges, mask)
    assert len(segs) > 0 and mask[segs.face].all()


def test_face_gradients_of_a_linear_function_are_exact():
    s = shapes.icosphere(1.0, 2)
    g = np.array([0.3, -1.2, 2.0])
    field = s.vertices @ g
    grad = face_gradients(s.vertices, s.faces, corner_values(field, s.faces))
    n = mesh.face_normals(s.vertices, s.faces)
    tangential = g - (n @ g)[:, None] * n
    np.testing.assert_allclose(grad, tangential, atol=1e-9)


def test_orientation_removes_crossings_from_unsigned_directions():
    """d1 with random signs and ∂k1/∂d1 that follows them: without the per-face orientation the
    sign flips make zero crossings everywhere; with it there are none (the field never vanishes)."""
    vertices, faces = _grid(16)
    topo = mesh.edge_topology(faces)
    rng = np.random.default_rng(1)
    sign = rng.choice([-1.0, 1.0], len(vertices))
    d1 = np.array([1.0, 0.2, 0.0])[None, :] * sign[:, None]
    derivative = 1.0 + vertices[:, 0]  # positive along +x everywhere
    stored = derivative * sign  # the derivative along the stored (flipped) d1
    raw = find_segments(corner_values(stored, faces), topo.face_edges)
    signs = orient_corners(d1, faces)
    fixed = find_segments(corner_values(stored, faces) * signs, topo.face_edges)
    assert len(raw) > len(faces) // 4
    assert len(fixed) == 0


def test_chain_paths_cycles_and_branches():
    segs = np.array(
        [
            [2, 1],
            [2, 3],
            [0, 1],
            [11, 10],
            [12, 11],
            [10, 12],
            [20, 21],
            [30, 31],
            [30, 32],
            [30, 33],
        ]
    )
    chains = chain_segments(segs)
    seg, end = chains.point_ends()
    po = chains.point_offsets
    polylines = [
        [int(segs[s, e]) for s, e in zip(seg[po[i] : po[i + 1]], end[po[i] : po[i + 1]])]
        for i in range(len(chains))
    ]
    assert [0, 1, 2, 3] in polylines or [3, 2, 1, 0] in polylines
    cycle = [p for p, c in zip(polylines, chains.closed) if c]
    assert len(cycle) == 1 and cycle[0][0] == cycle[0][-1] and sorted(cycle[0][:-1]) == [10, 11, 12]
    # a node with three segments ends all of them
    assert sum(1 for p in polylines if 30 in p) == 3
    assert all(len(p) == 2 for p in polylines if 30 in p)
    assert chains.closed.sum() == 1
    # deterministic under a permutation of the input
    perm = np.random.default_rng(0).permutation(len(segs))
    again = chain_segments(segs[perm])
    assert len(again) == len(chains)


def test_chain_closes_sphere_contour_loop():
    s = shapes.icosphere(1.0, 3)
    topo = mesh.edge_topology(s.faces)
    segs = find_segments(corner_values(s.vertices[:, 2] - 0.1, s.faces), topo.face_edges)
    chains = chain_segments(segs.edge)
    assert len(chains) == 1 and chains.closed[0]
    assert len(chains.segment) == len(segs)


def _lineset(points, closed=False, level=None, min_length=0.0):
    points = np.asarray(points, float)
    n = len(points)
    return LineSet(
        size=(64, 64),
        points=points,
        offsets=np.array([0, n]),
        family=np.array([0], np.int8),
        closed=np.array([closed]),
        level=np.full(n - 1, 3, np.int8) if level is None else np.asarray(level, np.int8),
        depth=np.ones(n, np.float32),
        min_length=min_length,
    )


def test_split_runs_reopens_closed_polylines_at_a_cut():
    square = [[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]]
    lines = _lineset(square, closed=True)
    # drop the second segment: the rest is one piece through the seam
    out = split_runs(lines, np.array([True, False, True, True]))
    assert len(out) == 1 and not out.closed[0]
    np.testing.assert_allclose(out.points, [[10, 10], [0, 10], [0, 0], [10, 0]])
    # kept whole: stays closed
    whole = split_runs(lines, np.ones(4, bool))
    assert whole.closed[0] and len(whole.points) == 5
    # a short run is dropped by the length test
    open_line = _lineset([[0, 0], [1, 0], [2, 0], [20, 0], [21, 0]])
    out = split_runs(open_line, np.array([True, False, False, True]), min_length=1.5)
    assert len(out) == 0
    out = split_runs(open_line, np.array([True, True, False, True]), min_length=1.5)
    assert len(out) == 1 and np.allclose(out.points, [[0, 0], [1, 0], [2, 0]])


def test_run_labels_merge_across_the_seam():
    offsets = np.array([0, 6])
    labels, _ = run_labels(offsets, np.array([True]), np.array([True, False, True, True, True]))
    assert labels[0] == labels[4] and labels[1] == -1 and labels[2] == labels[3] == labels[4]


def test_at_level_masks_by_segment_level_and_length():
    pts = [[0, 0], [5, 0], [10, 0], [15, 0], [20, 0]]
    lines = _lineset(pts, level=[0, 3, 3, 1], min_length=4.0)
    assert len(lines.at_level("contours", 0)) == 1
    l3 = lines.at_level("contours", 3)
    np.testing.assert_allclose(l3.points, [[5, 0], [10, 0], [15, 0]])
    l2 = lines.at_level("contours", 2)
    assert len(l2) == 1 and len(l2.points) == 3


def test_assign_levels_thresholds_and_run_minimum():
    n = 11
    points = np.stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)], 1)
    strength = np.array([0.1, 1.0, 1.0, 1.0, 0.1, 3.0, 0.1, 2.0, 2.0, 2.0, 2.0])[: n - 1]
    curves = Curves(
        "ridges",
        points,
        np.array([0, n]),
        np.array([False]),
        np.zeros(n - 1, np.int64),
        strength,
        np.ones(n - 1),
    )
    level = assign_levels(curves, np.array([0.5, 1.5, 2.5, 3.5]), np.array([2.0, 2.0, 2.0, 2.0]))
    # the lone 3.0 segment is a run of weight 1 < 2: never drawn; runs of 3 and 4 segments survive
    assert level.tolist() == [-1, 0, 0, 0, -1, -1, -1, 1, 1, 1]


@pytest.mark.parametrize("n", [0, 1])
def test_empty_and_single_inputs(n):
    segs = np.array([[1, 2]] * n, np.int64).reshape(n, 2)
    chains = chain_segments(segs)
    assert len(chains) == n
