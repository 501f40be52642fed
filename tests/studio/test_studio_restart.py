"""Ctrl+C loses nothing: ``linestyle studio`` (a real process on a real socket) gets three keyframes
that are never saved and a draft, is stopped with SIGINT and started again on the same shot. The tab
left open tells the artist in one line what to do within 10 s of the new server answering (and stops
asking the server); the new server's URL lists the three keyframes, refined, with their drawings,
and the draft is back on its frame."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
from studio_pages import DOCS_SCREENSHOT, SKIP_WITHOUT_CHROMIUM, free_port, wait_for

pytestmark = pytest.mark.skipif(**SKIP_WITHOUT_CHROMIUM)

RESTART_SCREENSHOT = DOCS_SCREENSHOT.parent / "studio-restart.png"


def start_studio(shot, model, out, port):
    """``linestyle studio`` in a child process: (process, the URL it printed)."""
    cmd = [sys.executable, "-m", "linestyle", "studio", str(shot), "--model", str(model),
           "--port", str(port), "--no-browser", "--output", str(out), "--budget", "0.5"]  # fmt: skip
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )  # fmt: skip
    for line in proc.stdout:
        if line.startswith("open http://"):
            return proc, line.split()[1]
    proc.kill()
    raise AssertionError(f"linestyle studio printed no URL (exit {proc.wait()})")


def wait_up(url: str, timeout: float = 60.0, clock=time.monotonic) -> float:
    """Block until the server at ``url`` answers; returns when (``clock()``)."""
    import httpx

    token = url.split("token=")[1]
    base = url.split("/?")[0]
    end = time.monotonic() + timeout
    while True:
        try:
            r = httpx.get(f"{base}/api/shot", headers={"X-LineStyle-Token": token}, timeout=5)
            if r.status_code == 200:
                return clock()
        except httpx.HTTPError:
            pass
        assert time.monotonic() < end, f"the studio at {base} did not answer"
        time.sleep(0.1)


def stop(proc) -> int:
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(40)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError("the studio did not stop within 40 s of SIGINT") from None


def draw(page, u0, v0, u1, v1, steps=12):
    box = page.locator("#layer-sheet").bounding_box()
    page.mouse.move(box["x"] + box["width"] * u0, box["y"] + box["height"] * v0)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * u1, box["y"] + box["height"] * v1, steps=steps)
    page.mouse.up()


def seek(page, t):
    page.evaluate("(t) => window.studio.timeline.seek(window.studio.timeline.indexOf(t))", t)
    wait_for(page, "(t) => window.studio.currentTime() === t", t, what=f"frame {t}")


def test_unsaved_keyframes_survive_sigint_and_the_old_tab_says_what_to_do(
    browser, tmp_path, shots, test_data
):
    shot = tmp_path / "spot_turntable.usdc"
    shutil.copy(shots / "spot_turntable.usdc", shot)
    out, model, port = tmp_path / "studio-out", test_data / "tiny_model", free_port()
    proc, url = start_studio(shot, model, out, port)
    second = None
    try:
        wait_up(url)
        page = browser.new_page()
        page.goto(url)
        wait_for(page, "() => window.studio && window.studio.ready", what="the page to start")
        # Three keyframes, never saved.
        for i, t in enumerate((4, 20, 36)):
            seek(page, t)
            draw(page, 0.25, 0.3 + 0.15 * i, 0.75, 0.6 - 0.1 * i)
            page.keyboard.press("k")
            wait_for(page, "(n) => window.studio.state.keyframes.length === n", i + 1,
                     what=f"keyframe {t}")  # fmt: skip
        wait_for(page, "() => window.studio.state.unsaved.count === 3", what="3 unsaved")
        assert page.locator("#unsaved").inner_text() == "3 unsaved changes"
        before = {k["frame"]: k["drawing_hash"] for k in page.evaluate(
            "() => window.studio.state.keyframes")}  # fmt: skip
        # ... and a draft on frame 44.
        seek(page, 44)
        draw(page, 0.2, 0.8, 0.8, 0.85)
        wait_for(page, "() => window.studio.state.serverDrafts.has(44) && "
                 "!window.studio.state.pendingDrafts.size", what="the draft kept")  # fmt: skip

        assert stop(proc) == 0  # Ctrl+C: a clean exit
        requests: list[str] = []
        page.on("request", lambda r: requests.append(r.url) if "/api/" in r.url else None)
        wait_for(page, "() => /does not answer/.test(document.getElementById('status').textContent)",
                 what="the page to notice")  # fmt: skip

        second, new_url = start_studio(shot, model, out, port)
        assert new_url != url  # a new per-launch token
        up = wait_up(new_url, clock=time.time)
        wait_for(page, "() => !document.getElementById('banner').hidden", timeout=30,
                 what="the one-line instruction")  # fmt: skip
        # When the page showed it (the page's clock), after the new server first answered.
        shown = page.evaluate("() => window.studio.lostAt") / 1000 - up
        assert shown < 10, f"the instruction came {shown:.1f} s after the new server answered"
        print(f"restart: the old tab's instruction {shown:.2f} s after the new server answered")
        text = page.locator("#banner-text").inner_text()
        assert "restarted" in text and "open the address it printed" in text
        assert "\n" not in text.strip()
        page.screenshot(path=str(tmp_path / "studio-restart.png"))
        if os.environ.get("LINESTYLE_DOCS_SCREENSHOT"):
            shutil.copy(tmp_path / "studio-restart.png", RESTART_SCREENSHOT)
        # Never an endless retry: the old tab has stopped asking.
        n = len(requests)
        page.wait_for_timeout(3000)
        assert len(requests) == n, requests[n:]
        # The old link, opened again, is a page that says what to do (not raw JSON).
        old = browser.new_page()
        response = old.goto(url)
        assert response.status == 403 and "open the URL the studio printed" in old.content()
        old.close()

        # The address the new server printed, in the same tab (nothing to lose: no prompt).
        assert not page.evaluate("() => window.studio.needsLeavePrompt()")
        page.goto(new_url)
        wait_for(page, "() => window.studio && window.studio.ready", what="the new page")
        wait_for(page, "() => window.studio.state.keyframes.length === 3 && window.studio.state"
                 ".keyframes.every((k) => k.stage === 'refined')", timeout=40,
                 what="the 3 keyframes, refined")  # fmt: skip
        after = page.evaluate("() => window.studio.state.keyframes")
        assert {k["frame"]: k["drawing_hash"] for k in after} == before
        assert all(k["has_drawing"] and k["saved"] is False for k in after)
        assert page.locator("#unsaved").inner_text() == "3 unsaved changes"
        assert "restored 3 keyframe(s)" in page.locator("#messages").inner_text()
        # Their drawings come back on the sheet with Edit; the draft is back on frame 44.
        page.locator("#key-list li[data-frame='20'] .key-edit").click()
        wait_for(page, "() => window.studio.currentTime() === 20 && !window.studio.sheet.isEmpty()",
                 what="keyframe 20's drawing on the sheet")  # fmt: skip
        seek(page, 44)
        wait_for(page, "() => !window.studio.sheet.isEmpty()", what="the draft on frame 44")
    finally:
        for p in (proc, second):
            if p is not None and p.poll() is None:
                stop(p)
