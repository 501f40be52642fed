"""The studio back end through its HTTP API (Starlette TestClient): every endpoint, the rejected
requests (token, Host, Origin, traversal, oversize, bad frames, undecodable images), the progressive
update (z0 frames before refined ones, nearest first, only between the neighbouring keyframes),
cancellation, export and the sidecar."""

from __future__ import annotations

import io
import json
import shutil
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("multipart")

from PIL import Image  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient  # noqa: E402

import linestyle as ls  # noqa: E402
from linestyle.studio import app as app_module  # noqa: E402
from linestyle.studio.app import create_app  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SHOT = ROOT / "examples" / "shots" / "spot_turntable.usdc"
MODEL = ROOT / "tests" / "data" / "tiny_model"
TOKEN = "test-token-123"
PORT = 8765
BASE = f"http://127.0.0.1:{PORT}"
AUTH = {"X-LineStyle-Token": TOKEN}


@pytest.fixture(scope="module")
def shot(tmp_path_factory) -> Path:
    """A private copy of the shot: saving writes its sidecar beside it."""
    folder = tmp_path_factory.mktemp("shot")
    path = folder / SHOT.name
    shutil.copy(SHOT, path)
    return path


@pytest.fixture(scope="module")
def seq(shot):
    return ls.open_stage(shot)


@pytest.fixture(scope="module")
def model():
    return ls.load_model(MODEL, threads=2)


@pytest.fixture
def make_client(seq, model, tmp_path):
    """``make_client(**create_app options)`` → TestClient on 127.0.0.1:8765; closed after the test."""
    apps = []

    def make(**kw):
        kw.setdefault("embed_budget", 0.6)
        kw.setdefault("warm", False)
        app = create_app(seq, model, tmp_path / "out", token=TOKEN, port=PORT, **kw)
        apps.append(app)
        return TestClient(app, base_url=BASE)

    yield make
    for app in apps:
        app.state.session.close()


@pytest.fixture
def client(make_client):
    return make_client()


def session_of(client):
    return client.app.state.session


def png_bytes(ink: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.rint((1.0 - np.clip(ink, 0, 1)) * 255).astype(np.uint8)).save(buf, "PNG")
    return buf.getvalue()


def npr_drawing(client, t: float, label: str = "sc1-rv1-ar0") -> bytes:
    r = client.get(f"/api/frame/{t:g}/npr.png?label={label}", headers=AUTH)
    assert r.status_code == 200
    return r.content


def upload(client, t, data: bytes, method="POST", refine=True, path=None):
    fields = {"refine": "1" if refine else "0"}
    if t is not None and method == "POST":
        fields["frame"] = str(t)
    return client.request(
        method,
        path or ("/api/keyframes" if method == "POST" else f"/api/keyframes/{t}"),
        headers=AUTH,
        files={"drawing": ("d.png", data, "image/png")},
        data=fields,
    )


def wait_job(client, job_id: str, timeout: float = 30.0) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        job = client.get(f"/api/jobs/{job_id}", headers=AUTH).json()
        if job["state"] in ("done", "cancelled", "failed"):
            return job
        time.sleep(0.02)
    raise AssertionError(f"job {job_id} did not finish in {timeout} s")


def decode(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)))


# -- security ------------------------------------------------------------------------------------
def test_token_is_required_on_every_request(client):
    for path in ("/", "/api/shot", "/api/frame/0/drawing.png", "/static/app.js", "/nope"):
        r = client.get(path)
        assert r.status_code == 401, path
        assert "token" in r.json()["error"]
        assert r.headers["www-authenticate"] == "Bearer"
    assert client.post("/api/save").status_code == 401
    assert client.delete("/api/keyframes/3").status_code == 401
    for bad in (
        {"X-LineStyle-Token": "wrong"},
        {"Authorization": "Bearer wrong"},
        {"X-LineStyle-Token": TOKEN[:-1]},
    ):
        assert client.get("/api/shot", headers=bad).status_code == 403
    assert client.get("/api/shot?token=wrong").status_code == 403
    # A right token next to a wrong one is still refused.
    assert client.get("/api/shot?token=wrong", headers=AUTH).status_code == 403
    for good in ({"X-LineStyle-Token": TOKEN}, {"Authorization": f"Bearer {TOKEN}"}):
        assert client.get("/api/shot", headers=good).status_code == 200
    assert client.get(f"/api/shot?token={TOKEN}").status_code == 200


def test_token_cookie_serves_the_page_but_cannot_change_state(make_client):
    client = make_client()
    r = client.get(f"/?token={TOKEN}")
    assert r.status_code == 200
    cookie = r.headers["set-cookie"]
    assert cookie.startswith(f"linestyle_token_{PORT}={TOKEN}")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    # The page's own loads (static files, <img>) ride on the cookie ...
    assert client.get("/api/shot").status_code == 200
    assert client.get("/api/frame/0/shading.png").status_code == 200
    # ... but a state-changing request must carry the token itself (no CSRF through the cookie).
    r = client.post("/api/save")
    assert r.status_code == 401 and "X-LineStyle-Token" in r.json()["error"]
    assert client.delete("/api/keyframes/0").status_code == 401


def test_security_headers(client):
    r = client.get("/api/shot", headers=AUTH)
    assert r.headers["x-frame-options"] == "DENY"
    assert r.headers["referrer-policy"] == "no-referrer"
    assert r.headers["x-content-type-options"] == "nosniff"
    assert "frame-ancestors 'none'" in r.headers["content-security-policy"]
    assert "access-control-allow-origin" not in r.headers


