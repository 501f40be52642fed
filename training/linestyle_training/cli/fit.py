"""``linestyle-train fit``: train a config on datasets (or the synthetic task)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import click
from linestyle.cli import output_option
from linestyle.imaging import write_bytes

log = logging.getLogger(__name__)


def training_options(f):
    """Options shared by fit, finetune and adapt."""
    options = [
        click.option(
            "--steps",
            default=1000,
            show_default=True,
            type=click.IntRange(1),
            help="Total training steps (a resumed run continues up to this number).",
        ),
        click.option(
            "--set",
            "overrides",
            multiple=True,
            metavar="FIELD=VALUE",
            help="Override a config field (repeatable), e.g. --set lr=0.001.",
        ),
        click.option("--seed", default=0, show_default=True, type=int),
        click.option(
            "--device",
            default="auto",
            show_default=True,
            help="auto (CUDA when present), cpu, cuda, cuda:1 ...",
        ),
        click.option(
            "--d-every",
            default=1,
            show_default=True,
            type=click.IntRange(1),
            help="Discriminator step every N steps (cheaper on CPUs).",
        ),
        click.option(
            "--time-budget",
            default=None,
            metavar="SECONDS|2h|30m",
            help="Stop with a checkpoint when this wall time is spent.",
        ),
        click.option(
            "--vgg-weights",
            default=None,
            type=click.Path(path_type=Path),
            envvar="LINESTYLE_VGG_WEIGHTS",
            help="ImageNet VGG16 weights for the perceptual loss (else a logged fallback).",
        ),
        click.option("--log-every", default=10, show_default=True, type=click.IntRange(1)),
        click.option("--sample-every", default=250, show_default=True, type=click.IntRange(1)),
        click.option("--checkpoint-every", default=250, show_default=True, type=click.IntRange(1)),
        click.option(
            "--keep",
            default=3,
            show_default=True,
            type=click.IntRange(1),
            help="Checkpoints kept (plus best.pt).",
        ),
        click.option("--threads", default=None, type=int, help="torch CPU threads."),
    ]
    for option in reversed(options):
        f = option(f)
    return f


def parse_budget(text: str | None) -> float | None:
    if text is None:
        return None
    t = str(text).strip().lower()
    try:
        if t.endswith("h"):
            return float(t[:-1]) * 3600
        if t.endswith("m"):
            return float(t[:-1]) * 60
        if t.endswith("s"):
            return float(t[:-1])
        return float(t)
    except ValueError:
        raise click.BadParameter(
            f"{text!r} is not a duration like 2h, 30m or 600", param_hint="--time-budget"
        ) from None


def make_options(ctx_quiet: bool, **kw):
    from ..fit import FitOptions

    return FitOptions(
        steps=kw["steps"],
        seed=kw["seed"],
        log_every=kw["log_every"],
        sample_every=kw["sample_every"],
        checkpoint_every=kw["checkpoint_every"],
        keep=kw["keep"],
        device=kw["device"],
        d_every=kw["d_every"],
        time_budget=parse_budget(kw["time_budget"]),
        threads=kw["threads"],
        quiet=ctx_quiet,
    )


def _quiet() -> bool:
    from linestyle.cli import quiet

    return quiet()


@click.command("fit")
@click.argument("data", nargs=-1, required=True)
@click.option(
    "--config",
    "config_name",
    default="lite",
    show_default=True,
    help="Named config: paper, lite, tiny, lite-vanilla.",
)
@output_option("Run folder (checkpoints, logs, samples).", "run")
@click.option("--resume", is_flag=True, help="Continue from the run's latest checkpoint.")
@training_options
def fit_command(data, config_name, run, resume, **kw):
    """Train a model on DATA (dataset folders or shards, or `synthetic`).

    \b
    Examples:
      linestyle-train fit data/ --config lite -o runs/lite --steps 3000
      linestyle-train fit data/ -o runs/lite --steps 6000 --resume        # continue a run
      torchrun --nproc_per_node 4 -m linestyle_training.fit data/ --config paper -o runs/paper
    """
    from ..configs import get_config
    from ..fit import fit, open_source

    config = get_config(config_name, list(kw.pop("overrides")))
    options = make_options(_quiet(), **kw)
    source = open_source(list(data), config, seed=options.seed)
    result = fit(
        source,
        config,
        run,
        options,
        resume=resume,
        provenance={"command": "fit", "data": [str(d) for d in data]},
        vgg_weights=kw["vgg_weights"],
    )
    _report(result, run)


def _report(result, run: Path) -> None:
    if not _quiet():
        click.echo(
            f"step {result.step}: {result.steps_per_hour:.0f} steps/h; "
            f"checkpoint {result.checkpoint}" + (f", best {result.best}" if result.best else ""),
            err=True,
        )
    write_bytes(
        run / "result.json",
        json.dumps(
            {
                "step": result.step,
                "seconds": result.seconds,
                "steps_per_hour": result.steps_per_hour,
                "last": result.last,
                "checkpoint": str(result.checkpoint),
                "stopped_by": result.stopped_by,
            },
            indent=2,
        ),
    )


command = fit_command
