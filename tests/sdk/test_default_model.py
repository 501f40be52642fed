"""The default model ships inside the package, loads without arguments and draws."""

from __future__ import annotations

from pathlib import Path

import linestyle as ls
import numpy as np
from linestyle.model import DEFAULT_MODEL_DIR

ROOT = Path(__file__).resolve().parents[2]


def test_default_model_ships_loads_and_draws():
    files = [p for p in DEFAULT_MODEL_DIR.rglob("*") if p.is_file()]
    assert sum(p.stat().st_size for p in files) <= 30 * 2**20  # ≤ 30 MB in the wheel
    model = ls.load_model(threads=2)
    assert model.size == (256, 256) and model.has_gradient and len(model.presets) >= 68
    seq = ls.open_stage(ROOT / "examples" / "shots" / "spot_turntable.usdc")
    maps = ls.geometry_maps(seq, 0, size=model.size)
    from linestyle.selection import bands_for

    drawing = model.generate(
        model.encode_geometry(maps),
        model.presets[model.default_preset],
        maps.data,
        **bands_for(model, seq, 0, model.size),  # line selection (#22): the frame's NPR lines
    )
    ink = drawing > 0.5
    assert 0.001 < ink.mean() < 0.2  # lines, not a blank page nor a black one
    assert ink[~maps.mask].mean() < 0.02  # and they are drawn on the shape
    assert np.isfinite(drawing).all()
