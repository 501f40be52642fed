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


def write_character_and_set(path: str | Path, frames: int = 24, moving: bool = True) -> Path:
    """Write the shot (time codes 0 .. frames − 1, 24 fps, a camera at z = 7) and return its path.

    ``moving=False``: the character stands still at mid-crossing and the camera dollies sideways
    instead (a rigid shot: curvature is computed once and reused)."""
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
    spin = char.AddRotateYOp()
    if moving:
        for t in range(frames):
            u = t / max(frames - 1, 1)
            op.Set(Gf.Vec3d(-1.2 + 2.4 * u, -0.75 + 0.08 * np.sin(2 * np.pi * 2 * u), 0.6), t)
            spin.Set(-25.0 + 50.0 * u, t)
    else:
        op.Set(Gf.Vec3d(0.0, -0.75, 0.6))
        spin.Set(0.0)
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
    cam_op = cam.AddTranslateOp()
    if moving:
        cam_op.Set(Gf.Vec3d(0.0, 0.1, 7.0))
    else:
        for t in range(frames):
            cam_op.Set(Gf.Vec3d(-0.6 + 1.2 * t / max(frames - 1, 1), 0.1, 7.0), t)

    collection = Usd.CollectionAPI.Apply(root.GetPrim(), "character")
    collection.CreateIncludesRel().AddTarget("/Root/Character")
    stage.GetRootLayer().Save()
    return path


SILHOUETTE = {"contours": 0, "boundaries": 0}
ALL_FAMILIES = {
    "contours": 0,
    "boundaries": 0,
    "suggestive": 0,
    "ridges": 0,
    "valleys": 0,
    "apparent": 0,
}
STYLES = {"silhouette": SILHOUETTE, "all": ALL_FAMILIES}


def style_separation(
    seq,
    model,
    own: dict,
    sets,
    key_frame: float = 0.0,
    frames=None,
    size=(256, 256),
    steps: int = 50,
    threshold: float = 0.5,
    also: tuple = (),
) -> dict:
    """The acceptance measurement of line sets with different keyframe styles.

    ``own`` maps set names ("default" included) to a style of :data:`STYLES`. Each set gets one
    keyframe at ``key_frame``: the NPR drawing of that set (the rest of the scene occluding) in its
    own style, embedded on the set's maps. On every frame of ``frames`` (default: 3..12 frames from
    the keyframe) each set's layer is compared (:func:`linestyle.metrics.chamfer`) with the set's
    NPR drawing in its own style and in the other style. Returns ``{"rows": [(t, set, d_own,
    d_other)], "wins": {set: frames nearer its own style}, "npr_wins": {…} (the same for NPR line
    sets drawn in the own styles), "frames": n, "keyframe": {set: (d_own, d_other)}, "layers":
    {t: LineSetFrame}, "npr": {(style, t): LineSetFrame}, "keys": Keyframes}``; with ``also``
    (more ink thresholds), ``"at": {threshold: {"rows", "wins", "npr_wins"}}`` for each of
    ``threshold`` and ``also`` (one embedding and render, several measurements).
    """
    from ..keyframes import Keyframes
    from ..linesets import LineSets, embed_line_set, npr_line_sets, render_line_sets
    from ..maps import geometry_maps
    from ..metrics import chamfer
    from ..selection import bands_for

    sets = sets if isinstance(sets, LineSets) else LineSets(sets)
    assignment = sets.assign(seq)
    if frames is None:
        frames = [t for t in seq.time_codes if 3 <= abs(t - key_frame) <= 12]
    other = {n: ("all" if s == "silhouette" else "silhouette") for n, s in own.items()}
    npr = {}
    for t in [key_frame] + list(frames):
        for style, sel in STYLES.items():
            npr[(style, t)] = npr_line_sets(seq, t, size, sets, {"*": sel})[0]
    maps = geometry_maps(seq, key_frame, size=size)
    labels = assignment.pixel_labels(seq.frame(key_frame), maps.visibility.face_id, seq.cache)
    keys = Keyframes()
    for i, name in enumerate(assignment.names):
        drawing = npr[(own[name], key_frame)].layers[name]
        z, _, _ = embed_line_set(
            model, drawing, maps, labels, i, name, steps=steps,
            **bands_for(model, seq, key_frame, size),
        )  # fmt: skip
        keys.add(key_frame, z, line_set="" if name == "default" else name)
    layers = {
        f.time: f for f in render_line_sets(seq, model, sets, keys, size, [key_frame, *frames])
    }
    sel = {n: STYLES[s] for n, s in own.items()}
    refs = {t: npr_line_sets(seq, t, size, sets, sel)[0] for t in frames}

    def measure(thr):
        rows, wins = [], dict.fromkeys(assignment.names, 0)
        npr_wins = dict.fromkeys(assignment.names, 0)
        for t in frames:
            for name in assignment.names:
                layer = layers[t].layers[name]
                mine, theirs = npr[(own[name], t)].layers[name], npr[(other[name], t)].layers[name]
                a = chamfer(layer, mine, thr)
                b = chamfer(layer, theirs, thr)
                wins[name] += a < b
                ref = refs[t].layers[name]
                npr_wins[name] += chamfer(ref, mine, thr) < chamfer(ref, theirs, thr)
                rows.append((t, name, a, b))
        return {"rows": rows, "wins": wins, "npr_wins": npr_wins}

    at = {float(thr): measure(thr) for thr in dict.fromkeys([threshold, *also])}
    rows, wins, npr_wins = (at[float(threshold)][k] for k in ("rows", "wins", "npr_wins"))
    at_key = {
        n: (
            chamfer(layers[key_frame].layers[n], npr[(own[n], key_frame)].layers[n], threshold),
            chamfer(layers[key_frame].layers[n], npr[(other[n], key_frame)].layers[n], threshold),
        )
        for n in assignment.names
    }
    return {
        "rows": rows,
        "wins": wins,
        "npr_wins": npr_wins,
        "frames": len(frames),
        "keyframe": at_key,
        "layers": layers,
        "npr": npr,
        "keys": keys,
        "at": at,
    }
