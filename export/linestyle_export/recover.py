"""Rebuild a training checkpoint from a model bundle's ONNX weights (the inverse of the export).

The default model was shipped as a bundle only (its training run was not kept). Every trained
parameter of GeoNet, StyleNet and the generator is in the bundle's initialisers — most under their
own name, the rest constant-folded by the exporter into a scaled, reshaped or sliced copy
(``affine.bias * bias_gain``, ``weight * weight_gain``, ``noise_const[:h, :w] * noise_strength``,
a PReLU slope as ``(1, C, 1, 1)``, a GroupNorm weight as ``(C, 1, 1)``...). Rather than hard-code
those rules, :func:`checkpoint_from_bundle` *probes* the exporter: it exports the same config with
random, distinct weights, pairs the probe's initialisers with the bundle's by position (the graphs
are the same, so the lists agree in order and shape — checked), and learns for each folded
initialiser which parameter it copies and with what scale or slice by comparing probe values. The
inverse of each rule, applied to the bundle's values, gives the parameters. Constant noise
buffers that only survive multiplied by their strength are taken from the config's seed-0
initialisation (the training loop never changes buffers; the bundle's unfolded buffers are checked
against it) and the strength is solved from the product.

The discriminator is not in a bundle: it is freshly initialised and recorded as such in the
checkpoint's provenance (``"discriminator": "fresh"``). The result is verified by re-exporting it
(:func:`verify_against_bundle`): every forward graph's output must match the bundle's.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

import numpy as np
from linestyle.errors import BundleError

log = logging.getLogger(__name__)

__all__ = ["checkpoint_from_bundle", "verify_against_bundle", "FORWARD_GRAPHS"]

FORWARD_GRAPHS = ("geonet", "stylenet", "generator")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _randomise(nets, seed: int = 1) -> None:
    """Distinct random weights that keep the exported graph's structure (PReLU slopes in [0, 1],
    so the exporter still rewrites them as max(x, a x); nothing exactly 0 or 1)."""
    import torch

    gen = torch.Generator().manual_seed(seed)
    prelu = set()
    with torch.no_grad():
        for module in nets.modules():
            if isinstance(module, torch.nn.PReLU):
                module.weight.copy_(torch.rand(module.weight.shape, generator=gen) * 0.8 + 0.1)
                prelu.add(id(module.weight))
        for p in nets.parameters():
            if id(p) not in prelu:
                p.add_(torch.randn(p.shape, generator=gen) * 0.1 + 0.01)


def _initialisers(model) -> list[tuple[str, np.ndarray]]:
    """Initialisers in the order the graph first uses them (the order of the torch forward;
    exporter versions differ in how they list initialisers, not in the order they compute)."""
    from onnx import numpy_helper

    first: dict[str, int] = {}
    for i, node in enumerate(model.graph.node):
        for name in node.input:
            first.setdefault(name, i)
    items = [(t.name, numpy_helper.to_array(t)) for t in model.graph.initializer]
    order = sorted(range(len(items)), key=lambda k: (first.get(items[k][0], 1 << 30), k))
    return [items[k] for k in order]


def _bundle_initialisers(bundle: Path, graph: str) -> list[tuple[str, np.ndarray]]:
    import onnx

    model = onnx.load(str(bundle / f"{graph}.onnx"), load_external_data=True)
    return _initialisers(model)


def _probe_export(module, args, inputs, outputs, dynamic_batch):
    """The graph :func:`linestyle_export.graphs.export_onnx` writes for ``module`` (loaded back)."""
    import tempfile

    import onnx

    from .graphs import export_onnx

    with tempfile.TemporaryDirectory(prefix="linestyle-probe-") as tmp:
        path = Path(tmp) / "probe.onnx"
        export_onnx(module, args, path, list(inputs), list(outputs), dynamic_batch)
        return onnx.load(str(path))


def _match(value: np.ndarray, state: dict[str, np.ndarray], scalars: dict[str, float]):
    """How a probe initialiser derives from one probe state tensor: (key, index, scale) with
    ``value == scale * state[key][index]`` (index a tuple of slices, or None for a reshape);
    ``scale`` is a float or the key of the scalar parameter it equals. None when nothing fits."""
    v = value.astype(np.float64).ravel()
    if v.size == 0 or not np.isfinite(v).all() or np.abs(v).max() == 0:
        return None
    found = []
    for key, full in state.items():
        candidates = []
        if full.size == v.size:
            candidates.append((None, full.ravel()))
        elif full.ndim == value.ndim and full.size > v.size:
            diff = [d for d in range(full.ndim) if full.shape[d] != value.shape[d]]
            if all(full.shape[d] > value.shape[d] for d in diff):
                if len(diff) == 1:  # a slice along one axis, at any offset
                    d = diff[0]
                    for start in range(full.shape[d] - value.shape[d] + 1):
                        index = [slice(None)] * full.ndim
                        index[d] = slice(start, start + value.shape[d])
                        candidates.append((tuple(index), full[tuple(index)].ravel()))
                else:  # a prefix crop (noise_const[:h, :w])
                    index = tuple(slice(0, s) for s in value.shape)
                    candidates.append((index, full[index].ravel()))
        for index, src in candidates:
            src = src.astype(np.float64)
            if np.abs(src).min() < 1e-12:
                continue
            ratio = v / src
            r0 = float(np.median(ratio))
            if r0 == 0 or np.abs(ratio - r0).max() > 1e-5 * abs(r0):
                continue
            if v.size == 1 and abs(r0 - 1.0) > 1e-6:
                continue  # one number "matches" any scalar: only an exact copy counts
            scale: float | str = r0
            for skey, sval in scalars.items():
                if skey != key and abs(sval - r0) <= 1e-6 * max(abs(r0), 1e-12):
                    scale = skey  # a product with a scalar parameter (noise strength)
            found.append((abs(r0 - 1.0) > 1e-6, key, index, scale))
    if not found:
        return None
    found.sort(key=lambda f: f[0])  # exact copies first
    return found[0][1:]


def _graph_modules(nets, config, graph: str):
    from . import graphs

    specs = graphs.graph_specs(nets, config, gradient=False)
    return specs[graph]


def checkpoint_from_bundle(bundle: str | Path, out: str | Path, seed: int = 0) -> Path:
    """Write a training checkpoint for ``bundle`` (a bundle folder) at ``out`` and return ``out``.

    Raises :class:`BundleError` when the bundle's graphs do not have the structure that this
    code's exporter writes for the bundle's config (another exporter version), or when a
    parameter cannot be recovered.
    """
    import torch
    from linestyle_training.configs import Config
    from linestyle_training.networks import build_networks

    from .checkpoint import save_checkpoint

    bundle = Path(bundle)
    manifest = json.loads((bundle / "manifest.json").read_text())
    prov = manifest.get("provenance") or {}
    if "config" not in prov:
        raise BundleError(f"{bundle}: manifest has no provenance config; cannot rebuild")
    config = Config.from_dict(prov["config"])
    nets = build_networks(config, seed=seed).eval()
    reference = build_networks(config, seed=seed).eval()  # seed-0 buffers
    _randomise(nets, seed=seed + 1)
    nets.generator.set_noise_mode(manifest.get("generator", {}).get("noise_mode", "const"))

    recovered: dict[str, set[str]] = {}
    for graph in FORWARD_GRAPHS:
        if graph == "geonet" and nets.geonet is None:
            continue
        spec = _graph_modules(nets, config, graph)
        module = spec.module
        probe = _initialisers(
            _probe_export(module, spec.args, spec.inputs, spec.outputs, spec.dynamic_batch)
        )
        shipped = _bundle_initialisers(bundle, graph)
        if [a.shape for _, a in probe] != [b.shape for _, b in shipped]:
            raise BundleError(
                f"{bundle / (graph + '.onnx')}: its initialisers differ in number or shape from "
                "what this exporter writes for the same config; rebuild with the linestyle "
                "version that exported it"
            )
        tensors = {k: v for k, v in module.state_dict(keep_vars=True).items()}
        state = {k: v.detach().double().numpy().copy() for k, v in tensors.items()}
        scalars = {k: float(v.ravel()[0]) for k, v in state.items() if v.size == 1}
        new = {k: np.full(v.shape, np.nan) for k, v in state.items()}
        pending_products = []
        for (name, pvalue), (_, svalue) in zip(probe, shipped):
            svalue = svalue.astype(np.float64)
            if name in state:  # stored under its own name
                new[name] = svalue.reshape(state[name].shape)
                continue
            found = _match(pvalue, state, scalars)
            if found is None:
                continue  # a derived tensor (sum of squares) or a constant: checked at the end
            key, index, scale = found
            if isinstance(scale, str):
                pending_products.append((key, index, scale, svalue))
                continue
            target = svalue.reshape(state[key].shape if index is None else state[key][index].shape)
            if index is None:
                new[key] = target / scale
            else:
                new[key][index] = target / scale
        for key, index, scalar_key, svalue in pending_products:
            ref_key = _reference_key(graph, key)
            if np.isnan(new[key]).any():  # buffer not stored on its own: the seed-0 buffer
                buf = getattr(reference, graph).state_dict()[ref_key].double().numpy()
                new[key] = buf.copy()
            src = new[key] if index is None else new[key][index]
            ratio = svalue.ravel() / src.ravel()
            new[scalar_key] = np.array(np.median(ratio)).reshape(state[scalar_key].shape)
        missing = [k for k, v in new.items() if np.isnan(v).any()]
        if missing:
            raise BundleError(
                f"{bundle / (graph + '.onnx')}: cannot recover {', '.join(missing[:5])} from "
                "the graph's initialisers"
            )
        with torch.no_grad():
            for key, value in new.items():
                tensors[key].copy_(torch.from_numpy(value).to(tensors[key].dtype))
        target = getattr(nets, graph)
        own = target.state_dict(keep_vars=True)
        with torch.no_grad():
            for key, value in module.state_dict().items():
                ref_key = _reference_key(graph, key)
                if ref_key in own:
                    own[ref_key].copy_(value.reshape(own[ref_key].shape))
        recovered[graph] = set(new)
    _check_buffers(nets, reference)
    with torch.no_grad():  # the discriminator is not in a bundle: fresh, seed-0
        for p, q in zip(nets.discriminator.parameters(), reference.discriminator.parameters()):
            p.copy_(q)
    provenance = {
        "command": "checkpoint-from-bundle",
        "bundle": str(bundle),
        "bundle_manifest_sha256": _sha256(bundle / "manifest.json"),
        "bundle_weights_sha256": manifest.get("files", {}).get("weights.bin"),
        "bundle_provenance": prov.get("checkpoint"),
        "discriminator": "fresh (seed-0 initialisation; the bundle carries no discriminator)",
        "step_meaning": "training steps of the bundle's model (its provenance step)",
        "normalisation": manifest.get("normalisation"),
    }
    step = int(prov.get("step") or 0)
    return save_checkpoint(out, config, nets, step, provenance)


def _reference_key(graph: str, key: str) -> str:
    """A graph module's state key → the key in that network's own state dict."""
    prefixes = {
        "geonet": ("geonet.",),
        "stylenet": ("stylenet.",),
        "generator": ("gen.generator.gen.", "gen.generator."),
    }[graph]
    for p in prefixes:
        if key.startswith(p):
            return key[len(p) :]
    return key


def _check_buffers(nets, reference) -> None:
    """The generator's constant noise buffers that the bundle stores whole must be the seed-0
    ones (else the seed-0 fill-in of the folded ones would be wrong)."""
    import torch

    for (name, a), (_, b) in zip(
        nets.generator.named_buffers(), reference.generator.named_buffers()
    ):
        if not torch.equal(a, b):
            raise BundleError(
                f"generator buffer {name} differs from the seed-0 initialisation; the model was "
                "not trained from seed 0 and its folded noise cannot be separated"
            )


def verify_against_bundle(checkpoint: str | Path, bundle: str | Path, seed: int = 3) -> dict:
    """Max |Δ| between the bundle's forward graphs (ONNX Runtime) and the checkpoint's torch
    networks on random inputs. Returns ``{graph: max_abs}``."""
    import torch
    from linestyle.model import load_model

    from . import graphs
    from .checkpoint import load_checkpoint

    config, nets = load_checkpoint(checkpoint)
    nets.generator.set_noise_mode("const")
    model = load_model(bundle)
    ex = graphs.example_inputs(nets, config, 2, seed)
    out = {}
    with torch.no_grad():
        g = nets.geonet(ex["maps"])
        want = {
            "geonet": g,
            "stylenet": nets.stylenet(ex["drawing"], ex["maps"]),
            "generator": graphs.generator_graph(nets.generator, config)(g, ex["z"], ex["maps"]),
        }
    got = {}
    sessions = {name: model.session(name) for name in FORWARD_GRAPHS}
    feeds = {
        "geonet": {"maps": ex["maps"].numpy()},
        "stylenet": {"drawing": ex["drawing"].numpy(), "maps": ex["maps"].numpy()},
        "generator": {"g": g.numpy(), "z": ex["z"].numpy(), "maps": ex["maps"].numpy()},
    }
    for name in FORWARD_GRAPHS:
        got[name] = sessions[name].run(None, feeds[name])[0]
        out[name] = float(np.abs(got[name] - want[name].numpy()).max())
    return out
