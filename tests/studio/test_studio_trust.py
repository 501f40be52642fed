"""A studio an artist can trust (issue 29), in headless Chromium: nothing is lost (drafts survive a
reload, Delete can be undone byte for byte, K on an empty sheet asks, closing with unsaved keyframes
asks), the artist's drawing beside what the model generated, stroke-style previews, downloads,
keys that respect the focused control, focus rings, the shortcut sheet and an axe-core audit."""

from __future__ import annotations

import hashlib
import io
import os
import shutil
import zipfile
from pathlib import Path

import pytest
from studio_pages import ROOT, SKIP_WITHOUT_CHROMIUM, wait_for

pytestmark = pytest.mark.skipif(**SKIP_WITHOUT_CHROMIUM)

AXE = Path(__file__).resolve().parent / "vendor" / "axe.min.js"
DOCS = ROOT / "docs" / "images"

# Mouse strokes in sheet coordinates (0..1): a loop around the cow and, for the comparison,
# hatching on the empty paper of the top-left corner, which a model drawing from geometry cannot
# reproduce.
LOOP = [(0.5 + 0.28 * c, 0.55 + 0.25 * s) for c, s in
        [(1, 0), (0.7, 0.7), (0, 1), (-0.7, 0.7), (-1, 0), (-0.7, -0.7), (0, -1), (0.7, -0.7),
         (1, 0)]]  # fmt: skip
HATCH = [[(0.04, 0.04 + 0.03 * i), (0.2, 0.04 + 0.03 * i)] for i in range(5)]


def draw(page, points, steps=4):
    box = page.locator("#layer-sheet").bounding_box()

    def at(u, v):
        return box["x"] + box["width"] * u, box["y"] + box["height"] * v

    page.mouse.move(*at(*points[0]))
    page.mouse.down()
    for u, v in points[1:]:
        page.mouse.move(*at(u, v), steps=steps)
    page.mouse.up()


def seek(page, t):
    page.evaluate("(t) => window.studio.timeline.seek(window.studio.timeline.indexOf(t))", t)
    wait_for(page, "(t) => window.studio.currentTime() === t", t, what=f"frame {t}")


def keys(page):
    return page.evaluate("() => window.studio.state.keyframes")


def ink_in(page, canvas_id, box=(0.0, 0.0, 1.0, 1.0), red=False):
    """Pixels with ink (dark, or red where ``red``) inside a box (fractions) of a canvas."""
    return page.evaluate(
        """([id, b, red]) => {
      const c = document.getElementById(id);
      const x0 = Math.floor(b[0] * c.width), y0 = Math.floor(b[1] * c.height);
      const w = Math.max(1, Math.floor((b[2] - b[0]) * c.width));
      const h = Math.max(1, Math.floor((b[3] - b[1]) * c.height));
      const d = c.getContext("2d").getImageData(x0, y0, w, h).data;
      let n = 0;
      for (let i = 0; i < d.length; i += 4) {
        if (red ? d[i + 3] > 128 && d[i] > 150 && d[i + 1] < 100
                : d[i + 3] > 128 && d[i] + d[i + 1] + d[i + 2] < 384) n += 1;
      }
      return n;
    }""",
        [canvas_id, list(box), red],
    )


def axe_audit(page) -> tuple[list[dict], set[str]]:
    """axe-core's WCAG 2 A/AA rules on the page as it is: (violations, ids of the rules passed)."""
    page.evaluate(AXE.read_text() + "\n;0")
    result = page.evaluate(
        """async () => {
      const r = await axe.run(document, {runOnly: {type: "tag", values: ["wcag2a", "wcag2aa"]}});
      return {passes: r.passes.map((v) => v.id), violations: r.violations.map((v) => ({
        id: v.id, help: v.help,
        nodes: v.nodes.slice(0, 5).map((n) => n.target.join(" ") + " :: " + n.failureSummary)}))};
    }"""
    )
    return result["violations"], set(result["passes"])


