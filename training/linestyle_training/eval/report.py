"""The whole evaluation behind ``linestyle-train eval``: every table and figure of ``report.md``.

Sections (supplementary §4-§5 and Table 1 of the first paper, plus what the issue adds):

1. Embedding of held-out drawings (NPR with unseen parameters, NPR w/ edits, freehand-like):
   L1 and perceptual error of the StyleNet projection alone, optimised without the blur pyramid and
   optimised with it (torch L-BFGS, supp. eq. 1).
2. Disentanglement (supp. Fig. 5): codes projected from frames b and c redraw frame a.
3. Interpolation at a fixed frame (Table 1: L_sparsity, L_interp, L_stroke, and L_interp over the
   end-point distance) and across frames (strips, a PCA of perceptual features like Fig. 8).
4. Temporal coherence: motion-compensated flicker at a constant style, model vs per-frame NPR.
5. Generalisation: a constant style over held-out frames vs over training frames; with
   ``finetuned`` (a model of another shot fine-tuned here), before vs after.
6. Baseline: every table has one column per model (ours, ``baseline``, ``finetuned``).

With ``EvalOptions.line_selection`` (issue 22) the geometry models (``ours``, ``finetuned``; not the
vanilla baseline, which has no geometry to draw NPR lines from) get the runtime's line selection
(:meth:`StyleModel.with_selection`): every projection, embedding and drawing of a code in every
section goes through it, with the bands of the frame being drawn (:class:`_Bands`).
"""

from __future__ import annotations

import json
import logging
import math
import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from linestyle.dataset import NPR_LABELS
from linestyle.errors import ConfigError
from linestyle.imaging import write_bytes

from . import figures
from . import metrics as M
from .embedding import StyleModel, embed
from .heldout import (
    KIND_TITLES,
    KINDS,
    EvalShot,
    choose_frames,
    edit_strokes,
    freehand_jitter,
    random_unseen_spec,
    training_times,
)

log = logging.getLogger(__name__)

__all__ = ["EvalOptions", "evaluate", "load_model", "ROLE_TITLES"]

ROLE_TITLES = {"ours": "ours", "baseline": "baseline", "finetuned": "finetuned"}
DONOR_LABEL = "sc0-rv0-ar0"  # level 0 has the most lines: the source of added strokes


@dataclass
class EvalOptions:
    shot: str | None = None  # default: the dataset's first shot
    frames: str | None = None  # "A:B" held-out time codes (default: unseen frames, see heldout)
    max_frames: int = 10  # consecutive held-out frames used
    steps: int = 15  # L-BFGS iterations per embedding
    triplets: int = 3  # disentanglement triplets (a, b, c)
    inbetweens: int = 3  # in-betweens of the static-frame interpolation
    train_samples: int = 160  # training drawings in the PCA cloud
    train_frames: int = 6  # training frames of the generalisation comparison
    seed: int = 0
    stage: str | None = None  # the shot's USD file (default: from the dataset manifest)
    renderer: str = "auto"
    vgg_weights: str | None = None
    quick: bool = False
    ablate_all: bool = False  # the no-pyramid ablation on every drawing (default: one per kind)
    # issue 22: codes [z | w] with the runtime's line selection for the geometry models (off:
    # the reports made before it are reproduced exactly)
    line_selection: bool = False

    def resolved(self) -> EvalOptions:
        """``quick``: fewer frames, iterations, triplets and samples (a smoke test in ~1 minute)."""
        if not self.quick:
            return self
        return EvalOptions(
            **{
                **asdict(self),
                "max_frames": min(self.max_frames, 4),
                "steps": min(self.steps, 8),
                "triplets": min(self.triplets, 1),
                "inbetweens": min(self.inbetweens, 3),
                "train_samples": min(self.train_samples, 40),
                "train_frames": min(self.train_frames, 3),
            }
        )


def load_model(path: str | Path, name: str) -> StyleModel:
    """A run folder (``checkpoints/best.pt``, else the latest) or a ``.pt`` checkpoint."""
    from linestyle_export.checkpoint import CheckpointError, load_checkpoint

    from ..fit import find_latest_checkpoint

    path = Path(path)
    if path.is_dir():
        best = path / "checkpoints" / "best.pt"
        chosen = best if best.is_file() else find_latest_checkpoint(path)
        if chosen is None:
            raise CheckpointError(f"{path}: run folder without checkpoints; train it first")
        path = chosen
    config, nets = load_checkpoint(path)
    model = StyleModel(config, nets, name=name)
    model.checkpoint = str(path)
    return model


# --------------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------------


def _t(x: np.ndarray) -> torch.Tensor:
    a = torch.from_numpy(np.ascontiguousarray(x, np.float32))
    return a[None, None] if a.ndim == 2 else a[None]


def _np(x: torch.Tensor) -> np.ndarray:
    return x.detach()[0, 0].float().numpy()


class _Bands:
    """The (13, H, W) line-selection bands of a frame of the shot (cached), from the same NPR
    layers its drawings are composed of; ``None`` for every frame when no model has line
    selection (so the models without it are called exactly as before)."""

    def __init__(self, shot: EvalShot, active: bool):
        self.shot = shot
        self.active = active
        self._b: dict = {}

    def __call__(self, t: float) -> np.ndarray | None:
        if not self.active:
            return None
        from linestyle.selection import bands_from_layers

        t = float(t)
        if t not in self._b:
            self._b[t] = bands_from_layers(self.shot.frame(t).layers)
        return self._b[t]


