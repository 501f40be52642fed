"""Atomic writes: a failing write (disk full, read-only folder) is one OutputError, the old file is
byte-identical, no temporary file is left; USD layers are saved the same way; the sidecar lock
serialises concurrent writers."""

from __future__ import annotations

import os
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
from faults import disk_full, snapshot, temp_files
from linestyle.errors import OutputError
from linestyle.imaging import atomic_write, file_lock, write_bytes, write_drawing


def test_atomic_write_disk_full_keeps_the_old_file(tmp_path):
    target = tmp_path / "frame.png"
    write_drawing(target, np.eye(16, dtype=np.float32))
    before = snapshot(tmp_path)
    with disk_full(after_bytes=10) as budget, pytest.raises(OutputError) as err:
        write_drawing(target, np.ones((16, 16), np.float32))
    assert budget.hits == 1
    message = str(err.value)
    assert "\n" not in message and str(target) in message and "disk full" in message
    assert snapshot(tmp_path) == before
    assert temp_files(tmp_path) == []


def test_atomic_write_fsync_failure_keeps_the_old_file(tmp_path):
    target = tmp_path / "codes.npy"
    with atomic_write(target) as f:
        np.save(f, np.zeros(4, np.float32))
    before = snapshot(tmp_path)
    with disk_full(after_bytes=None, at_fsync=True), pytest.raises(OutputError):
        with atomic_write(target) as f:
            np.save(f, np.ones(4, np.float32))
    assert snapshot(tmp_path) == before and temp_files(tmp_path) == []


def test_atomic_write_other_exceptions_pass_through_and_clean_up(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(ZeroDivisionError):
        with atomic_write(target, "w") as f:
            f.write("half")
            raise ZeroDivisionError("interrupted")
    assert not target.exists() and temp_files(tmp_path) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder_is_one_line(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(OutputError, match="cannot write here"):
            write_bytes(folder / "x.txt", "x")
    finally:
        folder.chmod(0o755)


def test_read_only_folder_as_root_is_one_line(tmp_path):
    # A path under a regular file cannot be created by anyone (root included).
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError) as err:
        write_bytes(blocker / "x.txt", "x")
    assert "\n" not in str(err.value) and str(blocker / "x.txt") in str(err.value)


def test_written_file_has_umask_permissions(tmp_path):
    path = write_bytes(tmp_path / "a.txt", "hello")
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask
    assert path.read_text() == "hello"


def test_file_lock_serialises_threads(tmp_path):
    target = tmp_path / "counter.txt"
    write_bytes(target, "0")

    def bump():
        for _ in range(20):
            with file_lock(target):
                value = int(target.read_text())
                write_bytes(target, str(value + 1))

    threads = [threading.Thread(target=bump) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert target.read_text() == "160"


def test_file_lock_serialises_processes(tmp_path):
    import subprocess
    import sys
    import textwrap

    target = tmp_path / "counter.txt"
    write_bytes(target, "0")
    script = textwrap.dedent(
        """
        import sys
        from pathlib import Path
        from linestyle.imaging import file_lock, write_bytes
        target = Path(sys.argv[1])
        for _ in range(50):
            with file_lock(target):
                write_bytes(target, str(int(target.read_text()) + 1))
        """
    )
    procs = [subprocess.Popen([sys.executable, "-c", script, str(target)]) for _ in range(2)]
    assert all(p.wait(timeout=120) == 0 for p in procs)
    assert target.read_text() == "100"


# -- USD layers ------------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_save_layer_keeps_format_and_old_file(tmp_path, suffix):
    from linestyle.usd import save_layer
    from pxr import Sdf

    path = tmp_path / f"layer{suffix}"
    layer = Sdf.Layer.CreateNew(str(path))
    layer.comment = "first"
    save_layer(layer)
    assert path.read_bytes().startswith(b"#usda" if suffix == ".usda" else b"PXR-USDC")
    before = snapshot(tmp_path)
    layer.comment = "second"
    with disk_full(after_bytes=5, at_fsync=True), pytest.raises(OutputError) as err:
        save_layer(layer)
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    assert snapshot(tmp_path) == before and temp_files(tmp_path) == []
    save_layer(layer)
    assert Sdf.Layer.OpenAsAnonymous(str(path)).comment == "second"
    assert not layer.dirty


def test_sidecar_disk_full_keeps_every_keyframe(tmp_path, small_shot):
    import shutil

    from linestyle import Keyframes
    from linestyle.usd import load_keyframes, save_keyframes, sidecar_path

    shot = Path(shutil.copy(small_shot, tmp_path / "shot.usda"))
    keys = Keyframes({0: np.zeros(8, np.float32), 3: np.ones(8, np.float32)})
    save_keyframes(shot, keys)
    before = snapshot(tmp_path)
    keys.add(5, np.full(8, 2.0, np.float32))
    with disk_full(after_bytes=100), pytest.raises(OutputError):
        save_keyframes(shot, keys)
    assert snapshot(tmp_path) == before and temp_files(tmp_path) == []
    assert sidecar_path(shot).stat().st_size > 0
    assert sorted(load_keyframes(shot).times) == [0.0, 3.0]  # the failed save left no trace
    save_keyframes(shot, keys)
    assert sorted(load_keyframes(shot).times) == [0.0, 3.0, 5.0]


def test_concurrent_cli_adds_keep_every_keyframe(tmp_path, small_shot):
    """Four `linestyle keyframes add` processes at once (a studio save is the same lock): the
    read-modify-write of each is serialised, so the sidecar ends with all four keyframes."""
    import subprocess
    import sys

    from linestyle.usd import load_keyframes

    shot = Path(shutil.copy(small_shot, tmp_path / "shot.usda"))
    model = Path(__file__).resolve().parents[1] / "data" / "tiny_model"
    procs = []
    for t in range(4):
        code = tmp_path / f"z{t}.npy"
        np.save(code, np.full(32, float(t), np.float32))
        cmd = [sys.executable, "-m", "linestyle", "-q", "keyframes", "add", str(shot), "--frame",
               str(t), "--code", str(code), "--model", str(model)]  # fmt: skip
        procs.append(subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True))
    errors = [p.communicate(timeout=180)[1] for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, errors
    keys = load_keyframes(shot)
    assert sorted(keys.times) == [0.0, 1.0, 2.0, 3.0]
    for k in keys:
        assert np.allclose(k.code, k.time)
