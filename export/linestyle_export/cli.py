"""``linestyle-export CHECKPOINT -o BUNDLE``: a training checkpoint -> a model bundle."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import click
from linestyle.errors import LineStyleError

EXPORT_MODULES = ("torch", "onnx", "onnxscript")


@click.command("linestyle-export", context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="linestyle", prog_name="linestyle-export")
@click.argument("checkpoint", type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--output",
    "output",
    required=True,
    type=click.Path(path_type=Path),
    metavar="BUNDLE",
    help="Bundle folder to write (or BUNDLE.zip with --zip).",
)
@click.option("--zip", "as_zip", is_flag=True, help="Write a .zip of the bundle folder.")
@click.option(
    "--presets",
    type=click.Path(path_type=Path),
    default=None,
    metavar="CODES.npz",
    help="Named style presets: an .npz of label -> (N, z_dim) training codes; each "
    "preset is the mean code of its label, and all codes give the PCA basis.",
)
@click.option(
    "--pca-codes",
    type=click.Path(path_type=Path),
    default=None,
    metavar="CODES.npy",
    help="(N, z_dim) training codes for the PCA basis (default: the preset codes, "
    "else StyleNet codes of random inputs).",
)
@click.option(
    "--noise",
    type=click.Choice(["const", "off"]),
    default="const",
    show_default=True,
    help="Generator noise in the exported graphs (StyleGAN2's fixed buffer, or none).",
)
@click.option(
    "--no-gradient",
    is_flag=True,
    help="Skip embed_loss.onnx / embed_grad.onnx (embedding becomes gradient-free).",
)
@click.option(
    "--code-prior",
    type=click.FloatRange(min=0.0),
    default=None,
    help="Default weight of the embedding's code-manifold prior, recorded in the manifest "
    "(Model.embed's code_prior; 0/absent: off).",
)
@click.option(
    "--line-selection/--no-line-selection",
    default=False,
    show_default=True,
    help="Style codes also carry NPR line selection (13 weights after z, fitted at embedding; "
    "linestyle.selection): a keyframe's line families carry to every frame.",
)
@click.option("--no-check", is_flag=True, help="Skip the parity check against torch.")
@click.option("-q", "--quiet", is_flag=True, help="Only errors.")
def main(
    checkpoint: Path,
    output: Path,
    as_zip: bool,
    presets: Path | None,
    pca_codes: Path | None,
    noise: str,
    no_gradient: bool,
    code_prior: float | None,
    line_selection: bool,
    no_check: bool,
    quiet: bool,
) -> None:
    """Export CHECKPOINT (written by linestyle-train) as an ONNX model bundle for the runtime.

    Writes geonet, stylenet, generator, embed_loss and embed_grad graphs (weights shared in one
    file), codes.npz and manifest.json, checks every graph against torch, and prints a summary.

    \b
    Examples:
      linestyle-export runs/lite/checkpoint.pt -o bundles/lite
      linestyle-export runs/lite/best.pt -o lite.zip --zip --presets runs/lite/codes.npz
    """
    logging.basicConfig(
        level=logging.WARNING if quiet else logging.INFO,
        format="%(levelname)s: %(message)s",
        force=True,
    )
    for noisy in ("onnx_ir", "onnxscript", "torch.onnx", "torch._dynamo", "torch.export"):
        logging.getLogger(noisy).setLevel(logging.ERROR)
    import importlib.util

    from linestyle.errors import INSTALL_TRAIN

    missing = [m for m in EXPORT_MODULES if importlib.util.find_spec(m) is None]
    if missing:
        click.echo(
            f"error: linestyle-export needs the training toolkit ({', '.join(missing)} not "
            f"installed); install it with {INSTALL_TRAIN}",
            err=True,
        )
        sys.exit(2)
    try:
        import numpy as np

        from .bundle import export_checkpoint

        if as_zip and output.suffix != ".zip":
            output = output.with_name(output.name + ".zip")
        codes = None
        if pca_codes is not None:
            try:
                codes = np.load(pca_codes, allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise LineStyleError(
                    f"{pca_codes}: cannot read codes ({exc}); pass an .npy of (N, z_dim) codes"
                ) from None
        path = export_checkpoint(
            checkpoint,
            output,
            presets=presets,
            pca_codes=codes,
            zip_bundle=as_zip,
            noise_mode=noise,
            gradient=not no_gradient,
            check=not no_check,
            code_prior=code_prior,
            line_selection=line_selection,
        )
        if not quiet:
            from linestyle.model import load_model

            summary = load_model(path).summary()
            for key in (
                "bundle",
                "config",
                "resolution",
                "z_dim",
                "graphs",
                "presets",
                "grad_error",
                "size_bytes",
            ):
                click.echo(f"{key:<20}{summary[key]}")
    except LineStyleError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)


command = main

if __name__ == "__main__":  # pragma: no cover
    main()
