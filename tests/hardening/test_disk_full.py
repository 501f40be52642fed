"""A full disk at every write site: ENOSPC injected in-process after N bytes (and at fsync) while
``keyframes add``, ``render`` (frames, preview, SVG, USD curves), ``embed``, ``npr --svg``,
``restyle`` and ``maps`` rewrite outputs they wrote before. Each must exit 2 with one line, leave
every earlier file byte-identical and leave no temporary file; a real small tmpfs (when ``mount``
works here) checks the same without injection."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from corpus import TINY, lines_image, png_bytes, stage_text
from faults import disk_full, snapshot, temp_files
from linestyle.cli import main

SVG = (
    '<svg xmlns="http://www.w3.org/2000/svg" width="64" height="64">'
    '<path d="M 4 4 L 40 30 L 60 10" fill="none" stroke="black" stroke-width="2"/></svg>'
)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("inputs")
    (folder / "shot.usda").write_text(stage_text())
    (folder / "key.png").write_bytes(png_bytes(lines_image(32)))
    (folder / "in.svg").write_text(SVG)
    np.save(folder / "z1.npy", np.linspace(-1, 1, 32).astype(np.float32))
    np.save(folder / "z2.npy", np.linspace(1, -1, 32).astype(np.float32))
    return folder


def _commands(i: Path, o: Path) -> dict[str, tuple[list[str], list[str]]]:
    """name → (first run that writes the earlier outputs, the run that meets the full disk)."""
    shot, model = str(i / "shot.usda"), str(TINY)
    side = str(o / "shot.linestyle.usda")
    add = ["keyframes", "add", shot, "--model", model, "--sidecar", side]
    render = ["render", shot, "-o", str(o), "--model", model, "--frames", "0:1"]
    return {
        "keyframes_add": (add + ["--frame", "1", "--code", str(i / "z1.npy")],
                          add + ["--frame", "2", "--code", str(i / "z2.npy")]),
        "render": (render, render),
        "render_preview": (render + ["--preview", str(o / "p.gif")],) * 2,
        "render_usd_curves": (render + ["--svg", "--usd-curves", str(o / "lines.usda")],) * 2,
        "render_usd_curves_crate": (render + ["--usd-curves", str(o / "lines.usdc")],) * 2,
        "embed": ([ "embed", shot, "--frame", "0", "--drawing", str(i / "key.png"), "--model",
                   model, "--method", "stylenet", "-o", str(o / "z.npy")],) * 2,
        "npr_svg": (["npr", shot, "-o", str(o), "--size", "32", "--frames", "0:1", "--svg"],) * 2,
        "restyle": (["restyle", str(i / "in.svg"), "--to", "jaggy", "-o", str(o / "r.svg")],) * 2,
        "restyle_png": (["restyle", str(i / "in.svg"), "--to", "jaggy", "-o", str(o / "r.png")],) * 2,
        "maps": (["maps", shot, "-o", str(o), "--size", "32", "--frames", "0"],) * 2,
    }  # fmt: skip


def _run(args) -> tuple[int, str]:
    result = CliRunner().invoke(main, args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise AssertionError(f"uncaught {result.exception!r}") from result.exception
    assert "Traceback" not in result.output
    return result.exit_code, result.stderr


def _fails_cleanly(args, out: Path, before: dict, **fault) -> None:
    with disk_full(**fault) as budget:
        code, err = _run(args)
    assert budget.hits >= 1, "the fault was never reached: the write bypassed atomic_write"
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert code == 2 and len(lines) == 1, err
    assert str(out) in lines[0] and ("disk full" in lines[0] or "No space" in lines[0]), lines[0]
    assert snapshot(out) == before, "an earlier output changed"
    assert temp_files(out) == []


@pytest.mark.parametrize("name", list(_commands(Path("i"), Path("o"))))
def test_full_disk_keeps_every_earlier_file(inputs, tmp_path, name):
    out = tmp_path / "out"
    out.mkdir()
    first, again = _commands(inputs, out)[name]
    code, err = _run(first)
    assert code == 0, err
    before = snapshot(out)
    assert before, "the first run wrote nothing"
    _fails_cleanly(again, out, before, after_bytes=0)
    _fails_cleanly(again, out, before, after_bytes=200)
    # Half of what the run writes: the disk fills in the middle (after some frames).
    written = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    _fails_cleanly(again, out, before, after_bytes=written // 2)
    _fails_cleanly(again, out, before, after_bytes=None, at_fsync=True)
    code, err = _run(again)  # with space again, the same command works
    assert code == 0, err


# -- a real full disk -------------------------------------------------------------------------------


@contextlib.contextmanager
def _tmpfs(size: str):
    folder = Path(f"/tmp/linestyle-tmpfs-{os.getpid()}")
    folder.mkdir(exist_ok=True)
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
                          capture_output=True)  # fmt: skip
    if proc.returncode != 0:
        folder.rmdir()
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.decode().strip()[:120]}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)
        with contextlib.suppress(OSError):
            folder.rmdir()


def _fill(folder: Path) -> None:
    """Fill the file system to the last byte (unbuffered, so nothing is pending at close)."""
    for name, chunk in (("filler", 65536), ("filler2", 1)):
        with contextlib.suppress(OSError), open(folder / name, "wb", buffering=0) as f:
            while True:
                f.write(b"\0" * chunk)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="tmpfs is Linux")
def test_real_full_tmpfs(inputs):
    with _tmpfs("4m") as disk:
        shot = disk / "shot.usda"
        shutil.copy(inputs / "shot.usda", shot)
        out = disk / "out"
        render = ["render", str(shot), "-o", str(out), "--model", str(TINY), "--frames", "0:1",
                  "--usd-curves", str(out / "lines.usdc")]  # fmt: skip
        add = ["keyframes", "add", str(shot), "--model", str(TINY)]
        assert _run(add + ["--frame", "1", "--code", str(inputs / "z1.npy")])[0] == 0
        assert _run(render)[0] == 0
        before = snapshot(disk)
        _fill(disk)
        for args in (add + ["--frame", "2", "--code", str(inputs / "z2.npy")], render):
            code, err = _run(args)
            lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
            assert code == 2 and len(lines) == 1, err
            after = {k: v for k, v in snapshot(disk).items() if not k.startswith("filler")}
            assert after == before
            assert temp_files(disk) == []
        for name in ("filler", "filler2"):
            (disk / name).unlink(missing_ok=True)
        assert _run(add + ["--frame", "2", "--code", str(inputs / "z2.npy")])[0] == 0
