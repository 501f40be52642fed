"""Fault injection for the hardening tests: a disk that fills up after N bytes, in-process.

Every output of linestyle goes through :func:`linestyle.imaging.atomic_write` (handles from
``imaging._fdopen``, durability from ``imaging._fsync``); :func:`disk_full` replaces both so the
N+1-th byte written (or the fsync of a file USD exported) fails with ``ENOSPC``, as a full disk does.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
from pathlib import Path

from linestyle import imaging


class _Budget:
    def __init__(self, after_bytes: int | None, at_fsync: bool):
        self.left = after_bytes
        self.at_fsync = at_fsync
        self.hits = 0  # how many writes were refused

    def take(self, n: int) -> None:
        if self.left is None:
            return
        if n > self.left:
            self.left = 0
            self.hits += 1
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.left -= n


class _FullHandle:
    """A file handle that refuses bytes past the budget (and forwards everything else)."""

    def __init__(self, handle, budget: _Budget):
        self._handle = handle
        self._budget = budget

    def write(self, data):
        n = len(data.encode("utf-8")) if isinstance(data, str) else memoryview(data).nbytes
        self._budget.take(n)
        return self._handle.write(data)

    def writelines(self, lines):
        for line in lines:
            self.write(line)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return self._handle.__exit__(*exc)

    def __iter__(self):
        return iter(self._handle)

    def __getattr__(self, name):
        return getattr(self._handle, name)


@contextlib.contextmanager
def disk_full(after_bytes: int | None = 0, at_fsync: bool = False):
    """Within the block, writes through ``atomic_write`` fail with ENOSPC once ``after_bytes``
    bytes were written (None: never by size); ``at_fsync`` also fails every fsync (a crate layer
    exported by USD, a delayed-allocation error). Yields the budget (``.hits`` = refusals)."""
    budget = _Budget(after_bytes, at_fsync)
    real_fdopen, real_fsync = imaging._fdopen, imaging._fsync

    def fdopen(fd, mode="r", *args, **kwargs):
        return _FullHandle(real_fdopen(fd, mode, *args, **kwargs), budget)

    def fsync(fd):
        if budget.at_fsync:
            budget.hits += 1
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_fsync(fd)

    imaging._fdopen, imaging._fsync = fdopen, fsync
    try:
        yield budget
    finally:
        imaging._fdopen, imaging._fsync = real_fdopen, real_fsync


def snapshot(folder: Path) -> dict[str, str]:
    """sha256 of every file under ``folder`` (relative path → digest)."""
    out = {}
    for path in sorted(Path(folder).rglob("*")):
        if path.is_file():
            out[str(path.relative_to(folder))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def temp_files(folder: Path) -> list[str]:
    """Temporary files atomic_write / save_layer leave behind (there must be none)."""
    return sorted(
        str(p.relative_to(folder))
        for p in Path(folder).rglob(".*")
        if p.is_file() and not p.name.endswith(".lock")
    )