def draw_across(m: StyleModel, c_src, c_tgt, times, maps_t: dict, geo, bands) -> list[np.ndarray]:
    """Codes interpolated linearly from ``c_src`` (first frame) to ``c_tgt`` (last frame), each
    frame drawn from its own geometry — and, with line selection, its own bands (the weights
    interpolate with z)."""
    drawn = []
    for k, t in enumerate(times):
        w = k / (len(times) - 1)
        code = (1 - w) * c_src + w * c_tgt
        drawn.append(_np(m.draw(geo(m, t, maps_t[t]), code, maps_t[t], bands(t))))
    return drawn


class _Geometry:
    """g per (model, time) cached; maps tensors per time."""

    def __init__(self):
        self._g: dict = {}

    def __call__(self, model: StyleModel, key, maps: torch.Tensor):
        k = (model.name, key)
        if k not in self._g:
            self._g[k] = model.geometry(maps)
        return self._g[k]


def _fmt(v, digits: int = 4) -> str:
    if v is None:
        return "–"
    if isinstance(v, str):
        return v
    if isinstance(v, float) and math.isinf(v):
        return "∞"
    if isinstance(v, float) and math.isnan(v):
        return "n/a"
    return f"{v:.{digits}f}" if abs(v) < 1000 else f"{v:.4g}"


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(c) for c in r) + " |")
    return "\n".join(lines)


def _mean(values) -> float:
    v = [x for x in values if x is not None and np.isfinite(x)]
    return float(np.mean(v)) if v else float("nan")


# --------------------------------------------------------------------------------------------------
# the evaluation
# --------------------------------------------------------------------------------------------------


