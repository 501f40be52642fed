"""``linestyle-train dataset-merge``: merge the shard folders of one dataset into one."""

from __future__ import annotations

import click
from linestyle.cli import quiet


@click.command("dataset-merge")
@click.argument("shards", nargs=-1, required=True, metavar="SHARD...")
@click.option("-o", "--output", required=True, metavar="DATA", help="Merged dataset folder.")
def command(shards, output):
    """Merge dataset shards (made with `linestyle-train dataset --shard i/n`) into one folder.

    Frame files are hard-linked where possible (else copied). Shards of different datasets are
    refused. Training can also read the shard folders directly (`linestyle-train fit A/ B/ ...`).

    \b
    Example:
      linestyle-train dataset-merge part0/ part1/ part2/ -o data/
    """
    from ..data import make

    manifest = make.merge(shards, output)
    if not quiet():
        n = len(manifest["frames"])
        state = "complete" if manifest["complete"] else f"{manifest['expected_frames'] - n} missing"
        click.echo(f"{output}: {n} frames from {len(shards)} shard(s), {state}", err=True)
