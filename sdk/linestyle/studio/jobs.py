"""Background jobs of the studio: keyframe embedding, progressive regeneration, exports.

A :class:`Job` has an id, a kind, a state (``queued`` → ``running`` → ``done`` | ``cancelled`` |
``failed``), a progress fraction and a phase. Jobs run on worker threads, one per *lane*: edits
(add / replace / delete / refine a keyframe) share the ``edit`` lane, exports the ``export`` lane, so
an export never waits behind an L-BFGS embedding and an edit never waits behind an export.

A newer edit cancels the older edit jobs (``submit(..., supersede=True)``): a queued one is dropped at
once, a running one stops at its next :meth:`JobContext.check` — between two generated batches, or
between two loss evaluations of the embedding — so the newest edit is what the artist sees first.
"""

from __future__ import annotations

import itertools
import logging
import secrets
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

from ..errors import LineStyleError

log = logging.getLogger(__name__)

__all__ = ["Job", "JobCancelled", "JobContext", "JobManager", "STATES"]

STATES = ("queued", "running", "done", "cancelled", "failed")
FINISHED = ("done", "cancelled", "failed")


class JobCancelled(Exception):
    """Raised inside a job function by :meth:`JobContext.check` once the job was cancelled."""


@dataclass(eq=False)
class Job:
    """One unit of background work and what it reports."""

    id: str
    kind: str
    lane: str
    fn: Callable[[JobContext], dict | None] = field(repr=False)
    frame: float | None = None  # the frame the job was asked for (the edited keyframe)
    # The frame the job works on now (a job also finishes other keyframes left unrefined).
    focus: float | None = None
    state: str = "queued"
    progress: float = 0.0
    phase: str = "queued"
    message: str = ""
    result: dict | None = None
    error: str | None = None
    superseded_by: str | None = None
    created: float = field(default_factory=time.time)
    started: float | None = None
    finished: float | None = None
    # Seconds since the job was created at which milestones were reached ("first_frame", ...).
    timings: dict = field(default_factory=dict)
    _clock: float = field(default_factory=time.perf_counter, repr=False)
    _cancel: threading.Event = field(default_factory=threading.Event, repr=False)
    _done: threading.Event = field(default_factory=threading.Event, repr=False)

    @property
    def cancel_requested(self) -> bool:
        return self._cancel.is_set()

    @property
    def finished_state(self) -> bool:
        return self.state in FINISHED

    def elapsed(self) -> float:
        return time.perf_counter() - self._clock

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the job finished (any final state); False on timeout."""
        return self._done.wait(timeout)

    def to_dict(self) -> dict:
        return {
            "id": self.id,
            "kind": self.kind,
            "lane": self.lane,
            "frame": self.frame,
            "focus": self.focus if self.focus is not None else self.frame,
            "state": self.state,
            "progress": round(float(self.progress), 4),
            "phase": self.phase,
            "message": self.message,
            "cancel_requested": self.cancel_requested,
            "superseded_by": self.superseded_by,
            "created": self.created,
            "started": self.started,
            "finished": self.finished,
            "timings": dict(self.timings),
            "result": self.result,
            "error": self.error,
        }


class JobContext:
    """What a job function sees: cancellation checks, progress and milestone reports."""

    def __init__(self, job: Job, manager: JobManager):
        self.job = job
        self._manager = manager

    @property
    def cancelled(self) -> bool:
        return self.job._cancel.is_set()

    def check(self) -> None:
        """Raise :class:`JobCancelled` if the job was cancelled (call it often)."""
        if self.job._cancel.is_set():
            raise JobCancelled(self.job.id)

    def progress(
        self,
        fraction: float,
        phase: str | None = None,
        message: str | None = None,
        frame: float | None = None,
    ) -> None:
        """Report progress; ``frame`` is the frame the message is about (``job.focus``)."""
        with self._manager._lock:
            self.job.progress = min(max(float(fraction), 0.0), 1.0)
            if phase is not None:
                self.job.phase = phase
            if message is not None:
                self.job.message = message
            if frame is not None:
                self.job.focus = float(frame)

    def mark(self, name: str) -> float:
        """Record the first time a milestone is reached (seconds since the job was created)."""
        with self._manager._lock:
            if name not in self.job.timings:
                self.job.timings[name] = round(self.job.elapsed(), 4)
            return self.job.timings[name]


class JobManager:
    """Worker threads (one per lane) running :class:`Job` s in submission order.

    Parameters
    ----------
    lanes : names of the lanes; each gets one daemon worker thread.
    keep : how many finished jobs are remembered for ``GET /api/jobs/{id}``.
    """

    def __init__(self, lanes: tuple[str, ...] = ("edit", "export"), keep: int = 256):
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        self._queues: dict[str, list[Job]] = {lane: [] for lane in lanes}
        self._running: dict[str, Job | None] = {lane: None for lane in lanes}
        self._jobs: OrderedDict[str, Job] = OrderedDict()
        self._keep = int(keep)
        self._closed = False
        self._counter = itertools.count(1)
        self._threads = [
            threading.Thread(target=self._work, args=(lane,), name=f"studio-{lane}", daemon=True)
            for lane in lanes
        ]
        for thread in self._threads:
            thread.start()

    # -- submitting --------------------------------------------------------------------------
    def submit(
        self,
        kind: str,
        fn: Callable[[JobContext], dict | None],
        lane: str = "edit",
        frame: float | None = None,
        supersede: bool = False,
    ) -> Job:
        """Queue ``fn(ctx)``; with ``supersede`` every unfinished job of the lane is cancelled."""
        if lane not in self._queues:
            raise ValueError(f"unknown job lane {lane!r}")
        job_id = f"{next(self._counter):04d}-{secrets.token_hex(3)}"
        job = Job(job_id, kind, lane, fn, frame=frame)
        with self._lock:
            if self._closed:
                raise LineStyleError("the studio is shutting down; no new jobs")
            if supersede:
                for old in self._unfinished(lane):
                    self._cancel(old, superseded_by=job.id)
            self._jobs[job.id] = job
            self._queues[lane].append(job)
            self._forget_old()
            self._wake.notify_all()
        return job

    def _unfinished(self, lane: str) -> list[Job]:
        running = self._running[lane]
        return [j for j in self._queues[lane]] + ([running] if running is not None else [])

    def _forget_old(self) -> None:
        while len(self._jobs) > self._keep:
            oldest = next(iter(self._jobs.values()))
            if not oldest.finished_state:
                break
            self._jobs.popitem(last=False)

    # -- queries -----------------------------------------------------------------------------
    def get(self, job_id: str) -> Job | None:
        with self._lock:
            return self._jobs.get(job_id)

    def list(self, active_only: bool = False) -> list[Job]:
        with self._lock:
            jobs = list(self._jobs.values())
        return [j for j in jobs if not (active_only and j.finished_state)]

    def busy(self, lane: str | None = None) -> bool:
        with self._lock:
            lanes = [lane] if lane else list(self._queues)
            return any(self._queues[n] or self._running[n] is not None for n in lanes)

    def wait_idle(self, timeout: float | None = None, lane: str | None = None) -> bool:
        """Block until no job is queued or running (in ``lane``, or any); False on timeout."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._lock:
            while self.busy(lane):
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._wake.wait(left if left is not None else 0.5)
        return True

    # -- cancelling --------------------------------------------------------------------------
    def cancel(self, job_id: str) -> Job | None:
        with self._lock:
            job = self._jobs.get(job_id)
            if job is not None:
                self._cancel(job)
            return job

    def _cancel(self, job: Job, superseded_by: str | None = None) -> None:
        if job.finished_state:
            return
        job._cancel.set()
        if superseded_by and job.superseded_by is None:
            job.superseded_by = superseded_by
        if job.state == "queued":  # never started: finished right away
            queue = self._queues[job.lane]
            if job in queue:
                queue.remove(job)
            self._finish(job, "cancelled")

    def _finish(self, job: Job, state: str, error: str | None = None) -> None:
        job.state = state
        job.error = error
        job.finished = time.time()
        if state == "done":
            job.progress = 1.0
        job.phase = state
        job._done.set()
        self._wake.notify_all()

    # -- the workers -------------------------------------------------------------------------
    def _work(self, lane: str) -> None:
        while True:
            with self._lock:
                while not self._queues[lane] and not self._closed:
                    self._wake.wait()
                if self._closed:
                    return
                job = self._queues[lane].pop(0)
                job.state = "running"
                job.phase = "running"
                job.started = time.time()
                self._running[lane] = job
            ctx = JobContext(job, self)
            state, error, result = "done", None, None
            try:
                ctx.check()
                result = job.fn(ctx)
            except JobCancelled:
                state = "cancelled"
            except LineStyleError as exc:
                state, error = "failed", str(exc)
            except Exception as exc:  # a bug: keep the server alive, report it
                log.exception("studio job %s (%s) failed", job.id, job.kind)
                state, error = "failed", f"internal error: {type(exc).__name__}: {exc}"
            with self._lock:
                if state == "done" and job._cancel.is_set() and result is None:
                    state = "cancelled"
                job.result = result
                self._running[lane] = None
                self._finish(job, state, error)

    def close(self, timeout: float = 5.0) -> None:
        """Cancel everything and stop the workers."""
        with self._lock:
            self._closed = True
            for lane in self._queues:
                for job in self._unfinished(lane):
                    self._cancel(job)
            self._wake.notify_all()
        for thread in self._threads:
            thread.join(timeout)
