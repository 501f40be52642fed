"""Does the keyframe's style carry to every frame? (issue 22, ``linestyle-train eval --style-accuracy``)

Five line-selection styles are drawn by the project's NPR (:data:`STYLES`: contours only;
+ suggestive contours; + ridges/valleys; + apparent ridges; all families at level 0). For each shot,
keyframe time t0 and style i, the keyframe drawing S_i(t0) is embedded through the public path
(:meth:`linestyle.model.Model.embed`, as ``linestyle render --keyframe`` and the studio use it) and
the model draws frame t0 + Δ from that code, Δ ∈ :data:`DELTAS`. The drawing is *classified* as the
style j whose NPR drawing S_j(t0 + Δ) is nearest by symmetric chamfer distance of the line pixels
(ink ≥ 0.5); the F1 score of line pixels at 2 px tolerance gives a second confusion matrix.

Reported per shot: confusion matrices (chamfer and F1), accuracy per Δ and pooled over Δ > 0, the
diagonal / off-diagonal mean chamfer ratio over Δ > 0, the per-style chamfer to its own NPR drawing
(mean over t0, per Δ), the interior "lines, not bands" share (pixels ≥ 3 px inside the coverage
mask: the share of ink ≥ 0.2 that is ≥ 0.5, beside the NPR drawings' share), and four baselines —
copy-the-keyframe (S_i(t0) unchanged), StyleNet's z0 alone, the bundle's default preset (one code
for every style) and the NPR oracle (S_i(t0 + Δ) itself, which shows how far apart the styles are).

Everything here uses the runtime SDK only (ONNX Runtime): it evaluates bundles, not checkpoints.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage

log = logging.getLogger(__name__)

__all__ = [
    "DELTAS",
    "STYLES",
    "StyleAccuracyOptions",
    "chamfer",
    "f1_at",
    "lines_not_bands",
    "npr_styles",
    "run_style_accuracy",
]

#: (name, NPR layers added to the contours)
STYLES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("contours", ()),
    ("+suggestive", ("sc0",)),
    ("+ridges/valleys", ("rv0",)),
    ("+apparent", ("ar0",)),
    ("all level 0", ("sc0", "rv0", "ar0")),
)
DELTAS: tuple[int, ...] = (0, 3, 6, 12)
INK = 0.5
METHODS = ("model", "copy", "z0", "preset", "oracle")


@dataclass
class StyleAccuracyOptions:
    steps: int = 50  # L-BFGS iterations of Model.embed (its default, as render uses it)
    deltas: tuple[int, ...] = DELTAS
    spot_t0: tuple[float, ...] = (0.0, 16.0, 32.0)
    procedural_t0: tuple[float, ...] = (0.0, 16.0, 32.0)
    procedural_frames: int = 48
    tolerance_px: float = 2.0
    renderer: str = "auto"
    code_prior: float | None = None  # Model.embed's code-manifold prior (None: the bundle's own)
    sheet: bool = True
    extra: dict = field(default_factory=dict)


# ------------------------------------------------------------------------------------------------
# metrics
# ------------------------------------------------------------------------------------------------
def _edt_to(ink: np.ndarray) -> np.ndarray:
    """Distance (px) of every pixel to the nearest ink pixel (inf when there is none)."""
    if not ink.any():
        return np.full(ink.shape, np.inf)
    return ndimage.distance_transform_edt(~ink)


def chamfer(a: np.ndarray, b: np.ndarray, ink: float = INK) -> float:
    """Symmetric chamfer distance (px) between the line pixels (≥ ``ink``) of two drawings:
    the mean of (mean distance of a's pixels to b's) and (b's to a's). Both blank: 0; one blank:
    the image diagonal."""
    pa, pb = a >= ink, b >= ink
    if not pa.any() and not pb.any():
        return 0.0
    if not pa.any() or not pb.any():
        return float(np.hypot(*a.shape))
    return 0.5 * (float(_edt_to(pb)[pa].mean()) + float(_edt_to(pa)[pb].mean()))


def f1_at(pred: np.ndarray, target: np.ndarray, tol: float = 2.0, ink: float = INK) -> float:
    """F1 of line pixels at ``tol`` px: precision = share of predicted pixels within tol of a target
    pixel, recall = share of target pixels within tol of a predicted one."""
    pp, pt = pred >= ink, target >= ink
    if not pp.any() and not pt.any():
        return 1.0
    if not pp.any() or not pt.any():
        return 0.0
    precision = float((_edt_to(pt)[pp] <= tol).mean())
    recall = float((_edt_to(pp)[pt] <= tol).mean())
    return 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)


def lines_not_bands(drawing: np.ndarray, mask: np.ndarray, inset: int = 3) -> float:
    """On pixels inside ``mask`` and ≥ ``inset`` px from its boundary: the share of ink ≥ 0.2 that
    is ≥ 0.5 (1 = crisp lines, → 0 = soft grey bands). NaN without any ink there."""
    inner = ndimage.binary_erosion(mask.astype(bool), iterations=inset)
    soft = (drawing >= 0.2) & inner
    if not soft.any():
        return float("nan")
    return float(((drawing >= 0.5) & inner).sum() / soft.sum())


# ------------------------------------------------------------------------------------------------
# shots and NPR styles
# ------------------------------------------------------------------------------------------------
def npr_styles(
    seq, t: float, size: tuple[int, int], renderer: str = "auto", layers=None
) -> np.ndarray:
    """(5, H, W) drawings of :data:`STYLES` at frame ``t`` (ink = 1), composed from one NPR pass
    (``layers``: that pass, when the caller has it)."""
    from linestyle import npr

    if layers is None:
        layers = npr.layers(seq, t, size, renderer=renderer)
    out = []
    for _, added in STYLES:
        d = layers["contours"].copy()
        for name in added:
            np.maximum(d, layers[name], out=d)
        out.append(d)
    return np.stack(out).astype(np.float32)


def procedural_shot(folder: Path, frames: int = 48) -> Path:
    """The committed procedural shot (fixed seed), written once into ``folder``."""
    from linestyle.testing.procedural import SEED, write_folded_blob

    path = Path(folder) / f"folded_blob_seed{SEED}_{frames}f.usdc"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        write_folded_blob(path, frames=frames)
    return path


# ------------------------------------------------------------------------------------------------
# the evaluation
# ------------------------------------------------------------------------------------------------
def _frames(seq, t0s: Sequence[float], deltas: Sequence[int]) -> dict[float, list[int]]:
    """Keyframe times that exist, each with the Δ whose frame exists in the shot."""
    times = set(float(t) for t in seq.time_codes)
    out = {}
    for t0 in t0s:
        if float(t0) in times:
            out[float(t0)] = [d for d in deltas if float(t0) + d in times]
    return out


def evaluate_shot(
    model,
    stage: str | Path,
    t0s: Sequence[float],
    options: StyleAccuracyOptions,
    progress: Callable[[str], None] = lambda m: None,
    name: str | None = None,
) -> dict:
    """All numbers of one shot (see the module doc); drawings kept for the contact sheet."""
    import linestyle as ls
    from linestyle import npr
    from linestyle.maps import MapMaker
    from linestyle.selection import bands_from_layers

    seq = ls.open_stage(str(stage))
    size = tuple(model.size)
    maker = MapMaker(seq, size, renderer=options.renderer)
    plan = _frames(seq, t0s, options.deltas)
    if not plan:
        raise ValueError(f"{stage}: none of the keyframe times {list(t0s)} is a frame of the shot")
    needed = sorted({t0 + d for t0, ds in plan.items() for d in ds})
    maps, masks, styles, gs, bands = {}, {}, {}, {}, {}
    selects = getattr(model, "selection", None) is not None
    for t in needed:
        m = maker.maps(t)
        maps[t], masks[t] = m.data, m.mask
        layers = npr.layers(seq, t, size, renderer=options.renderer)
        styles[t] = npr_styles(seq, t, size, options.renderer, layers=layers)
        # the model's line-selection bands come from the same NPR pass as the styles
        bands[t] = {"bands": bands_from_layers(layers)} if selects else {}
        gs[t] = model.encode_geometry(m.data)
    name_p = model.default_preset
    preset = model.presets[name_p] if name_p is not None else _default_code(model)
    n = len(STYLES)
    records = []  # one per (t0, style i, Δ, method): chamfer row to every style j, F1 row
    drawings: dict = {}
    embed_seconds = []
    for t0, ds in plan.items():
        for i in range(n):
            key = styles[t0][i]
            started = time.perf_counter()
            z, report = model.embed(
                key, maps[t0], steps=options.steps, code_prior=options.code_prior, **bands[t0]
            )
            embed_seconds.append(time.perf_counter() - started)
            z0 = np.asarray(model.encode_style(key, maps[t0], **bands[t0]), np.float32)
            z0 = z0.reshape(-1)
            progress(
                f"  {name or stage}: t0={t0:g} style {STYLES[i][0]}: embedded in "
                f"{embed_seconds[-1]:.1f} s (loss {report.final_loss:.5f})"
            )
            for d in ds:
                t = t0 + d
                outs = {
                    "model": _draw(model, gs[t], z, maps[t], bands[t]),
                    "z0": _draw(model, gs[t], z0, maps[t], bands[t]),
                    "preset": _draw(model, gs[t], preset, maps[t], bands[t]),
                    "copy": key,
                    "oracle": styles[t][i],
                }
                for method, img in outs.items():
                    ch = [chamfer(img, styles[t][j]) for j in range(n)]
                    f1 = [f1_at(img, styles[t][j], options.tolerance_px) for j in range(n)]
                    records.append(
                        {
                            "t0": t0,
                            "style": i,
                            "delta": d,
                            "method": method,
                            "chamfer": ch,
                            "f1": f1,
                            "bands": lines_not_bands(img, masks[t]),
                        }
                    )
                drawings[(t0, i, d)] = outs["model"]
    summary = summarise(records, options.deltas)
    summary["npr_bands"] = _npr_bands(styles, masks)
    summary["embed_seconds_median"] = float(np.median(embed_seconds))
    summary["frames"] = {str(k): v for k, v in plan.items()}
    return {"summary": summary, "records": records, "drawings": drawings, "styles": styles}


def _draw(model, g, z, maps, bands=None) -> np.ndarray:
    width, height = model.size
    return np.asarray(model.generate(g, z, maps, **(bands or {})), np.float32).reshape(
        height, width
    )


def _default_code(model) -> np.ndarray:
    if model.pca is not None:
        return model.full_code(np.asarray(model.pca.mean, np.float32))
    return np.zeros(model.z_dim, np.float32)


def _npr_bands(styles: dict, masks: dict) -> list[float]:
    """Per style, the NPR drawings' lines-not-bands share over the evaluated frames."""
    n = len(STYLES)
    out = []
    for i in range(n):
        vals = [lines_not_bands(styles[t][i], masks[t]) for t in styles]
        vals = [v for v in vals if np.isfinite(v)]
        out.append(float(np.mean(vals)) if vals else float("nan"))
    return out


