"""``linestyle-train adapt``: one command from a shot to a model bundle adapted to it."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import click
from linestyle.cli import output_option
from linestyle.imaging import write_bytes

from .fit import _quiet, parse_budget

log = logging.getLogger(__name__)


def _checkpoint_of(source: Path) -> Path:
    """A training checkpoint from a checkpoint file, a run folder, or a bundle that records one."""
    from ..fit import find_latest_checkpoint
    from .finetune import _resolve_checkpoint

    return _resolve_checkpoint(source, find_latest_checkpoint)


@click.command("adapt")
@click.argument("shot", type=click.Path(path_type=Path))
@click.option(
    "--from",
    "base",
    required=True,
    type=click.Path(path_type=Path),
    help="Checkpoint (.pt), run folder, or a bundle that records its training checkpoint "
    "(the default model does: sdk/linestyle/models/default).",
)
@output_option("Folder for the shot's dataset, the fine-tuning run and the bundle.", "run")
@click.option(
    "--budget",
    default="2h",
    show_default=True,
    help="Wall-clock budget for fine-tuning (e.g. 2h, 45m, 600).",
)
@click.option(
    "--steps",
    default=1000,
    show_default=True,
    type=click.IntRange(1),
    help="Fine-tuning steps at most (the paper: reasonable after 500-1k).",
)
@click.option("--frames", default=None, metavar="A:B", help="Frames of the shot to adapt to.")
@click.option("--camera", default=None, metavar="PRIM")
@click.option("--workers", default=1, show_default=True, type=click.IntRange(1))
@click.option("--threads", default=None, type=int, help="torch CPU threads.")
@click.option("--device", default="auto", show_default=True)
def adapt_command(shot, base, run, budget, steps, frames, camera, workers, threads, device):
    """Adapt a trained model to SHOT: make the shot's dataset, fine-tune within a wall-clock budget,
    evaluate, and export a bundle to OUTPUT/bundle.

    \b
    Examples:
      linestyle-train adapt myshot.usd --from runs/lite -o adapted/ --budget 2h
      linestyle render myshot.usd --model adapted/bundle -o frames/
    """
    from linestyle_export.bundle import export_checkpoint
    from linestyle_export.checkpoint import read_checkpoint

    from ..codes import style_codes, write_codes
    from ..configs import Config
    from ..data import make
    from ..fit import FitOptions, fit, open_source

    started = time.perf_counter()
    checkpoint = _checkpoint_of(base)
    config = Config.from_dict(read_checkpoint(checkpoint)["config"])
    run.mkdir(parents=True, exist_ok=True)
    data = run / "data"
    size = (config.resolution, config.resolution)
    plan = make.plan_dataset([shot], size=size, frames=frames, camera=camera)
    make.generate(plan, data, workers=workers)
    made = time.perf_counter() - started
    seconds = parse_budget(budget)
    remaining = None if seconds is None else max(60.0, seconds - made)
    options = FitOptions(
        steps=steps,
        quiet=_quiet(),
        time_budget=remaining,
        threads=threads,
        device=device,
        checkpoint_every=max(50, steps // 4),
        sample_every=max(50, steps // 4),
    )
    source = open_source([str(data)], config)
    result = fit(
        source,
        config,
        run / "run",
        options,
        init_checkpoint=checkpoint,
        provenance={"command": "adapt", "shot": str(shot), "base": str(checkpoint)},
    )
    best = result.best or result.checkpoint
    val = read_checkpoint(best).get("val")
    from linestyle_export.checkpoint import load_checkpoint

    _, nets = load_checkpoint(best)
    codes = style_codes(nets, [str(data)], resolution=config.resolution)
    write_codes(run / "codes.npz", codes)
    bundle = export_checkpoint(best, run / "bundle", presets=run / "codes.npz")
    summary = {
        "shot": str(shot),
        "base": str(checkpoint),
        "steps": result.step,
        "steps_per_hour": result.steps_per_hour,
        "dataset_seconds": made,
        "total_seconds": time.perf_counter() - started,
        "validation_l1": val,
        "bundle": str(bundle),
    }
    write_bytes(run / "adapt.json", json.dumps(summary, indent=2))
    if not _quiet():
        click.echo(
            f"adapted {shot} in {summary['total_seconds'] / 60:.1f} min "
            f"({result.step} steps, held-out L1 {val:.4f}); bundle {bundle}",
            err=True,
        )


command = adapt_command
