"""``linestyle embed``: a keyframe drawing → its style code (and the reconstruction it gives)."""

from __future__ import annotations

from pathlib import Path

import click

from . import (
    FINITE,
    POSITIVE,
    THREADS,
    camera_option,
    echo_result,
    json_option,
    model_option,
    output_option,
    renderer_option,
    subdivide_option,
)


@click.command("embed")
@click.argument("stage", type=click.Path(path_type=Path))
@click.option("--frame", "t", required=True, type=FINITE, help="Time code the drawing was made at.")
@click.option(
    "--drawing",
    required=True,
    type=click.Path(path_type=Path),
    help="PNG/JPEG: grayscale, RGB or RGBA; dark or opaque pixels are ink.",
)
@output_option("Where to write the code (.npy); the reconstruction PNG goes beside it.")
@model_option
@camera_option
@subdivide_option
@renderer_option
@click.option(
    "--method",
    type=click.Choice(["gradient", "gradient-free", "stylenet"]),
    default="gradient",
    show_default=True,
    help="L-BFGS on the exported gradient, CMA-ES in the PCA subspace, or StyleNet only.",
)
@click.option(
    "--steps", default=50, show_default=True, type=click.IntRange(1), help="Optimiser iterations."
)
@click.option(
    "--time-budget", default=None, type=POSITIVE, help="Seconds; keep the best code so far."
)
@click.option("--threads", default=0, type=THREADS, help="ONNX Runtime threads (0: all cores).")
@json_option
def embed_command(
    stage,
    t,
    drawing,
    output,
    model_path,
    camera,
    renderer,
    method,
    steps,
    time_budget,
    threads,
    subdivide="auto",
    as_json=False,
):
    """Embed DRAWING, drawn over frame T of STAGE, into the model's style space.

    The drawing is conformed to the model frame with the camera's fit rule and brought to the
    training drawings' stroke width; z0 = StyleNet(drawing) is refined by L-BFGS on the bundle's
    exported blur-pyramid loss and gradient.

    \b
    Examples:
      linestyle embed examples/shots/cesiumman_walk_skel.usdc --frame 12 --drawing key12.png -o key12.npy
      linestyle embed shot.usd --frame 40 --drawing sketch.jpg -o z40.npy --method gradient-free
    """
    import numpy as np

    from ..imaging import atomic_write, read_drawing, write_drawing
    from ..maps import geometry_maps
    from ..selection import bands_for
    from ..stage import open_stage
    from ._settings import shot_settings

    seq = open_stage(stage, camera=camera, subdivide=subdivide)
    t = seq.check_time(t)
    # flag > sidecar (lineStyle:model) > the bundled default; a missing sidecar model exits 2
    model = shot_settings(stage, model=model_path).load_model(threads=threads or None)
    target = read_drawing(drawing, size=model.size)
    maps = geometry_maps(seq, t, size=model.size, renderer=renderer)
    kw = bands_for(model, seq, t, model.size, renderer)
    z, report = model.embed(target, maps, method=method, steps=steps, time_budget=time_budget, **kw)
    if output.suffix != ".npy":
        output = output.with_suffix(".npy")
    with atomic_write(output) as f:
        np.save(f, np.asarray(z, np.float32))
    g = model.encode_geometry(maps) if model.uses_geometry else None
    recon = model.generate(g, z, maps.data, **kw)
    recon_path = output.with_name(output.stem + ".recon.png")
    write_drawing(recon_path, recon)
    echo_result(
        f"{output}: loss {report.z0_loss:.4g} (StyleNet) -> {report.final_loss:.4g} "
        f"({100 * report.improvement:.0f}% lower) in {report.iterations} iterations, "
        f"{report.evaluations} evaluations, {report.seconds:.1f} s; reconstruction {recon_path}",
        {
            "output": str(output),
            "reconstruction": str(recon_path),
            "frame": float(t),
            "z0_loss": float(report.z0_loss),
            "final_loss": float(report.final_loss),
            "iterations": int(report.iterations),
            "evaluations": int(report.evaluations),
            "seconds": float(report.seconds),
        },
        as_json,
    )


command = embed_command