def summarise(records: list[dict], deltas: Sequence[int]) -> dict:
    """Accuracies, confusion matrices, ratios and per-style chamfers of every method."""
    n = len(STYLES)
    out: dict = {"methods": {}}
    for method in METHODS:
        rows = [r for r in records if r["method"] == method]
        if not rows:
            continue
        res: dict = {"accuracy": {}, "accuracy_f1": {}}
        for d in deltas:
            sel = [r for r in rows if r["delta"] == d]
            if sel:
                res["accuracy"][str(d)] = float(
                    np.mean([int(np.argmin(r["chamfer"]) == r["style"]) for r in sel])
                )
                res["accuracy_f1"][str(d)] = float(
                    np.mean([int(np.argmax(r["f1"]) == r["style"]) for r in sel])
                )
        later = [r for r in rows if r["delta"] > 0]
        at0 = [r for r in rows if r["delta"] == 0]
        if later:
            res["accuracy_pooled"] = float(
                np.mean([int(np.argmin(r["chamfer"]) == r["style"]) for r in later])
            )
            res["accuracy_f1_pooled"] = float(
                np.mean([int(np.argmax(r["f1"]) == r["style"]) for r in later])
            )
            diag = [r["chamfer"][r["style"]] for r in later]
            off = [c for r in later for j, c in enumerate(r["chamfer"]) if j != r["style"]]
            res["diag_off_ratio"] = float(np.mean(diag) / max(np.mean(off), 1e-12))
            res["confusion_chamfer"] = _confusion(later, "chamfer", n)
            res["confusion_f1"] = _confusion(later, "f1", n)
            res["own_chamfer"] = {
                str(d): [
                    float(
                        np.mean(
                            [r["chamfer"][i] for r in later if r["style"] == i and r["delta"] == d]
                        )
                    )
                    if any(r["style"] == i and r["delta"] == d for r in later)
                    else float("nan")
                    for i in range(n)
                ]
                for d in deltas
                if d > 0
            }
            bands = [
                [r["bands"] for r in later if r["style"] == i and np.isfinite(r["bands"])]
                for i in range(n)
            ]
            res["bands"] = [float(np.mean(b)) if b else float("nan") for b in bands]
        if at0:
            res["confusion_chamfer_delta0"] = _confusion(at0, "chamfer", n)
        out["methods"][method] = res
    return out


