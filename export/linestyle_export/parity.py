"""Parity of exported graphs against torch (the same weights, fresh inputs).

Tolerances (issue 10): every graph output within ``1e-4`` max abs of torch eager (the forward graphs
at batch 3, so the dynamic batch axis is exercised); the embedding gradient within ``1e-3`` relative
error ``||grad_ort - grad_torch|| / ||grad_torch||`` at a ``z`` different from the one used while
tracing (a z baked into the graph would show up here).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from linestyle.bundle import GRAPH_FILES
from linestyle.errors import LineStyleError

__all__ = ["ParityError", "check_parity", "FORWARD_TOL", "GRADIENT_TOL"]

FORWARD_TOL = 1e-4
GRADIENT_TOL = 1e-3


class ParityError(LineStyleError):
    """An exported graph disagrees with torch beyond the tolerances."""


def _session(path: Path, threads: int):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def check_parity(
    folder: str | os.PathLike,
    networks,
    config,
    seed: int = 1,
    threads: int = 1,
    raise_on_failure: bool = True,
) -> dict:
    """Run every graph in ``folder`` and its torch reference on fresh random inputs.

    Returns ``{graph: {"max_abs": float, ...}, "embed_grad": {"rel_error": float, ...}}``.
    Raises :class:`ParityError` when a tolerance is exceeded (unless ``raise_on_failure=False``).
    """
    import torch

    from .graphs import embed_inputs, embed_loss_module, example_inputs, generator_inputs

    folder = Path(folder)
    report: dict = {}
    failures: list[str] = []
    ex = example_inputs(networks, config, 3, seed)

    def compare(name: str, got: np.ndarray, want: torch.Tensor) -> None:
        want = want.detach()
        err = float(np.abs(got - want.numpy()).max())
        report[name] = {"max_abs": err, "scale": float(want.abs().max())}
        if not err <= FORWARD_TOL:
            failures.append(f"{name} max abs error {err:.2e} > {FORWARD_TOL:g}")

    with torch.no_grad():
        if networks.geonet is not None and (folder / GRAPH_FILES["geonet"]).is_file():
            (g,) = _session(folder / GRAPH_FILES["geonet"], threads).run(
                None, {"maps": ex["maps"].numpy()}
            )
            compare("geonet", g, networks.geonet(ex["maps"]))
        (z,) = _session(folder / GRAPH_FILES["stylenet"], threads).run(
            None, {"drawing": ex["drawing"].numpy(), "maps": ex["maps"].numpy()}
        )
        compare("stylenet", z, networks.stylenet(ex["drawing"], ex["maps"]))
        names = generator_inputs(config)
        (img,) = _session(folder / GRAPH_FILES["generator"], threads).run(
            None, {n: ex[n].numpy() for n in names}
        )
        maps = ex["maps"] if config.generator_needs_maps else None
        compare("generator", img, networks.generator(ex.get("g"), ex["z"], maps))

    if (folder / GRAPH_FILES["embed_grad"]).is_file():
        ex1 = example_inputs(networks, config, 1, seed + 100)
        names = embed_inputs(config)
        feeds = {n: ex1[n].numpy() for n in names}
        loss_module = embed_loss_module(networks, config, fast=False)
        z = ex1["z"].clone().requires_grad_(True)
        want = loss_module(ex1.get("g"), z, ex1["target"], ex1["maps"] if "maps" in names else None)
        (want_grad,) = torch.autograd.grad(want, z)
        want_grad = want_grad.numpy()
        (loss,) = _session(folder / GRAPH_FILES["embed_loss"], threads).run(None, feeds)
        compare("embed_loss", np.asarray(loss), want)
        loss2, grad = _session(folder / GRAPH_FILES["embed_grad"], threads).run(None, feeds)
        rel = float(np.linalg.norm(grad - want_grad) / max(np.linalg.norm(want_grad), 1e-30))
        loss_err = float(abs(float(loss2) - float(want.detach())))
        report["embed_grad"] = {
            "rel_error": rel,
            "loss_max_abs": loss_err,
            "grad_norm": float(np.linalg.norm(want_grad)),
        }
        if not rel <= GRADIENT_TOL:
            failures.append(f"embed_grad gradient relative error {rel:.2e} > {GRADIENT_TOL:g}")
        if not loss_err <= FORWARD_TOL:
            failures.append(f"embed_grad loss error {loss_err:.2e} > {FORWARD_TOL:g}")
    if failures and raise_on_failure:
        raise ParityError(f"{folder}: exported graphs disagree with torch: {'; '.join(failures)}")
    report["ok"] = not failures
    return report
