"""``linestyle strokes``: style sets for stroke style translation (Freeman et al. 2003).

A style set holds the same lines drawn in several styles. ``sheet`` prints the generic lines as a
trace sheet, an artist traces them in their own hand, and ``import`` adds the traced sheet to a set
as a new style; ``preview`` draws a set's lines in every style; ``list`` shows what a set holds.
"""

from __future__ import annotations

import click

STYLE_SET_HELP = "Style-set JSON (default: the shipped synthetic set: generic, jaggy, brushy)."


@click.group("strokes")
def command() -> None:
    """Stroke style sets: trace sheets, importing a drawn style, previews.

    \b
    Examples:
      linestyle strokes list
      linestyle strokes sheet -o sheet.svg
      linestyle strokes import sheet_traced.svg --name mine -o my_styles.json
      linestyle strokes preview --style-set my_styles.json -o styles.png
    """


@command.command("list")
@click.option("--style-set", "style_set", default=None, metavar="JSON", help=STYLE_SET_HELP)
def list_styles(style_set: str | None) -> None:
    """List the styles and lines of a style set.

    \b
    Example:
      linestyle strokes list --style-set my_styles.json
    """
    from ..strokes import load_style_set

    ss = load_style_set(style_set)
    click.echo(f"{ss.path}: {len(ss)} lines, styles: {', '.join(ss.style_names)}")
    if ss.description:
        click.echo(ss.description)


@command.command("sheet")
@click.option(
    "-o", "--output", required=True, type=click.Path(dir_okay=False), help="SVG to write."
)
@click.option("--style-set", "style_set", default=None, metavar="JSON", help=STYLE_SET_HELP)
@click.option("--style", default="generic", show_default=True, help="Style whose lines are traced.")
@click.option("--columns", default=8, show_default=True, type=click.IntRange(1, 64))
def sheet(output: str, style_set: str | None, style: str, columns: int) -> None:
    """Write a trace sheet: the set's lines, faint, one per cell, to draw over in your style.

    Draw each line with stroked paths (any SVG editor; stroke-width is the line's width) on the
    'drawing' layer, starting at the red dot, then read it back with 'linestyle strokes import'.

    \b
    Example:
      linestyle strokes sheet -o sheet.svg
    """
    from ..imaging import atomic_write
    from ..strokes import load_style_set
    from ..strokes.svgio import trace_sheet

    ss = load_style_set(style_set)
    text = trace_sheet(ss, style, columns)
    with atomic_write(output, "w") as handle:
        handle.write(text)
    click.echo(f"wrote {output}: {len(ss)} lines of style {style!r}")


@command.command("import")
@click.argument("sheet_svg", type=click.Path(dir_okay=False))
@click.option("--name", required=True, help="Name of the new style.")
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="Style-set JSON to write (the input set plus the new style).",
)
@click.option(
    "--style-set",
    "style_set",
    default=None,
    metavar="JSON",
    help="The set the sheet was made from. " + STYLE_SET_HELP,
)
@click.option(
    "--reference", default="generic", show_default=True, help="Style the sheet was traced from."
)
def import_sheet(
    sheet_svg: str, name: str, output: str, style_set: str | None, reference: str
) -> None:
    """Read a traced trace sheet and save the style set with it as a new style.

    \b
    Example:
      linestyle strokes import sheet_traced.svg --name mine -o my_styles.json
    """
    from ..strokes import load_style_set
    from ..strokes.svgio import read_trace_sheet

    ss = load_style_set(style_set)
    out = read_trace_sheet(sheet_svg, ss, name, reference)
    out.save(output)
    click.echo(f"wrote {output}: styles {', '.join(out.style_names)}")


@command.command("preview")
@click.option(
    "-o", "--output", required=True, type=click.Path(dir_okay=False), help="PNG (or .svg) to write."
)
@click.option("--style-set", "style_set", default=None, metavar="JSON", help=STYLE_SET_HELP)
@click.option(
    "--lines",
    "n_lines",
    default=12,
    show_default=True,
    type=click.IntRange(1, 10000),
    help="How many lines to show.",
)
def preview(output: str, style_set: str | None, n_lines: int) -> None:
    """Draw the first lines of a set in every style, one row per style.

    \b
    Example:
      linestyle strokes preview -o styles.png
    """
    import numpy as np

    from ..imaging import atomic_write, write_drawing
    from ..strokes import load_style_set, rasterise, render_svg

    ss = load_style_set(style_set)
    n = min(n_lines, len(ss))
    ext = max(float(np.ptp(s.points, axis=0).max()) for s in ss.style(ss.style_names[0])[:n])
    cell = int(np.ceil(ext + 24))
    strokes = []
    for row, style in enumerate(ss.style_names):
        for col, line in enumerate(ss.style(style)[:n]):
            centre = np.array([(col + 0.5) * cell, (row + 0.5) * cell])
            strokes.append(line.replace(points=line.points - line.points.mean(0) + centre))
    size = (n * cell, len(ss.style_names) * cell)
    if output.lower().endswith(".svg"):
        with atomic_write(output, "w") as handle:
            handle.write(render_svg(strokes, size))
    else:
        write_drawing(output, rasterise(strokes, size))
    click.echo(f"wrote {output}: rows {', '.join(ss.style_names)}")
