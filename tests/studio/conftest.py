"""Fixtures of the studio's browser tests (helpers in studio_pages.py)."""

from __future__ import annotations

import shutil
import threading
import time

import pytest
from studio_pages import CHROMIUM, CHROMIUM_ARGS, free_port


@pytest.fixture
def studio(tmp_path, shots, test_data):
    """A running studio on a copy of the Spot turntable: (url, shot path, app)."""
    pytest.importorskip("uvicorn")
    import uvicorn
    from linestyle.studio.app import create_app

    shot = tmp_path / "spot_turntable.usdc"
    shutil.copy(shots / "spot_turntable.usdc", shot)
    port = free_port()
    app = create_app(
        str(shot),
        str(test_data / "tiny_model"),
        tmp_path / "studio-out",
        port=port,
        embed_budget=1.0,
        embed_steps=30,
    )
    server = uvicorn.Server(
        uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", access_log=False)
    )
    thread = threading.Thread(target=server.run, name="studio-test-server", daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        assert thread.is_alive(), "the studio server stopped during start-up"
        assert time.monotonic() < deadline, "the studio server did not start within 20 s"
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}/?token={app.state.token}", shot, app
    finally:
        server.should_exit = True
        thread.join(10)


@pytest.fixture
def browser(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path / "chromium-profile"),
            executable_path=str(CHROMIUM),
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1280, "height": 800},
            accept_downloads=True,
        )
        try:
            yield context
        finally:
            context.close()