def _confusion(rows: list[dict], metric: str, n: int) -> list[list[int]]:
    """counts[true style][predicted style] (nearest by chamfer, or best F1)."""
    m = np.zeros((n, n), int)
    for r in rows:
        pick = int(np.argmin(r[metric])) if metric == "chamfer" else int(np.argmax(r[metric]))
        m[r["style"], pick] += 1
    return m.tolist()


# ------------------------------------------------------------------------------------------------
# report
# ------------------------------------------------------------------------------------------------
def run_style_accuracy(
    model_path: str | Path | None,
    out: str | Path,
    spot: str | Path | None,
    options: StyleAccuracyOptions | None = None,
    progress: Callable[[str], None] = lambda m: None,
    procedural: bool = True,
) -> dict:
    """Evaluate a bundle on Spot and the procedural shot; write ``style_accuracy.json``,
    ``style_accuracy.md`` and the contact sheet ``style_accuracy_sheet.png`` into ``out``."""
    from linestyle.model import load_model

    options = options or StyleAccuracyOptions()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model = load_model(model_path) if model_path is not None else load_model()
    shots = []
    if spot is not None:
        spot = Path(spot)
        shots.append(("spot" if "spot" in spot.stem else spot.stem, spot, options.spot_t0))
    if procedural:
        shots.append(
            ("procedural", procedural_shot(out, options.procedural_frames), options.procedural_t0)
        )
    results: dict = {
        "model": str(model.path),
        "fingerprint": _fingerprint(model),
        "styles": [s[0] for s in STYLES],
        "deltas": list(options.deltas),
        "steps": options.steps,
        "shots": {},
    }
    kept = {}
    for name, stage, t0s in shots:
        progress(f"style accuracy on {name} ({stage})")
        res = evaluate_shot(model, stage, t0s, options, progress, name)
        results["shots"][name] = {"stage": str(stage), **res["summary"]}
        kept[name] = res
    from linestyle.imaging import atomic_write

    with atomic_write(out / "style_accuracy.json") as handle:
        handle.write(json.dumps(results, indent=2).encode())
    with atomic_write(out / "style_accuracy.md") as handle:
        handle.write(markdown(results).encode())
    if options.sheet:
        contact_sheet(kept, out / "style_accuracy_sheet.png")
    return results


