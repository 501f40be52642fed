"""The runtime works where torch cannot be imported: load a bundle, encode, generate, embed-gradient."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

SDK = Path(__file__).resolve().parents[2] / "sdk" / "linestyle"

# A meta-path finder that makes every ``import torch...`` fail, installed before anything else.
_SCRIPT = textwrap.dedent(
    """
    import sys

    class BlockTorch:
        def find_spec(self, name, path=None, target=None):
            if name == "torch" or name.startswith(("torch.", "torchvision", "functorch")):
                raise ImportError(f"torch is blocked in this test: {name}")
            return None

    sys.meta_path.insert(0, BlockTorch())
    try:
        import torch  # noqa: F401
        raise SystemExit("torch import was not blocked")
    except ImportError:
        pass

    import json
    import numpy as np
    import linestyle as ls

    model = ls.load_model(sys.argv[1], threads=1)
    rng = np.random.default_rng(0)
    r = model.resolution
    maps = rng.random((6, r, r), dtype=np.float32)
    drawing = (rng.random((r, r)) > 0.9).astype(np.float32)
    g = model.encode_geometry(maps)
    z = model.encode_style(drawing, maps)
    frame = model.generate(g, z, maps)
    batch = model.generate(np.stack([g, g]), np.stack([z, model.presets["default"]]),
                           np.stack([maps, maps]))
    loss, grad = model.embed_loss_and_grad(g, z, drawing, maps)
    print(json.dumps({
        "g": list(g.shape), "z": list(z.shape), "frame": list(frame.shape),
        "batch": list(batch.shape), "range": [float(frame.min()), float(frame.max())],
        "loss": loss, "grad": list(grad.shape), "grad_finite": bool(np.isfinite(grad).all()),
        "torch_loaded": any(m == "torch" or m.startswith("torch.") for m in sys.modules),
        "summary_z_dim": model.summary()["z_dim"],
    }))
    """
)


@pytest.fixture(scope="module")
def tiny(request, tmp_path_factory):
    pytest.importorskip("torch")  # exporting the fixture bundle needs torch (the check does not)
    from linestyle_export.testing import tiny_bundle

    cache = request.config.cache
    root = cache.mkdir("linestyle_tiny_bundle") if cache else tmp_path_factory.mktemp("tiny")
    return tiny_bundle(root)


def test_runtime_without_torch(tiny, tmp_path):
    script = tmp_path / "no_torch.py"
    script.write_text(_SCRIPT)
    res = subprocess.run(
        [sys.executable, str(script), str(tiny[1])], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["g"] == [32, 4, 4] and out["z"] == [32] and out["frame"] == [64, 64]
    assert out["batch"] == [2, 64, 64]
    assert 0.0 <= out["range"][0] <= out["range"][1] <= 1.0
    assert out["loss"] > 0 and out["grad"] == [32] and out["grad_finite"]
    assert not out["torch_loaded"] and out["summary_z_dim"] == 32


@pytest.mark.parametrize("name", ["bundle.py", "model.py"])
def test_runtime_modules_never_import_torch(name):
    tree = ast.parse((SDK / name).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module.split(".")[0])
    assert "torch" not in imported and "onnx" not in imported
