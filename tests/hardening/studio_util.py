"""Launching a real ``linestyle studio`` process for the hardening tests."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

URL_LINE = re.compile(r"^open (http://127\.0\.0\.1:(\d+)/\?token=(\S+))$")


def drawing_png(size: int = 64, seed: int = 0) -> bytes:
    """A black-on-white PNG with a few strokes."""
    from PIL import Image, ImageDraw

    rng = np.random.default_rng(seed)
    img = Image.new("L", (size, size), 255)
    draw = ImageDraw.Draw(img)
    for _ in range(4):
        x0, y0, x1, y1 = (int(v) for v in rng.integers(4, size - 4, 4))
        draw.line((x0, y0, x1, y1), fill=0, width=2)
    buf = io.BytesIO()
    img.save(buf, "PNG")
    return buf.getvalue()


class Studio:
    """``linestyle studio SHOT --port 0`` in a child process; ``url``/``port``/``token`` come from
    its ``open …`` line, read the moment it is printed."""

    def __init__(self, shot: Path, model: Path, output: Path, timeout: float = 120.0):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        cmd = [sys.executable, "-m", "linestyle", "studio", str(shot), "--model", str(model)]
        cmd += ["--port", "0", "--no-browser", "--output", str(output), "--threads", "1"]
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
        )
        end = time.monotonic() + timeout
        self.url = None
        while time.monotonic() < end:
            line = self.proc.stdout.readline()
            if not line:
                break
            match = URL_LINE.match(line.strip())
            if match:
                self.url, self.port, self.token = (
                    match.group(1),
                    int(match.group(2)),
                    match.group(3),
                )
                break
        if self.url is None:
            self.close()
            raise AssertionError(f"the studio printed no URL: {self.proc.stderr.read()[-2000:]}")
        self.base = f"http://127.0.0.1:{self.port}"
        self.headers = {"X-LineStyle-Token": self.token}

    def close(self) -> str:
        self.proc.terminate()
        try:
            _, err = self.proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        return err

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
