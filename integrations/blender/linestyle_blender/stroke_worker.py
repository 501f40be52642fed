"""The stroke worker: a second process that vectorises and restyles frames for the add-on.

Blender's Python runs the add-on's threads under one GIL, and the stroke work (vectorise, track,
K-NN restyle) is Python-heavy, so a second core is used by a second process. The add-on starts this
file as a script with the interpreter Blender runs (``sys.executable``), in isolated mode, with the
folders of the SDK, numpy and scipy as arguments; it never imports ``bpy`` or ``pxr``.

Protocol (pickles with an 8-byte length on stdin / stdout; stdout is the protocol alone: fd 1 is
pointed at stderr once the protocol has its own copy of it):

* → ``("begin", job, appearances, size, extrapolate, ease)``: a render; ``appearances`` are the
  keyframes' appearance dicts by time (empty: vectorise only);
* → ``("frame", job, key, t, drawing, motion, run)``: one frame; ``run`` is None inside a tracking
  run, else the run's number where tracking restarts (``AppearanceStyler.restart(run)``: ids and
  seeds depend on it, so a run gives the same strokes here as in Blender's process);
  ← ``("strokes", job, key, strokes, ink, cpu_s)``, or ``("error", job, exc)``;
* → ``("cancel", job)``: drop the job's remaining frames; → ``("quit",)``.
"""

from __future__ import annotations

import os
import pickle
import queue
import struct
import sys
import threading
import time

_HEAD = struct.Struct("<Q")


def read_message(stream):
    """One message, or None at the end of the stream."""
    head = stream.read(_HEAD.size)
    if len(head) < _HEAD.size:
        return None
    (n,) = _HEAD.unpack(head)
    data = stream.read(n)
    if len(data) < n:
        return None
    return pickle.loads(data)


def write_message(stream, message) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEAD.pack(len(data)) + data)
    stream.flush()


def main(argv: list[str]) -> int:
    for folder in reversed(argv):
        if folder not in sys.path:
            sys.path.insert(0, folder)
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # stray prints (ours or a library's) go to stderr, never into the protocol
    inp = os.fdopen(os.dup(0), "rb")
    sys.modules.setdefault("pxr", None)  # the stroke work needs no USD; never load a second one
    from linestyle.errors import DrawingError
    from linestyle.strokes.appearance import Appearance, AppearanceStyler
    from linestyle.strokes.vectorise import vectorise

    inbox: queue.Queue = queue.Queue()

    def reader() -> None:  # keeps the parent's writes from blocking while a frame is processed
        while True:
            message = read_message(inp)
            inbox.put(message)
            if message is None:
                return

    threading.Thread(target=reader, daemon=True).start()
    write_message(out, ("ready", os.getpid()))
    job = None
    styler = None
    while True:
        message = inbox.get()
        if message is None or message[0] == "quit":
            return 0
        kind = message[0]
        if kind == "begin":
            _, job, appearances, size, extrapolate, ease = message
            styler = None
            try:
                if appearances:
                    apps = {
                        float(t): Appearance.from_dict(a, f"keyframe at frame {float(t):g}")
                        for t, a in appearances.items()
                    }
                    styler = AppearanceStyler(apps, size, extrapolate=extrapolate, ease=ease)
            except Exception as exc:
                write_message(out, ("error", job, _portable(exc)))
                job = None
        elif kind == "cancel":
            if message[1] == job:
                job = None
        elif kind == "frame":
            _, jid, key, t, drawing, motion, run = message
            if jid != job:
                continue  # a cancelled job's frame
            c0 = time.process_time()
            try:
                if styler is not None:
                    if run is not None:
                        styler.restart(run)
                    strokes, ink = styler.drawing(drawing, motion, float(t)), styler.darkness
                else:
                    try:
                        strokes = vectorise(drawing)
                    except DrawingError:  # a blank frame
                        strokes = []
                    ink = 1.0
            except Exception as exc:
                write_message(out, ("error", jid, _portable(exc)))
                job = None
                continue
            write_message(out, ("strokes", jid, key, strokes, ink, time.process_time() - c0))


def _portable(exc: BaseException):
    """The exception itself when it survives a pickle round trip, else a RuntimeError with its text."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
