"""``linestyle info STAGE|BUNDLE``: what a shot or a model bundle holds."""

from __future__ import annotations

import json
from pathlib import Path

import click

from . import camera_option, subdivide_option


@click.command("info")
@click.argument("path", type=click.Path(path_type=Path))
@camera_option
@subdivide_option
@click.option("--prim", default=None, metavar="PRIM", help="Only meshes under this prim.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
def info(
    path: Path, camera: str | None, prim: str | None, as_json: bool, subdivide: str = "auto"
) -> None:
    """Describe a USD shot (meshes, counts, frames, fps, cameras, warnings) or a model bundle.

    \b
    Examples:
      linestyle info examples/shots/robot_dance_skel.usdc
      linestyle info model_bundle/ --json
    """
    if path.is_dir() or path.suffix == ".zip":
        from ..model import load_model

        model = load_model(path)
        summary = model.summary()
        click.echo(json.dumps(summary, indent=2) if as_json else _format_bundle(summary))
        return
    from ..stage import open_stage

    seq = open_stage(path, camera=camera, prim=prim, subdivide=subdivide)
    summary = seq.summary()
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    lines = [
        f"shot      {summary['path']}",
        f"frames    {summary['frames']} ({summary['first']:g}..{summary['last']:g}) "
        f"at {summary['fps']:g} fps, {summary['up_axis']}-up",
        f"meshes    {len(summary['meshes'])}: {summary['vertices']} vertices, "
        f"{summary['triangles']} triangles" + (" (rigid motion)" if summary["rigid"] else ""),
    ]
    for m in summary["meshes"]:
        lines.append(f"          {m['path']}: {m['vertices']} v, {m['triangles']} tris")
    source = summary.get("camera_source")
    lines.append(
        f"cameras   {', '.join(summary['cameras']) or 'none'}; using {summary['camera']}"
        + (f" ({source})" if source and source not in ("automatic", "ambiguous") else "")
    )
    if summary.get("meters_per_unit") not in (None, 1.0):
        lines.append(f"units     metersPerUnit {summary['meters_per_unit']:g}")
    for w in summary["warnings"]:
        lines.append(f"warning   {w}")
    click.echo("\n".join(lines))


def _format_bundle(summary: dict) -> str:
    return "\n".join(f"{k:<14}{v}" for k, v in summary.items())


command = info
