"""The studio with line sets (#28): pick the set you draw for, the other sets faded, keyframes per set
saved to the sidecar — through the HTTP API, on the generated character-and-set shot."""

from __future__ import annotations

import io
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("multipart")

import linestyle as ls  # noqa: E402
from linestyle.keyframes import Keyframes  # noqa: E402
from linestyle.linesets import LineSets  # noqa: E402
from linestyle.studio.app import create_app  # noqa: E402
from linestyle.studio.session import FADED_INK  # noqa: E402
from linestyle.testing.linesets import write_character_and_set  # noqa: E402
from linestyle.usd import load_style, save_keyframes  # noqa: E402
from PIL import Image  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient  # noqa: E402


TINY = Path(__file__).resolve().parents[2] / "tests" / "data" / "tiny_model"
TOKEN = "tok-linesets"
AUTH = {"X-LineStyle-Token": TOKEN}
BASE = "http://127.0.0.1:8766"


@pytest.fixture
def client(tmp_path):
    if not (TINY / "manifest.json").is_file():
        pytest.skip("tests/data/tiny_model missing")
    shot = write_character_and_set(tmp_path / "shot.usda", 8)
    model = ls.load_model(TINY, threads=2)
    keys = Keyframes()
    keys.add(0, model.presets[sorted(model.presets)[0]])
    keys.add(0, model.presets[sorted(model.presets)[-1]], line_set="hero")
    save_keyframes(shot, keys, line_sets=LineSets({"hero": ["/Root/Character"]}))
    seq = ls.open_stage(shot)
    app = create_app(seq, model, tmp_path / "out", token=TOKEN, port=8766, warm=False,
                     embed_budget=0.5)  # fmt: skip
    with TestClient(app, base_url=BASE) as c:
        yield c
    app.state.session.close()


def _wait(client, job_id, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        job = client.get(f"/api/jobs/{job_id}", headers=AUTH).json()
        if job["state"] in ("done", "cancelled", "failed"):
            assert job["state"] == "done", job
            return job
        time.sleep(0.05)
    raise AssertionError("job did not finish")


def _grey(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("L"), np.float32) / 255.0


def test_studio_draws_for_one_set_with_the_others_faded_and_saves_every_set(client):
    shot = client.get("/api/shot", headers=AUTH).json()
    assert shot["line_sets"] == ["default", "hero"] and shot["line_set"] == "default"
    assert [k["frame"] for k in shot["keyframes"]] == [0.0]
    session = client.app.state.session
    shading_all = _grey(client.get("/api/frame/3/shading.png", headers=AUTH).content)

    r = client.post("/api/line-set", json={"name": "hero"}, headers=AUTH)
    assert r.status_code == 202 and r.json()["line_set"] == "hero"
    assert [k["frame"] for k in r.json()["keyframes"]] == [0.0]  # the hero's own keyframe
    _wait(client, r.json()["job"]["id"])
    labels, index = session._set_labels(3.0)
    wall, hero = labels == 0, labels == index
    shading = _grey(client.get("/api/frame/3/shading.png?line_set=hero", headers=AUTH).content)
    assert np.allclose(shading[hero], shading_all[hero], atol=1 / 255)
    # the other set faded to a quarter of its contrast
    assert np.allclose(shading[wall], 1 - 0.25 * (1 - shading_all[wall]), atol=1.5 / 255)
    assert (shading_all[wall] < 0.7).mean() > 0.15 and shading[wall].min() > 0.8
    ink = 1.0 - _grey(client.get("/api/frame/3/drawing.png", headers=AUTH).content)
    assert ink[wall].max() <= FADED_INK + 1 / 255  # the wall: a light tone, no lines
    assert ink[hero].max() > 0.3
    # the generator saw the hero's maps only
    maps = session.maps(3.0)
    assert (maps[:, ~hero] == 0).all() and np.abs(maps[:, hero]).sum() > 0

    # a keyframe drawn for the hero, then saved: both sets' keyframes land in the sidecar
    drawing = np.zeros(tuple(session.size)[::-1], np.float32)
    drawing[hero] = 1.0
    drawing[wall] = 1.0  # ink on the wall: ignored for the hero
    buf = io.BytesIO()
    Image.fromarray(np.rint((1 - drawing) * 255).astype(np.uint8)).save(buf, "PNG")
    r = client.post("/api/keyframes", headers=AUTH, data={"frame": "3", "refine": "0"},
                    files={"drawing": ("d.png", buf.getvalue(), "image/png")})  # fmt: skip
    assert r.status_code in (200, 202), r.text
    _wait(client, r.json()["job"]["id"])
    assert client.post("/api/save", headers=AUTH).status_code == 200
    keys = load_style(session.seq.path).keyframes
    assert sorted((k.line_set, k.time) for k in keys) == [("", 0.0), ("hero", 0.0), ("hero", 3.0)]

    r = client.post("/api/line-set", json={"name": "villain"}, headers=AUTH)
    assert r.status_code == 404 and "no line set 'villain'" in r.text
