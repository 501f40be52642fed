"""``linestyle-train eval``: evaluate a trained model (and a baseline) into a report folder."""

from __future__ import annotations

from pathlib import Path

import click
from linestyle.cli import output_option


@click.command("eval")
@click.argument("run", type=click.Path(path_type=Path))
@click.argument("data", nargs=-1, required=False)
@output_option("Report folder (report.md, results.json, PNG figures).", "out")
@click.option(
    "--baseline",
    type=click.Path(path_type=Path),
    default=None,
    help="A baseline run or .pt (e.g. lite-vanilla) evaluated on the same drawings.",
)
@click.option(
    "--finetuned",
    type=click.Path(path_type=Path),
    default=None,
    help="RUN fine-tuned on DATA's shot: before/after fine-tuning columns.",
)
@click.option("--shot", default=None, help="Shot of DATA to evaluate (default: its first).")
@click.option(
    "--frames",
    default=None,
    metavar="A:B",
    help="Held-out time codes (default: frames the run never saw, else the last ones).",
)
@click.option(
    "--max-frames",
    default=10,
    show_default=True,
    type=click.IntRange(3),
    help="Consecutive held-out frames used.",
)
@click.option(
    "--steps",
    default=15,
    show_default=True,
    type=click.IntRange(1),
    help="L-BFGS iterations per embedding.",
)
@click.option(
    "--triplets",
    default=3,
    show_default=True,
    type=click.IntRange(1),
    help="Disentanglement triplets (a, b, c).",
)
@click.option(
    "--stage",
    default=None,
    type=click.Path(path_type=Path),
    help="The shot's USD file (default: the path in DATA's manifest).",
)
@click.option(
    "--renderer", type=click.Choice(["auto", "gl", "embree"]), default="auto", show_default=True
)
@click.option(
    "--vgg-weights",
    default=None,
    type=click.Path(path_type=Path),
    envvar="LINESTYLE_VGG_WEIGHTS",
    help="ImageNet VGG16 weights for the perceptual metrics (else the logged fallback).",
)
@click.option("--seed", default=0, show_default=True, type=int)
@click.option(
    "--threads",
    default=1,
    show_default=True,
    type=click.IntRange(1),
    help="torch CPU threads (batch-1 passes: one thread is fastest on a busy machine).",
)
@click.option(
    "--ablate-all",
    is_flag=True,
    help="Run the no-pyramid ablation on every drawing (default: one per kind).",
)
@click.option("--quick", is_flag=True, help="Fewer frames, iterations and samples (smoke test).")
@click.option(
    "--line-selection",
    is_flag=True,
    help="Issue 22: give RUN (and --finetuned) the runtime's line selection — codes [z | w], w "
    "fitted on the keyframe's NPR bands, every frame drawn max(G, w·bands of that frame). The "
    "vanilla --baseline is evaluated as it is. Default off (earlier reports reproduce).",
)
@click.option(
    "--style-accuracy",
    is_flag=True,
    help="Issue-22 style accuracy of the bundle RUN: five NPR line-selection styles embedded at t0 "
    "with Model.embed and drawn at t0+Δ on Spot (--stage) and the procedural shot. DATA unused.",
)
@click.option(
    "--deltas",
    default="0,3,6,12",
    show_default=True,
    help="Style accuracy: frame offsets Δ from the keyframe.",
)
@click.option(
    "--t0",
    "t0s",
    default="0,16,32",
    show_default=True,
    help="Style accuracy: keyframe times on both shots.",
)
@click.option(
    "--no-procedural", is_flag=True, help="Style accuracy: skip the procedural deforming shot."
)
@click.option(
    "--code-prior",
    type=float,
    default=None,
    help="Style accuracy: weight of Model.embed's code-manifold prior (default: the bundle's).",
)
def eval_command(
    run,
    data,
    out,
    baseline,
    finetuned,
    shot,
    frames,
    max_frames,
    steps,
    triplets,
    stage,
    renderer,
    vgg_weights,
    seed,
    threads,
    ablate_all,
    quick,
    line_selection,
    style_accuracy,
    deltas,
    t0s,
    no_procedural,
    code_prior,
):
    """Evaluate RUN (a run folder: best.pt, else the latest; or a .pt) on dataset DATA.

    Writes OUT/report.md with the embedding, disentanglement, interpolation (Table 1), temporal
    coherence, generalisation and baseline tables, the PNG figures and results.json.

    \b
    Examples:
      linestyle-train eval runs/lite data/ -o report/
      linestyle-train eval runs/lite data/ -o report/ --baseline runs/vanilla --quick
      linestyle-train eval runs/lite data_shot2/ -o report2/ --finetuned runs/lite_shot2
      linestyle-train eval --style-accuracy sdk/linestyle/models/default -o report/ \
          --stage examples/shots/spot_turntable.usdc
    """
    if style_accuracy:
        _style_accuracy(run, out, stage, steps, deltas, t0s, no_procedural, renderer, code_prior)
        return
    if not data:
        raise click.UsageError("DATA is required (a dataset folder) unless --style-accuracy")
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        _run(
            run,
            data,
            out,
            baseline,
            finetuned,
            shot,
            frames,
            max_frames,
            steps,
            triplets,
            stage,
            renderer,
            vgg_weights,
            seed,
            ablate_all,
            quick,
            line_selection,
        )
    finally:
        torch.set_num_threads(previous)


