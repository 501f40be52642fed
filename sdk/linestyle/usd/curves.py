"""Strokes of every frame as one time-sampled ``UsdGeomBasisCurves`` prim, to load over the shot.

Each frame's strokes (pixel coordinates) are placed on a plane ``distance`` in front of that
frame's camera, so that seen through the camera they cover exactly the pixels they were drawn on,
with widths scaled the same way. Two placements:

``"world"``
    ``/LineStyle/Strokes`` holds world-space points: the plane moves with the camera.
``"camera"`` (screen space under the camera)
    ``/LineStyle/Camera`` is an ``Xform`` with the camera's time-sampled camera-to-world matrix and
    ``/LineStyle/Camera/Strokes`` holds camera-space points (z = −distance): parent it to — or
    constrain it to — the shot's camera in a DCC and the curves stay glued to the view.

One prim carries time samples of ``points``, ``curveVertexCounts``, ``widths`` (primvar,
``vertex`` interpolation: one width per point) and ``extent`` at every frame; a frame with no
strokes has empty arrays. ``basis="bezier"`` writes cubic Béziers through the stroke's points
(Catmull–Rom tangents: ``3n − 2`` vertices for n points, ``wrap = nonperiodic``);
``basis="linear"`` writes the polylines. The layer gets the shot's fps, frame range and up axis
and is written atomically (to a temporary file beside it, then renamed).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import OutputError
from .layers import save_layer

__all__ = ["PLACEMENTS", "BASES", "catmull_rom_beziers", "pixels_to_camera", "write_curves"]

PLACEMENTS = ("world", "camera")
BASES = ("bezier", "linear")


def pixels_to_camera(
    xy: np.ndarray, camera, size: tuple[int, int], distance: float
) -> tuple[np.ndarray, float]:
    """Camera-space points (n, 3) on the plane z = −distance that project to pixels ``xy (n, 2)``.

    Also returns the size in scene units of one pixel on that plane (to scale widths).
    """
    width, height = size
    left, right, bottom, top = camera.window(size)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    sx = left + xy[:, 0] / width * (right - left)
    sy = top - xy[:, 1] / height * (top - bottom)
    scale = 1.0 if camera.orthographic else float(distance)
    pts = np.column_stack([sx * scale, sy * scale, np.full(len(xy), -float(distance))])
    return pts, (right - left) / width * scale


def catmull_rom_beziers(points: np.ndarray, values: np.ndarray | None = None):
    """Cubic Bézier control points through ``points (n, d)``: (3n − 2, d) (and values alike).

    Interior tangents are Catmull–Rom (P[i+1] − P[i−1]) / 2, end tangents one-sided; a segment's
    inner controls sit a third of a tangent from its ends. ``values (n,)`` (widths) are
    interpolated linearly onto the inner controls.
    """
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    if n < 2:
        return (p.copy(), None if values is None else np.asarray(values, float).copy())
    tangent = np.empty_like(p)
    tangent[1:-1] = 0.5 * (p[2:] - p[:-2])
    tangent[0] = p[1] - p[0]
    tangent[-1] = p[-1] - p[-2]
    out = np.empty((3 * n - 2, p.shape[1]))
    out[0::3] = p
    out[1::3] = p[:-1] + tangent[:-1] / 3.0
    out[2::3] = p[1:] - tangent[1:] / 3.0
    if values is None:
        return out, None
    v = np.asarray(values, dtype=np.float64)
    vo = np.empty(3 * n - 2)
    vo[0::3] = v
    vo[1::3] = (2 * v[:-1] + v[1:]) / 3.0
    vo[2::3] = (v[:-1] + 2 * v[1:]) / 3.0
    return out, vo


def _frame_arrays(strokes, camera, size, distance, basis):
    """points (m, 3) camera space, counts (c,), widths (m,) of one frame."""
    pts_all, counts, widths = [], [], []
    for s in strokes:
        if len(s.points) < 2:
            continue
        p3, px = pixels_to_camera(s.points, camera, size, distance)
        w = np.maximum(s.thickness, 1e-3) * px
        if basis == "bezier":
            p3, w = catmull_rom_beziers(p3, w)
        pts_all.append(p3)
        widths.append(w)
        counts.append(len(p3))
    if not pts_all:
        return np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0)
    return np.concatenate(pts_all), np.array(counts, np.int64), np.concatenate(widths)


def write_curves(
    path: str | os.PathLike,
    frames: Mapping[float, Sequence] | Sequence[tuple[float, Sequence]],
    size: tuple[int, int],
    camera: Callable[[float], object] | object,
    placement: str = "world",
    basis: str = "bezier",
    distance: float | None = None,
    fps: float = 24.0,
    up_axis: str = "Y",
    shot: str | os.PathLike | None = None,
) -> Path:
    """Write strokes per frame as a time-sampled BasisCurves layer (``.usda``/``.usdc``/``.usd``).

    Parameters
    ----------
    path : output layer
    frames : ``{time: strokes}`` or ``[(time, strokes), ...]``; strokes in pixels of ``size``
    size : (width, height) of the drawings
    camera : a :class:`linestyle.stage.Camera`, or ``camera(t)`` giving the camera at time t
        (e.g. ``lambda t: seq.frame(t).camera``)
    placement : ``"world"`` or ``"camera"`` (see the module docstring)
    basis : ``"bezier"`` or ``"linear"``
    distance : plane distance in front of the camera (scene units); default twice the near
        clipping distance of the first frame's camera
    fps, up_axis : layer metadata (use the shot's)
    shot : optional path of the shot to add as a sublayer (relative to the output when possible)

    Returns the written path. Raises OutputError on a bad option or an unwritable path.
    """
    from .._usd import require_usd

    require_usd("writing USD curves")
    from pxr import Gf, Usd, UsdGeom, Vt

    if placement not in PLACEMENTS:
        raise OutputError(f"{path}: placement {placement!r} is not one of {', '.join(PLACEMENTS)}")
    if basis not in BASES:
        raise OutputError(f"{path}: curve basis {basis!r} is not one of {', '.join(BASES)}")
    path = Path(path)
    if path.suffix.lower() not in (".usda", ".usdc", ".usd"):
        raise OutputError(f"{path}: the curves layer must be a .usda, .usdc or .usd file")
    items = sorted((frames.items() if isinstance(frames, Mapping) else frames), key=lambda x: x[0])
    if not items:
        raise OutputError(f"{path}: no frames to write")
    camera_at = camera if callable(camera) and not hasattr(camera, "window") else (lambda t: camera)
    if distance is None:
        near = float(camera_at(items[0][0]).clipping_range[0])
        distance = 2.0 * near if near > 0 else 0.1

    stage = Usd.Stage.CreateInMemory()
    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))
    stage.SetStartTimeCode(float(items[0][0]))
    stage.SetEndTimeCode(float(items[-1][0]))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis.upper() == "Z" else UsdGeom.Tokens.y)
    root = UsdGeom.Xform.Define(stage, "/LineStyle")
    stage.SetDefaultPrim(root.GetPrim())
    if shot is not None:
        shot = Path(shot)
        try:
            rel = os.path.relpath(shot.resolve(), path.resolve().parent)
        except ValueError:
            rel = str(shot.resolve())
        stage.GetRootLayer().subLayerPaths.append(rel)
    if placement == "camera":
        holder = UsdGeom.Xform.Define(stage, "/LineStyle/Camera")
        xform_op = holder.AddTransformOp()
        curves = UsdGeom.BasisCurves.Define(stage, "/LineStyle/Camera/Strokes")
    else:
        curves = UsdGeom.BasisCurves.Define(stage, "/LineStyle/Strokes")
    curves.CreateTypeAttr(UsdGeom.Tokens.cubic if basis == "bezier" else UsdGeom.Tokens.linear)
    curves.CreateBasisAttr(UsdGeom.Tokens.bezier)
    curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
    pts_attr = curves.CreatePointsAttr()
    cnt_attr = curves.CreateCurveVertexCountsAttr()
    ext_attr = curves.CreateExtentAttr()
    widths = curves.CreateWidthsAttr()
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    prim = curves.GetPrim()
    prim.SetCustomDataByKey("linestyle:imageSize", Gf.Vec2i(int(size[0]), int(size[1])))
    prim.SetCustomDataByKey("linestyle:planeDistance", float(distance))
    UsdGeom.Gprim(prim).CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0.0, 0.0, 0.0)]))

    for t, strokes in items:
        t = float(t)
        cam = camera_at(t)
        pts, counts, w = _frame_arrays(strokes, cam, size, distance, basis)
        c2w = np.asarray(cam.camera_to_world, dtype=np.float64)
        if placement == "world":
            pts = pts @ c2w[:3, :3].T + c2w[:3, 3]
            # Widths are lengths on the plane; a camera transform with scale would change them.
            w = w * float(np.cbrt(abs(np.linalg.det(c2w[:3, :3]))))
        else:
            # USD matrices are row-vector (transposed) relative to our column-vector convention.
            xform_op.Set(Gf.Matrix4d(*c2w.T.reshape(-1).tolist()), t)
        pts_attr.Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)), t)
        cnt_attr.Set(Vt.IntArray.FromNumpy(counts.astype(np.int32)), t)
        widths.Set(Vt.FloatArray.FromNumpy(w.astype(np.float32)), t)
        if len(pts):
            lo = pts.min(axis=0) - w.max() / 2
            hi = pts.max(axis=0) + w.max() / 2
        else:
            lo = hi = np.zeros(3)
        ext_attr.Set(Vt.Vec3fArray([Gf.Vec3f(*lo.tolist()), Gf.Vec3f(*hi.tolist())]), t)

    save_layer(stage.GetRootLayer(), path)
    return path
