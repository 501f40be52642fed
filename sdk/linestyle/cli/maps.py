"""``linestyle maps``: the six geometry channels of every frame, as .npz files and colour previews."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import click

from ..errors import OutputError
from . import (
    camera_option,
    deprecated_alias,
    echo_result,
    frames_option,
    json_option,
    output_option,
    parse_size_option,
    progress,
    renderer_option,
    subdivide_option,
    use_alias,
)

log = logging.getLogger(__name__)

SHEET_ROWS = 6  # frames on the contact sheet


def frame_stem(t: float) -> str:
    """``12`` → ``0012``, ``12.5`` → ``0012.5`` (sortable file names)."""
    whole = int(t // 1)
    rest = t - whole
    return f"{whole:04d}" if rest == 0 else f"{whole:04d}{f'{rest:g}'[1:]}"


@click.command("maps")
@click.argument("stage", type=click.Path(path_type=Path))
@output_option("Output folder (created).", "out")
@frames_option
@click.option(
    "--every",
    default=1,
    show_default=True,
    type=click.IntRange(1, 1000),
    metavar="N",
    help="Every N-th frame of the range.",
)
@deprecated_alias("--step", "--every", "step_alias", type=click.IntRange(1, 1000))
@click.option(
    "--size", default="256", show_default=True, metavar="N|WxH", help="Map size in pixels."
)
@camera_option
@subdivide_option
@click.option("--prim", default=None, metavar="PRIM", help="Only meshes under this prim.")
@renderer_option
@click.option(
    "--normalisation",
    "norm_path",
    default=None,
    type=click.Path(path_type=Path),
    help="normalisation.json (from a dataset or an earlier run) instead of measuring the shot.",
)
@click.option(
    "--visibility",
    is_flag=True,
    help="Also store face ids, barycentrics, raw depth and motion vectors per frame.",
)
@click.option("--no-preview", is_flag=True, help="Skip the per-frame preview PNGs.")
@json_option
def maps_command(
    stage: Path,
    out: Path,
    frames: str | None,
    every: int,
    size: str,
    camera: str | None,
    prim: str | None,
    renderer: str,
    norm_path: Path | None,
    visibility: bool,
    no_preview: bool,
    subdivide: str = "auto",
    step_alias: int | None = None,
    as_json: bool = False,
) -> None:
    """Write the geometry maps (N·V, depth, DwKr, κ1⁺, κ1⁻, q1) of a shot.

    One OUT/maps_<frame>.npz per frame (data (6,H,W) float32, mask, channels, normalisation), a
    colour preview OUT/preview_<frame>.png (blue low, red high), OUT/contact_sheet.png and
    OUT/normalisation.json (the per-shot scales, reusable with --normalisation).

    \b
    Examples:
      linestyle maps examples/shots/teapot_turntable.usdc -o out/maps --size 512
      linestyle maps shot.usd -o out/maps --frames 1:24 --size 384x256 --renderer embree
    """
    import numpy as np

    from ..imaging import atomic_write, write_png
    from ..maps import MapMaker, MapNormalisation, MapsError, contact_sheet, preview
    from ..raster import motion_vectors
    from ..stage import open_stage

    size_wh = parse_size_option(size)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder; give an output folder")
    normalisation = None
    if norm_path is not None:
        from ..jsonio import read_json

        if not norm_path.is_file():
            raise MapsError(f"{norm_path}: normalisation file not found")
        data = read_json(norm_path, MapsError, advice="pass a normalisation.json of linestyle maps")
        try:
            normalisation = MapNormalisation.from_dict(data)
        except (AttributeError, KeyError, TypeError, ValueError) as exc:
            raise MapsError(f"{norm_path}: not a normalisation JSON ({exc})") from None

    seq = open_stage(stage, camera=camera, prim=prim, subdivide=subdivide)
    times = seq.select(frames, use_alias(every, step_alias, "--step", "--every", 1))
    # Read every frame before writing anything: a broken frame (NaN points, bad topology) refuses
    # the whole run instead of leaving half a shot behind.
    for t in times:
        seq.frame(t)

    start = time.perf_counter()
    sheet_times = set(
        times[i] for i in np.unique(np.linspace(0, len(times) - 1, SHEET_ROWS).round().astype(int))
    )
    sheet = []
    with MapMaker(seq, size_wh, renderer, normalisation) as maker:
        norm = maker.normalisation
        with progress(times, label=f"maps {stage.name}") as bar:
            for i, t in enumerate(bar):
                m = maker.maps(t)
                motion = None
                if visibility and i + 1 < len(times):
                    nxt = seq.frame(times[i + 1])
                    motion = motion_vectors(m.visibility, seq.frame(t), nxt)
                stem = frame_stem(t)
                m.save(out / f"maps_{stem}.npz", visibility=visibility, motion=motion)
                if not no_preview:
                    write_png(out / f"preview_{stem}.png", preview(m))
                if t in sheet_times:
                    sheet.append(m)
        write_png(out / "contact_sheet.png", contact_sheet(sheet))
        with atomic_write(out / "normalisation.json", "w") as handle:
            json.dump(norm.to_dict(), handle, indent=2)
        backend = maker.rasterizer.backend
    elapsed = time.perf_counter() - start
    echo_result(
        f"wrote {len(times)} frame(s) of maps to {out} ({size_wh[0]}x{size_wh[1]}, {backend}, "
        f"{1000 * elapsed / max(len(times), 1):.0f} ms/frame)",
        {
            "output": str(out),
            "frames": [float(t) for t in times],
            "size": list(size_wh),
            "renderer": backend,
            "seconds": round(elapsed, 3),
        },
        as_json,
    )


command = maps_command
