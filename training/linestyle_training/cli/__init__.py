"""The ``linestyle-train`` command line (dataset, fit, finetune, adapt, eval).

Sub-commands are discovered like ``linestyle``'s: every module here that defines a module-level
``command`` is one. User errors print one line and exit 2.
"""

from __future__ import annotations

import click
from linestyle.cli import _Group, setup_logging
from linestyle.errors import INSTALL_TRAIN

# What every sub-command needs beyond the runtime (the [train] extra): checked before it runs, so a
# runtime-only install prints the install line and exits 2 without writing anything.
TRAIN_MODULES = ("torch", "onnx", "onnxscript", "skimage", "pxr")


class _TrainGroup(_Group):
    requires = TRAIN_MODULES
    install = INSTALL_TRAIN


@click.group(
    "linestyle-train", cls=_TrainGroup, context_settings={"help_option_names": ["-h", "--help"]}
)
@click.version_option(package_name="linestyle", prog_name="linestyle-train")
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