@pytest.mark.parametrize(
    "host",
    [
        "evil.example",
        f"evil.example:{PORT}",
        f"127.0.0.1.evil.example:{PORT}",
        f"127.0.0.1:{PORT + 1}",
        f"localhost:{PORT}@evil.example",
        "",
    ],
)
def test_foreign_host_is_refused(client, host):
    r = client.get("/api/shot", headers={**AUTH, "Host": host})
    assert r.status_code == 403
    assert "not allowed" in r.json()["error"]


@pytest.mark.parametrize("host", [f"127.0.0.1:{PORT}", f"localhost:{PORT}", f"[::1]:{PORT}"])
def test_loopback_hosts_are_allowed(client, host):
    assert client.get("/api/shot", headers={**AUTH, "Host": host}).status_code == 200


def test_foreign_origin_is_refused(client):
    for origin in (
        "http://evil.example",
        f"http://evil.example:{PORT}",
        f"http://127.0.0.1:{PORT + 1}",
    ):
        r = client.post("/api/save", headers={**AUTH, "Origin": origin})
        assert r.status_code == 403 and "origin" in r.json()["error"]
        assert client.get("/api/shot", headers={**AUTH, "Origin": origin}).status_code == 403
    assert client.post("/api/save", headers={**AUTH, "Origin": "null"}).status_code == 403
    r = client.post("/api/jobs/x/cancel", headers={**AUTH, "Sec-Fetch-Site": "cross-site"})
    assert r.status_code == 403
    # The studio's own origin passes the guard (404: there is no such job).
    r = client.post("/api/jobs/x/cancel", headers={**AUTH, "Origin": BASE})
    assert r.status_code == 404


def test_no_client_path_reaches_the_file_system(client, monkeypatch, tmp_path):
    static = tmp_path / "static"
    (static / "sub").mkdir(parents=True)
    (static / "index.html").write_text("<!doctype html><title>studio page</title>")
    (static / "app.js").write_text("export const ok = 1;")
    (static / "sub" / "x.css").write_text("body {}")
    (tmp_path / "secret.txt").write_text("TOP-SECRET-CONTENT")
    monkeypatch.setattr(app_module, "STATIC_DIR", static)
    r = client.get("/", headers=AUTH)
    assert r.status_code == 200 and "studio page" in r.text
    r = client.get("/static/app.js", headers=AUTH)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/javascript")
    assert client.get("/static/sub/x.css", headers=AUTH).status_code == 200
    for path in (
        "/static/../secret.txt",
        "/static/%2e%2e/secret.txt",
        "/static/..%2Fsecret.txt",
        "/static/sub/../../secret.txt",
        "/static//etc/passwd",
        "/static/%2Fetc%2Fpasswd",
        "/static/sub/%2e%2e/%2e%2e/secret.txt",
    ):
        r = client.get(path, headers=AUTH)
        assert r.status_code == 404, path
        assert "TOP-SECRET" not in r.text
    for path in (
        "/api/frame/..%2F..%2Fetc%2Fpasswd/drawing.png",
        "/api/frame/%2e%2e/drawing.png",
        "/api/frame/0/maps/..%2F..%2Fsecret.png",
        "/api/keyframes/..%2Fsecret.txt",
        "/api/jobs/..%2F..%2Fsecret/files/0",
    ):
        r = client.get(path, headers=AUTH)
        assert r.status_code in (400, 404), path
        assert "TOP-SECRET" not in r.text


def test_fallback_page_without_static_files(client, monkeypatch, tmp_path):
    monkeypatch.setattr(app_module, "STATIC_DIR", tmp_path / "none")
    r = client.get("/", headers=AUTH)
    assert r.status_code == 200 and "HTTP API is running" in r.text


# -- shot and frame images --------------------------------------------------------------------
def test_shot_info(client, seq, model):
    info = client.get("/api/shot", headers=AUTH).json()
    assert info["frames"] == [float(t) for t in seq.time_codes]
    assert len(info["frames"]) == 48 and info["fps"] == seq.fps
    assert info["resolution"] == [64, 64]
    assert info["keyframes"] == []
    assert info["default_preset"] == model.default_preset
    assert model.default_preset in info["presets"]
    assert set(info["stroke_styles"]) >= {"generic", "jaggy", "brushy"}
    assert info["limits"]["max_upload_bytes"] > 0
    assert info["model"]["z_dim"] == model.z_dim


def test_frame_images(client):
    r = client.get("/api/frame/12/shading.png", headers=AUTH)
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    shading = decode(r.content)
    assert shading.shape == (64, 64)
    assert shading[0, 0] == 255 and shading.min() < 200  # white paper, grey shape
    for channel in ("ndotv", "depth", "dwkr", "k1_pos", "k1_neg", "q1"):
        r = client.get(f"/api/frame/12/maps/{channel}.png", headers=AUTH)
        assert r.status_code == 200
        rgb = decode(r.content)
        assert rgb.shape == (64, 64, 3)
        assert (rgb[0, 0] == 255).all()  # background white
    r = client.get("/api/frame/12/maps/normals.png", headers=AUTH)
    assert r.status_code == 404 and "channels are" in r.json()["error"]
    sparse = decode(npr_drawing(client, 12, "sc3-rv3-ar3"))
    dense = decode(npr_drawing(client, 12, "sc0-rv0-ar0"))
    assert sparse.shape == (64, 64)
    assert (dense < 128).sum() >= (sparse < 128).sum() > 0  # level 0 has the most lines
    for label in ("sc4-rv0-ar0", "canny1", "../../x", "sc1_rv1_ar1"):
        r = client.get(f"/api/frame/12/npr.png?label={label}", headers=AUTH)
        assert r.status_code == 400, label
    r = client.get("/api/frame/12/npr.png?label=sc1-rv1-ar0&transparent=1", headers=AUTH)
    assert decode(r.content).shape == (64, 64, 4)