def _fingerprint(model) -> str | None:
    fp = getattr(model, "fingerprint", None)
    return fp() if callable(fp) else fp


def markdown(results: dict) -> str:
    """The report tables of :func:`run_style_accuracy`'s results."""
    names = results["styles"]
    lines = [
        f"# Style accuracy — {results['model']}",
        "",
        f"Five NPR line-selection styles; keyframe at t0 embedded with `Model.embed` "
        f"({results['steps']} L-BFGS iterations), drawn at t0 + Δ; nearest style by symmetric "
        "chamfer of line pixels (ink ≥ 0.5).",
        "",
    ]
    for shot, res in results["shots"].items():
        m = res["methods"]
        lines += [f"## {shot} (`{res['stage']}`, keyframes {list(res['frames'])})", ""]
        head = (
            "| method | "
            + " | ".join(f"Δ={d}" for d in results["deltas"])
            + " | pooled Δ>0 | F1-pooled Δ>0 | diag/off chamfer Δ>0 |"
        )
        lines += [head, "|---" * (len(results["deltas"]) + 4) + "|"]
        for method, r in m.items():
            acc = " | ".join(
                f"{r['accuracy'].get(str(d), float('nan')):.2f}" for d in results["deltas"]
            )
            lines.append(
                f"| {method} | {acc} | {r.get('accuracy_pooled', float('nan')):.2f} | "
                f"{r.get('accuracy_f1_pooled', float('nan')):.2f} | "
                f"{r.get('diag_off_ratio', float('nan')):.2f} |"
            )
        lines.append("")
        for metric in ("chamfer", "f1"):
            conf = m["model"].get(f"confusion_{metric}")
            if conf is None:
                continue
            lines += [
                f"Model confusion over Δ > 0 ({metric}; rows: keyframe style, columns: nearest):",
                "",
                "| | " + " | ".join(names) + " |",
                "|---" * (len(names) + 1) + "|",
            ]
            for i, row in enumerate(conf):
                lines.append(f"| {names[i]} | " + " | ".join(str(v) for v in row) + " |")
            lines.append("")
        lines += [
            "Own-style chamfer (px, mean over t0) per Δ: model / copy-the-keyframe / default preset:",
            "",
            "| style | " + " | ".join(f"Δ={d}" for d in results["deltas"] if d > 0) + " |",
            "|---" * (sum(1 for d in results["deltas"] if d > 0) + 1) + "|",
        ]
        for i, nm in enumerate(names):
            cells = []
            for d in results["deltas"]:
                if d == 0:
                    continue
                vals = [
                    m[k]["own_chamfer"].get(str(d), [float("nan")] * len(names))[i]
                    for k in ("model", "copy", "preset")
                ]
                cells.append(" / ".join(f"{v:.2f}" for v in vals))
            lines.append(f"| {nm} | " + " | ".join(cells) + " |")
        lines += [
            "",
            "Interior lines, not bands (share of ink ≥ 0.2 that is ≥ 0.5, ≥ 3 px inside the mask), "
            "model vs NPR:",
            "",
            "| style | model | NPR | |Δ| |",
            "|---|---|---|---|",
        ]
        for i, nm in enumerate(names):
            a, b = m["model"]["bands"][i], res["npr_bands"][i]
            lines.append(f"| {nm} | {a:.2f} | {b:.2f} | {abs(a - b):.2f} |")
        lines += ["", f"Median embedding time: {res['embed_seconds_median']:.1f} s.", ""]
    return "\n".join(lines) + "\n"


