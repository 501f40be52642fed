"""The studio's page end to end, in headless Chromium (Debian's ``chromium``) driven by Playwright.

The studio is served by uvicorn on 127.0.0.1 (a free port) for a copy of the bundled Spot turntable
with the small trained test bundle; the test draws a stroke with the mouse, adds a keyframe with K,
waits for the progressive regeneration, plays, saves the keyframe to the sidecar and deletes it.

Playwright's own browsers are never downloaded (that cannot work here): CI installs Chromium with
``apt-get install -y chromium``. Without ``/usr/bin/chromium`` the test is skipped.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from urllib.parse import urlsplit

import pytest
from studio_pages import DOCS_SCREENSHOT, PEN_STROKE, SKIP_WITHOUT_CHROMIUM, wait_for

pytestmark = pytest.mark.skipif(**SKIP_WITHOUT_CHROMIUM)


def test_studio_draw_keyframe_play_save_delete(studio, browser, tmp_path):
    from linestyle.usd import load_keyframes

    url, shot, app = studio
    token = app.state.token
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(f"pageerror: {exc}"))
    page.on("console", lambda m: errors.append(f"console: {m.text}") if m.type == "error" else None)
    requests = []
    page.on("request", lambda r: requests.append(r))

    page.goto(url)
    wait_for(page, "() => window.studio && window.studio.ready", what="the page to start")
    # The initial job draws every frame; frame 0's drawing and its shading reference are shown.
    wait_for(page, "() => window.studio.shown().version > 0", what="frame 0's drawing")
    wait_for(page, "() => window.studio.reference.key === 'shading:0:'", what="the reference")
    first = page.evaluate("() => window.studio.shown()")
    assert first["time"] == 0
    assert page.locator("#frame-no").inner_text() == "0"
    assert page.locator("#fps").inner_text() == "24"

    # Reference opacity slider drives the reference layer.
    page.locator("#ref-opacity").fill("35")
    opacity = page.evaluate(
        "() => getComputedStyle(document.getElementById('layer-reference')).opacity"
    )
    assert float(opacity) == pytest.approx(0.35)

    # Geometry-map preview toggle: the reference switches to the depth map and back.
    page.select_option("#reference", "depth")
    wait_for(page, "() => window.studio.reference.key === 'depth:0:'", what="the depth preview")
    page.select_option("#reference", "shading")
    wait_for(page, "() => window.studio.reference.key === 'shading:0:'", what="shading again")

    # Draw a stroke with the mouse: a loop around the cow.
    box = page.locator("#layer-sheet").bounding_box()
    cx, cy = box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.55
    rx, ry = box["width"] * 0.28, box["height"] * 0.25
    import math

    page.mouse.move(cx + rx, cy)
    page.mouse.down()
    for i in range(1, 41):
        a = 2 * math.pi * i / 40
        page.mouse.move(cx + rx * math.cos(a), cy + ry * math.sin(a) * (1 + 0.15 * math.sin(3 * a)))
    page.mouse.up()
    assert page.evaluate("() => window.studio.sheet.strokes") == 1
    assert page.evaluate("() => !window.studio.sheet.isEmpty()")
    # Ctrl+Z / Ctrl+Shift+Z undo and redo the stroke.
    page.keyboard.press("Control+z")
    assert page.evaluate("() => window.studio.sheet.isEmpty()")
    page.keyboard.press("Control+Shift+z")
    assert page.evaluate("() => !window.studio.sheet.isEmpty()")
    page.screenshot(path=str(tmp_path / "studio-drawing.png"))

    # K adds the sheet as a keyframe at frame 0; the shot regenerates progressively.
    page.keyboard.press("k")
    wait_for(page, "() => document.querySelectorAll('#key-list li').length === 1", what="the key")
    wait_for(
        page,
        "() => window.studio.lastPreviewSeconds !== undefined",
        what="the first regenerated frame on screen",
    )
    preview = page.evaluate("() => window.studio.lastPreviewSeconds")
    assert 0 < preview < 20
    assert page.locator("#t-first").inner_text() not in ("–", "…")
    wait_for(
        page,
        "() => document.querySelector('#key-list li .stage').classList.contains('refined')",
        timeout=30,
        what="the keyframe to be refined",
    )
    wait_for(page, "() => /0 z0 · 0 pending/.test(document.getElementById('frame-stages').textContent)",
             what="every frame refined")  # fmt: skip
    after = wait_for(
        page,
        "(v) => { const s = window.studio.shown(); return s.version > v && s.stage === 'refined' && s; }",
        first["version"],
        what="frame 0 redrawn with the refined code",
    )
    assert after["time"] == 0
    wait_for(page, "() => /\\d/.test(document.getElementById('t-refined').textContent)",
             what="the refined time")  # fmt: skip
    assert page.locator("#t-z0").inner_text() not in ("–", "…")
    assert page.evaluate("() => window.studio.timeline.keyframes.has(0)")
    assert "keyframe" in page.locator("#badge").inner_text()
    page.screenshot(path=str(tmp_path / "studio-keyframe.png"))

    # Edit the keyframe (its drawing comes back on the sheet), add a stroke, replace it with K.
    page.locator("#key-list li .key-edit").click()
    wait_for(page, "() => !window.studio.sheet.isEmpty()", what="the keyframe's drawing")
    assert page.locator("#key-list li .key-edit").inner_text() == "Replace"
    page.mouse.move(cx - rx * 0.5, cy - ry * 0.2)
    page.mouse.down()
    page.mouse.move(cx, cy + ry * 0.3, steps=8)
    page.mouse.move(cx + rx * 0.5, cy - ry * 0.2, steps=8)
    page.mouse.up()
    page.keyboard.press("k")
    wait_for(
        page,
        "() => { const k = window.studio.state.keyframes[0];"
        " return k && k.revision === 1 && k.stage === 'refined'; }",
        timeout=30,
        what="the replaced keyframe to be refined",
    )

    # Play (space) at the shot's fps, pause (space): the shown frame changed.
    page.keyboard.press(" ")
    assert page.evaluate("() => window.studio.timeline.playing")
    wait_for(page, "() => window.studio.currentTime() >= 6", what="playback to advance")
    page.keyboard.press(" ")
    assert not page.evaluate("() => window.studio.timeline.playing")
    t = page.evaluate("() => window.studio.currentTime()")
    assert t > 0
    assert page.locator("#frame-no").inner_text() == str(int(t))
    shown = wait_for(
        page,
        "(t) => { const s = window.studio.shown(); return s.time === t && s; }",
        t,
        what="the paused frame's drawing",
    )
    assert shown["checksum"] != after["checksum"]
    # Arrow keys step one frame.
    page.keyboard.press("ArrowRight")
    assert page.evaluate("() => window.studio.currentTime()") == t + 1
    page.keyboard.press("ArrowLeft")
    page.screenshot(path=str(tmp_path / "studio-playback.png"))

    # Scrub: a click three quarters along the timeline shows a frame near 35 of 0..47.
    tl = page.locator("#timeline").bounding_box()
    page.mouse.click(tl["x"] + 10 + (tl["width"] - 20) * 0.75, tl["y"] + tl["height"] / 2)
    scrubbed = page.evaluate("() => window.studio.currentTime()")
    assert 33 <= scrubbed <= 37
    assert page.locator("#frame-no").inner_text() == str(int(scrubbed))
    wait_for(page, "(t) => window.studio.shown().time === t", scrubbed, what="the scrubbed frame")

    # Pen pressure thins the line (synthetic pen events: Playwright's mouse has no pressure).
    ink = page.evaluate(PEN_STROKE, 1.0)
    page.locator("#clear").click()
    light = page.evaluate(PEN_STROKE, 0.2)
    assert 0 < light < 0.7 * ink
    assert "pen 0.20" in page.locator("#pressure-hint").inner_text()
    page.locator("#clear").click()
    page.keyboard.press("Home")
    assert page.evaluate("() => window.studio.currentTime()") == 0
    page.keyboard.press("End")
    assert page.evaluate("() => window.studio.currentTime()") == 47
    page.keyboard.press("Shift+ArrowLeft")  # to the previous keyframe
    assert page.evaluate("() => window.studio.currentTime()") == 0
    for _ in range(9):
        page.keyboard.press("ArrowRight")

    # Start from the current frame's drawing, clear it, start from an NPR mix (paper Fig. 3).
    page.locator("#from-frame").click()
    wait_for(page, "() => !window.studio.sheet.isEmpty()", what="the frame on the sheet")
    page.locator("#clear").click()
    assert page.evaluate("() => window.studio.sheet.isEmpty()")
    page.locator("#ref-opacity").fill("70")
    page.select_option("#npr-sc", "0")
    page.locator("#from-npr").click()
    wait_for(page, "() => !window.studio.sheet.isEmpty()", what="the NPR drawing on the sheet")
    assert "my drawing" in page.locator("#badge").inner_text()
    page.screenshot(path=str(tmp_path / "studio-npr.png"))
    page.locator("#clear").click()

    # Export a GIF: the job writes it to the studio's output folder.
    page.locator("#export-gif").click()
    job = wait_for(
        page,
        "() => window.studio.lastExport && window.studio.lastExport.state === 'done'"
        " && window.studio.lastExport",
        what="the GIF export",
    )
    gif = Path(job["result"]["folder"]) / job["result"]["files"][0]
    assert gif.suffix == ".gif" and gif.stat().st_size > 0

    # Save to shot: the keyframe is in the sidecar (beside the copied shot, never examples/).
    page.locator("#save").click()
    saved = wait_for(page, "() => window.studio.lastSave", what="the save")
    assert Path(saved["sidecar"]).parent == shot.parent
    keys = load_keyframes(shot)
    assert keys is not None and keys.times == [0.0]

    # Delete it from the keyframes panel; save again: the sidecar has no keyframes left.
    page.locator("#key-list li .key-delete").click()
    wait_for(page, "() => document.querySelectorAll('#key-list li').length === 0", what="delete")
    wait_for(page, "() => !window.studio.timeline.keyframes.size", what="the marker to go")
    page.evaluate("() => { window.studio.lastSave = null; }")
    page.locator("#save").click()
    wait_for(page, "() => window.studio.lastSave", what="the second save")
    assert len(load_keyframes(shot)) == 0

    page.screenshot(path=str(tmp_path / "studio.png"))
    if os.environ.get("LINESTYLE_DOCS_SCREENSHOT"):
        shutil.copy(tmp_path / "studio-npr.png", DOCS_SCREENSHOT)

    # The token travels only in the page URL and the X-LineStyle-Token header.
    origin = "{0.scheme}://{0.netloc}".format(urlsplit(url))
    for req in requests:
        assert req.url.startswith(origin) or req.url.startswith("data:"), req.url
        if "/api/" in req.url:
            assert "token" not in req.url, req.url
            assert req.headers.get("x-linestyle-token") == token, req.url
    assert not errors, errors
