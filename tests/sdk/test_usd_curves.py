"""Time-sampled UsdGeomBasisCurves of per-frame strokes, placed in front of the shot's camera."""

from __future__ import annotations

import linestyle as ls
import numpy as np
import pytest
from linestyle.errors import OutputError
from linestyle.strokes import Stroke
from linestyle.usd.curves import catmull_rom_beziers, write_curves

SIZE = (320, 240)


@pytest.fixture(scope="module")
def shot(shots):
    seq = ls.open_stage(shots / "spot_turntable.usdc")
    times = seq.time_codes[:3]
    cameras = {t: seq.frame(t).camera for t in times}
    rng = np.random.default_rng(0)
    frames = {}
    for i, t in enumerate(times):
        strokes = []
        for j in range(3 + i):
            pts = np.cumsum(rng.normal(0, 4, (12, 2)), axis=0) + rng.uniform(40, 200, 2)
            strokes.append(Stroke(pts, rng.uniform(0.5, 4.0, 12), id=f"s{j}"))
        frames[t] = strokes
    frames[times[-1]] = []  # a frame without lines
    return seq, times, cameras, frames


def _open(path, prim):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    assert stage is not None
    return stage, UsdGeom.BasisCurves(stage.GetPrimAtPath(prim))


@pytest.mark.parametrize("placement", ["world", "camera"])
@pytest.mark.parametrize("basis", ["linear", "bezier"])
def test_curves_layer_samples_every_frame_and_projects_onto_the_strokes(
    tmp_path, shot, placement, basis
):
    from pxr import UsdGeom

    seq, times, cameras, frames = shot
    out = write_curves(
        tmp_path / "lines.usda", frames, SIZE, cameras.__getitem__, placement, basis, fps=seq.fps
    )
    prim = "/LineStyle/Strokes" if placement == "world" else "/LineStyle/Camera/Strokes"
    stage, curves = _open(out, prim)
    assert stage.GetTimeCodesPerSecond() == seq.fps
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (times[0], times[-1])
    assert curves.GetTypeAttr().Get() == ("linear" if basis == "linear" else "cubic")
    assert curves.GetWidthsInterpolation() == UsdGeom.Tokens.vertex
    for attr in (curves.GetPointsAttr(), curves.GetCurveVertexCountsAttr(), curves.GetWidthsAttr()):
        assert attr.GetTimeSamples() == list(times)
    for t in times:
        pts = np.array(curves.GetPointsAttr().Get(t), dtype=np.float64).reshape(-1, 3)
        counts = np.array(curves.GetCurveVertexCountsAttr().Get(t))
        widths = np.array(curves.GetWidthsAttr().Get(t))
        strokes = frames[t]
        assert len(counts) == len(strokes)
        assert counts.sum() == len(pts) == len(widths)
        if not strokes:
            continue
        assert (widths > 0).all()
        world = UsdGeom.Xformable(curves.GetPrim()).ComputeLocalToWorldTransform(t)
        m = np.array(world).T  # USD row-vector matrices → column-vector convention
        xy, depth = cameras[t].project(pts @ m[:3, :3].T + m[:3, 3], SIZE)
        assert (depth > 0).all()
        knots = xy if basis == "linear" else xy[np.concatenate([[0], np.cumsum(counts)[:-1]])]
        if basis == "linear":
            np.testing.assert_allclose(xy, np.vstack([s.points for s in strokes]), atol=1e-3)
        else:  # every third vertex of a Bézier chain is a stroke point
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            np.testing.assert_allclose(knots, np.array([s.points[0] for s in strokes]), atol=1e-3)
            on = np.concatenate([np.arange(a, a + c, 3) for a, c in zip(starts, counts)])
            np.testing.assert_allclose(xy[on], np.vstack([s.points for s in strokes]), atol=1e-3)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # atomic: no leftovers


def test_widths_are_pixel_widths_on_the_plane(tmp_path, shot):
    seq, times, cameras, frames = shot
    t = times[0]
    stroke = Stroke(np.array([[100.0, 120.0], [200.0, 120.0]]), 4.0)
    out = write_curves(tmp_path / "w.usdc", {t: [stroke]}, SIZE, cameras[t], basis="linear")
    _, curves = _open(out, "/LineStyle/Strokes")
    pts = np.array(curves.GetPointsAttr().Get(t))
    width = np.array(curves.GetWidthsAttr().Get(t))
    # The segment is 100 px long: 4 px of width is 4 % of its length on the plane.
    np.testing.assert_allclose(width / np.linalg.norm(pts[1] - pts[0]), 0.04, rtol=1e-4)


def test_catmull_rom_beziers_pass_through_points():
    p = np.array([[0.0, 0], [1, 0], [2, 1], [4, 1]])
    bez, w = catmull_rom_beziers(p, np.array([1.0, 2, 3, 4]))
    assert bez.shape == (10, 2)
    np.testing.assert_allclose(bez[0::3], p)
    np.testing.assert_allclose(w[0::3], [1, 2, 3, 4])


def test_bad_output_is_a_one_line_error(tmp_path, shot):
    _, times, cameras, frames = shot
    with pytest.raises(OutputError, match=r"\.usda"):
        write_curves(tmp_path / "lines.txt", frames, SIZE, cameras.__getitem__)
    with pytest.raises(OutputError, match="placement"):
        write_curves(tmp_path / "l.usda", frames, SIZE, cameras.__getitem__, placement="up")
    with pytest.raises(OutputError, match="no frames"):
        write_curves(tmp_path / "l.usda", {}, SIZE, cameras.__getitem__)