def contact_sheet(kept: dict, path: Path, delta_cols: Sequence[int] = DELTAS) -> None:
    """Per shot, the first keyframe time: rows = styles; columns = keyframe drawing, then for each
    Δ the model's drawing beside the NPR drawing of that style (black ink on white)."""
    from PIL import Image, ImageDraw

    blocks = []
    for name, res in kept.items():
        t0 = min(float(t) for t in res["summary"]["frames"])
        ds = [d for d in delta_cols if (t0, 0, d) in res["drawings"]]
        rows = []
        for i in range(len(STYLES)):
            cells = [res["styles"][t0][i]]
            for d in ds:
                cells += [res["drawings"][(t0, i, d)], res["styles"][t0 + d][i]]
            rows.append(np.concatenate([np.pad(c, 2, constant_values=0.35) for c in cells], 1))
        block = np.concatenate(rows, 0)
        img = Image.fromarray(((1.0 - np.clip(block, 0, 1)) * 255).astype(np.uint8))
        canvas = Image.new("L", (img.width, img.height + 16), 255)
        canvas.paste(img, (0, 16))
        label = f"{name}: keyframe t0={t0:g} | " + " | ".join(f"G / NPR at +{d}" for d in ds)
        ImageDraw.Draw(canvas).text((4, 2), label, fill=0)
        blocks.append(canvas)
    width = max(b.width for b in blocks)
    sheet = Image.new("L", (width, sum(b.height for b in blocks)), 255)
    y = 0
    for b in blocks:
        sheet.paste(b, (0, y))
        y += b.height
    from linestyle.imaging import atomic_write

    with atomic_write(path) as handle:
        sheet.save(handle, format="PNG")
