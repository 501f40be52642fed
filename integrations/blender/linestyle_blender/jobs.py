"""Background work that never blocks Blender's UI and never touches Blender data off the main thread.

A :class:`Job` runs ``work(job)`` in a thread. The work puts *events* on a queue with
:meth:`Job.emit`; :meth:`Job.poll` — registered with ``bpy.app.timers`` — runs on Blender's main
thread, hands each event to ``apply(event)`` (the only place Blender data is written), updates the
progress, and unregisters itself once the thread is done and the queue is empty. :meth:`Job.cancel`
sets a flag the work checks before every frame, so a render stops within one frame.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
import traceback
from collections.abc import Callable

log = logging.getLogger(__name__)

POLL_SECONDS = 0.05
_current: Job | None = None


class Cancelled(Exception):
    """Raised inside the work when the job was cancelled."""


class Job:
    def __init__(
        self,
        name: str,
        work: Callable[[Job], None],
        apply: Callable[[object], None],
        done: Callable[[Job], None] | None = None,
        total: int = 0,
    ):
        self.name = name
        self._work = work
        self._apply = apply
        self._done = done
        self.total = total
        self.count = 0  # events of kind "frame" applied
        self.emitted = 0
        self.error: BaseException | None = None
        self.error_text = ""
        self.cancelled_at: float | None = None
        self.finished_at: float | None = None
        self.started_at = 0.0
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self._queue: queue.Queue = queue.Queue()
        self._thread: threading.Thread | None = None
        self.status = ""
        self._finished = False
        self.emit_times: list[float] = []

    # -- worker side ------------------------------------------------------------------------------
    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def check(self) -> None:
        """Raise :class:`Cancelled` when the job was cancelled (call between frames)."""
        if self._cancel.is_set():
            raise Cancelled

    def emit(self, event) -> None:
        """Queue ``event`` for the main thread; raise :class:`Cancelled` once the job is cancelled
        (atomically with :meth:`cancel`: nothing is handed over after Cancel)."""
        with self._lock:
            if self._cancel.is_set():
                raise Cancelled
            self.emit_times.append(time.perf_counter())
            self.emitted += 1
            self._queue.put(event)

    def _run(self) -> None:
        try:
            self._work(self)
        except Cancelled:
            pass
        except BaseException as exc:  # reported on the main thread
            self.error = exc
            self.error_text = traceback.format_exc()
        finally:
            self.finished_at = time.perf_counter()

    # -- main thread ------------------------------------------------------------------------------
    def start(self, timers: bool = True) -> Job:
        global _current
        if is_running():
            from .host import HostError

            raise HostError(f"linestyle is busy ({_current.name}); wait or press Cancel")
        _current = self
        self.started_at = time.perf_counter()
        self._thread = threading.Thread(
            target=self._run, name=f"linestyle {self.name}", daemon=True
        )
        self._thread.start()
        if timers:
            import bpy

            bpy.app.timers.register(self.poll, first_interval=POLL_SECONDS)
        return self

    def cancel(self) -> None:
        with self._lock:
            if not self._cancel.is_set():
                self.cancelled_at = time.perf_counter()
                self._cancel.set()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def poll(self) -> float | None:
        """Timer callback: apply queued events; None (unregister) when finished."""
        global _current
        if self._finished:
            return None
        deadline = time.perf_counter() + 0.1  # keep the UI responsive: at most ~100 ms per tick
        while time.perf_counter() < deadline:
            try:
                event = self._queue.get_nowait()
            except queue.Empty:
                break
            try:
                self._apply(event)
            except Exception as exc:  # a failure writing Blender data stops the job
                self.error = exc
                self.error_text = traceback.format_exc()
                self.cancel()
        if self.alive or not self._queue.empty():
            return POLL_SECONDS
        self._finished = True
        if _current is self:
            _current = None
        if self._done is not None:
            self._done(self)
        return None

    def wait(self, timeout: float = 600.0) -> None:
        """Drive :meth:`poll` until the job ends (scripts and tests without an event loop)."""
        end = time.perf_counter() + timeout
        while self.poll() is not None:
            if time.perf_counter() > end:
                self.cancel()
                raise TimeoutError(f"linestyle {self.name} did not finish in {timeout} s")
            time.sleep(0.01)


def current() -> Job | None:
    return _current


def is_running() -> bool:
    return _current is not None and (_current.alive or not _current._queue.empty())