def test_drawing_has_version_stage_and_etag(client):
    r = client.get("/api/frame/5/drawing.png", headers=AUTH)
    assert r.status_code == 200
    drawing = decode(r.content)
    assert drawing.shape == (64, 64) and drawing.min() < 128  # the preset draws some ink
    version = int(r.headers["x-linestyle-version"])
    assert version >= 1 and r.headers["x-linestyle-stage"] == "refined"
    etag = r.headers["etag"]
    again = client.get("/api/frame/5/drawing.png", headers={**AUTH, "If-None-Match": etag})
    assert again.status_code == 304 and again.content == b""
    rgba = decode(client.get("/api/frame/5/drawing.png?transparent=1", headers=AUTH).content)
    assert rgba.shape == (64, 64, 4)
    np.testing.assert_allclose(rgba[..., 3].astype(int), 255 - drawing.astype(int), atol=1)
    # The stroke-style picker's preview: the frame vectorised and redrawn in that style.
    r = client.get("/api/frame/5/drawing.png?stroke_style=brushy", headers=AUTH)
    assert r.status_code == 200 and r.headers["etag"] != etag
    assert decode(r.content).shape == (64, 64)
    r = client.get("/api/frame/5/drawing.png?stroke_style=nope", headers=AUTH)
    assert r.status_code == 400 and "stroke style" in r.json()["error"]


@pytest.mark.parametrize(
    "frame,status",
    [("48", 404), ("-1", 404), ("3.5", 404), ("abc", 400), ("nan", 400), ("inf", 400),
     ("1e3", 400), ("0x1", 400), ("1-2", 400)],
)  # fmt: skip
def test_bad_frame(client, frame, status):
    for what in ("drawing.png", "shading.png", "maps/depth.png", "npr.png"):
        r = client.get(f"/api/frame/{frame}/{what}", headers=AUTH)
        assert r.status_code == status, (frame, what)
        assert "frame" in r.json()["error"]
    assert client.delete(f"/api/keyframes/{frame}", headers=AUTH).status_code == status


# -- uploads ---------------------------------------------------------------------------------------
def test_rejected_uploads(make_client):
    client = make_client(max_body=200_000, max_image_side=1024)
    good = npr_drawing(client, 10)
    r = upload(client, 10, b"\x89PNG\r\n\x1a\n this is not a png")
    assert r.status_code == 400 and "image" in r.json()["error"]
    r = upload(client, 10, b"")
    assert r.status_code == 400
    gif = io.BytesIO()
    Image.new("L", (8, 8), 0).save(gif, "GIF")
    r = upload(client, 10, gif.getvalue())
    assert r.status_code == 400 and "GIF" in r.json()["error"]
    wide = io.BytesIO()
    Image.new("L", (2000, 4), 0).save(wide, "PNG")  # small file, too many pixels per side
    r = upload(client, 10, wide.getvalue())
    assert r.status_code == 413 and "2000x4" in r.json()["error"]
    blank = io.BytesIO()
    Image.new("L", (64, 64), 255).save(blank, "PNG")
    r = upload(client, 10, blank.getvalue())
    assert r.status_code == 400 and "empty" in r.json()["error"]
    noise = np.random.default_rng(0).integers(0, 255, (500, 500), dtype=np.uint8)
    big = io.BytesIO()
    Image.fromarray(noise).save(big, "PNG")
    assert len(big.getvalue()) > 200_000
    r = upload(client, 10, big.getvalue())
    assert r.status_code == 413 and "larger than" in r.json()["error"]
    # Streamed without a Content-Length, the limit still holds.
    chunks = iter([big.getvalue()[i : i + 65536] for i in range(0, len(big.getvalue()), 65536)])
    r = client.post(
        "/api/keyframes",
        headers={**AUTH, "Content-Type": "multipart/form-data; boundary=x"},
        content=chunks,
    )
    assert r.status_code == 413
    r = upload(client, 99, good)
    assert r.status_code == 400 and "not a frame of the shot" in r.json()["error"]
    r = upload(client, "../../etc/passwd", good)
    assert r.status_code == 400
    r = client.post("/api/keyframes", headers=AUTH, data={"frame": "10"})
    assert r.status_code == 415
    r = client.post(
        "/api/keyframes", headers=AUTH, files={"other": ("d.png", good, "image/png")},
        data={"frame": "10"},
    )  # fmt: skip
    assert r.status_code == 400 and "drawing" in r.json()["error"]
    r = client.post("/api/keyframes", headers=AUTH, files={"drawing": ("d.png", good, "image/png")})
    assert r.status_code == 400 and "frame" in r.json()["error"]
    r = upload(client, 10, good, method="PUT")
    assert r.status_code == 404  # nothing to replace
    assert client.delete("/api/keyframes/10", headers=AUTH).status_code == 404
    assert client.get("/api/keyframes/10/drawing.png", headers=AUTH).status_code == 404
    assert client.get("/api/keyframes", headers=AUTH).json()["keyframes"] == []


# -- progressive update ----------------------------------------------------------------------------
def record_publications(session):
    """Wrap the session's publish step: [(frame, stage, version)] in publication order."""
    log = []
    original = session._publish

    def publish(t, drawing, code, stage):
        version = original(t, drawing, code, stage)
        log.append((t, stage, version))
        return version

    session._publish = publish
    return log


