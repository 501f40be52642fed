"""The add-on's side of the stroke worker process (:mod:`.stroke_worker`).

:class:`StrokeWorker` starts the process once per Blender session (the imports take a second; later
renders find it warm), sends it frames and hands its results to a callback from a reader thread.
Where no separate Python interpreter can be started (``sys.executable`` is not one, or the start
fails), :func:`get` returns None and the add-on does all the stroke work in its own thread.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import threading
from pathlib import Path

from .stroke_worker import read_message, write_message

log = logging.getLogger(__name__)

SCRIPT = Path(__file__).with_name("stroke_worker.py")
_worker: StrokeWorker | None = None
_failed = False


def _folders() -> list[str]:
    """Where the worker finds the SDK, numpy and scipy (the add-on's own import locations)."""
    import linestyle
    import numpy
    import scipy

    out: list[str] = []
    for mod in (linestyle, numpy, scipy):
        folder = str(Path(mod.__file__).resolve().parents[1])
        if folder not in out:
            out.append(folder)
    return out


class StrokeWorker:
    def __init__(self):
        exe = Path(sys.executable or "")
        if not exe.is_file() or "python" not in exe.name.lower():
            raise OSError(f"{exe}: not a Python interpreter")
        env = dict(os.environ)
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            env[var] = "1"  # one core's worth: the add-on's threads use the others
        self.proc = subprocess.Popen(
            [str(exe), "-I", str(SCRIPT), *_folders()],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
        )
        self._lock = threading.Lock()
        self.listener = None  # called with each result message, from the reader thread
        self.ready = threading.Event()
        self.dead = False
        threading.Thread(target=self._read, name="linestyle stroke worker", daemon=True).start()

    def _read(self) -> None:
        while True:
            try:
                message = read_message(self.proc.stdout)
            except Exception as exc:  # a broken pipe or a torn pickle
                log.error("linestyle stroke worker: %s", exc)
                message = None
            if message is None:
                self.dead = True
                listener = self.listener
                if listener is not None:
                    listener(("dead",))
                return
            if message[0] == "ready":
                self.ready.set()
                continue
            listener = self.listener
            if listener is not None:
                listener(message)

    @property
    def alive(self) -> bool:
        return not self.dead and self.proc.poll() is None

    def send(self, message) -> None:
        with self._lock:
            write_message(self.proc.stdin, message)

    def close(self) -> None:
        try:
            self.send(("quit",))
            self.proc.stdin.close()
            self.proc.wait(timeout=5)
        except Exception:
            self.proc.kill()


def get() -> StrokeWorker | None:
    """The running stroke worker, started on first use; None where none can run."""
    global _worker, _failed
    if _worker is not None and _worker.alive:
        return _worker
    if _failed and _worker is None:
        return None
    try:
        _worker = StrokeWorker()
    except Exception as exc:
        log.warning("linestyle: no stroke worker process (%s); strokes run in one thread", exc)
        _worker, _failed = None, True
    return _worker


def close() -> None:
    global _worker
    if _worker is not None:
        _worker.close()
        _worker = None
