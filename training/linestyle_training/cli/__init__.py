"""The ``linestyle-train`` command line (dataset, fit, finetune, adapt, eval).

Sub-commands are discovered like ``linestyle``'s: every module here that defines a module-level
``command`` is one. User errors print one line and exit 2.
"""

from __future__ import annotations

import click
from linestyle.cli import _Group, setup_logging


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-q", "--quiet", is_flag=True, help="Silence messages and progress bars.")
@click.option("-v", "--verbose", is_flag=True, help="Debug messages.")
@click.pass_context
def main(ctx: click.Context, quiet: bool, verbose: bool) -> None:
    """linestyle-train: make training data, train, fine-tune, adapt and evaluate models.

    \b
    Examples:
      linestyle-train dataset examples/shots/*.usdc -o data/ --size 256
      linestyle-train fit data/ --config lite -o runs/lite --steps 3000
    """
    ctx.ensure_object(dict)
    ctx.obj["quiet"] = quiet
    setup_logging(quiet, verbose)