def test_add_keyframe_progressive_update(client):
    session = session_of(client)
    client.get("/api/frame/0/drawing.png", headers=AUTH)
    before = client.get("/api/frames/status", headers=AUTH).json()["version"]
    log = record_publications(session)
    r = upload(client, 10, npr_drawing(client, 10))
    assert r.status_code == 202
    body = r.json()
    assert body["keyframe"]["frame"] == 10 and body["keyframe"]["stage"] == "queued"
    # The first update is a z0 frame, the long poll delivers it.
    status = client.get(f"/api/frames/status?since={before}&wait=10", headers=AUTH).json()
    assert status["frames"] and {f["stage"] for f in status["frames"]} <= {"z0", "refined"}
    job = wait_job(client, body["job"]["id"])
    assert job["state"] == "done", job
    assert job["result"]["z0"] == [10.0] and job["result"]["refined"] == [10.0]
    t = job["timings"]
    assert 0 < t["first_frame"] <= t["z0_done"] <= t["refined_done"]
    # Every frame came back twice: first with z0, later refined; all z0 frames before any refined.
    z0 = [(f, v) for f, s, v in log if s == "z0"]
    refined = [(f, v) for f, s, v in log if s == "refined"]
    assert sorted(f for f, _ in z0) == session.times == sorted(f for f, _ in refined)
    assert max(v for _, v in z0) < min(v for _, v in refined)
    # Nearest frames first: the keyframe itself, then outwards.
    distances = [abs(f - 10) for f, _ in z0]
    assert distances[0] == 0 and distances == sorted(distances)
    assert [abs(f - 10) for f, _ in refined] == sorted(abs(f - 10) for f, _ in refined)
    # The API reports the refined frames and the refined keyframe with its embedding report.
    final = client.get(f"/api/frames/status?since={before}", headers=AUTH).json()
    assert {f["stage"] for f in final["frames"]} == {"refined"}
    assert final["stages"]["refined"] == 48
    keys = client.get("/api/keyframes", headers=AUTH).json()["keyframes"]
    assert [k["frame"] for k in keys] == [10.0] and keys[0]["stage"] == "refined"
    report = keys[0]["report"]
    assert report["method"] == "gradient" and report["final_loss"] <= report["z0_loss"]
    r = client.get("/api/frame/10/drawing.png", headers=AUTH)
    assert r.headers["x-linestyle-stage"] == "refined"
    assert client.get("/api/keyframes/10/drawing.png", headers=AUTH).status_code == 200
    # Adding at an existing keyframe is a conflict (replace is PUT).
    assert upload(client, 10, npr_drawing(client, 10)).status_code == 409


def test_only_frames_between_neighbouring_keyframes_change(client):
    session = session_of(client)
    for t in (10, 30):
        job = upload(client, t, npr_drawing(client, t), refine=False).json()["job"]
        assert wait_job(client, job["id"])["state"] == "done"
    log = record_publications(session)
    job = upload(client, 20, npr_drawing(client, 20, "sc0-rv2-ar1")).json()["job"]
    assert wait_job(client, job["id"])["state"] == "done"
    changed = {f for f, _, _ in log}
    assert changed == {float(t) for t in range(11, 30)}
    assert log[0][:2] == (20.0, "z0")
    # A frame is refined once every keyframe its code depends on is: 20 itself, not 15 (10 is z0).
    status = {f["frame"]: f["stage"] for f in client.get("/api/frames/status", headers=AUTH)
              .json()["frames"]}  # fmt: skip
    assert status[20.0] == "refined" and status[15.0] == status[25.0] == status[5.0] == "z0"
    # Deleting 20 brings back exactly the frames between 10 and 30.
    log.clear()
    job = client.delete("/api/keyframes/20", headers=AUTH).json()["job"]
    assert wait_job(client, job["id"])["state"] == "done"
    assert {f for f, _, _ in log} == {float(t) for t in range(11, 30)}
    assert [k["frame"] for k in client.get("/api/keyframes", headers=AUTH).json()["keyframes"]] == [
        10.0,
        30.0,
    ]


def test_replace_and_refine_keyframe(client):
    session = session_of(client)
    job = upload(client, 24, npr_drawing(client, 24), refine=False).json()["job"]
    assert wait_job(client, job["id"])["state"] == "done"
    z_first = session.records[24.0].code.copy()
    r = upload(client, 24, npr_drawing(client, 24, "sc3-rv3-ar3"), method="PUT", refine=False)
    assert r.status_code == 202 and r.json()["job"]["kind"] == "replace"
    assert r.json()["keyframe"]["revision"] == 1
    assert wait_job(client, r.json()["job"]["id"])["state"] == "done"
    assert not np.array_equal(session.records[24.0].code, z_first)
    r = client.post("/api/keyframes/24/refine", headers=AUTH)
    assert r.status_code == 202
    assert wait_job(client, r.json()["job"]["id"])["state"] == "done"
    key = client.get("/api/keyframes", headers=AUTH).json()["keyframes"][0]
    assert key["stage"] == "refined" and key["report"]["method"] == "gradient"


def slow_embedding(monkeypatch, model, seconds=0.02):
    """Each L-BFGS evaluation takes at least ``seconds`` more: the refinement cannot converge
    before the test has cancelled it."""
    original = model.embed_loss_and_grad

    def slow(*args, **kwargs):
        time.sleep(seconds)
        return original(*args, **kwargs)

    monkeypatch.setattr(model, "embed_loss_and_grad", slow)


def test_cancelled_job_stops(make_client, model, monkeypatch):
    slow_embedding(monkeypatch, model)
    client = make_client(embed_budget=60.0, embed_steps=100_000)
    session = session_of(client)
    job = upload(client, 16, npr_drawing(client, 16)).json()["job"]
    end = time.monotonic() + 20
    while client.get(f"/api/jobs/{job['id']}", headers=AUTH).json()["phase"] != "refine":
        assert time.monotonic() < end, "the job never reached the refinement"
        time.sleep(0.02)
    r = client.post(f"/api/jobs/{job['id']}/cancel", headers=AUTH)
    assert r.status_code == 200 and r.json()["cancel_requested"]
    started = time.monotonic()
    final = wait_job(client, job["id"], timeout=10)
    assert final["state"] == "cancelled"
    assert time.monotonic() - started < 5  # stopped within L-BFGS, not at the 60 s budget
    version = session.version
    time.sleep(0.3)
    assert session.version == version  # nothing published after the cancel
    key = client.get("/api/keyframes", headers=AUTH).json()["keyframes"][0]
    assert key["stage"] == "z0"  # keeps StyleNet's code
    # Cancelling a finished job changes nothing.
    assert client.post(f"/api/jobs/{job['id']}/cancel", headers=AUTH).json()["state"] == "cancelled"
    assert client.get("/api/jobs/nope", headers=AUTH).status_code == 404
    assert client.post("/api/jobs/nope/cancel", headers=AUTH).status_code == 404