def contrast(fg: str, bg: str) -> float:
    def lum(rgb):
        c = [v / 255 for v in rgb]
        c = [v / 12.92 if v <= 0.03928 else ((v + 0.055) / 1.055) ** 2.4 for v in c]
        return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]

    def parse(text):
        return [int(float(v)) for v in text[text.index("(") + 1 : text.index(")")].split(",")[:3]]

    a, b = lum(parse(fg)), lum(parse(bg))
    return (max(a, b) + 0.05) / (min(a, b) + 0.05)


def api_get(app, path):
    import httpx

    port = app.state.config.port
    return httpx.get(
        f"http://127.0.0.1:{port}{path}", headers={"X-LineStyle-Token": app.state.token}
    )


def test_studio_an_artist_can_trust(studio, browser, tmp_path):
    url, shot, app = studio
    page = browser.new_page()
    page.set_viewport_size({"width": 1440, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(f"pageerror: {exc}"))
    page.on("console", lambda m: errors.append(f"console: {m.text}") if m.type == "error" else None)
    page.goto(url)
    wait_for(page, "() => window.studio && window.studio.ready", what="the page to start")
    wait_for(page, "() => window.studio.shown().version > 0", what="frame 0's drawing")

    # No "refined" badge without a keyframe: the frames are the bundle's preset.
    badge = page.locator("#badge").inner_text()
    assert "preset" in badge and "refined" not in badge
    assert "preset" in page.locator("#frame-stages").inner_text()
    assert page.locator("#unsaved").is_hidden()

    # K on an empty sheet asks; Escape answers no and nothing is added.
    page.keyboard.press("k")
    wait_for(page, "() => document.getElementById('confirm').open", what="the question")
    assert "empty" in page.locator("#confirm-text").inner_text()
    page.keyboard.press("Escape")
    wait_for(page, "() => !document.getElementById('confirm').open", what="the dialog to close")
    wait_for(page, "() => /no keyframe added/.test(document.getElementById('messages').textContent)",
             what="the answer noted")  # fmt: skip
    assert keys(page) == []

    # Keys on a focused control act on the control, not on the shortcuts.
    page.focus("#show-generated")
    page.keyboard.press(" ")
    assert not page.is_checked("#show-generated")
    assert not page.evaluate("() => window.studio.timeline.playing")
    page.keyboard.press(" ")
    assert page.is_checked("#show-generated")
    page.focus("#width")
    page.keyboard.press("ArrowRight")
    assert page.input_value("#width") == "1.25"
    assert page.evaluate("() => window.studio.currentTime()") == 0
    page.focus("#tool-eraser")
    page.keyboard.press(" ")
    assert page.get_attribute("#tool-eraser", "aria-pressed") == "true"
    assert not page.evaluate("() => window.studio.timeline.playing")
    page.keyboard.press("Escape")  # the keyboard back to the shortcuts
    page.keyboard.press(" ")
    assert page.evaluate("() => window.studio.timeline.playing")
    page.keyboard.press(" ")
    page.keyboard.press("b")
    assert page.get_attribute("#tool-pen", "aria-pressed") == "true"
    # The focused timeline is a slider: arrows move it.
    page.evaluate("() => window.studio.timeline.seek(0)")
    page.focus("#timeline")
    page.keyboard.press("ArrowRight")
    page.keyboard.press("ArrowRight")
    assert page.evaluate("() => window.studio.currentTime()") == 2
    assert page.get_attribute("#timeline", "aria-valuenow") == "2"
    page.keyboard.press("Escape")

    # ? lists every shortcut.
    page.keyboard.press("?")
    wait_for(page, "() => document.getElementById('shortcuts').open", what="the shortcut sheet")
    sheet_text = page.locator("#shortcuts").inner_text()
    for key in ("Space", "K", "Shift", "Home", "Ctrl", "Esc", "?", "C"):
        assert key in sheet_text, key
    page.screenshot(path=str(tmp_path / "studio-shortcuts.png"))
    page.keyboard.press("Escape")
    wait_for(page, "() => !document.getElementById('shortcuts').open", what="the sheet to close")

    # A visible focus ring on every control reached with Tab (the black Pen button included).
    page.evaluate("() => document.activeElement && document.activeElement.blur()")
    rings, first = [], None
    for _ in range(80):
        page.keyboard.press("Tab")
        el = page.evaluate(
            """() => { const e = document.activeElement; const s = getComputedStyle(e);
          let bg = "rgb(255, 255, 255)";
          for (let p = e.parentElement; p; p = p.parentElement) {
            const c = getComputedStyle(p).backgroundColor;
            if (c && c !== "rgba(0, 0, 0, 0)" && c !== "transparent") { bg = c; break; }
          }
          return {id: e.id || e.textContent.trim().slice(0, 20), tag: e.tagName,
                  style: s.outlineStyle, width: parseFloat(s.outlineWidth), color: s.outlineColor,
                  bg}; }"""
        )
        key = (el["tag"], el["id"])
        if key == first or el["tag"] == "BODY":
            break
        first = first or key
        rings.append(el)
    ids = {r["id"] for r in rings}
    assert {"tool-pen", "width", "add-key", "save", "help", "timeline", "play"} <= ids, ids
    for r in rings:
        assert r["style"] != "none" and r["width"] >= 2, r
        assert contrast(r["color"], r["bg"]) >= 3.0, r
    page.evaluate("() => document.activeElement && document.activeElement.blur()")

    # A draft on the sheet survives a reload (the server keeps it in the journal).
    seek(page, 5)
    draw(page, LOOP)
    wait_for(page, "() => window.studio.state.serverDrafts.has(5) && "
             "!window.studio.state.pendingDrafts.size", what="the draft to be kept")  # fmt: skip
    before = page.evaluate("() => window.studio.sheet.state().image.data.filter((v, i) => i % 4 == 3 && v > 128).length")  # fmt: skip
    assert before > 0
    assert not page.evaluate("() => window.studio.needsLeavePrompt()")  # nothing would be lost
    page.reload()
    wait_for(page, "() => window.studio && window.studio.ready", what="the page after a reload")
    assert page.evaluate("() => window.studio.timeline.drafts.has(5)")
    seek(page, 5)
    wait_for(page, "() => !window.studio.sheet.isEmpty()", what="the draft back on the sheet")
    after = page.evaluate("() => window.studio.sheet.state().image.data.filter((v, i) => i % 4 == 3 && v > 128).length")  # fmt: skip
    assert after == before

    # Hatching on the empty paper, then K: a keyframe the model cannot fully reproduce.
    for stroke in HATCH:
        draw(page, stroke, steps=6)
    page.keyboard.press("k")
    wait_for(page, "() => window.studio.state.keyframes.length === 1", what="the keyframe")
    wait_for(page, "() => window.studio.state.keyframes[0].stage === 'refined'", timeout=40,
             what="the keyframe refined")  # fmt: skip
    assert page.evaluate("() => window.studio.state.serverDrafts.size") == 0  # a keyframe now
    wait_for(page, "() => !document.getElementById('unsaved').hidden", what="the unsaved mark")
    assert page.locator("#unsaved").inner_text() == "1 unsaved change"
    assert "unsaved" in page.locator("#key-list li").inner_text()

    # Progress lines name the frame being worked on (an edit job also refines other keyframes).
    line = page.evaluate(
        "() => window.studio.jobLine({kind: 'add', frame: 28, focus: 20, state: 'running',"
        " phase: 'refine', message: 'L-BFGS on frame 20'})"
    )
    assert line == "frame 20: refine — L-BFGS on frame 20 (add of frame 28)"
    assert page.locator("#job-text").inner_text().startswith(("frame 5:", "idle"))

    # Side by side: the artist's drawing and the generated frame, with the loss and dropped ink.
    page.keyboard.press("c")
    wait_for(page, "() => window.studio.compared && window.studio.compared.frame === 5",
             what="the comparison")  # fmt: skip
    assert page.locator("#stack").is_hidden() and page.locator("#compare").is_visible()
    cmp = page.evaluate("() => window.studio.compared")
    assert cmp["dropped_ink"] > 0 and cmp["loss"] is not None
    corner = (0.0, 0.0, 0.25, 0.25)
    mine, generated = ink_in(page, "cmp-mine"), ink_in(page, "cmp-generated")
    assert mine > 0 and generated > 0
    assert ink_in(page, "cmp-mine", corner) > 10
    assert ink_in(page, "cmp-generated", corner) < 0.25 * ink_in(page, "cmp-mine", corner)
    assert ink_in(page, "cmp-dropped", corner, red=True) > 0  # the hatching is marked dropped
    # The stroke appearance, learned after the refinement, adds the unpaired-ink share.
    wait_for(page, "() => /unpaired ink/.test(document.getElementById('cmp-info').textContent)",
             what="the unpaired-ink share")  # fmt: skip
    info = page.locator("#cmp-info").inner_text()
    assert "embedding loss" in info and "not reproduced" in info
    assert page.evaluate("() => window.studio.compared.unpaired_ink") > 0
    page.screenshot(path=str(tmp_path / "studio-compare.png"))
    page.keyboard.press("c")
    assert page.locator("#stack").is_visible()

    # The stroke-style picker previews in the canvas.
    plain = page.evaluate("() => window.studio.shown().checksum")
    page.select_option("#stroke-style", "brushy")
    page.evaluate("() => document.activeElement.blur()")
    wait_for(page, "() => (window.studio.generated.key || '').endsWith(':brushy')",
             what="the brushy preview")  # fmt: skip
    assert page.evaluate("() => window.studio.shown().checksum") != plain
    assert "brushy strokes (preview)" in page.locator("#badge").inner_text()
    page.select_option("#stroke-style", "")
    page.evaluate("() => document.activeElement.blur()")
    wait_for(page, "(c) => window.studio.shown().checksum === c", plain, what="back to plain")

    # Delete, then Undo: the same keyframe, byte for byte (drawing hash, code, drawing PNG).
    key = keys(page)[0]
    png = hashlib.sha256(api_get(app, "/api/keyframes/5/drawing.png").content).hexdigest()
    page.locator("#key-list li .key-delete").click()
    wait_for(page, "() => !window.studio.state.keyframes.length", what="the delete")
    wait_for(page, "() => !document.getElementById('toast').hidden", what="the Undo offer")
    assert "Keyframe 5 deleted" in page.locator("#toast").inner_text()
    page.locator("#toast-undo").click()
    wait_for(page, "() => window.studio.state.keyframes.length === 1", what="the undo")
    back = keys(page)[0]
    for field in ("drawing_hash", "code_hash", "stage", "revision", "report"):
        assert back[field] == key[field], field
    assert hashlib.sha256(api_get(app, "/api/keyframes/5/drawing.png").content).hexdigest() == png
    assert page.locator("#toast").is_hidden()

    # Exports are downloadable from the page: one GIF, a ZIP of the PNG sequence.
    page.locator("#export-gif").click()
    page.locator("#export-png").click()
    wait_for(page, "() => document.querySelectorAll('#export-list button.download').length === 2",
             timeout=60, what="both exports")  # fmt: skip
    downloads = {}
    for button in page.locator("#export-list button.download").all():
        with page.expect_download() as info:
            button.click()
        d = info.value
        downloads[Path(d.suggested_filename).suffix] = Path(d.path()).read_bytes()
    assert downloads[".gif"][:6] == b"GIF89a"
    names = zipfile.ZipFile(io.BytesIO(downloads[".zip"])).namelist()
    assert len(names) == 48 and all(n.endswith(".png") for n in names)

    # axe-core: no WCAG 2 A/AA violations (contrast, labels, names, ARIA) with everything shown.
    violations, passed = axe_audit(page)
    assert not violations, violations
    # ... and the rules did run on this page: text contrast, form labels, button names.
    assert {"color-contrast", "label", "button-name", "aria-valid-attr-value"} <= passed, passed
    page.screenshot(path=str(tmp_path / "studio-trust.png"))
    if os.environ.get("LINESTYLE_DOCS_SCREENSHOT"):
        shutil.copy(tmp_path / "studio-shortcuts.png", DOCS / "studio-shortcuts.png")

    # Closing the tab with an unsaved keyframe: the browser's leave-page prompt.
    assert page.evaluate("() => window.studio.needsLeavePrompt()")
    with page.expect_event("dialog") as prompt:
        page.close(run_before_unload=True)
    assert prompt.value.type == "beforeunload"
    prompt.value.accept()
    assert not errors, errors
