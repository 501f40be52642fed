"""A generated shot for line sets: a character-like shape walking in front of a detailed background.

``/Root/Character`` (an Xform with a ``translate`` animation) holds ``Body`` (a rounded box, a superellipsoid with ridges along its edges)
and ``Head`` (a smaller icosphere); ``/Root/Set/Wall`` is a torus facing the camera whose tube is
rippled along both directions, so it has contours, suggestive contours, ridges and valleys all over.
The character crosses in front of the wall from left to right, so what it hides changes every
frame. ``/Root`` carries a ``UsdCollectionAPI`` collection ``character`` that includes
``/Root/Character`` (for sets given as collections).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["write_character_and_set"]


def _mesh(stage, path: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    from pxr import UsdGeom, Vt

    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(vertices, np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(faces)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(faces, np.int32).ravel()))
    mesh.CreateSubdivisionSchemeAttr("none")


def _rippled_torus(R=1.55, r=0.55, n_major=160, n_minor=64, ripples=(9, 5), amp=0.07):
    from .shapes import grid_faces

    phi = np.repeat(np.arange(n_major) * (2 * np.pi / n_major), n_minor)
    theta = np.tile(np.arange(n_minor) * (2 * np.pi / n_minor), n_major)
    tube = r + amp * np.sin(ripples[0] * phi) * np.cos(ripples[1] * theta)
    rho = R + tube * np.cos(theta)
    vertices = np.stack([rho * np.cos(phi), rho * np.sin(phi), tube * np.sin(theta)], axis=1)
    return vertices, grid_faces(n_major, n_minor)


def write_character_and_set(path: str | Path, frames: int = 24) -> Path:
    """Write the shot (time codes 0 .. frames − 1, 24 fps, a camera at z = 7) and return its path."""
    from pxr import Gf, Usd, UsdGeom

    from .shapes import icosphere, superellipsoid

    path = Path(path)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(frames - 1)
    stage.SetFramesPerSecond(24)
    stage.SetTimeCodesPerSecond(24)
    root = UsdGeom.Xform.Define(stage, "/Root")
    stage.SetDefaultPrim(root.GetPrim())

    # The background: a rippled torus facing the camera, behind the character.
    UsdGeom.Xform.Define(stage, "/Root/Set").AddTranslateOp().Set(Gf.Vec3d(0.0, 0.1, -1.6))
    wall_v, wall_f = _rippled_torus()
    _mesh(stage, "/Root/Set/Wall", wall_v, wall_f)

    # The character: a body and a head that cross the frame.
    char = UsdGeom.Xform.Define(stage, "/Root/Character")
    op = char.AddTranslateOp()
    for t in range(frames):
        u = t / max(frames - 1, 1)
        op.Set(Gf.Vec3d(-1.2 + 2.4 * u, -0.75 + 0.08 * np.sin(2 * np.pi * 2 * u), 0.6), t)
    spin = char.AddRotateYOp()
    for t in range(frames):
        spin.Set(-25.0 + 50.0 * t / max(frames - 1, 1), t)
    body = superellipsoid((0.55, 0.5, 0.8), e1=0.45, e2=0.55, n_lat=40, n_lon=80)
    # poles on ±z → on ±y (upright), counter-clockwise winding kept (a rotation)
    _mesh(stage, "/Root/Character/Body", body.vertices[:, [0, 2, 1]] * [1, 1, -1], body.faces)
    head = icosphere(1.0, 3)
    _mesh(stage, "/Root/Character/Head", head.vertices * 0.33 + [0.0, 1.05, 0.05], head.faces)

    cam = UsdGeom.Camera.Define(stage, "/Root/Camera")
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(36.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100.0))
    cam.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.1, 7.0))

    collection = Usd.CollectionAPI.Apply(root.GetPrim(), "character")
    collection.CreateIncludesRel().AddTarget("/Root/Character")
    stage.GetRootLayer().Save()
    return path
