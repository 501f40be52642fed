"""``linestyle npr``: object-space NPR line drawings of every frame (PNG, optional SVG)."""

from __future__ import annotations

import logging
from pathlib import Path

import click

from ..errors import ConfigError, OutputError
from . import (
    POSITIVE,
    camera_option,
    frames_option,
    output_option,
    parse_size_option,
    progress,
    renderer_option,
    subdivide_option,
)

log = logging.getLogger(__name__)

ALL_LINES = "contours,suggestive,ridges,valleys,apparent,creases"


def _frame_stem(t: float) -> str:
    whole = int(t // 1)
    rest = t - whole
    return f"{whole:04d}" if rest == 0 else f"{whole:04d}{f'{rest:g}'[1:]}"


def parse_levels(values: tuple[str, ...]) -> dict[str, int]:
    """``("ridges=2", "suggestive=0")`` → ``{"ridges": 2, "suggestive": 0}`` (ConfigError if bad)."""
    from ..npr.extract import LINE_CHOICES
    from ..npr.lineset import check_level

    out: dict[str, int] = {}
    for item in values:
        name, sep, level = item.partition("=")
        name = name.strip()
        if not sep:
            raise ConfigError(f"--level {item!r} is not FAMILY=LEVEL (e.g. --level ridges=2)")
        if name not in LINE_CHOICES:
            raise ConfigError(
                f"unknown line family {name!r} in --level; choose from {', '.join(LINE_CHOICES)}"
            )
        out[name] = check_level(name, level.strip())
    return out


@click.command("npr")
@click.argument("stage", type=click.Path(path_type=Path))
@output_option("Output folder (created): npr_<frame>.png [and .svg].", "out")
@click.option(
    "--lines",
    default="contours,suggestive,ridges,valleys,apparent",
    show_default=True,
    metavar="LIST",
    help=f"Comma-separated families from {ALL_LINES},boundaries,materials "
    "(contours include mesh boundaries).",
)
@click.option(
    "--level",
    "level_items",
    multiple=True,
    metavar="FAMILY=0..3",
    help="Level of a family: 0 = most lines (default) … 3 = fewest. Repeatable.",
)
@click.option("--svg", is_flag=True, help="Also write one SVG per frame (a <path> per polyline).")
@click.option("--width", type=POSITIVE, default=None, help="Stroke width in px (default H/256).")
@frames_option
@click.option("--size", default="512", show_default=True, metavar="N|WxH", help="Image size.")
@camera_option
@subdivide_option
@click.option("--prim", default=None, metavar="PRIM", help="Only meshes under this prim.")
@click.option(
    "--line-set",
    "line_set_items",
    multiple=True,
    metavar="SET=LIST",
    help="Draw line set SET (from the sidecar; 'default' = everything else) with these families, "
    "the rest of the scene occluding it; writes the composite plus SET/npr_<frame>.png layers. "
    "Sets not given use --lines. Repeatable.",
)
@renderer_option
def npr_command(
    stage: Path,
    out: Path,
    lines: str,
    level_items: tuple[str, ...],
    svg: bool,
    width: float | None,
    frames: str | None,
    size: str,
    camera: str | None,
    prim: str | None,
    renderer: str,
    line_set_items: tuple[str, ...] = (),
    subdivide: str = "auto",
) -> None:
    """Draw contours, suggestive contours, ridges, valleys, apparent ridges and creases of a shot.

    Lines are extracted on the 3D mesh (not edge-detected in the image), hidden with a visibility
    buffer and drawn as anti-aliased strokes, black on white. Levels are fixed once per shot, so a
    level means the same lines on every frame.

    \b
    Examples:
      linestyle npr examples/shots/teapot_turntable.usdc -o out/npr --frames 0:11 --svg
      linestyle npr shot.usd -o out/npr --lines contours,ridges,valleys --level ridges=2 --size 1024
      linestyle npr shot.usd -o out/npr --line-set hero=contours --line-set default=contours,ridges
    """
    from .. import npr
    from ..imaging import atomic_write, write_drawing
    from ..npr.extract import check_lines
    from ..stage import open_stage

    size_wh = parse_size_option(size)
    families = check_lines(lines)
    levels = parse_levels(level_items)
    for name in levels:
        if name not in families and not (name == "boundaries" and "contours" in families):
            raise ConfigError(f"--level {name}=… given but {name} is not in --lines ({lines})")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder; give an output folder")
    seq = open_stage(stage, camera=camera, prim=prim, subdivide=subdivide)
    times = seq.select(frames)
    selection = {f: levels.get(f, 0) for f in families}
    if "contours" in families:
        selection.setdefault("boundaries", levels.get("contours", 0))
    if line_set_items:
        if prim is not None:
            raise ConfigError(
                "--prim and --line-set: line sets draw a part of the shot with the whole scene "
                "occluding it; drop --prim"
            )
        _npr_line_sets(
            seq, stage, out, times, size_wh, line_set_items, selection, levels, svg, width, renderer
        )
        return
    _check_coverage(seq, times, size_wh, renderer)
    out.mkdir(parents=True, exist_ok=True)
    with progress(times, label="npr", length=len(times)) as bar:
        for t in bar:
            lineset = npr.extract(seq, t, size_wh, lines=families, renderer=renderer)
            drawn = lineset.select(selection)
            stem = f"npr_{_frame_stem(t)}"
            if len(drawn) == 0:
                log.info("%s: frame %g: no visible line; writing an empty drawing", stage, t)
            write_drawing(out / f"{stem}.png", npr.draw(drawn, width=width))
            if svg:
                with atomic_write(out / f"{stem}.svg", "w") as handle:
                    handle.write(npr.to_svg(drawn, width=width))
    log.info("%s: %d frame(s) written to %s", stage, len(times), out)


def _check_coverage(seq, times, size, renderer) -> None:
    """Refuse (before writing anything) a shot whose mesh covers no pixel in the first selected
    frame nor in frames sampled over the shot — a camera that sees nothing (aimed away, clipping
    range in the wrong units) would otherwise give blank drawings and exit 0."""
    from ..errors import StageError
    from ..maps import sample_times
    from ..npr.extract import rasterizer

    raster = rasterizer(seq, size, renderer)
    # the selection first, then frames across the whole shot (a farm chunk of frames where the
    # subject is off screen still draws its empty frames)
    for t in list(times[:1]) + sample_times(seq.time_codes, 8):
        if (raster.face_ids(seq.frame(t)) >= 0).any():
            return
    camera = seq.camera_path or "the automatic camera"
    raise StageError(
        f"{seq.path}: the mesh covers no pixel through {camera} at frame {times[0]:g} nor at frames "
        "sampled over the shot; check the camera's aim and clipping range, or --prim"
    )


def _npr_line_sets(seq, stage, out, times, size_wh, items, selection, levels, svg, width, renderer):
    from ..imaging import atomic_write
    from ..linesets import LineSets, npr_line_sets
    from ..linesets_io import lines_svg
    from ..npr.extract import check_lines

    sets = LineSets.of_shot(stage)
    selections = {"*": selection}
    for item in items:
        name, sep, fams = item.partition("=")
        name = name.strip()
        if not sep or not fams.strip():
            raise ConfigError(f"--line-set {item!r} is not SET=FAMILIES (e.g. hero=contours)")
        sets.check(name, str(stage))
        chosen = check_lines(fams)
        selections[name] = {f: levels.get(f, 0) for f in chosen}
    out.mkdir(parents=True, exist_ok=True)
    with progress(times, label="npr line sets", length=len(times)) as bar:
        for t in bar:
            frame, lines = npr_line_sets(seq, t, size_wh, sets, selections, renderer, width)
            stem = f"npr_{_frame_stem(t)}"
            _write_npr_layers(out, stem, frame)
            if svg:
                with atomic_write(out / f"{stem}.svg", "w") as handle:
                    handle.write(lines_svg(lines, size_wh, frame.order, width))
    log.info(
        "%s: %d frame(s) of %d line set(s) written to %s", stage, len(times), len(sets.keys), out
    )


def _write_npr_layers(out: Path, stem: str, frame) -> None:
    import json

    from ..imaging import atomic_write, write_drawing

    write_drawing(out / f"{stem}.png", frame.composite)
    for name, ink in frame.layers.items():
        write_drawing(out / name / f"{stem}.png", ink, transparent=True)
    with atomic_write(out / f"{stem}.layers.json", "w") as f:
        json.dump(
            {
                "time": frame.time,
                "order": frame.order,
                "layers": {n: f"{n}/{stem}.png" for n in frame.layers},
            },
            f,
            indent=1,
        )


command = npr_command
