"""Write a model bundle (DESIGN §4): five ONNX graphs, one shared weights file, codes, manifest.

Layout of a bundle folder (or a ``.zip`` of it)::

    manifest.json      format version, resolution, channels, normalisation, z_dim, graph signatures,
                       preset names, PCA summary, provenance, parity numbers, sha256 of every file
    geonet.onnx        maps (B, 6, H, W)              -> g (B, C, H/16, W/16)
    stylenet.onnx      drawing (B, 1, H, W), maps     -> z (B, z_dim)
    generator.onnx     g, z [, maps]                  -> drawing (B, 1, H, W)
    embed_loss.onnx    g, z, target [, maps] (B = 1)  -> loss
    embed_grad.onnx    g, z, target [, maps] (B = 1)  -> loss, grad (dloss/dz)
    weights.bin        the ONNX initialisers of all graphs, each distinct tensor stored once
    codes.npz          preset_codes (P, z_dim), pca_mean (z_dim,), pca_components (K, z_dim),
                       pca_variance (K,)

``maps`` is an input of the generator graphs when the config re-injects the geometry maps
(``manifest["generator"]["needs_maps"]``); ``g`` is absent for generators without geometry input.
The embedding loss is supplementary eq. (1) with the L1 norm taken as a mean over pixels (so its
scale does not depend on resolution): ``sum_k mean |GauSm_k(target) - GauSm_k(G(g; z))|``.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import logging
import os
import shutil
import subprocess
import tempfile
import time
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from linestyle.bundle import (
    CODES_FILE,
    FORMAT_VERSION,
    GRAPH_FILES,
    MANIFEST,
    WEIGHTS_FILE,
)
from linestyle.errors import BundleError, OutputError

log = logging.getLogger(__name__)

__all__ = [
    "export_bundle",
    "export_checkpoint",
    "DEFAULT_NORMALISATION",
    "MAP_CHANNELS",
    "pca_basis",
]

MAP_CHANNELS = ("ndotv", "depth", "dwkr", "k1_pos", "k1_neg", "q1")

#: used when neither the checkpoint provenance nor its dataset manifests record the normalisation;
#: the rule of :mod:`linestyle.maps`: curvature channels (dwkr, k1_pos, k1_neg, q1) divided by the
#: sequence's 90th percentile of positive values and clipped to ±4, ndotv in [0, 1], depth from 1
#: (nearest) to 0.1 (farthest), background 0
DEFAULT_NORMALISATION: dict = {
    "percentile": 90.0,
    "clip": [-4.0, 4.0],
    "curvature_channels": ["dwkr", "k1_pos", "k1_neg", "q1"],
    "depth_range": [0.1, 1.0],
    "source": "defaults (linestyle.maps)",
}

#: tensors smaller than this stay inside their graph (an external reference costs ~100 bytes)
_INLINE_BYTES = 1024


# ---------------------------------------------------------------------------------------------
# codes: presets and PCA
# ---------------------------------------------------------------------------------------------
def pca_basis(codes: np.ndarray, max_components: int = 64) -> dict[str, np.ndarray]:
    """Principal axes of ``codes (N, z_dim)``: mean, components (K, z_dim) (unit rows), variance."""
    codes = np.asarray(codes, dtype=np.float64)
    if codes.ndim != 2 or len(codes) < 2:
        raise ValueError(f"PCA needs (N >= 2, z_dim) codes, got shape {codes.shape}")
    mean = codes.mean(0)
    _, s, vt = np.linalg.svd(codes - mean, full_matrices=False)
    k = int(min(max_components, len(codes) - 1, codes.shape[1]))
    var = s[:k] ** 2 / (len(codes) - 1)
    return {
        "pca_mean": mean.astype(np.float32),
        "pca_components": vt[:k].astype(np.float32),
        "pca_variance": var.astype(np.float32),
    }


def _sample_codes(networks, config, n: int = 64, seed: int = 0) -> np.ndarray:
    """StyleNet codes of random sparse drawings over random maps (fallback when no codes given)."""
    import torch

    gen = torch.Generator().manual_seed(seed)
    r = config.resolution
    maps = torch.rand(n, config.map_channels, r, r, generator=gen)
    drawing = (torch.rand(n, 1, r, r, generator=gen) > 0.92).float()
    with torch.no_grad():
        return networks.stylenet(drawing, maps).numpy()


def _read_presets(presets: Any, z_dim: int) -> dict[str, np.ndarray]:
    """``{label: (N, z_dim) or (z_dim,)}`` from a mapping or an ``.npz`` path."""
    if presets is None:
        return {}
    if isinstance(presets, (str, os.PathLike)):
        path = Path(presets)
        try:
            with np.load(path, allow_pickle=False) as data:
                presets = {k: data[k] for k in data.files}
        except (OSError, ValueError) as exc:
            raise BundleError(
                f"{path}: cannot read preset codes ({exc}); pass an .npz of "
                "label -> (N, z_dim) codes"
            ) from None
    out = {}
    for label, codes in presets.items():
        a = np.asarray(codes, dtype=np.float32)
        a = a[None] if a.ndim == 1 else a
        if a.ndim != 2 or a.shape[1] != z_dim or len(a) == 0:
            raise BundleError(
                f"preset {label!r}: codes have shape {a.shape}, expected (N, {z_dim})"
            )
        out[str(label)] = a
    return out


# ---------------------------------------------------------------------------------------------
# weights sharing
# ---------------------------------------------------------------------------------------------
def _share_weights(models: dict[str, Any], weights_path: Path) -> dict[str, int]:
    """Move every initialiser of ``_INLINE_BYTES`` or more into one file, each distinct byte string
    once (graphs share conv weights byte for byte). Returns byte counts for the report."""
    from onnx import TensorProto, numpy_helper

    offsets: dict[str, tuple[int, int]] = {}
    total = shared = 0
    with open(weights_path, "wb") as out:
        for model in models.values():
            for tensor in model.graph.initializer:
                if tensor.data_location == TensorProto.EXTERNAL:
                    continue
                data = numpy_helper.to_array(tensor).tobytes()
                if len(data) < _INLINE_BYTES:
                    continue
                total += len(data)
                key = hashlib.sha256(data).hexdigest()
                if key in offsets:
                    shared += len(data)
                else:
                    pad = (-out.tell()) % 64  # aligned for memory mapping
                    out.write(b"\0" * pad)
                    offsets[key] = (out.tell(), len(data))
                    out.write(data)
                offset, length = offsets[key]
                tensor.ClearField("raw_data")
                for field in ("float_data", "int32_data", "int64_data", "double_data"):
                    tensor.ClearField(field)
                tensor.data_location = TensorProto.EXTERNAL
                del tensor.external_data[:]
                for k, v in (("location", WEIGHTS_FILE), ("offset", offset), ("length", length)):
                    entry = tensor.external_data.add()
                    entry.key, entry.value = k, str(v)
        out.flush()
        os.fsync(out.fileno())
    return {"initialiser_bytes": total, "deduplicated_bytes": shared}


def _loss_only(grad_model):
    """``embed_loss``: the gradient graph cut down to the nodes its ``loss`` output needs.

    The loss part of ``grad_and_value`` is the forward loss itself, so this equals exporting the
    pass-1 graph, without a second dynamo export (and its weights are the same tensors).
    """
    import onnx

    model = onnx.ModelProto()
    model.CopyFrom(grad_model)
    graph = model.graph
    keep_outputs = [o for o in graph.output if o.name == "loss"]
    del graph.output[:]
    graph.output.extend(keep_outputs)
    needed = {"loss"}
    kept = []
    for node in reversed(list(graph.node)):
        if any(o in needed for o in node.output):
            kept.append(node)
            needed.update(i for i in node.input if i)
            for attr in node.attribute:  # subgraphs (If/Loop) read outer names too
                for sub in list(attr.g.node if attr.HasField("g") else []):
                    needed.update(i for i in sub.input if i)
    del graph.node[:]
    graph.node.extend(reversed(kept))
    inits = [t for t in graph.initializer if t.name in needed]
    del graph.initializer[:]
    graph.initializer.extend(inits)
    infos = [v for v in graph.value_info if v.name in needed]
    del graph.value_info[:]
    graph.value_info.extend(infos)
    onnx.checker.check_model(model)
    return model


# ---------------------------------------------------------------------------------------------
# provenance
# ---------------------------------------------------------------------------------------------
def _git_commit() -> str | None:
    try:
        here = Path(__file__).resolve().parent
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def _normalisation(provenance: Mapping) -> dict:
    """The map-normalisation rule the model was trained with.

    From ``provenance["normalisation"]`` if the training loop stored it, else from the
    ``manifest.json`` of the datasets named in ``provenance["data"]`` (rule fields of the first
    shot, per-shot scales kept for reference), else :data:`DEFAULT_NORMALISATION`.
    """
    rule_keys = ("percentile", "clip", "depth_range")
    if isinstance(provenance.get("normalisation"), Mapping):
        norm = dict(provenance["normalisation"])
        norm.setdefault("source", "checkpoint provenance")
        return json.loads(json.dumps(norm, default=str))
    data = provenance.get("data") or []
    data = [data] if isinstance(data, (str, os.PathLike)) else list(data)
    shots: dict[str, dict] = {}
    sources = []
    for folder in data:
        path = Path(str(folder)) / "manifest.json"
        try:
            manifest = json.loads(path.read_text())
        except (OSError, ValueError, TypeError):
            continue
        for name, info in (manifest.get("shots") or {}).items():
            norm = (info or {}).get("normalisation")
            if isinstance(norm, Mapping) and "scales" in norm:
                shots[str(name)] = dict(norm)
        sources.append(str(path))
    if shots:
        first = next(iter(shots.values()))
        out = dict(DEFAULT_NORMALISATION)
        out.update({k: first[k] for k in rule_keys if k in first})
        out["source"] = "dataset manifest " + ", ".join(sources)
        out["training_shots"] = {n: v.get("scales") for n, v in shots.items()}
        return json.loads(json.dumps(out, default=str))
    return json.loads(json.dumps(DEFAULT_NORMALISATION))


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------
# the writer
# ---------------------------------------------------------------------------------------------
def export_bundle(
    config,
    networks,
    out: str | os.PathLike,
    *,
    presets: Mapping | str | os.PathLike | None = None,  # label -> (N, z_dim) codes, or an .npz
    pca_codes: np.ndarray | None = None,  # (N, z_dim) training codes for the PCA basis
    provenance: Mapping | None = None,  # checkpoint provenance (data, commit, dataset manifest)
    step: int | None = None,
    zip_bundle: bool | None = None,  # default: when ``out`` ends in .zip
    noise_mode: str = "const",  # generator noise in the graphs: "const" (fixed buffer) or "off"
    gradient: bool = True,  # also write embed_loss.onnx / embed_grad.onnx
    check: bool = True,  # parity of every graph against torch (raises on failure)
    optimize: bool = True,  # onnxscript's optimiser on every graph (smaller files, slower export)
    seed: int = 0,
    code_prior: float | None = None,  # Model.embed's default code-manifold prior (issue 22 (b))
    line_selection: bool = False,  # codes carry NPR line selection (linestyle.selection, issue 22)
) -> Path:
    """Export ``networks`` (a ``Networks`` module of ``config``) as a bundle at ``out``.

    Returns the bundle path. The bundle is assembled in a temporary folder beside ``out`` and
    renamed into place, so an interrupted export leaves no half-written bundle.

    Raises
    ------
    ParityError : a graph disagrees with torch beyond the tolerances (with ``check``).
    OutputError : ``out`` cannot be written.
    """
    import onnx
    import torch

    from . import graphs
    from .parity import check_parity

    t_start = time.perf_counter()
    out = Path(out)
    zip_bundle = out.suffix == ".zip" if zip_bundle is None else zip_bundle
    provenance = dict(provenance or {})
    if noise_mode not in ("const", "off"):
        raise BundleError(f"noise_mode must be 'const' or 'off' for export, got {noise_mode!r}")

    import copy

    networks = copy.deepcopy(networks)  # the caller's (possibly training) networks stay as they are
    networks.eval()
    for p in networks.parameters():
        p.requires_grad_(False)
    networks.generator.set_noise_mode(noise_mode)

    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    except OSError as exc:
        raise OutputError(
            f"{out}: cannot write here ({exc.strerror}); choose another output"
        ) from None
    try:
        torch.manual_seed(seed)
        specs = graphs.graph_specs(networks, config, gradient=gradient)
        models = {}
        for name, spec in specs.items():
            t0 = time.perf_counter()
            path = work / GRAPH_FILES[name]
            if name == "embed_loss" and "embed_grad" in specs:
                continue  # cut out of the gradient graph below: one export fewer
            graphs.export_onnx(
                spec.module,
                spec.args,
                path,
                spec.inputs,
                spec.outputs,
                spec.dynamic_batch,
                optimize=optimize,
            )
            models[name] = onnx.load(str(path), load_external_data=True)
            log.info("exported %s in %.1f s", GRAPH_FILES[name], time.perf_counter() - t0)
        if "embed_loss" in specs and "embed_grad" in models:
            models["embed_loss"] = _loss_only(models["embed_grad"])
            models = {n: models[n] for n in specs}  # manifest order
        sharing = _share_weights(models, work / WEIGHTS_FILE)
        for name, model in models.items():
            onnx.save(model, str(work / GRAPH_FILES[name]))

        parity = check_parity(work, networks, config, seed=seed + 1) if check else None

        # style codes: presets (mean per label) and a PCA basis of training codes
        preset_codes = _read_presets(presets, config.z_dim)
        if pca_codes is not None:
            all_codes, pca_source = np.asarray(pca_codes, np.float32), "training codes"
        elif preset_codes and sum(len(c) for c in preset_codes.values()) >= 2:
            all_codes = np.concatenate(list(preset_codes.values()))
            pca_source = "preset codes"
        else:
            all_codes = _sample_codes(networks, config, seed=seed)
            pca_source = "StyleNet codes of random inputs (no training codes given)"
        names = sorted(preset_codes)
        means = [preset_codes[n].mean(0) for n in names]
        if "default" not in preset_codes:
            names.append("default")
            means.append(all_codes.mean(0))
        codes = {"preset_codes": np.stack(means).astype(np.float32), **pca_basis(all_codes)}
        np.savez(work / CODES_FILE, **codes)

        manifest = _manifest(
            config,
            networks,
            specs,
            names,
            codes,
            pca_source,
            provenance,
            step,
            parity,
            sharing,
            noise_mode,
        )
        if code_prior:
            manifest["embedding"]["code_prior"] = float(code_prior)
        if line_selection:
            manifest["style_code"] = selection_table(config.z_dim, config.resolution)
        manifest["files"] = {
            p.name: _sha256(p) for p in sorted(work.iterdir()) if p.name != MANIFEST
        }
        (work / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
        os.chmod(work, 0o755)  # mkdtemp makes it private
        _place(work, out, zip_bundle)
    except OSError as exc:  # disk full or a vanished folder while writing the bundle's files
        raise OutputError(
            f"{out}: cannot write the bundle ({exc.strerror or exc}); free some space or choose "
            "another output — nothing was replaced"
        ) from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
    log.info("bundle %s written in %.1f s", out, time.perf_counter() - t_start)
    return out


def _manifest(
    config,
    networks,
    specs,
    preset_names,
    codes,
    pca_source,
    provenance,
    step,
    parity,
    sharing,
    noise_mode,
) -> dict:
    import linestyle
    import onnxruntime
    import torch

    graphs_info = {
        name: {
            "file": GRAPH_FILES[name],
            "inputs": {
                n: list(_shape(a, spec.dynamic_batch)) for n, a in zip(spec.inputs, spec.args)
            },
            "outputs": list(spec.outputs),
            "dynamic_batch": spec.dynamic_batch,
        }
        for name, spec in specs.items()
    }
    prov = {
        "config": config.to_dict(),
        "config_name": config.name,
        "step": step if step is not None else getattr(networks, "step", None),
        "commit": provenance.get("commit") or _git_commit(),
        "data": provenance.get("data"),
        "exported": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "versions": {
            "linestyle": linestyle.__version__,
            "torch": torch.__version__,
            "onnxruntime": onnxruntime.__version__,
        },
        "checkpoint": {k: v for k, v in provenance.items() if k not in ("normalisation",)},
    }
    return {
        "format": "linestyle-bundle",
        "format_version": FORMAT_VERSION,
        "resolution": config.resolution,
        "size": [config.resolution, config.resolution],
        "channels": list(MAP_CHANNELS[: config.map_channels]),
        "map_channels": config.map_channels,
        "normalisation": _normalisation(provenance),
        "z_dim": config.z_dim,
        "g_shape": (
            [config.g_channels, config.g_resolution, config.g_resolution]
            if config.uses_geometry
            else None
        ),
        "generator": {
            "needs_maps": bool(config.generator_needs_maps),
            "uses_geometry": bool(config.uses_geometry),
            "noise_mode": noise_mode,
            "output": "drawing in [0, 1], ink = 1",
        },
        "embedding": {
            "loss": "sum_k mean|GauSm_k(target) - GauSm_k(G(g; z))| (supp. eq. 1, mean over pixels)",
            "pyramid_kernels": list(config.pyramid_kernels),
            "gradient": "embed_grad" in specs,
        },
        "graphs": graphs_info,
        "weights": {"file": WEIGHTS_FILE, **sharing},
        "presets": preset_names,
        "default_preset": "default",
        "pca": {
            "file": CODES_FILE,
            "components": int(codes["pca_components"].shape[0]),
            "source": pca_source,
            "explained_variance": [round(float(v), 6) for v in codes["pca_variance"][:8]],
        },
        "parity": parity,
        "provenance": json.loads(json.dumps(prov, default=str)),
    }


def _shape(a, dynamic_batch: bool) -> list:
    shape = list(a.shape)
    if dynamic_batch:
        shape[0] = "batch"
    return shape


def _place(work: Path, out: Path, zip_bundle: bool) -> None:
    """Move the finished bundle into place (folder rename, or an atomically written zip)."""
    try:
        if zip_bundle:
            from linestyle.imaging import atomic_write

            with (
                atomic_write(out) as handle,
                zipfile.ZipFile(handle, "w", zipfile.ZIP_DEFLATED) as z,
            ):
                for p in sorted(work.iterdir()):
                    z.write(p, p.name)
            return
        old = None
        if out.exists():
            if not (out / MANIFEST).is_file() and any(out.iterdir()):
                raise OutputError(
                    f"{out}: exists and is not a model bundle; choose another output folder"
                )
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.replace(out, old)
        os.replace(work, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot write bundle ({exc.strerror or exc})") from None


def export_checkpoint(checkpoint: str | os.PathLike, out: str | os.PathLike, **kwargs: Any) -> Path:
    """:func:`export_bundle` of a checkpoint file written by ``save_checkpoint``.

    Provenance and step come from the checkpoint; presets / PCA codes stored in its provenance
    under ``"presets"`` / ``"pca_codes"`` are not read (pass them as arguments).
    """
    from .checkpoint import load_checkpoint

    config, networks = load_checkpoint(checkpoint)
    provenance = dict(networks.provenance)
    provenance.setdefault("checkpoint", str(Path(checkpoint)))
    kwargs.setdefault("step", networks.step)
    return export_bundle(config, networks, out, provenance=provenance, **kwargs)


def selection_table(z_dim: int, resolution: int = 256) -> dict:
    """The manifest's ``style_code`` table of a bundle whose codes carry line selection; the
    coverage tolerance is 2 px at 256² (anti-aliasing and small offsets), scaled with the
    resolution, at least 1 px."""
    from linestyle.selection import Selection

    tolerance = max(1.0, 2.0 * int(resolution) / 256.0)
    return {"selection": Selection(offset=int(z_dim), tolerance=tolerance).as_manifest()}


def enable_line_selection(bundle: str | os.PathLike) -> Path:
    """Give an exported bundle folder line selection (:mod:`linestyle.selection`): its manifest
    gains ``style_code.selection``; graphs, weights and codes are unchanged (presets get the
    selection their names give when loaded). The bundle's fingerprint changes, so keyframes
    embedded with it before are re-embedded. The manifest is replaced atomically."""
    from linestyle.imaging import atomic_write

    root = Path(bundle)
    path = root / MANIFEST
    if not path.is_file():
        raise OutputError(f"{root}: not a bundle folder (no {MANIFEST}); export one first")
    manifest = json.loads(path.read_text())
    manifest["style_code"] = selection_table(int(manifest["z_dim"]), int(manifest["resolution"]))
    with atomic_write(path) as handle:
        handle.write((json.dumps(manifest, indent=2) + "\n").encode())
    return root
