"""``linestyle restyle``: redraw a drawing, an SVG or a folder of frames in another stroke style."""

from __future__ import annotations

from pathlib import Path

import click

from . import (
    POSITIVE,
    FiniteFloat,
    deprecated_alias,
    echo_result,
    json_option,
    output_option,
    subdivide_option,
    use_alias,
)


@click.command("restyle")
@click.argument("source_path", metavar="IN", type=click.Path(path_type=Path))
@click.option("--to", "target", required=True, metavar="STYLE", help="Style to draw in.")
@click.option(
    "--from",
    "source",
    default="generic",
    show_default=True,
    metavar="STYLE",
    help="Style the input is drawn in.",
)
@click.option("-k", default=6, show_default=True, type=click.IntRange(1, 64), help="Nearest lines.")
@click.option(
    "--style-set",
    "style_set",
    default=None,
    type=click.Path(dir_okay=False, path_type=Path),
    help="Style-set JSON (default: the shipped synthetic set: generic, jaggy, brushy).",
)
@deprecated_alias(
    "--set", "--style-set", "set_alias", type=click.Path(dir_okay=False, path_type=Path)
)
@click.option(
    "--mode",
    default="knn",
    show_default=True,
    type=click.Choice(["knn", "nearest", "all"]),
    help="K-NN combination, the nearest training line, or all lines (Freeman 2003).",
)
@output_option("OUT.svg or OUT.png for one drawing; a folder for a frames folder.")
@click.option(
    "--format",
    "formats",
    default="png,svg",
    show_default=True,
    help="Files per frame when restyling a folder: png, svg or png,svg.",
)
@click.option(
    "--boil", is_flag=True, help="Folders: restyle every frame afresh (no stroke identity)."
)
@click.option("--threshold", default=0.5, show_default=True, type=FiniteFloat(0.0, 1.0, min_open=True),
              help="Ink level of a line pixel.")  # fmt: skip
@click.option(
    "--preview",
    default=None,
    type=click.Path(dir_okay=False, path_type=Path),
    help="Folders: also write a preview GIF.",
)
@click.option("--fps", default=24.0, show_default=True, type=POSITIVE, help="Preview frame rate.")
@click.option(
    "--stage",
    "stage_path",
    default=None,
    type=click.Path(dir_okay=False, path_type=Path),
    help="Folders: the shot the frames were rendered from (frame.NNNN.png = time code NNNN); its "
    "motion vectors carry stroke identity from frame to frame.",
)
@click.option("--camera", default=None, metavar="PRIM", help="With --stage: the camera prim.")
@subdivide_option
@json_option
def command(
    source_path: Path,
    target: str,
    source: str,
    k: int,
    style_set: Path | None,
    mode: str,
    output: Path,
    formats: str,
    boil: bool,
    threshold: float,
    preview: Path | None,
    fps: float,
    stage_path: Path | None,
    camera: str | None,
    subdivide: str = "auto",
    set_alias: Path | None = None,
    as_json: bool = False,
) -> None:
    """Vectorise IN (a PNG, an SVG, or a folder of frame PNGs) and redraw its strokes in STYLE.

    Raster drawings are thinned and traced into strokes; SVG strokes are read as they are. Each
    stroke is fitted as a combination of its K nearest training lines of --from and redrawn with
    the same weights in --to (Freeman, Tenenbaum & Pasztor 2003). In a folder, strokes keep their
    identity (and style) from frame to frame unless --boil is given.

    \b
    Examples:
      linestyle restyle drawing.png --to brushy -o brushy.svg
      linestyle restyle lines.svg --to jaggy -k 4 -o jaggy.png
      linestyle restyle out/walk/ --to brushy -o out/walk_brushy/ --preview walk_brushy.gif
      linestyle restyle out/walk/ --to jaggy -o out/walk_jaggy/ --stage shot.usd
      linestyle restyle sketch.png --to mine --style-set my_styles.json -o mine.svg
    """
    from ..errors import DrawingError, OutputError
    from ..imaging import atomic_write, write_drawing
    from ..strokes import load_style_set, rasterise, render_svg
    from ..strokes.pipeline import Restyler, frame_images, read_strokes

    style_set = use_alias(style_set, set_alias, "--set", "--style-set")
    ss = load_style_set(style_set)
    ss.style(source)
    ss.style(target)
    if not source_path.exists():
        raise DrawingError(f"{source_path}: not found; give a PNG, an SVG or a folder of frames")
    restyler = Restyler(
        target,
        source,
        k=k,
        mode=mode,
        style_set=ss,
        boil=boil,
        vectorise_options={"threshold": threshold},
    )

    if not source_path.is_dir():
        suffix = output.suffix.lower()
        if suffix not in (".svg", ".png"):
            raise OutputError(f"{output}: the output of one drawing must be a .svg or .png file")
        strokes, size = read_strokes(source_path, threshold=threshold)
        out = restyler.strokes(strokes)
        if suffix == ".svg":
            with atomic_write(output, "w") as handle:
                handle.write(render_svg(out, size))
        else:
            write_drawing(output, rasterise(out, size))
        echo_result(
            f"wrote {output}: {len(out)} strokes in style {target!r}",
            {"output": str(output), "strokes": len(out), "style": target, "size": list(size)},
            as_json,
        )
        return

    kinds = {f.strip().lower() for f in formats.split(",") if f.strip()}
    if not kinds or not kinds <= {"png", "svg"}:
        raise OutputError(f"--format {formats!r}: choose png, svg or png,svg")
    if output.suffix.lower() in (".svg", ".png"):
        raise OutputError(f"{output}: the output of a frames folder must be a folder")
    files = frame_images(source_path)
    from ..imaging import read_drawing

    drawings = []
    n_strokes = 0
    seq = motion = None
    if stage_path is not None:
        from ..stage import open_stage

        seq = open_stage(stage_path, camera=camera, subdivide=subdivide)
    previous = None
    for f in files:
        ink = read_drawing(f)
        size = (ink.shape[1], ink.shape[0])
        mv = None
        if seq is not None:
            from ..strokes.pipeline import SequenceMotion, frame_time

            t = seq.check_time(frame_time(f))
            motion = motion or SequenceMotion(seq, size)
            mv = motion(previous, t) if previous is not None else None
            previous = t
        out = restyler.drawing(ink, mv)
        n_strokes += len(out)
        restyled = rasterise(out, size) if out else ink * 0
        if "png" in kinds:
            write_drawing(output / f"{f.stem}.png", restyled)
        if "svg" in kinds:
            with atomic_write(output / f"{f.stem}.svg", "w") as handle:
                handle.write(render_svg(out, size))
        drawings.append(restyled)
    if motion is not None:
        motion.close()
    if preview is not None:
        from .render import _write_preview

        _write_preview(preview, drawings, fps)
    echo_result(
        f"wrote {len(files)} frames ({n_strokes} strokes) in style {target!r} to {output}"
        + (f"; preview {preview}" if preview else ""),
        {
            "output": str(output),
            "frames": len(files),
            "strokes": n_strokes,
            "style": target,
            "preview": str(preview) if preview else None,
        },
        as_json,
    )