def evaluate(
    models: dict[str, StyleModel],
    data: str | Path | list,
    out: str | Path,
    options: EvalOptions | None = None,
    progress=None,  # callable(str) for progress messages
) -> dict:
    """Run every section for ``models`` (role -> model; "ours" first) on dataset ``data``; write
    ``report.md``, ``results.json`` and the figures into ``out``. Returns the results dict."""
    from linestyle.dataset import open as open_dataset

    from ..vgg import load_vgg16, vgg_status

    opts = (options or EvalOptions()).resolved()
    say = progress or (lambda msg: log.info(msg))
    started = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if "ours" not in models:
        raise ConfigError("evaluate needs the model under the role 'ours'")
    if opts.line_selection:
        # the geometry models get the runtime's line selection; the vanilla baseline (no
        # geometry, W space) is evaluated as it is
        models = {
            r: (m.with_selection() if m.uses_geometry and m.space == "z" else m)
            for r, m in models.items()
        }
    roles = list(models)
    ours = models["ours"]
    cfg = ours.config  # perceptual units of every metric: ours' VGG taps and resolution
    folders = data if isinstance(data, (list, tuple)) else [data]
    dataset = open_dataset(folders)
    for role, m in models.items():
        if tuple(dataset.size) != (m.resolution, m.resolution):
            raise ConfigError(
                f"{folders[0]}: dataset is {dataset.size[0]}x{dataset.size[1]} but the {role} "
                f"model draws {m.resolution}x{m.resolution}; make the dataset at --size "
                f"{m.resolution}"
            )
    vgg = load_vgg16(opts.vgg_weights).eval()
    vstat = vgg_status(vgg)
    shot_name = opts.shot or dataset.shots[0]
    shot = EvalShot(dataset, shot_name, stage=opts.stage, renderer=opts.renderer)
    trained = training_times(getattr(ours.nets, "provenance", {}), dataset, shot_name)
    explicit = shot.seq.select(opts.frames) if opts.frames else None
    times, unseen = choose_frames(shot.time_codes, trained, opts.max_frames, explicit)
    if len(times) < 3:
        raise ConfigError(
            f"{shot_name}: need at least 3 consecutive held-out frames, got {times}; "
            "pass --frames A:B with a wider range"
        )
    say(
        f"held-out frames of {shot_name}: {times[0]:g}..{times[-1]:g} ({len(times)}, "
        f"{'unseen in training' if unseen else 'seen in training: unseen styles only'})"
    )
    consistency = _consistency(shot, dataset, shot_name)
    if consistency and consistency["drawing_l1"] > 1e-3:
        log.warning(
            "%s: frame %g redrawn now differs from the stored training drawing (mean |diff| "
            "%.4f): the NPR code changed since the dataset was made; held-out drawings are "
            "drawn by the current code",
            folders[0],
            consistency["time"],
            consistency["drawing_l1"],
        )
    rng = np.random.default_rng(opts.seed)
    geo = _Geometry()
    bands = _Bands(shot, any(m.selection is not None for m in models.values()))
    frames = {}
    for t in times:
        frames[t] = shot.frame(t)
    maps_t = {t: _t(frames[t].maps) for t in times}
    ta, tb = times[0], times[-1]

    # ---- the test drawings ------------------------------------------------------------------
    labels = list(rng.choice(NPR_LABELS, size=2, replace=False))
    specs = [random_unseen_spec(rng)]
    while len(specs) < 2:
        s = random_unseen_spec(rng)
        if s != specs[0]:
            specs.append(s)

    def make(kind: str, i: int, t: float, seed: int) -> np.ndarray:
        f = frames[t]
        r = np.random.default_rng([opts.seed, seed])
        if kind == "npr":
            return f.drawing(specs[i])
        base = f.drawing(labels[i])
        if kind == "edited":
            return edit_strokes(
                base, f.drawing(DONOR_LABEL), r, mask=f.mask, protect=f.layers["contours"]
            )
        return freehand_jitter(base, r)

    tests = {k: [make(k, i, ta, 10 * j + i) for i in range(2)] for j, k in enumerate(KINDS)}
    targets_b = {k: make(k, 1, tb, 100 + j) for j, k in enumerate(KINDS)}
    results: dict = {
        "shot": shot_name,
        "frames": times,
        "unseen": unseen,
        "trained_frames": len(trained),
        "consistency": consistency,
        "labels": labels,
        "specs": specs,
        "vgg": vstat,
        "pyramid_kernels": list(cfg.pyramid_kernels),
        "options": asdict(opts),
        "models": {
            r: {
                "checkpoint": getattr(m, "checkpoint", None),
                "config": m.config.name,
                "step": m.step,
                "space": m.space,
                "geometry": m.uses_geometry,
                "line_selection": None if m.selection is None else m.selection.as_manifest(),
            }
            for r, m in models.items()
        },
    }
    figs: dict[str, str] = {}

    # ---- 1. embedding ---------------------------------------------------------------------------
    say("1/5 embedding")
    emb: dict = {r: {} for r in roles}
    codes: dict = {r: {} for r in roles}
    curves: dict = {}
    for role, m in models.items():
        g = geo(m, ta, maps_t[ta])
        b_a = bands(ta)
        rows, caps = [], []
        for kind in KINDS:
            for i, target in enumerate(tests[kind]):
                tgt = _t(target)
                z0 = m.project(tgt, maps_t[ta], b_a)
                p0 = m.draw(g, z0, maps_t[ta], b_a)
                pyr = embed(
                    m, tgt, maps_t[ta], g, pyramid=True, steps=opts.steps, start=z0, bands=b_a
                )
                p2 = m.draw(g, pyr.code, maps_t[ta], b_a)
                # the no-pyramid ablation on the first drawing of each kind (cost)
                plain = (
                    embed(
                        m, tgt, maps_t[ta], g, pyramid=False, steps=opts.steps, start=z0, bands=b_a
                    )
                    if i == 0 or opts.ablate_all
                    else None
                )
                p1 = m.draw(g, plain.code, maps_t[ta], b_a) if plain is not None else None
                entry = {
                    "projection": M.reconstruction_errors(p0, tgt, cfg, vgg),
                    "no_pyramid": M.reconstruction_errors(p1, tgt, cfg, vgg) if plain else None,
                    "pyramid": M.reconstruction_errors(p2, tgt, cfg, vgg),
                    # what drawing nothing scores: L1 alone is near it for sparse drawings
                    "blank": M.reconstruction_errors(torch.zeros_like(tgt), tgt, cfg, vgg),
                    "seconds": {
                        "pyramid": pyr.seconds,
                        "no_pyramid": plain.seconds if plain else None,
                    },
                    "evaluations": {
                        "pyramid": pyr.evaluations,
                        "no_pyramid": plain.evaluations if plain else None,
                    },
                }
                if m.selection is not None:
                    truth = specs[i] if kind == "npr" else labels[i]
                    entry["selection"] = _selection_entry(pyr.weights, truth, b_a)
                    # G alone from the same code: what the selected bands add
                    entry["pyramid_without_selection"] = M.reconstruction_errors(
                        m.render(g, pyr.code, maps_t[ta]).detach(), tgt, cfg, vgg
                    )
                emb[role].setdefault(kind, []).append(entry)
                codes[role][(kind, i)] = pyr.code
                if role == "ours":
                    curves[f"{kind}{i + 1} pyramid"] = pyr.losses
                    if plain is not None:
                        curves[f"{kind}{i + 1} plain"] = plain.losses
                rows.append([target, _np(p0), None if p1 is None else _np(p1), _np(p2)])
                caps.append(
                    [""]
                    + [
                        f"L1+P {entry[k]['l1+percep']:.3f}" if entry[k] else "not run"
                        for k in ("projection", "no_pyramid", "pyramid")
                    ]
                )
        row_labels = [f"{KIND_TITLES[k].split(' (')[0]} {i + 1}" for k in KINDS for i in range(2)]
        figs[f"embedding_{role}"] = str(
            figures.drawing_grid(
                out / f"embedding_{role}.png",
                rows,
                row_labels,
                ["target", "StyleNet projection", "optimised, no pyramid", "optimised, pyramid"],
                caps,
                tile=min(192, m.resolution * 3),
                title=f"Embedding ({role}, frame {ta:g})",
            ).name
        )
    results["embedding"] = emb
    figs["embedding_curves"] = str(
        figures.line_plot(
            out / "embedding_curves.png",
            {
                k: (list(range(len(v))), [x / v[0] if v[0] > 0 else x for x in v])
                for k, v in curves.items()
            },
            title="L-BFGS: loss / projection loss (ours)",
            xlabel="loss evaluation",
            ylabel="relative loss",
        ).name
    )

    # ---- 2. disentanglement ---------------------------------------------------------------------
    say("2/5 disentanglement")
    dis: dict = {r: [] for r in roles}
    drng = np.random.default_rng([opts.seed, 2])
    triplets = []
    for _ in range(opts.triplets):
        a, b, c = (float(x) for x in drng.choice(times, size=3, replace=False))
        x, y = (str(v) for v in drng.choice(NPR_LABELS, size=2, replace=False))
        triplets.append((a, b, c, x, y))
    for role, m in models.items():
        rows = []
        for a, b, c, x, y in triplets:
            ia = _t(frames[a].drawing(x))
            ga = geo(m, a, maps_t[a])
            za = m.project(ia, maps_t[a], bands(a))
            zb = m.project(_t(frames[b].drawing(x)), maps_t[b], bands(b))
            zc = m.project(_t(frames[c].drawing(x)), maps_t[c], bands(c))
            zy = m.project(_t(frames[a].drawing(y)), maps_t[a], bands(a))
            # every code redraws frame a: with line selection, with frame a's bands
            pa, pb, pc, py = (m.draw(ga, z, maps_t[a], bands(a)) for z in (za, zb, zc, zy))
            gz = m.generator_code  # code distances of the generator's part (as without selection)
            dis[role].append(
                {
                    "frames": [a, b, c],
                    "label": x,
                    "other_label": y,
                    "same_frame": M.reconstruction_errors(pa, ia, cfg, vgg),
                    "from_b": M.reconstruction_errors(pb, ia, cfg, vgg),
                    "from_c": M.reconstruction_errors(pc, ia, cfg, vgg),
                    "other_style": M.reconstruction_errors(py, ia, cfg, vgg),
                    "code_distance_bc": float((gz(zb) - gz(zc)).square().mean()),
                    "code_distance_ay": float((gz(za) - gz(zy)).square().mean()),
                }
            )
            if m.selection is not None:
                wa, wb, wc, wy = (m.selection_weights(z)[0] for z in (za, zb, zc, zy))
                dis[role][-1]["weight_distance_bc"] = float(np.abs(wb - wc).mean())
                dis[role][-1]["weight_distance_ay"] = float(np.abs(wa - wy).mean())
            rows.append(
                [
                    frames[a].drawing(x),
                    _np(pa),
                    frames[b].drawing(x),
                    _np(pb),
                    frames[c].drawing(x),
                    _np(pc),
                ]
            )
        figs[f"disentanglement_{role}"] = str(
            figures.drawing_grid(
                out / f"disentanglement_{role}.png",
                rows,
                [f"a={a:g} b={b:g} c={c:g}" for a, b, c, *_ in triplets],
                ["I_a", "G(g_a; z_a)", "I_b", "G(g_a; z_b)", "I_c", "G(g_a; z_c)"],
                tile=min(160, m.resolution * 3),
                title=f"Disentanglement ({role})",
            ).name
        )
    results["disentanglement"] = dis

    # ---- 3. interpolation -------------------------------------------------------------------------
    say("3/5 interpolation")
    ts = np.linspace(0.0, 1.0, opts.inbetweens + 2)
    interp: dict = {r: {} for r in roles}
    across: dict = {r: {} for r in roles}
    rows, row_labels = [], []
    seq_drawings: dict = {}
    for kind in KINDS:
        for role, m in models.items():
            g = geo(m, ta, maps_t[ta])
            c1, c2 = codes[role][(kind, 0)], codes[role][(kind, 1)]
            # [z | w] codes interpolate whole: the selection weights with z
            seq = torch.cat([m.draw(g, (1 - t) * c1 + t * c2, maps_t[ta], bands(ta)) for t in ts])
            interp[role][kind] = M.interpolation_metrics(seq, cfg, vgg)
            rows.append([tests[kind][0]] + [s[0].numpy() for s in seq] + [tests[kind][1]])
            row_labels.append(f"{KIND_TITLES[kind].split(' (')[0]} ({role})")
    figs["interp_static"] = str(
        figures.drawing_grid(
            out / "interp_static.png",
            rows,
            row_labels,
            ["source"] + [f"t={t:.2f}" for t in ts] + ["target"],
            tile=min(144, ours.resolution * 3),
            title=f"Interpolation at frame {ta:g}",
        ).name
    )
    rows, row_labels = [], []
    for kind in KINDS:
        for role, m in models.items():
            g_b = geo(m, tb, maps_t[tb])
            tgt = _t(targets_b[kind])
            c_src = codes[role][(kind, 0)]
            c_tgt = embed(
                m, tgt, maps_t[tb], g_b, pyramid=True, steps=opts.steps, bands=bands(tb)
            ).code
            drawn = draw_across(m, c_src, c_tgt, times, maps_t, geo, bands)
            seq_drawings[(role, kind)] = drawn
            rows.append([tests[kind][0]] + drawn + [targets_b[kind]])
            row_labels.append(f"{KIND_TITLES[kind].split(' (')[0]} ({role})")
    figs["interp_frames"] = str(
        figures.drawing_grid(
            out / "interp_frames.png",
            rows,
            row_labels,
            ["source"] + [f"{t:g}" for t in times] + ["target"],
            tile=min(112, ours.resolution * 2),
            title=f"Interpolation across frames {ta:g}..{tb:g}",
        ).name
    )
    results["interpolation"] = interp

    # motion between consecutive held-out frames (shared by flicker and the across-frame metrics)
    motions = [shot.motion(times[i], times[i + 1]) for i in range(len(times) - 1)]

    # PCA of perceptual features of training drawings (Fig. 8) with the trajectories
    say("   perceptual embedding of training drawings")
    prng = np.random.default_rng([opts.seed, 8])
    shot_frames = dataset.shot_frames(shot_name) or list(range(len(dataset)))
    cloud = []
    picks = [
        (int(prng.choice(shot_frames)), str(prng.choice(dataset.labels)))
        for _ in range(opts.train_samples)
    ]
    for start in range(0, len(picks), 16):
        batch = np.stack([dataset.drawing(i, lab) for i, lab in picks[start : start + 16]])
        cloud.append(M.pooled_features(torch.from_numpy(batch)[:, None], cfg, vgg))
    cloud = np.concatenate(cloud)
    mean, basis = M.pca_fit(cloud)
    traj = {}
    for (role, kind), drawn in seq_drawings.items():
        feats = M.pooled_features(torch.from_numpy(np.stack(drawn))[:, None], cfg, vgg)
        across[role][kind] = {
            "flicker": M.flicker_sequence(drawn, motions),
            **M.path_smoothness(feats),
        }
        if role == "ours" or len(roles) <= 2:
            traj[f"{kind} ({role})"] = M.pca_project(feats, mean, basis)
    figs["pca"] = str(
        figures.scatter_plot(
            out / "pca.png",
            M.pca_project(cloud, mean, basis),
            traj,
            title="Perceptual features (PCA): training drawings, interpolations across frames",
        ).name
    )
    results["interpolation_frames"] = across

    # ---- 4. temporal coherence --------------------------------------------------------------------
    say("4/5 temporal coherence")
    npr_styles = {f"label {labels[0]}": labels[0], f"unseen {specs[0]}": specs[0]}
    temporal: dict = {}
    series: dict = {}
    strip_rows, strip_labels = [], []
    xs = times[1:]
    for title, spec in npr_styles.items():
        npr_seq = [frames[t].drawing(spec) for t in times]
        per = M.frame_flickers(npr_seq, motions)
        raw = M.frame_flickers(npr_seq, [None] * len(motions))
        temporal[title] = {
            "npr": {"mean": _mean(per), "per_frame": per, "uncompensated": _mean(raw)}
        }
        series[f"NPR {spec}"] = (xs, per)
        strip_rows.append(npr_seq)
        strip_labels.append(f"NPR {spec}")
        for role, m in models.items():
            ref = _t(npr_seq[0])
            # the unseen spec at frame a is the first NPR test drawing: reuse its pyramid code
            code = (
                m.project(ref, maps_t[ta], bands(ta))
                if spec in NPR_LABELS
                else codes[role][("npr", 0)]
            )
            drawn = [_np(m.draw(geo(m, t, maps_t[t]), code, maps_t[t], bands(t))) for t in times]
            per = M.frame_flickers(drawn, motions)
            fidelity = M.reconstruction_errors(
                torch.from_numpy(np.stack(drawn))[:, None],
                torch.from_numpy(np.stack(npr_seq))[:, None],
                cfg,
                vgg,
            )
            temporal[title][role] = {
                "mean": _mean(per),
                "per_frame": per,
                "ink": float(np.mean([d.mean() for d in drawn])),
                "fidelity": fidelity,  # against the per-frame NPR drawings of the style
            }
            series[f"{role} {spec}"] = (xs, per)
            strip_rows.append(drawn)
            strip_labels.append(f"{role} {spec}")
    results["temporal"] = temporal
    figs["flicker"] = str(
        figures.line_plot(
            out / "flicker.png",
            series,
            title="Flicker per frame (motion-compensated, per unit ink)",
            xlabel="frame",
            ylabel="flicker",
        ).name
    )
    figs["temporal_strip"] = str(
        figures.drawing_grid(
            out / "temporal_strip.png",
            strip_rows,
            strip_labels,
            [f"{t:g}" for t in times],
            tile=min(112, ours.resolution * 2),
            title="Constant style over the held-out frames",
        ).name
    )

    # ---- 5. generalisation --------------------------------------------------------------------
    say("5/5 generalisation")
    gen: dict = {}
    label = labels[0]
    tr_idx = [i for i in shot_frames if dataset.frames[i][1] not in set(times)]
    tr_idx = (
        [
            tr_idx[int(k)]
            for k in np.linspace(0, len(tr_idx) - 1, min(opts.train_frames, len(tr_idx)))
        ]
        if tr_idx
        else []
    )
    gseries: dict = {}
    for role, m in models.items():
        z = m.project(_t(frames[ta].drawing(label)), maps_t[ta], bands(ta))
        held = []
        for t in times:
            p = m.draw(geo(m, t, maps_t[t]), z, maps_t[t], bands(t))
            held.append(M.reconstruction_errors(p, _t(frames[t].drawing(label)), cfg, vgg))
        seen = []
        seen_t = []
        if tr_idx:
            # training frames: stored drawings and maps; with line selection the bands of the
            # same frame from the stage (the consistency check compares the two NPR passes)
            got0 = dataset.read(tr_idx[0], [label])
            z_tr = m.project(_t(got0[label]), _t(got0["maps"]), bands(dataset.frames[tr_idx[0]][1]))
            for i in tr_idx:
                got = dataset.read(i, [label])
                mp = _t(got["maps"])
                p = m.draw(m.geometry(mp), z_tr, mp, bands(dataset.frames[i][1]))
                seen.append(M.reconstruction_errors(p, _t(got[label]), cfg, vgg))
                seen_t.append(dataset.frames[i][1])
        gen[role] = {
            "heldout": {k: _mean(e[k] for e in held) for k in ("l1", "percep", "l1+percep")},
            "training": {k: _mean(e[k] for e in seen) for k in ("l1", "percep", "l1+percep")},
            "heldout_per_frame": [e["l1+percep"] for e in held],
            "training_per_frame": [e["l1+percep"] for e in seen],
            "training_frames": seen_t,
        }
        gseries[f"{role} held-out"] = (times, [e["l1+percep"] for e in held])
        if seen:
            gseries[f"{role} training"] = (seen_t, [e["l1+percep"] for e in seen])
    results["generalisation"] = gen
    figs["generalisation"] = str(
        figures.line_plot(
            out / "generalisation.png",
            gseries,
            title=f"Constant style {label}: L1 + perceptual error per frame",
            xlabel="frame",
            ylabel="L1+percep",
        ).name
    )
    shot.close()
    results["seconds"] = time.perf_counter() - started
    results["figures"] = figs
    write_bytes(out / "results.json", json.dumps(_jsonable(results), indent=2))
    write_bytes(out / "report.md", _markdown(results, roles))
    say(f"report written to {out / 'report.md'} in {results['seconds']:.0f} s")
    return results