def _run(
    run,
    data,
    out,
    baseline,
    finetuned,
    shot,
    frames,
    max_frames,
    steps,
    triplets,
    stage,
    renderer,
    vgg_weights,
    seed,
    ablate_all,
    quick,
    line_selection=False,
):
    from linestyle.cli import quiet

    from ..eval.report import EvalOptions, evaluate, load_model

    models = {"ours": load_model(run, "ours")}
    if baseline is not None:
        models["baseline"] = load_model(baseline, "baseline")
    if finetuned is not None:
        models["finetuned"] = load_model(finetuned, "finetuned")
    options = EvalOptions(
        shot=shot,
        frames=frames,
        max_frames=max_frames,
        steps=steps,
        triplets=triplets,
        seed=seed,
        stage=str(stage) if stage else None,
        renderer=renderer,
        vgg_weights=str(vgg_weights) if vgg_weights else None,
        quick=quick,
        ablate_all=ablate_all,
        line_selection=line_selection,
    )
    say = (lambda msg: None) if quiet() else (lambda msg: click.echo(msg, err=True))
    evaluate(models, list(data), out, options, progress=say)


def _ints(text: str, what: str) -> tuple:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise click.BadParameter(f"{what}: comma-separated numbers, got {text!r}") from None


def _style_accuracy(
    run, out, stage, steps, deltas, t0s, no_procedural, renderer, code_prior=None
) -> None:
    from linestyle.cli import quiet
    from linestyle.errors import BundleError
    from linestyle_export.checkpoint import is_bundle

    from ..eval.style_accuracy import StyleAccuracyOptions, markdown, run_style_accuracy

    if not is_bundle(run):
        raise BundleError(
            f"{run}: --style-accuracy evaluates a model bundle (the runtime path); export the "
            "checkpoint with linestyle-export first"
        )
    if stage is None:
        default = Path("examples/shots/spot_turntable.usdc")
        stage = default if default.is_file() else None
        if stage is None:
            click.echo(
                "warning: no --stage and no examples/shots/spot_turntable.usdc here; "
                "Spot is skipped",
                err=True,
            )
    ts = _ints(t0s, "--t0")
    options = StyleAccuracyOptions(
        steps=steps if steps != 15 else 50,  # the eval default (15) is for the other tables
        deltas=tuple(int(d) for d in _ints(deltas, "--deltas")),
        spot_t0=ts,
        procedural_t0=ts,
        renderer=renderer,
        code_prior=code_prior,
    )
    say = (lambda msg: None) if quiet() else (lambda msg: click.echo(msg, err=True))
    results = run_style_accuracy(
        run, out, stage, options, progress=say, procedural=not no_procedural
    )
    if not quiet():
        click.echo(markdown(results))


command = eval_command
