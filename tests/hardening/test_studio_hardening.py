"""The studio under concurrency and a full disk: the URL is printed only once the server accepts
connections; parallel *Save to shot* requests are serialised by the sidecar lock (every one answers
200 and the sidecar holds every keyframe); a full disk answers 507 with one line and leaves the old
sidecar byte-identical."""

from __future__ import annotations

import shutil
import socket
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

pytest.importorskip("starlette")
pytest.importorskip("uvicorn")
httpx = pytest.importorskip("httpx")

from faults import disk_full, snapshot, temp_files  # noqa: E402
from studio_util import Studio, drawing_png  # noqa: E402


def _connect_at_once(port: int) -> None:
    # No retry: the first connection attempt right after the URL line must succeed.
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        assert s.recv(12).startswith(b"HTTP/1.1")


def _launches(n, small_shot, tiny_model, tmp_path):
    for i in range(n):
        with Studio(small_shot, tiny_model, tmp_path / f"out{i}") as studio:
            _connect_at_once(studio.port)


def test_url_is_printed_only_when_the_server_listens(small_shot, tiny_model, tmp_path):
    # One launch here, one more in test_parallel_saves_are_serialised; 100 in the slow test.
    _launches(1, small_shot, tiny_model, tmp_path)


@pytest.mark.slow
def test_hundred_launches_all_connect(small_shot, tiny_model, tmp_path):
    _launches(100, small_shot, tiny_model, tmp_path)


def test_port_in_use_is_one_line(small_shot, tiny_model, tmp_path):
    from linestyle.cli.studio import listening_socket
    from linestyle.errors import OutputError

    held = listening_socket("127.0.0.1", 0)
    try:
        with pytest.raises(OutputError, match="cannot listen") as err:
            sock = listening_socket("127.0.0.1", held.getsockname()[1])
            sock.close()
        assert "\n" not in str(err.value)
    finally:
        held.close()


def _add_keyframes(client: httpx.Client, frames) -> None:
    for t in frames:
        r = client.post(
            "/api/keyframes",
            files={"drawing": ("d.png", drawing_png(seed=int(t)), "image/png")},
            data={"frame": str(t), "refine": "0"},
        )
        assert r.status_code == 202, r.text
    end = time.monotonic() + 60
    while time.monotonic() < end:
        keys = client.get("/api/keyframes").json()["keyframes"]
        if {k["frame"] for k in keys} >= set(map(float, frames)) and all(
            k.get("stage") in ("z0", "refined") for k in keys
        ):
            return
        time.sleep(0.05)
    raise AssertionError(f"keyframes never got a code: {keys}")


def test_parallel_saves_are_serialised(small_shot, tiny_model, tmp_path):
    from linestyle.usd import load_keyframes, sidecar_path

    shot = Path(shutil.copy(small_shot, tmp_path / "shot.usda"))
    side = sidecar_path(shot)
    frames = [0, 2, 5]
    with Studio(shot, tiny_model, tmp_path / "out") as studio:
        _connect_at_once(studio.port)
        with httpx.Client(base_url=studio.base, headers=studio.headers, timeout=60) as client:
            _add_keyframes(client, frames)

            def save(_):
                r = client.post("/api/save")
                return r.status_code, r.text

            with ThreadPoolExecutor(20) as pool:
                for _ in range(10):
                    side.unlink(missing_ok=True)
                    results = list(pool.map(save, range(20)))
                    assert [s for s, _ in results] == [200] * 20, results
                    assert sorted(load_keyframes(shot).times) == [float(t) for t in frames]
    assert temp_files(tmp_path) == []


def test_save_on_a_full_disk_is_507_and_keeps_the_sidecar(small_shot, tiny_model, tmp_path):
    import linestyle as ls
    from linestyle.studio.app import create_app

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from starlette.testclient import TestClient

    shot = Path(shutil.copy(small_shot, tmp_path / "shot.usda"))
    seq, model = ls.open_stage(shot), ls.load_model(tiny_model, threads=1)
    app = create_app(seq, model, tmp_path / "out", token="t", port=8765, warm=False)
    try:
        client = TestClient(app, base_url="http://127.0.0.1:8765")
        client.headers.update({"X-LineStyle-Token": "t"})
        _add_keyframes(client, [1])
        assert client.post("/api/save").status_code == 200
        _add_keyframes(client, [4])
        # The edit job goes on after z0 (stroke appearance, journal): let it finish first.
        assert app.state.session.jobs.wait_idle(60)
        before = snapshot(tmp_path)
        for budget in (0, 50, 400):
            with disk_full(after_bytes=budget):
                r = client.post("/api/save")
            assert r.status_code == 507, r.text
            error = r.json()["error"]
            assert "\n" not in error and "disk full" in error
            assert snapshot(tmp_path) == before and temp_files(tmp_path) == []
        with disk_full(after_bytes=None, at_fsync=True):
            assert client.post("/api/save").status_code == 507
        assert snapshot(tmp_path) == before
        assert client.post("/api/save").status_code == 200
        assert sorted(ls.usd.load_keyframes(shot).times) == [1.0, 4.0]
    finally:
        app.state.session.close()