def _selection_entry(weights: np.ndarray, truth: str, frame_bands: np.ndarray) -> dict:
    """The fitted line selection of a test drawing beside the NPR style it was made from
    (``truth``: the unseen spec, or the training label that was edited / jittered), compared on
    the bands that have lines at that frame."""
    from linestyle.selection import BANDS, preset_weights

    w = np.asarray(weights, np.float32)
    true = preset_weights(truth)
    present = (np.asarray(frame_bands) >= 0.5).reshape(len(BANDS), -1).any(axis=1)
    agree = ((w >= 0.5) == (true >= 0.5)) & present
    return {
        "weights": [float(v) for v in w],
        "selected": [b for b, v in zip(BANDS, w) if v >= 0.5],
        "style": truth,
        "style_bands": [b for b, v, p in zip(BANDS, true, present) if v >= 0.5 and p],
        "bands_with_lines": int(present.sum()),
        "bands_agreeing": int(agree.sum()),
    }


def _consistency(shot: EvalShot, dataset, shot_name: str) -> dict | None:
    """Redraw one stored frame of the shot and compare: held-out frames are drawn by the code
    running now, training frames by the code that made the dataset."""
    idx = dataset.shot_frames(shot_name)
    if not idx:
        return None
    i = idx[0]
    t = dataset.frames[i][1]
    if not any(abs(t - c) < 1e-6 for c in shot.time_codes):
        return None
    labels = ["sc0-rv0-ar0", "sc3-rv3-ar3"]
    f = shot.frame(t)
    got = dataset.read(i, labels)
    return {
        "time": t,
        "drawing_l1": float(np.mean([np.abs(f.drawing(k) - got[k]).mean() for k in labels])),
        "ink_stored": float(np.mean([got[k].mean() for k in labels])),
        "maps_max": float(np.abs(f.maps - got["maps"]).max()),
        "code_version": dataset.manifest.get("code_version"),
    }


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, np.integer)):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


