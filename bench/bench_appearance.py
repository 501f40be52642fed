"""Stroke appearance carried from a keyframe (issue 24): acceptance numbers on real shots, and cost.

For each synthetic keyframe of known appearance — widths 1 / 2.5 / 4 / 6 px, strokes tapering to a
point, dashes 8 on / 5 off, ``restyle --to jaggy`` and ``--to brushy`` of the generic lines — drawn
over the model's own lines at t0 (G(g_t0, z_default) vectorised, so the keyframe has the shot's
lines), the keyframe is embedded (z*), its appearance learned against G(g_t0, z*), and frames
t0 … t0 + 12 are generated with z* and restyled (:class:`AppearanceStyler`, motion vectors of the
visibility buffer for stroke identity). At t0 + 6 and t0 + 12, on strokes ≥ 20 px:

- width: median distance-transform medial width of the restyled frame vs the keyframe's (and the
  model's own drawing, as-generated, for comparison);
- taper: vector thickness at 5 % of arc length from each end / stroke median (median over strokes);
- dashes: period and duty re-measured on the restyled raster (learn_appearance of it);
- wobble: fraction of strokes nearer (mean control-point L2, mean removed) to ``--to <style>`` of
  that frame's generic lines than to the other style;
- flicker: motion-compensated flicker per unit ink (linestyle.metrics.flicker) of the restyled
  frames vs the generated ones.

Cost: per frame, vectorise + restyle + raster at 256² and the raster of the same strokes scaled to
1920×1080, against the generation of that frame (the peer, same run). The machine is shared.

    .venv/bin/python bench/bench_appearance.py                       # Spot + procedural blob
    .venv/bin/python bench/bench_appearance.py --shot spot --figures # also docs/images/appearance_*
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import linestyle as ls  # noqa: E402
import numpy as np  # noqa: E402
from linestyle.embed import keyframe_appearance  # noqa: E402
from linestyle.metrics import flicker  # noqa: E402
from linestyle.strokes.appearance import AppearanceStyler, _arc, dash_stroke, learn_appearance  # noqa: E402
from linestyle.strokes.bspline import fit_bspline, resample  # noqa: E402
from linestyle.strokes.pipeline import SequenceMotion  # noqa: E402
from linestyle.strokes.render import rasterise  # noqa: E402
from linestyle.strokes.translation import translate  # noqa: E402
from linestyle.strokes.vectorise import vectorise  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
IMAGES = ROOT / "docs" / "images"


def procedural_shot(path: Path, frames: int = 24) -> Path:
    """A torus tilted towards the camera on a slow turntable (3° per frame)."""
    from linestyle.testing.shapes import torus
    from linestyle.testing.stages import _add_camera, _define_mesh, _new_stage
    from pxr import UsdGeom

    shape = torus(1.0, 0.35, 120, 60)
    stage = _new_stage(path, end=frames - 1)
    xf = UsdGeom.Xform.Define(stage, "/Root/Turntable")
    xf.AddRotateXOp().Set(35.0)
    op = xf.AddRotateYOp()
    for t in range(frames):
        op.Set(3.0 * t, t)
    _define_mesh(
        stage,
        "/Root/Turntable/Torus",
        shape.vertices,
        np.full(len(shape.faces), 3),
        shape.faces.reshape(-1),
    )
    _add_camera(stage, eye=(0.0, 0.0, 5.0))
    stage.GetRootLayer().Save()
    return path


def medial_width(drawing: np.ndarray) -> float:
    strokes = [s for s in vectorise(drawing) if s.length >= 20]
    if not strokes:
        return float("nan")
    return float(np.median(np.concatenate([s.thickness for s in strokes])))


def taper_ratio(strokes) -> float:
    r = []
    for s in strokes:
        a = _arc(s.points)
        if a[-1] < 20 or np.allclose(s.points[0], s.points[-1]):
            continue
        ends = np.interp([0.05 * a[-1], 0.95 * a[-1]], a, s.thickness)
        r.append(ends.max() / max(np.median(s.thickness), 1e-9))
    return float(np.median(r)) if r else float("nan")


def centred(strokes):
    c = fit_bspline(resample(strokes), 20)
    c[:, :, :2] -= c[:, :, :2].mean(axis=1, keepdims=True)
    return c


def cases(lines):
    def tapered(s, w):
        a = _arc(s.points)
        u = a / max(a[-1], 1e-9)
        return s.replace(thickness=np.maximum(w * np.minimum(1, np.minimum(u, 1 - u) / 0.2), 0.05))

    out = {
        f"width {w:g}": [s.replace(thickness=np.full(len(s), w)) for s in lines]
        for w in (1, 2.5, 4, 6)
    }
    out["taper"] = [tapered(s, 4.0) for s in lines]
    out["dashes 8/5"] = sum(
        (dash_stroke(s.replace(thickness=np.full(len(s), 2.0)), 8, 5) for s in lines), []
    )
    out["jaggy"] = translate(lines, target="jaggy")
    out["brushy"] = translate(lines, target="brushy")
    return out


def run_shot(name, stage_path, model, t0, size, figures, embed_steps, only=()):
    seq = ls.open_stage(stage_path)
    times = [t for t in seq.time_codes if t0 <= t <= t0 + 12]
    maps = {t: ls.geometry_maps(seq, t, size=size) for t in times}
    g = {t: model.encode_geometry(maps[t]) for t in times}
    from linestyle.render import preset_code
    from linestyle.selection import bands_for

    bands = {t: bands_for(model, seq, t, size) for t in times}  # line selection (#22), if any
    z_default = preset_code(model)
    generic0 = model.generate(g[t0], z_default, maps[t0].data, **bands[t0])
    lines = [s for s in vectorise(generic0) if s.length >= 4]
    motion = SequenceMotion(seq, size)
    results = {}
    sheet = []
    for case, strokes in cases(lines).items():
        if only and case not in only:
            continue
        key = rasterise(strokes, size)
        t_e = time.perf_counter()
        z, rep = model.embed(key, maps[t0], steps=embed_steps, time_budget=30.0, **bands[t0])
        t_e = time.perf_counter() - t_e
        app = keyframe_appearance(model, key, maps[t0], z, **bands[t0])
        styler = AppearanceStyler({t0: app}, size)
        prev = None
        gen, out, out_strokes, inputs, cost = {}, {}, {}, {}, []
        for t in times:
            t1, c1 = time.perf_counter(), time.process_time()
            gen[t] = model.generate(g[t], z, maps[t].data, **bands[t])
            tg, cg = time.perf_counter() - t1, time.process_time() - c1
            tm, cm = time.perf_counter(), time.process_time()
            mv = motion(prev, t) if prev is not None else None  # stroke identity needs them
            t2, c2 = time.perf_counter(), time.process_time()
            tm, cm = t2 - tm, c2 - cm
            st = styler.drawing(gen[t], mv, t)
            out[t] = rasterise(st, size, styler.darkness)
            t3, c3 = time.perf_counter(), time.process_time()
            out_strokes[t], inputs[t] = st, styler.last_input
            cost.append((tg, t3 - t2, cg, c3 - c2, tm, cm))
            prev = t
        row = {
            "learned": app.summary(),
            "amplification": app.amplification,
            "embed_s": round(t_e, 1),
            "key_width": round(medial_width(key), 2),
        }
        for dt in (6, 12):
            t = t0 + dt
            if t not in out:
                continue
            r = {
                "width": round(medial_width(out[t]), 2),
                "as_generated_width": round(medial_width(gen[t]), 2),
            }
            if case == "taper":
                r["taper_5pct"] = round(taper_ratio(out_strokes[t]), 2)
            if case.startswith("dashes"):
                back = learn_appearance(out[t], gen[t])
                period = back.dash_on + back.dash_off
                r["dash_period"] = round(period, 2)
                r["dash_duty"] = round(back.dash_on / period, 2) if period > 0 else 0.0
                r["as_generated_dashed"] = learn_appearance(gen[t], gen[t]).dashed
            if case in ("jaggy", "brushy") and len(out_strokes[t]) != len(inputs[t]):
                r["nearer_own_style"] = "n/a (keyframe read as dashed)"
            elif case in ("jaggy", "brushy"):
                other = "brushy" if case == "jaggy" else "jaggy"
                src = [s for s in inputs[t]]
                mine = centred(out_strokes[t])
                own = np.linalg.norm(mine - centred(translate(src, target=case)), axis=-1).mean(1)
                oth = np.linalg.norm(mine - centred(translate(src, target=other)), axis=-1).mean(1)
                long_ = np.array([s.length for s in src]) >= 20
                r["nearer_own_style"] = round(float(np.mean((own < oth)[long_])), 2)
            row[f"t0+{dt}"] = r
        # Flicker of the restyled frames vs the generated ones (motion: frame t → previous).
        fl_out, fl_gen = [], []
        for a, b in zip(times[:-1], times[1:]):
            back = motion(b, a)
            fl_out.append(flicker(out[a], out[b], back))
            fl_gen.append(flicker(gen[a], gen[b], back))
        row["flicker_styled"] = round(float(np.nanmean(fl_out)), 3)
        row["flicker_generated"] = round(float(np.nanmean(fl_gen)), 3)
        row["flicker_ratio"] = round(row["flicker_styled"] / row["flicker_generated"], 2)
        c = np.array(cost)
        row["generate_ms_median"] = round(1e3 * float(np.median(c[:, 0])), 1)
        row["style_ms_median_256"] = round(1e3 * float(np.median(c[:, 1])), 1)
        row["motion_ms_median"] = round(1e3 * float(np.median(c[1:, 4])), 1)
        row["motion_cpu_ms_median"] = round(1e3 * float(np.median(c[1:, 5])), 1)
        row["generate_cpu_ms_median"] = round(1e3 * float(np.median(c[:, 2])), 1)
        row["style_cpu_ms_median_256"] = round(1e3 * float(np.median(c[:, 3])), 1)
        big = [
            s.replace(
                points=s.points * (1080 / size[1]) + [(1920 - 1080) / 2, 0],
                thickness=s.thickness * (1080 / size[1]),
            )
            for s in out_strokes[times[-1]]
        ]
        tb, cb = [], []
        for _ in range(3):
            t1, c1 = time.perf_counter(), time.process_time()
            rasterise(big, (1920, 1080))
            tb.append(time.perf_counter() - t1)
            cb.append(time.process_time() - c1)
        row["raster_ms_median_1080p"] = round(1e3 * float(np.median(tb)), 1)
        row["raster_cpu_ms_median_1080p"] = round(1e3 * float(np.median(cb)), 1)
        results[case] = row
        print(name, case, json.dumps(row), flush=True)
        if figures:
            sheet.append(
                (case, key, out[t0 + 6] if t0 + 6 in out else out[times[-1]], gen.get(t0 + 6))
            )
    motion.close()
    if figures and sheet:
        from PIL import Image, ImageDraw

        w, h = size
        img = Image.new("L", (3 * w, len(sheet) * (h + 14)), 255)
        d = ImageDraw.Draw(img)
        for i, (case, key, styled, generated) in enumerate(sheet):
            y = i * (h + 14)
            d.text((4, y), f"{case}: keyframe t0 | generated t0+6 | restyled t0+6", fill=0)
            for j, a in enumerate((key, generated, styled)):
                if a is None:
                    continue
                tile = Image.fromarray((255 * (1 - np.clip(a, 0, 1))).astype(np.uint8))
                img.paste(tile, (j * w, y + 14))
        IMAGES.mkdir(parents=True, exist_ok=True)
        img.save(IMAGES / f"appearance_{name}.png")
    return results


def acceptance(rows: dict) -> list[str]:
    """One line per acceptance point of issue 24 for one shot: the numbers and met / NOT MET."""

    def verdict(ok):
        return "met" if ok else "NOT MET"

    lines = []
    at = ("t0+6", "t0+12")
    for w in (1, 2.5, 4, 6):
        r = rows.get(f"width {w:g}")
        if r:
            got = [r[k]["width"] for k in at if k in r]
            # against the keyframe's own measured width (the measure reads a drawn 2.5 px as 2.26)
            ok = all(abs(g / r["key_width"] - 1) <= 0.15 for g in got)
            lines.append(
                f"width {w:g}: keyframe {r['key_width']}, t0+6/t0+12 {got} (±15 %) {verdict(ok)}"
            )
    r = rows.get("taper")
    if r:
        got = [r[k].get("taper_5pct") for k in at if k in r]
        ok = all(g is not None and g <= 0.35 for g in got)
        lines.append(f"taper@5%: {got} (≤ 0.35) {verdict(ok)}")
    r = rows.get("dashes 8/5")
    if r:
        per = [r[k]["dash_period"] for k in at if k in r]
        duty = [r[k]["dash_duty"] for k in at if k in r]
        ok = all(abs(p / 13 - 1) <= 0.2 for p in per) and all(abs(d - 8 / 13) <= 0.1 for d in duty)
        lines.append(f"dashes: period {per} (13 ±20 %), duty {duty} (0.62 ±0.1) {verdict(ok)}")
    for style in ("jaggy", "brushy"):
        r = rows.get(style)
        if r:
            got = [r[k].get("nearer_own_style") for k in at if k in r]
            ok = all(isinstance(g, float) and g >= 0.8 for g in got)
            lines.append(f"wobble {style}: nearer own style {got} (≥ 0.8) {verdict(ok)}")
    fl = {c: r["flicker_ratio"] for c, r in rows.items()}
    lines.append(
        f"flicker styled/generated: {fl} (≤ 1.2) {verdict(all(v <= 1.2 for v in fl.values()))}"
    )
    cpu = np.median([r["style_cpu_ms_median_256"] for r in rows.values()])
    wall = np.median([r["style_ms_median_256"] for r in rows.values()])
    big = np.median([r["raster_cpu_ms_median_1080p"] for r in rows.values()])
    bigw = np.median([r["raster_ms_median_1080p"] for r in rows.values()])
    gen = np.median([r["generate_ms_median"] for r in rows.values()])
    mot = np.median([r["motion_ms_median"] for r in rows.values()])
    mot_cpu = np.median([r.get("motion_cpu_ms_median", np.nan) for r in rows.values()])
    # A shared machine's wall times are several times the CPU times: both verdicts are printed
    # (on a quiet machine one thread's wall time is about its CPU time).
    lines.append(
        f"cost per frame: vectorise + restyle + raster at 256² {cpu:.0f} ms CPU / {wall:.0f} ms "
        f"wall, + motion vectors {mot_cpu:.0f} ms CPU / {mot:.0f} ms wall (≤ 100 in all): CPU "
        f"{verdict(cpu + mot_cpu <= 100)}, wall {verdict(wall + mot <= 100)}; "
        f"raster 1920×1080 {big:.0f} ms CPU / {bigw:.0f} ms wall (≤ 300) {verdict(bigw <= 300)};"
        f" generation {gen:.0f} ms wall (peer)"
    )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shot", choices=["spot", "procedural", "both"], default="both")
    ap.add_argument("--t0", type=float, default=0.0)
    ap.add_argument("--embed-steps", type=int, default=20)
    ap.add_argument("--figures", action="store_true")
    ap.add_argument("--json", type=Path, default=None, help="write all numbers here")
    ap.add_argument(
        "--cases",
        type=lambda v: [c.strip() for c in v.split(",") if c.strip()],
        default=[],
        help="only these keyframes, comma-separated (e.g. 'jaggy,dashes 8/5'); default: all",
    )
    args = ap.parse_args()
    model = ls.load_model(threads=1)
    size = tuple(model.size)
    out = {}
    if args.shot in ("spot", "both"):
        out["spot"] = run_shot(
            "spot",
            ROOT / "examples" / "shots" / "spot_turntable.usdc",
            model,
            args.t0,
            size,
            args.figures,
            args.embed_steps,
            args.cases,
        )
    if args.shot in ("procedural", "both"):
        with tempfile.TemporaryDirectory() as tmp:
            try:  # the procedural shot of "The keyframe's style carries" (issue 22)
                from linestyle.testing.procedural import write_folded_blob

                path = write_folded_blob(Path(tmp) / "blob.usda", frames=24)
            except ImportError:
                path = procedural_shot(Path(tmp) / "torus.usda")
            out["procedural"] = run_shot(
                "procedural", path, model, args.t0, size, args.figures, args.embed_steps, args.cases
            )
    for name, rows in out.items():
        for line in acceptance(rows):
            print(f"ACCEPT {name}: {line}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
