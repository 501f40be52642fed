"""#25 slow: a scene exported by Blender itself (the ``bpy`` module, Python 3.13) in centimetres —
shape keys as blend shapes, a flat-shaded crate, the camera under a non-uniformly scaled rig, a second
camera — read by linestyle: points against Blender's evaluated meshes, silhouettes against Gf."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import linestyle as ls
import numpy as np
import pytest
from _usdref import iou, reference_mask
from linestyle.raster import Rasterizer

pytestmark = pytest.mark.slow
HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]


def _bpy_python() -> str | None:
    candidates = [
        os.environ.get("LINESTYLE_BPY_PYTHON"),
        str(ROOT / ".venv-blender/bin/python"),
        shutil.which("python3.13"),
    ]
    for c in candidates:
        if c and Path(c).exists():
            probe = subprocess.run([c, "-c", "import bpy"], capture_output=True, timeout=120)
            if probe.returncode == 0:
                return c
    return None


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    python = _bpy_python()
    if python is None:
        pytest.skip("no Python 3.13 with bpy (set LINESTYLE_BPY_PYTHON or run make test-blender)")
    out = tmp_path_factory.mktemp("blender")
    subprocess.run(
        [python, str(HERE / "blender_scene.py"), str(out)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    return out / "scene.usda", dict(np.load(out / "blender.npz"))


def test_blender_export_reads_like_blender_draws(exported):
    from pxr import Usd

    path, blender = exported
    seq = ls.open_stage(path)
    assert seq.meters_per_unit == pytest.approx(0.01)
    cams = [c for c in seq.summary()["cameras"]]
    assert len(cams) == 2
    if seq.camera_source == "ambiguous":  # no render settings: a one-line error listing both
        with pytest.raises(ls.StageError, match="2 cameras"):
            seq.frame(1)
    main = next(c for c in cams if "CamMain" in c)
    seq = ls.open_stage(path, camera=main)
    stage = Usd.Stage.Open(str(path))
    for t in (1.0, 2.0, 3.0):
        frame = seq.frame(t)
        for name in ("Blob", "Crate"):
            r = next(m for m in frame.meshes if name in m.path)
            ours = frame.vertices[r.vertex_start : r.vertex_stop]
            theirs = blender[f"{name}_{int(t)}"] * 100.0  # metres -> the stage's centimetres
            size = np.linalg.norm(theirs.max(0) - theirs.min(0))
            # the crate is split at its hard edges: compare point sets
            from scipy.spatial import cKDTree

            d1, _ = cKDTree(theirs).query(ours)
            d2, _ = cKDTree(ours).query(theirs)
            assert max(d1.max(), d2.max()) <= 1e-5 * size, (name, t)
        for size in [(1920, 1080), (384, 256)]:
            with Rasterizer(size) as raster:
                mask = raster.render(frame).mask
            assert iou(mask, reference_mask(stage, main, size, t)) >= 0.99
    crate = next(m for m in seq.frame(1).meshes if "Crate" in m.path)
    assert crate.vertex_stop - crate.vertex_start == 24  # flat shaded: 8 corners x 3 faces
    # the blend shape moved the blob between frames 1 and 3 (Blender: shape key 0 -> 1)
    b1 = next(m for m in seq.frame(1).meshes if "Blob" in m.path)
    assert (
        np.abs(
            seq.frame(3).vertices[b1.vertex_start : b1.vertex_stop]
            - seq.frame(1).vertices[b1.vertex_start : b1.vertex_stop]
        ).max()
        > 10.0
    )