# --------------------------------------------------------------------------------------------------
# report.md
# --------------------------------------------------------------------------------------------------


def _selection_text(table: dict | None) -> str:
    if not table:
        return "no"
    mode = table.get("contours") or ("on" if table.get("draw_contours") else "off")
    contours = {
        "fill": "NPR contours only where G drew none",
        "on": "NPR contours drawn too",
        "off": "G draws the contours",
    }.get(mode, mode)
    return f"yes (13 bands, tolerance {table['tolerance_px']:g} px; {contours})"


def _markdown(r: dict, roles: list[str]) -> str:
    L: list[str] = []
    add = L.append
    models = r["models"]
    add("# Evaluation report\n")
    add(
        f"Shot `{r['shot']}`, held-out frames {r['frames'][0]:g}..{r['frames'][-1]:g} "
        f"({len(r['frames'])} frames, "
        + (
            "**not seen in training**"
            if r["unseen"]
            else "**seen in training** — the drawings' styles are held out, not the frames"
        )
        + f"; the run trained on {r['trained_frames']} frames of this shot).\n"
    )
    add(
        _table(
            ["role", "checkpoint", "config", "step", "code space", "geometry", "line selection"],
            [
                [
                    role,
                    f"`{m['checkpoint']}`",
                    m["config"],
                    str(m["step"]),
                    m["space"],
                    "yes" if m["geometry"] else "no (vanilla)",
                    _selection_text(m.get("line_selection")),
                ]
                for role, m in models.items()
            ],
        )
    )
    selecting = [role for role in roles if models[role].get("line_selection")]
    if selecting:
        add(
            "\n**Line selection** (`--line-selection`, issue 22) for "
            + ", ".join(f"`{role}`" for role in selecting)
            + ": codes are `[z | w]`; w (13 NPR band weights) is fitted on the keyframe's bands "
            "at its frame, z is embedded against what the selected bands do not draw, and every "
            "drawing below — embedding, disentanglement, interpolation, flicker, generalisation — "
            "is max(G(g_t; z), max_b w_b · band_b(t)) with frame t's own bands (the contours' "
            "band as the models table says, `Selection.apply`); interpolated codes interpolate w "
            "with z. A model without geometry (the vanilla baseline) is evaluated "
            "without it. Code distances in section 2 are of z alone.\n"
        )
    v = r["vgg"]
    add(
        "\nPerceptual terms use VGG16 "
        + (
            "ImageNet weights"
            if v.get("pretrained")
            else "**random-weight fallback** (no ImageNet file; numbers are comparable between models "
            "of this report, not with the paper)"
        )
        + f" `{json.dumps(v, sort_keys=True)[:160]}`. Blur pyramid kernels "
        f"{r['pyramid_kernels']} (supp. eq. 1 scaled to the resolution). Training labels "
        f"{', '.join(r['labels'])}; unseen NPR specs {', '.join(r['specs'])}. "
        f"L-BFGS {r['options']['steps']} iterations. Wall time {r['seconds']:.0f} s.\n"
    )
    c = r.get("consistency")
    if c:
        ok = c["drawing_l1"] <= 1e-3
        add(
            f"NPR consistency: frame {c['time']:g} redrawn now vs stored in the dataset: mean "
            f"|diff| {c['drawing_l1']:.4f} (stored ink {c['ink_stored']:.4f}), maps max |diff| "
            f"{c['maps_max']:.4f}. "
            + (
                "The held-out drawings are drawn like the training drawings.\n"
                if ok
                else "**The NPR code changed since the dataset was made** (dataset code "
                f"`{c['code_version']}`): held-out drawings are drawn by the current code, so "
                "part of every held-out error is this drift.\n"
            )
        )
    add(
        "Units: every term is a mean (per pixel or feature element), like the training losses; "
        "the paper reports sums, so only rankings compare with its tables. See "
        "`docs/eval/README.md` for the definitions.\n"
    )

    add("## 1. Embedding of held-out drawings\n")
    add(
        "L1 / perceptual error of G(g; z) against the target at frame "
        f"{r['frames'][0]:g}: StyleNet projection z0, L-BFGS from z0 on the plain L1 (no pyramid), "
        "and on the blur pyramid (ours). Means over the n drawings of each kind; the ablation "
        "columns are the drawings the no-pyramid optimisation also ran on (the first of each "
        "kind unless `--ablate-all`).\n"
    )

    def pair(entries, method):
        l1 = _mean(x[method]["l1"] for x in entries)
        pc = _mean(x[method]["percep"] for x in entries)
        return f"{l1:.4f} / {pc:.4f}"

    rows = []
    for role in roles:
        for kind in KINDS:
            e = r["embedding"][role][kind]
            ab = [x for x in e if x["no_pyramid"]]  # like with like: where the ablation ran
            rows.append(
                [role, KIND_TITLES[kind], str(len(e)), pair(e, "blank")]
                + [pair(e, "projection"), pair(e, "pyramid")]
                + [pair(ab, m) for m in ("projection", "no_pyramid", "pyramid")]
                + [f"{_mean(x['seconds']['pyramid'] for x in e):.1f}"]
            )
    header = ["model", "drawings", "n", "blank (reference)", "projection", "pyramid"]
    header += ["ablation: projection"]
    header += ["ablation: no pyramid", "ablation: pyramid", "s / embedding"]
    add(_table(header, rows))
    add(
        "\n(L1 / perceptual error. *blank*: the error of an empty drawing — for sparse line "
        "drawings L1 alone is close to it, so read L1 with P and the figure.)"
    )
    add("")
    for role in selecting:
        add(
            f"\n**Line selection of the test drawings ({role})** — bands fitted (w ≥ 0.5) vs the "
            "bands of the NPR style the drawing was made from (for edits and freehand-like: the "
            "training label before editing), on the bands that have lines at this frame; "
            "*G alone*: the error of the same pyramid code drawn without its selected lines.\n"
        )
        srows = []
        for kind in KINDS:
            for i, x in enumerate(r["embedding"][role][kind]):
                sel = x["selection"]
                srows.append(
                    [
                        f"{KIND_TITLES[kind]} {i + 1}",
                        f"`{sel['style']}`",
                        " ".join(sel["selected"]) or "none",
                        " ".join(sel["style_bands"]) or "none",
                        f"{sel['bands_agreeing']} / {sel['bands_with_lines']}",
                        pair([x], "pyramid"),
                        pair([x], "pyramid_without_selection"),
                    ]
                )
        add(
            _table(
                [
                    "drawing",
                    "made from",
                    "bands selected",
                    "bands of that style",
                    "agree",
                    "L1 / P",
                    "L1 / P, G alone",
                ],
                srows,
            )
        )
        add("")
    for role in roles:
        add(f"![embedding {role}]({r['figures'][f'embedding_{role}']})\n")
    add(f"![L-BFGS curves]({r['figures']['embedding_curves']})\n")

    add("## 2. Disentanglement (supp. Fig. 5)\n")
    add(
        "Target I_a (label x at frame a) redrawn from codes projected at frames b and c (same "
        "label), at a itself, and from another label y at a (what a *different* style costs).\n"
    )
    rows = []
    for role in roles:
        d = r["disentanglement"][role]
        rows.append(
            [role]
            + [
                _mean(x[k]["l1+percep"] for x in d)
                for k in ("same_frame", "from_b", "from_c", "other_style")
            ]
            + [_mean(x["code_distance_bc"] for x in d), _mean(x["code_distance_ay"] for x in d)]
        )
    add(
        _table(
            [
                "model",
                "z_a (same frame)",
                "z_b",
                "z_c",
                "z_y (other style)",
                "mean (z_b − z_c)²",
                "mean (z_a − z_y)²",
            ],
            rows,
        )
    )
    add("\n(L1 + perceptual error against I_a.)\n")
    for role in roles:
        add(f"![disentanglement {role}]({r['figures'][f'disentanglement_{role}']})\n")

    add("## 3. Interpolation\n")
    add("### At a fixed frame (Table 1)\n")
    add(
        "Codes of two drawings of each kind (pyramid embedding) interpolated linearly; statistics "
        "along the sequence (end points included). `L_interp / d`: L_interp over the perceptual "
        "distance between the generated end points — >= 1, 1 = perceptually straight; ∞ when the "
        "end points coincide (a blank or collapsed model). `L_stroke / s`: L_stroke over the "
        "stroke distance of the end points — >= 1, 1 = strokes switch whole, ≈ 1.41 mid "
        "cross-fade, 2 = blank.\n"
    )
    rows = []
    for kind in KINDS:
        for role in roles:
            x = r["interpolation"][role][kind]
            rows.append(
                [
                    KIND_TITLES[kind],
                    role,
                    x["sparsity"],
                    x["interp"],
                    x["stroke"],
                    x["endpoint_distance"],
                    x["interp_normalised"],
                    x.get("stroke_normalised", math.nan),
                ]
            )
    add(
        _table(
            [
                "drawings",
                "model",
                "L_sparsity",
                "L_interp",
                "L_stroke",
                "d(end points)",
                "L_interp / d",
                "L_stroke / s",
            ],
            rows,
        )
    )
    add(f"\n![interpolation at a frame]({r['figures']['interp_static']})\n")
    add("### Across frames\n")
    add(
        "The source's code at the first held-out frame, the target's at the last, interpolated "
        "linearly over the frames in between (each drawn from its own geometry). Flicker is "
        "motion-compensated (section 4); path steps are in the pooled perceptual feature space "
        "(max/mean near 1 = evenly paced).\n"
    )
    rows = []
    for kind in KINDS:
        for role in roles:
            x = r["interpolation_frames"][role][kind]
            rows.append(
                [
                    KIND_TITLES[kind],
                    role,
                    x["flicker"],
                    x["mean_step"],
                    x["max_step"],
                    x["max_over_mean"],
                ]
            )
    add(_table(["drawings", "model", "flicker", "mean step", "max step", "max / mean"], rows))
    add(f"\n![interpolation across frames]({r['figures']['interp_frames']})\n")
    add(f"![perceptual PCA]({r['figures']['pca']})\n")
    add(
        "Grey: training drawings of the shot; lines: the across-frame interpolations "
        "(ring = first frame, square = last).\n"
    )

    add("## 4. Temporal coherence\n")
    add(
        "Flicker = Σ|I_t − warp(I_{t−1})| / ink, warping with the mesh's own motion vectors; a "
        "constant style (a training label projected, an unseen NPR spec embedded) over the "
        "held-out frames, against per-frame NPR drawings of the same style.\n"
    )
    rows = []
    for title, t in r["temporal"].items():
        rows.append(
            [title, t["npr"]["mean"], t["npr"]["uncompensated"]]
            + [t[role]["mean"] for role in roles]
            + [t[role]["fidelity"]["l1+percep"] for role in roles]
            + [t[role]["ink"] for role in roles]
        )
    add(
        _table(
            ["style", "NPR per frame", "NPR, no motion compensation"]
            + [f"{role}" for role in roles]
            + [f"L1+P vs NPR ({role})" for role in roles]
            + [f"ink ({role})" for role in roles],
            rows,
        )
    )
    add(
        "\nThe uncompensated column is the NPR flicker without warping: the part of the frame "
        "difference that is the mesh's own motion, which the warp removes. Read flicker with "
        "fidelity (L1+P against the per-frame NPR drawings of the style): a blurry or static "
        "image flickers little and draws nothing right.\n"
    )
    add(f"![flicker]({r['figures']['flicker']})\n")
    add(f"![constant style]({r['figures']['temporal_strip']})\n")

    add("## 5. Generalisation\n")
    add(
        "A constant style (training label projected at the first held-out frame) over the held-out "
        "frames, against the same style over training frames of the shot (projected at the first "
        "of them). Held-out error close to the training error = the model generalises to the "
        "unseen frames."
        + (
            ""
            if r["unseen"]
            else " **These held-out frames were in the training set**: train on a "
            "part of the shot (`linestyle-train dataset --frames A:B`) to "
            "measure unseen frames."
        )
        + (
            " **The run trained on no frame of this shot**: the 'training' columns are its "
            "other frames (spread over the shot), unseen too — this compares two sets of unseen "
            "frames, not unseen with trained ones."
            if r.get("trained_frames") == 0
            else ""
        )
        + "\n"
    )
    rows = []
    for role in roles:
        g = r["generalisation"][role]
        rows.append(
            [
                role,
                g["heldout"]["l1"],
                g["heldout"]["percep"],
                g["training"]["l1"],
                g["training"]["percep"],
            ]
        )
    add(_table(["model", "held-out L1", "held-out P", "training L1", "training P"], rows))
    add(f"\n![generalisation]({r['figures']['generalisation']})\n")
    if "finetuned" in roles:
        add(
            "`finetuned` is the `ours` model fine-tuned on this shot: compare the two rows "
            "(before / after fine-tuning) in every table.\n"
        )

    add("## 6. Baseline\n")
    if "baseline" in roles:
        rows = []
        for kind in KINDS:
            row = [KIND_TITLES[kind]]
            for role in ("ours", "baseline"):
                x = r["interpolation"][role][kind]
                row += [
                    x["sparsity"],
                    x["interp"],
                    x["stroke"],
                    x["interp_normalised"],
                    x.get("stroke_normalised", math.nan),
                ]
            rows.append(row)
        add(
            _table(
                ["drawings"]
                + [
                    f"{k} ({role})"
                    for role in ("ours", "baseline")
                    for k in ("L_sparsity", "L_interp", "L_stroke", "L_interp/d", "L_stroke/s")
                ],
                rows,
            )
        )
        add(
            "\nThe baseline is embedded and interpolated in W (supp. Fig. 6); the columns of every "
            "table above compare the two models on the same drawings.\n"
        )
    else:
        add(
            "No baseline given: pass `--baseline RUN` (a `lite-vanilla` run trained on the same "
            "data) to add its columns.\n"
        )
    add(f"\n_Generated by `linestyle-train eval` on {platform.node()} ({platform.machine()})._\n")
    return "\n".join(L) + "\n"
