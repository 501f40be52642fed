"""A procedural deforming shot for evaluation: a lumpy blob with ridges, valleys and folds.

:func:`write_folded_blob` writes a USD stage of an icosphere whose radius is displaced by a fixed-seed
sum of travelling waves (smooth bumps and dents: ridges and valleys), sharp folds (``|sin|``
creases, which draw as ridge/valley lines and suggestive contours) and a slow twist, animated over
``frames`` time codes, with a camera. Nothing from this generator is in any training set
(``linestyle-train dataset`` never calls it); ``linestyle-train eval --style-accuracy`` uses it as
the unseen interior-detail shot beside Spot.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .shapes import icosphere

__all__ = ["folded_blob_points", "write_folded_blob", "SEED"]

SEED = 2207


def _directions(rng: np.random.Generator, n: int) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def folded_blob_points(unit: np.ndarray, t: float, frames: int, seed: int = SEED) -> np.ndarray:
    """Vertices at time ``t`` (0..frames-1) of the blob over the unit-sphere points ``unit``."""
    rng = np.random.default_rng(seed)
    phase = 2.0 * np.pi * t / max(frames, 1)
    # smooth lobes (bumps and dents)
    lobes = _directions(rng, 6)
    lobe_amp = rng.uniform(0.08, 0.16, 6) * rng.choice([-1.0, 1.0], 6)
    lobe_speed = rng.uniform(0.5, 1.5, 6)
    # travelling ridges: waves along random axes
    waves = _directions(rng, 4)
    wave_freq = rng.uniform(5.0, 9.0, 4)
    wave_amp = rng.uniform(0.025, 0.045, 4)
    # folds: sharp |sin| creases
    folds = _directions(rng, 3)
    fold_freq = rng.uniform(3.0, 5.0, 3)
    fold_amp = rng.uniform(0.04, 0.07, 3)
    r = np.ones(len(unit))
    for d, a, s in zip(lobes, lobe_amp, lobe_speed):
        c = unit @ d
        r += a * np.exp(-4.0 * (1.0 - c)) * (1.0 + 0.5 * np.sin(s * phase))
    for d, f, a in zip(waves, wave_freq, wave_amp):
        r += a * np.sin(f * (unit @ d) + phase)
    for d, f, a in zip(folds, fold_freq, fold_amp):
        r -= a * np.abs(np.sin(f * (unit @ d) + 0.5 * phase))
    p = unit * r[:, None]
    # slow twist about the up (y) axis, stronger at the top
    angle = 0.35 * np.sin(phase) * p[:, 1]
    c, s = np.cos(angle), np.sin(angle)
    x, z = p[:, 0] * c + p[:, 2] * s, -p[:, 0] * s + p[:, 2] * c
    return np.stack([x, p[:, 1] * 1.15, z], axis=1)


def write_folded_blob(
    path: str | Path, frames: int = 48, subdivisions: int = 5, seed: int = SEED
) -> Path:
    """Write the deforming blob (``frames`` time codes, 24 fps, Y up, with a camera) to ``path``."""
    from pxr import Gf, Usd, UsdGeom, Vt

    path = Path(path)
    base = icosphere(1.0, subdivisions)
    unit = base.vertices / np.linalg.norm(base.vertices, axis=1, keepdims=True)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(frames - 1)
    stage.SetTimeCodesPerSecond(24)
    root = UsdGeom.Xform.Define(stage, "/Root")
    stage.SetDefaultPrim(root.GetPrim())
    mesh = UsdGeom.Mesh.Define(stage, "/Root/Blob")
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(base.faces)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(base.faces.ravel().tolist()))
    points = mesh.CreatePointsAttr()
    for t in range(frames):
        pts = folded_blob_points(unit, t, frames, seed).astype(np.float32)
        points.Set(Vt.Vec3fArray.FromNumpy(pts), Usd.TimeCode(t))
    cam = UsdGeom.Camera.Define(stage, "/Root/Camera")
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(24.0)
    cam.CreateVerticalApertureAttr(24.0)
    eye = Gf.Vec3d(2.2, 1.2, 4.6)
    view = Gf.Matrix4d().SetLookAt(eye, Gf.Vec3d(0, 0, 0), Gf.Vec3d(0, 1, 0))
    cam.AddTransformOp().Set(view.GetInverse())
    stage.GetRootLayer().Save()
    return path
