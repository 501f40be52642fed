"""``linestyle-train dataset``: make the synthetic training set (64 NPR + 4 Canny drawings per frame)."""

from __future__ import annotations

import logging
import signal
import sys
import time
from contextlib import contextmanager

import click
from linestyle.cli import (
    camera_option,
    deprecated_alias,
    frames_option,
    parse_size_option,
    quiet,
    renderer_option,
    size_option,
    use_alias,
)

log = logging.getLogger(__name__)


@contextmanager
def _terminate_as_interrupt():
    """SIGTERM (a scheduler's kill) unwinds like Ctrl-C, so the manifest is written on the way out."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class _Bar:
    """A click progress bar over frames (silent with --quiet), showing seconds per frame."""

    def __init__(self, label: str):
        self.label = label
        self.bar = None
        self.started = time.perf_counter()
        self.done = 0

    def start(self, todo: int, total: int) -> None:
        if total > todo:
            log.info("%d of %d frames already made; making the other %d", total - todo, total, todo)
        if not quiet() and todo:
            self.bar = click.progressbar(
                length=todo, label=self.label, show_pos=True, file=sys.stderr
            )
            self.bar.__enter__()
        self.started = time.perf_counter()

    def update(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            if sys.stderr.isatty():  # a log file would get one line per label change
                rate = (time.perf_counter() - self.started) / max(self.done, 1)
                self.bar.label = f"{self.label} ({rate:.2f} s/frame)"
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None


@click.command("dataset")
@click.argument("stages", nargs=-1, required=True, metavar="STAGE...")
@click.option(
    "-o", "--output", required=True, metavar="DATA", help="Dataset folder (new, or to resume)."
)
@size_option
@frames_option
@click.option(
    "--every",
    default=1,
    show_default=True,
    type=click.IntRange(1),
    metavar="N",
    help="Every N-th frame of the range.",
)
@deprecated_alias("--step", "--every", "step_alias", type=click.IntRange(1))
@click.option(
    "--workers",
    default=1,
    show_default=True,
    type=click.IntRange(1),
    help="Processes over frames (each renders and draws whole frames).",
)
@click.option(
    "--shard",
    default=None,
    metavar="i/n",
    help="Make only part i of n (0-based; every n-th frame), for several machines; "
    "merge with `linestyle-train dataset-merge`.",
)
@camera_option
@click.option("--prim", default=None, metavar="PATH", help="Only meshes under this prim.")
@renderer_option
@click.option(
    "--subdivide",
    default=0,
    show_default=True,
    type=click.IntRange(0, 3),
    help="Subdivision levels of catmullClark (Catmull-Clark) and loop (Loop) meshes.",
)
@click.option(
    "--keep-layers", is_flag=True, help="Also store the 13 NPR layers each drawing is made of."
)
@click.option(
    "--preview",
    default=None,
    metavar="PNG",
    help="Also write a contact sheet (per shot: shading, "
    + ", ".join(("sc0-rv0-ar0", "sc3-rv3-ar3", "canny0", "…"))
    + ").",
)
@click.option("--source", default="npr", hidden=True, help="Frame source (npr, synthetic).")
def command(
    stages,
    output,
    size,
    frames,
    every,
    workers,
    shard,
    camera,
    prim,
    renderer,
    subdivide,
    keep_layers,
    preview,
    source,
    step_alias=None,
):
    """Make the training set of one or more shots: per frame the six geometry maps, the 64 NPR
    drawings (contours with one of 4 levels each of suggestive contours, ridges and valleys, and
    apparent ridges; labels sc{i}-rv{j}-ar{k}) and 4 Canny maps of the shaded image (canny0..3).

    Rerunning the same command resumes: finished frames are skipped. A folder that holds a
    different dataset is refused.

    \b
    Examples:
      linestyle-train dataset examples/shots/*.usdc -o data/ --size 256 --workers 2
      linestyle-train dataset shot.usdc -o data/ --frames 1:48 --preview sheet.png
      linestyle-train dataset shot.usdc -o part0/ --shard 0/2     # on machine 1
      linestyle-train dataset shot.usdc -o part1/ --shard 1/2     # on machine 2
      linestyle-train dataset-merge part0/ part1/ -o data/
    """
    from ..data import make

    size = parse_size_option(size)
    shard_spec = make.parse_shard(shard)
    plan = make.plan_dataset(
        stages,
        size=size,
        frames=frames,
        step=use_alias(every, step_alias, "--step", "--every", 1),
        camera=camera,
        prim=prim,
        renderer=renderer,
        subdivide=subdivide,
        keep_layers=keep_layers,
        source=source,
    )
    bar = _Bar("dataset")
    try:
        with _terminate_as_interrupt():
            manifest = make.generate(
                plan,
                output,
                workers=workers,
                shard=shard_spec,
                progress=bar.update,
                on_start=bar.start,
            )
    except KeyboardInterrupt:
        bar.close()
        click.echo(f"interrupted: rerun the same command to resume {output}", err=True)
        sys.exit(130)
    finally:
        bar.close()
    _summary(manifest, output)
    if preview:
        make.preview(output, preview)
        log.info("contact sheet: %s", preview)


def _summary(manifest: dict, output) -> None:
    if quiet():
        return
    n = len(manifest["frames"])
    kb = manifest.get("bytes_per_frame", 0) / 1024.0
    sec = manifest.get("seconds_per_frame", 0.0)
    state = "complete" if manifest["complete"] else f"{manifest['expected_frames'] - n} missing"
    part = manifest.get("shard")
    part = f" (shard {part['index']}/{part['count']})" if part else ""
    click.echo(
        f"{output}: {n} frames × {len(manifest['labels'])} drawings{part}, {state}; "
        f"{kb:.0f} KiB/frame, {sec:.2f} s/frame per worker",
        err=True,
    )