def test_newer_edit_cancels_older_job(make_client, model, monkeypatch):
    slow_embedding(monkeypatch, model)
    client = make_client(embed_budget=30.0, embed_steps=100_000)
    first = upload(client, 8, npr_drawing(client, 8)).json()["job"]
    session_of(client).embed_budget = 0.4  # the second job refines quickly
    second = upload(client, 40, npr_drawing(client, 40)).json()["job"]
    old = wait_job(client, first["id"], timeout=10)
    assert old["state"] == "cancelled" and old["superseded_by"] == second["id"]
    new = wait_job(client, second["id"])
    assert new["state"] == "done"
    # The newer job finished the older keyframe's work too.
    keys = client.get("/api/keyframes", headers=AUTH).json()["keyframes"]
    assert [(k["frame"], k["stage"]) for k in keys] == [(8.0, "refined"), (40.0, "refined")]
    assert client.get("/api/frames/status", headers=AUTH).json()["stages"]["refined"] == 48
    jobs = client.get("/api/jobs", headers=AUTH).json()["jobs"]
    assert {j["id"] for j in jobs} >= {first["id"], second["id"]}
    assert client.get("/api/jobs?active=1", headers=AUTH).json()["jobs"] == []


def test_delete_last_keyframe_returns_to_preset(client, model):
    session = session_of(client)
    preset = client.get("/api/frame/3/drawing.png", headers=AUTH).content
    job = upload(client, 3, npr_drawing(client, 3, "sc3-rv3-ar3"), refine=False).json()["job"]
    wait_job(client, job["id"])
    r = client.delete("/api/keyframes/3", headers=AUTH)
    assert r.status_code == 202 and r.json()["deleted"] == 3.0
    assert wait_job(client, r.json()["job"]["id"])["state"] == "done"
    assert client.get("/api/keyframes", headers=AUTH).json()["keyframes"] == []
    np.testing.assert_array_equal(session.frames[3.0].code, model.presets[model.default_preset])
    assert client.get("/api/frame/3/drawing.png", headers=AUTH).content == preset


def test_events_stream(client):
    client.get("/api/frame/0/drawing.png", headers=AUTH)
    with client.stream("GET", "/api/events?since=0&timeout=0.3", headers=AUTH) as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        text = "".join(r.iter_text())
    assert "event: frames" in text
    payload = json.loads(text.split("event: frames\ndata: ")[1].split("\n")[0])
    assert payload["frames"][0]["frame"] == 0.0
    assert client.get("/api/frames/status?since=x", headers=AUTH).status_code == 400


# -- export and save -----------------------------------------------------------------------------
def test_export(client, tmp_path):
    out = tmp_path / "out"
    results = {}
    for kind, style in (("png", None), ("gif", None), ("svg", None), ("png", "brushy")):
        r = client.post("/api/export", headers=AUTH, json={"kind": kind, "stroke_style": style})
        assert r.status_code == 202
        job = wait_job(client, r.json()["job"]["id"], timeout=60)
        assert job["state"] == "done", job
        results[(kind, style)] = job
    files = results[("png", None)]["result"]["files"]
    assert len(files) == 48 and files[0].endswith("frame.0000.png")
    first = decode((out / files[0]).read_bytes())
    np.testing.assert_array_equal(
        first, decode(client.get("/api/frame/0/drawing.png", headers=AUTH).content)
    )
    gif = results[("gif", None)]["result"]["files"]
    assert len(gif) == 1 and Image.open(out / gif[0]).n_frames == 48
    svgs = results[("svg", None)]["result"]["files"]
    assert len(svgs) == 48 and (out / svgs[0]).read_text().lstrip().startswith("<")
    assert "<path" in "".join((out / s).read_text() for s in svgs)
    brushy = results[("png", "brushy")]["result"]["files"]
    assert len(brushy) == 48 and "brushy" in brushy[0]
    job_id = results[("gif", None)]["id"]
    r = client.get(f"/api/jobs/{job_id}/files/0", headers=AUTH)
    assert r.status_code == 200 and r.content[:6] == b"GIF89a"
    assert client.get(f"/api/jobs/{job_id}/files/1", headers=AUTH).status_code == 404
    assert client.get(f"/api/jobs/{job_id}/files/-1", headers=AUTH).status_code == 404
    for body in ({"kind": "mp4"}, {"kind": "png", "stroke_style": "nope"}, {}, {"kind": 3}):
        assert client.post("/api/export", headers=AUTH, json=body).status_code == 400, body
    r = client.post(
        "/api/export",
        headers=AUTH,
        content=b"{",
    )
    assert r.status_code == 415
    r = client.post("/api/export", headers={**AUTH, "Content-Type": "application/json"},
                    content=b"{")  # fmt: skip
    assert r.status_code == 400


