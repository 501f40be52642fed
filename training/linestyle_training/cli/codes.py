"""``linestyle-train codes``: StyleNet codes per training label (bundle presets and PCA basis)."""

from __future__ import annotations

from pathlib import Path

import click
from linestyle.cli import output_option


@click.command("codes")
@click.argument("checkpoint", type=click.Path(path_type=Path))
@click.argument("data", nargs=-1, required=True)
@output_option("The .npz to write (label -> codes).")
@click.option(
    "--frames",
    "frames_per_label",
    default=16,
    show_default=True,
    type=click.IntRange(1),
    help="Frames sampled per label.",
)
def codes_command(checkpoint, data, output, frames_per_label):
    """Compute the StyleNet code of every label on sampled frames of DATA.

    The result feeds `linestyle-export --presets` (one preset per label, the mean code; all codes give
    the PCA basis for gradient-free embedding).

    \b
    Examples:
      linestyle-train codes runs/lite data/ -o runs/lite/codes.npz
      linestyle-export runs/lite/checkpoints/best.pt -o bundle/ --presets runs/lite/codes.npz
    """
    from linestyle_export.checkpoint import load_checkpoint

    from ..codes import style_codes, write_codes
    from ..fit import find_latest_checkpoint
    from .finetune import _resolve_checkpoint

    checkpoint = _resolve_checkpoint(checkpoint, find_latest_checkpoint)
    config, nets = load_checkpoint(checkpoint)
    codes = style_codes(
        nets,
        [str(d) for d in data],
        frames_per_label=frames_per_label,
        resolution=config.resolution,
    )
    write_codes(output, codes)
    click.echo(
        f"wrote {len(codes)} labels x {len(next(iter(codes.values())))} codes to {output}", err=True
    )


command = codes_command
