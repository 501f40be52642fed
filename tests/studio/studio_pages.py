"""Helpers for the studio's browser tests: Debian's Chromium driven by Playwright, a studio served
by uvicorn on a free port, polling in the page (its CSP forbids Playwright's wait_for_function)."""

from __future__ import annotations

import socket
import time
from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-quic",
    "--no-first-run",
    "--disable-sync",
]
ROOT = Path(__file__).resolve().parents[2]
# Set LINESTYLE_DOCS_SCREENSHOT=1 to refresh the README's screenshot (docs/images/studio.png).
DOCS_SCREENSHOT = ROOT / "docs" / "images" / "studio.png"

SKIP_WITHOUT_CHROMIUM = dict(
    condition=not CHROMIUM.exists(),
    reason="needs Debian's chromium at /usr/bin/chromium (apt-get install -y chromium)",
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# A horizontal pen stroke with the given pressure; returns the sheet's count of inked pixels.
PEN_STROKE = """(pressure) => {
  const el = document.getElementById("layer-sheet");
  const r = el.getBoundingClientRect();
  const y = r.top + r.height * 0.15;
  const send = (type, u) => el.dispatchEvent(new PointerEvent(type, {
    pointerId: 7, pointerType: "pen", isPrimary: true, pressure, button: 0, buttons: 1,
    clientX: r.left + r.width * u, clientY: y, bubbles: true, cancelable: true,
  }));
  send("pointerdown", 0.2);
  for (let i = 1; i <= 30; i += 1) send("pointermove", 0.2 + 0.02 * i);
  send("pointerup", 0.8);
  const d = el.getContext("2d").getImageData(0, 0, el.width, el.height).data;
  let n = 0;
  for (let i = 3; i < d.length; i += 4) if (d[i] > 128) n += 1;
  return n;
}"""


def wait_for(page, js: str, arg=None, timeout: float = 20.0, what: str | None = None):
    """Poll the function ``js(arg)`` in the page until it returns something truthy (the page's
    CSP forbids Playwright's wait_for_function, which compiles its predicate with eval)."""
    deadline = time.monotonic() + timeout
    while True:
        value = page.evaluate(js, arg)
        if value:
            return value
        if time.monotonic() > deadline:
            state = page.evaluate(
                "() => ({status: document.getElementById('status').textContent,"
                " messages: document.getElementById('messages').innerText,"
                " job: document.getElementById('job-text').textContent})"
            )
            raise AssertionError(f"timed out waiting for {what or js}; page: {state}")
        time.sleep(0.05)