def test_save_writes_the_sidecar_and_reopens(make_client, shot, seq, model, tmp_path):
    from linestyle.usd import load_keyframes, sidecar_path

    client = make_client()
    job = upload(client, 12, npr_drawing(client, 12), refine=False).json()["job"]
    assert wait_job(client, job["id"])["state"] == "done"
    try:
        r = client.post("/api/save", headers={**AUTH, "Origin": BASE})
        assert r.status_code == 200
        saved = r.json()
        sidecar = Path(saved["sidecar"])
        assert sidecar.parent == shot.parent and sidecar.is_file()
        assert saved["keyframes"] == [12.0] and saved["unrefined"] == [12.0]
        keys = load_keyframes(shot)
        code = session_of(client).records[12.0].code
        np.testing.assert_array_equal(keys.at(12), code)
        drawing = Path(keys[12].drawing)
        assert drawing.is_file() and drawing.parent == tmp_path / "out" / "keyframes"
        # A new studio on the same shot starts from the sidecar's keyframes.
        again = make_client()
        keys = again.get("/api/keyframes", headers=AUTH).json()["keyframes"]
        assert [(k["frame"], k["source"], k["stage"]) for k in keys] == [
            (12.0, "sidecar", "refined")
        ]
        assert again.get("/api/keyframes/12/drawing.png", headers=AUTH).status_code == 200
    finally:
        sidecar_path(shot).unlink(missing_ok=True)


def test_method_not_allowed_and_unknown_routes(client):
    assert client.put("/api/shot", headers=AUTH).status_code == 405
    r = client.get("/api/nothing", headers=AUTH)
    assert r.status_code == 404 and "error" in r.json()


def test_cli_studio_help_and_errors(tmp_path):
    from click.testing import CliRunner
    from linestyle.cli import main

    r = CliRunner().invoke(main, ["studio", "--help"])
    assert r.exit_code == 0 and "Examples:" in r.output and "--no-browser" in r.output
    r = CliRunner().invoke(main, ["studio", str(tmp_path / "missing.usdc"), "--no-browser"])
    assert r.exit_code == 2 and "error:" in r.output


def test_split_generation_equals_one_session(client, model):
    """The two single-threaded sessions draw exactly what one session draws."""
    from linestyle.render import GeometryCache

    session = session_of(client)
    assert session._split is not None
    times = session.times[:6]
    codes = np.stack([model.presets[model.default_preset]] * 6)
    cache = GeometryCache.of(session.seq, model, model.size)
    reference = model.generate(cache.geometry(times), codes, cache.maps_batch(times))
    np.testing.assert_array_equal(session._generate(times, codes), reference)


def test_cli_serves_on_loopback_with_the_printed_token(shot, tmp_path):
    """``linestyle studio`` end to end over a real socket: the printed URL works, nothing else."""
    import os
    import socket
    import subprocess
    import sys

    import httpx

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cmd = [sys.executable, "-m", "linestyle", "studio", str(shot), "--model", str(MODEL),
           "--port", str(port), "--no-browser", "--output", str(tmp_path / "cli-out")]  # fmt: skip
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )  # fmt: skip
    try:
        url = None
        for line in proc.stdout:
            if line.startswith("open http://"):
                url = line.split()[1]
                break
        assert url and url.startswith(f"http://127.0.0.1:{port}/?token=")
        token = url.split("token=")[1]
        end = time.monotonic() + 30
        while True:
            try:
                r = httpx.get(
                    f"http://127.0.0.1:{port}/api/shot", headers={"X-LineStyle-Token": token}
                )
                break
            except httpx.ConnectError:
                assert time.monotonic() < end, "the server did not start"
                time.sleep(0.1)
        assert r.status_code == 200 and len(r.json()["frames"]) == 48
        assert httpx.get(f"http://127.0.0.1:{port}/api/shot").status_code == 401
        r = httpx.get(
            f"http://127.0.0.1:{port}/api/shot",
            headers={"X-LineStyle-Token": token, "Host": "rebound.example"},
        )
        assert r.status_code == 403
        assert "server" not in r.headers  # no server banner
    finally:
        proc.terminate()
        proc.wait(10)


# -- never lose work: journal, undo, drafts --------------------------------------------------------
def keys_of(client) -> dict[float, dict]:
    return {k["frame"]: k for k in client.get("/api/keyframes", headers=AUTH).json()["keyframes"]}


