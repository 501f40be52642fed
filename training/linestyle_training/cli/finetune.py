"""``linestyle-train finetune``: continue a trained model on another shot's data."""

from __future__ import annotations

from pathlib import Path

import click

from .fit import _quiet, _report, make_options, training_options


@click.command("finetune")
@click.argument("checkpoint", type=click.Path(path_type=Path))
@click.argument("data", nargs=-1, required=True)
@click.option(
    "-o", "--output", "run", required=True, type=click.Path(path_type=Path), help="New run folder."
)
@click.option("--resume", is_flag=True, help="Continue this fine-tuning run's latest checkpoint.")
@training_options
def finetune_command(checkpoint, data, run, resume, **kw):
    """Fine-tune CHECKPOINT (a run's .pt, a run folder, or a model bundle such as
    sdk/linestyle/models/default, resolved to the training checkpoint it records) on DATA with
    fresh optimisers.

    The paper reports reasonable results after 500-1k iterations on an unseen animation.

    \b
    Examples:
      linestyle-train finetune runs/lite/checkpoints/best.pt data_shot2/ -o runs/shot2 --steps 1000
      linestyle-train finetune sdk/linestyle/models/default data/ -o runs/more --steps 2000
    """
    from linestyle_export.checkpoint import read_checkpoint

    from ..configs import Config
    from ..fit import find_latest_checkpoint, fit, open_source

    checkpoint = _resolve_checkpoint(checkpoint, find_latest_checkpoint)
    base = Config.from_dict(read_checkpoint(checkpoint)["config"])
    overrides = list(kw.pop("overrides"))
    config = base.replace(**_parse(base, overrides)) if overrides else base
    options = make_options(_quiet(), **kw)
    source = open_source(list(data), config, seed=options.seed)
    result = fit(
        source,
        config,
        run,
        options,
        resume=resume,
        init_checkpoint=None if resume else checkpoint,
        provenance={
            "command": "finetune",
            "data": [str(d) for d in data],
            "base_checkpoint": str(checkpoint),
        },
        vgg_weights=kw["vgg_weights"],
    )
    _report(result, run)


def _parse(base, overrides):
    from ..configs import parse_overrides

    return parse_overrides(overrides, where=f"finetune of {base.name}")


def _resolve_checkpoint(path: Path, find_latest) -> Path:
    """A checkpoint file, a run folder (its best or latest checkpoint), or a model bundle (the
    training checkpoint its manifest records, sha256-checked)."""
    from linestyle_export.checkpoint import CheckpointError, checkpoint_of_bundle, is_bundle

    if is_bundle(path):
        return checkpoint_of_bundle(path)
    if path.is_dir():
        best = path / "checkpoints" / "best.pt"
        latest = find_latest(path)
        chosen = best if best.is_file() else latest
        if chosen is None:
            raise CheckpointError(f"{path}: run folder without checkpoints; train it first")
        return chosen
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found; give a .pt file or a run folder")
    return path


command = finetune_command