def test_journal_restores_unsaved_keyframes_on_the_next_start(
    make_client, model, monkeypatch, tmp_path
):
    first = make_client()
    s1 = session_of(first)
    job = upload(first, 6, npr_drawing(first, 6)).json()["job"]
    assert wait_job(first, job["id"])["state"] == "done"
    # The server stops while the second keyframe is in L-BFGS: it is journalled at z0.
    slow_embedding(monkeypatch, model)
    s1.embed_budget = 60.0
    job = upload(first, 30, npr_drawing(first, 30)).json()["job"]
    end = time.monotonic() + 20
    while first.get(f"/api/jobs/{job['id']}", headers=AUTH).json()["phase"] != "refine":
        assert time.monotonic() < end, "the job never reached the refinement"
        time.sleep(0.02)
    before = keys_of(first)
    assert before[6.0]["stage"] == "refined" and before[30.0]["stage"] == "z0"
    assert first.get("/api/keyframes", headers=AUTH).json()["unsaved"]["count"] == 2
    folder = s1.journal.folder
    assert folder.parent == tmp_path / "out" / "journal"
    # Only complete files: the manifest and one .npy per drawing, no temporary names.
    assert sorted(p.name for p in folder.iterdir() if p.is_file())[-1] == "manifest.json"
    assert len(list(folder.glob("drawing-*.npy"))) == 2
    assert not [p for p in folder.rglob("*") if p.name.startswith(".")]
    s1.close()  # the server stops (Ctrl+C) without a save

    second = make_client()
    s2 = session_of(second)
    after = keys_of(second)
    assert sorted(after) == [6.0, 30.0]
    for t in (6.0, 30.0):
        assert after[t]["drawing_hash"] == before[t]["drawing_hash"]
        assert after[t]["has_drawing"] and not after[t]["saved"]
        np.testing.assert_array_equal(s2.records[t].drawing, s1.records[t].drawing)
    # The refined keyframe comes back with its exact code and report; the other is refined now.
    assert after[6.0]["code_hash"] == before[6.0]["code_hash"]
    assert after[6.0]["report"] == before[6.0]["report"]
    assert s2.records[6.0].appearance == s1.records[6.0].appearance is not None
    assert after[6.0]["unpaired_ink"] == before[6.0]["unpaired_ink"] is not None
    np.testing.assert_array_equal(s2.records[6.0].code, s1.records[6.0].code)
    info = second.get("/api/shot", headers=AUTH).json()
    assert info["restored"]["keyframes"] == [6.0, 30.0]
    assert info["unsaved"]["count"] == 2 and "restored 2 keyframe(s)" in info["notices"][0]
    restore = [j for j in second.get("/api/jobs", headers=AUTH).json()["jobs"]
               if j["kind"] == "restore"]  # fmt: skip
    assert len(restore) == 1
    assert wait_job(second, restore[0]["id"])["state"] == "done"
    assert keys_of(second)[30.0]["stage"] == "refined"
    # Saved: the journal says nothing is unsaved, and the next start reads the sidecar.
    from linestyle.usd import sidecar_path

    try:
        saved = second.post("/api/save", headers=AUTH).json()
        assert saved["unsaved"]["count"] == 0
        assert all(k["saved"] for k in keys_of(second).values())
        s2.close()
        third = make_client()
        keys = keys_of(third)
        assert [(t, k["source"]) for t, k in keys.items()] == [(6.0, "sidecar"), (30.0, "sidecar")]
        # The sidecar carries each keyframe's stroke appearance (render uses it).
        assert keys[6.0]["unpaired_ink"] == after[6.0]["unpaired_ink"]
        assert session_of(third).restored["keyframes"] == []
    finally:
        sidecar_path(s1.seq.path).unlink(missing_ok=True)


def test_journal_from_another_model_embeds_the_drawings_again(make_client, monkeypatch):
    from linestyle.studio import session as session_module

    first = make_client()
    job = upload(first, 12, npr_drawing(first, 12)).json()["job"]
    assert wait_job(first, job["id"])["state"] == "done"
    digest = keys_of(first)[12.0]["drawing_hash"]
    session_of(first).close()
    monkeypatch.setattr(session_module, "model_id", lambda model: "another-model")
    second = make_client()
    key = keys_of(second)[12.0]
    assert key["drawing_hash"] == digest and key["stage"] in ("queued", "z0", "refined")
    assert "embedded again" in session_of(second).notices[0]
    second.app.state.session.jobs.wait_idle(30)
    assert keys_of(second)[12.0]["stage"] == "refined"


def test_a_damaged_journal_is_ignored(make_client):
    first = make_client()
    job = upload(first, 12, npr_drawing(first, 12), refine=False).json()["job"]
    assert wait_job(first, job["id"])["state"] == "done"
    session_of(first).close()
    session_of(first).journal.manifest_path.write_text("{ not json")
    second = make_client()
    assert keys_of(second) == {}


def test_delete_then_undo_restores_the_keyframe_exactly(client):
    job = upload(client, 20, npr_drawing(client, 20)).json()["job"]
    assert wait_job(client, job["id"])["state"] == "done"
    before = keys_of(client)[20.0]
    png = client.get("/api/keyframes/20/drawing.png", headers=AUTH).content
    frame = client.get("/api/frame/20/drawing.png", headers=AUTH).content
    r = client.delete("/api/keyframes/20", headers=AUTH)
    assert r.status_code == 202 and r.json()["undo"] == "api/keyframes/20/restore"
    assert wait_job(client, r.json()["job"]["id"])["state"] == "done"
    assert keys_of(client) == {}
    r = client.post("/api/keyframes/20/restore", headers=AUTH)
    assert r.status_code == 202 and r.json()["job"]["kind"] == "restore"
    assert wait_job(client, r.json()["job"]["id"])["state"] == "done"
    after = keys_of(client)[20.0]
    assert after == before  # drawing hash, code hash, stage, report, revision
    assert client.get("/api/keyframes/20/drawing.png", headers=AUTH).content == png
    assert client.get("/api/frame/20/drawing.png", headers=AUTH).content == frame
    # Nothing left to undo; a keyframe added over a deleted one cannot be overwritten by undo.
    assert client.post("/api/keyframes/20/restore", headers=AUTH).status_code == 409
    client.delete("/api/keyframes/20", headers=AUTH)
    job = upload(client, 20, npr_drawing(client, 20, "sc3-rv3-ar3"), refine=False).json()["job"]
    wait_job(client, job["id"])
    assert client.post("/api/keyframes/20/restore", headers=AUTH).status_code == 409
    client.delete("/api/keyframes/20", headers=AUTH)
    session_of(client).jobs.wait_idle(10)
    assert client.post("/api/keyframes/21/restore", headers=AUTH).status_code == 404


def test_drafts_are_kept_until_they_become_a_keyframe(make_client):
    client = make_client()
    sheet = np.zeros((128, 128, 4), np.uint8)
    sheet[40:44, 10:100, 3] = 255
    buf = io.BytesIO()
    Image.fromarray(sheet).save(buf, "PNG")
    data = buf.getvalue()
    head = {**AUTH, "Content-Type": "image/png"}
    assert client.put("/api/drafts/7", headers=head, content=data).status_code == 200
    assert client.put("/api/drafts/9", headers=head, content=data).status_code == 200
    assert client.get("/api/drafts", headers=AUTH).json()["drafts"] == [7.0, 9.0]
    assert client.get("/api/drafts/7", headers=AUTH).content == data
    assert client.put("/api/drafts/7", headers=AUTH, content=data).status_code == 415
    bad = client.put("/api/drafts/7", headers=head, content=b"\x89PNG nope")
    assert bad.status_code == 400
    assert client.put("/api/drafts/99", headers=head, content=data).status_code == 404
    assert client.get("/api/drafts/8", headers=AUTH).status_code == 404
    session_of(client).close()
    # A new start of the studio finds them.
    again = make_client()
    assert again.get("/api/shot", headers=AUTH).json()["drafts"] == [7.0, 9.0]
    assert again.get("/api/drafts/9", headers=AUTH).content == data
    assert again.delete("/api/drafts/9", headers=AUTH).json()["deleted"] is True
    # Adding the keyframe at 7 retires its draft.
    job = upload(again, 7, npr_drawing(again, 7), refine=False).json()["job"]
    wait_job(again, job["id"])
    assert again.get("/api/drafts", headers=AUTH).json()["drafts"] == []


def test_compare_shows_the_ink_the_model_dropped(client):
    """A hatched patch on the empty paper around the shape: the generator, which draws from the
    geometry, cannot reproduce it, so the comparison reports that ink as dropped."""
    ink = decode(npr_drawing(client, 16)) < 128
    drawing = ink.astype(np.float32)
    drawing[2:14, 2:14] = 0
    drawing[2:14:2, 2:14] = 1.0  # hatching in the top-left corner (background there)
    job = upload(client, 16, png_bytes(drawing)).json()["job"]
    assert wait_job(client, job["id"])["state"] == "done"
    info = client.get("/api/keyframes/16/compare", headers=AUTH).json()
    assert info["frame"] == 16.0 and info["stage"] == "refined"
    assert info["loss"] is not None and info["loss"] <= info["z0_loss"]
    assert info["ink"] == int((drawing > 0.5).sum())
    assert 0.0 < info["dropped_ink"] < 1.0 and 0.0 <= info["added_ink"] <= 1.0
    # The stroke appearance learned from the keyframe: the hatching has no line to follow.
    assert 0.0 < info["unpaired_ink"] < 1.0
    key = keys_of(client)[16.0]
    assert key["unpaired_ink"] == info["unpaired_ink"]
    assert session_of(client).records[16.0].appearance["unpaired_ink"] == pytest.approx(
        info["unpaired_ink"], abs=1e-4
    )
    mask = decode(client.get("/api/keyframes/16/dropped.png", headers=AUTH).content)
    red = mask[..., 3] > 0
    assert red[2:14, 2:14].sum() > 0.5 * (drawing[2:14, 2:14] > 0.5).sum()
    assert red.sum() == round(info["dropped_ink"] * info["ink"])
    assert client.get("/api/keyframes/17/compare", headers=AUTH).status_code == 404


def test_progress_names_the_frame_it_works_on(make_client, monkeypatch):
    import re

    from linestyle.studio.jobs import JobContext

    seen = []
    original = JobContext.progress

    def record(self, fraction, phase=None, message=None, frame=None):
        original(self, fraction, phase, message, frame)
        seen.append((self.job.frame, self.job.focus, self.job.message))

    monkeypatch.setattr(JobContext, "progress", record)
    client = make_client()
    first = upload(client, 8, npr_drawing(client, 8), refine=False).json()["job"]
    wait_job(client, first["id"])
    r = client.post("/api/keyframes/8/refine", headers=AUTH)  # queued behind ...
    job = upload(client, 40, npr_drawing(client, 40)).json()["job"]  # ... this one, which wins
    assert wait_job(client, job["id"])["state"] == "done"
    assert wait_job(client, r.json()["job"]["id"])["state"] == "cancelled"
    mine = [(focus, msg) for frame, focus, msg in seen if frame == 40.0]
    named = [(focus, int(m.group(1))) for focus, msg in mine
             if (m := re.search(r"frame (\d+)", msg or ""))]  # fmt: skip
    assert {n for _, n in named} >= {8, 40}  # the job for 40 also refined 8 ...
    assert all(focus == n for focus, n in named)  # ... and said so with the right frame


def test_export_archive_downloads_every_file(client):
    import zipfile

    r = client.post("/api/export", headers=AUTH, json={"kind": "png"})
    job = wait_job(client, r.json()["job"]["id"], timeout=60)
    r = client.get(f"/api/jobs/{job['id']}/archive.zip", headers=AUTH)
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    assert r.headers["content-disposition"].endswith('.zip"')
    names = zipfile.ZipFile(io.BytesIO(r.content)).namelist()
    assert names == job["result"]["files"] and len(names) == 48
    assert client.get("/api/jobs/nope/archive.zip", headers=AUTH).status_code == 404


def test_an_old_link_in_a_browser_gets_a_page_that_says_what_to_do(client):
    r = client.get("/?token=old-token", headers={"Sec-Fetch-Mode": "navigate",
                                                  "Accept": "text/html"})  # fmt: skip
    assert r.status_code == 403 and r.headers["content-type"].startswith("text/html")
    assert "open the URL the studio printed" in r.text and "old-token" not in r.text
    r = client.get("/api/shot", headers={"X-LineStyle-Token": "old", "Sec-Fetch-Mode": "cors"})
    assert r.status_code == 403 and "restarted" in r.json()["error"]


def test_a_stale_cookie_from_the_last_launch_does_not_block_the_new_url(client):
    stale = {"Cookie": f"linestyle_token_{PORT}=token-of-the-last-launch"}
    r = client.get(f"/?token={TOKEN}", headers=stale)
    assert r.status_code == 200
    assert r.headers["set-cookie"].startswith(f"linestyle_token_{PORT}={TOKEN}")
    # Alone, the stale cookie is still refused; it never adds to a wrong explicit token.
    assert client.get("/api/shot", headers=stale).status_code == 403
    assert client.get("/api/shot?token=wrong", headers=stale).status_code == 403
