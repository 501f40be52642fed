"""Keyframe embedding on the CPU: time to convergence and final loss of

* L-BFGS-B driven by the bundle's exported ONNX gradient (what the runtime does),
* the same L-BFGS-B driven by torch autograd on the same weights (the peer),
* gradient-free CMA-ES in the bundle's PCA subspace,

on an NPR drawing of a frame with 20 % of its strokes removed. "Converged" = within 1 % of the loss
reached after 300 iterations of the ORT L-BFGS (issue 11); each method runs 300 iterations (CMA-ES:
60 generations) once, and the ORT L-BFGS also runs ``--repeats`` times under the interactive
``--budget`` (10 s), whose median loss is compared with the 300-iteration one.

    .venv/bin/python bench/bench_embed.py [--bundle B] [--checkpoint C] [--shot S] [--frame T]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: candidate optimisers run beside the shipped path (scipy L-BFGS-B): (label, extrapolate)
CANDIDATES = (("own L-BFGS, Armijo", False), ("own L-BFGS, Armijo + doubling", True))


def edited_npr(seq, t, size, label="sc1-rv1-ar1", remove=0.2, seed=0):
    """The NPR drawing of ``label`` at ``t`` with ``remove`` of its polylines erased."""
    import linestyle as ls
    from linestyle.testing.edits import edit_lines, label_lines

    lines = edit_lines(label_lines(ls.npr.extract(seq, t, size), label), remove, seed=seed)
    return ls.npr.draw(lines, size)


def time_to_converge(report, reference: float) -> float:
    """Seconds until the best loss is within 1 % of ``reference`` (NaN if never)."""
    for loss, t in zip(report.losses, report.times, strict=False):
        if loss <= reference * 1.01:
            return t
    return float("nan")


def evaluations_to_converge(report, reference: float) -> int:
    """Loss + gradient evaluations until within 1 % of ``reference`` (-1 if never): counted when
    the report has per-iteration counts, else estimated from the seconds per evaluation."""
    if report.evaluations_at:
        for loss, n in zip(report.losses, report.evaluations_at, strict=False):
            if loss <= reference * 1.01:
                return int(n)
        return -1
    t = time_to_converge(report, reference)
    if not np.isfinite(t):
        return -1
    return int(round(t / (report.seconds / max(report.evaluations, 1))))


def cpu_seconds() -> float:
    """User + system CPU time of this process (the machine may be shared: wall time is not the
    cost of an evaluation there, CPU time is closer)."""
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def measured(run):
    """``run()``'s report and the CPU milliseconds per evaluation it spent."""
    c0 = cpu_seconds()
    report = run()
    return report, 1000 * (cpu_seconds() - c0) / max(report.evaluations, 1)


def loss_at(report, iteration: int) -> float:
    """Best loss after ``iteration`` iterations (entry 0 is z0)."""
    return report.losses[min(iteration, len(report.losses) - 1)]


def loss_at_evaluations(report, n: int) -> float:
    """Best loss after at most ``n`` evaluations (a quiet machine's 10 s is about 95)."""
    best = report.losses[0]
    for loss, k in zip(report.losses, report.evaluations_at, strict=False):
        if k > n:
            break
        best = loss
    return best


def time_at(report, iteration: int) -> float:
    return report.times[min(iteration, len(report.times) - 1)]


def torch_lbfgs(checkpoint, maps, target, z0, steps):
    """scipy L-BFGS-B with torch autograd gradients of the same blur-pyramid loss."""
    import torch
    from linestyle.embed import EmbedReport
    from linestyle_export import graphs
    from linestyle_export.checkpoint import load_checkpoint
    from scipy.optimize import minimize

    config, nets = load_checkpoint(checkpoint)
    nets.generator.set_noise_mode("off")
    loss_mod = graphs.embed_loss_module(nets, config).eval()
    m = torch.from_numpy(maps.data[None])
    tgt = torch.from_numpy(target[None, None])
    with torch.no_grad():
        g = nets.geometry(m)
    start = time.perf_counter()
    curve, stamps = [], []

    def fun(z):
        zt = torch.from_numpy(z.astype(np.float32)[None]).requires_grad_(True)
        loss = loss_mod(g, zt, tgt, m) if config.generator_needs_maps else loss_mod(g, zt, tgt)
        (grad,) = torch.autograd.grad(loss, zt)
        return float(loss), grad.numpy().reshape(-1).astype(np.float64)

    def cb(intermediate_result=None):
        curve.append(float(intermediate_result.fun))
        stamps.append(time.perf_counter() - start)

    l0, _ = fun(z0.astype(np.float64))
    curve.append(l0)
    stamps.append(time.perf_counter() - start)
    res = minimize(
        fun,
        z0.astype(np.float64),
        jac=True,
        method="L-BFGS-B",
        callback=cb,
        options={"maxiter": steps, "ftol": 0.0, "gtol": 0.0, "maxcor": 20},
    )
    return EmbedReport(
        "torch",
        l0,
        float(res.fun),
        curve,
        stamps,
        [],
        int(res.nfev),
        time.perf_counter() - start,
        int(res.nit),
        "",
    )


def armijo_lbfgs(model, g, z0, target, maps, steps, extrapolate=False, tolerance=0.0):
    """A candidate to replace scipy's L-BFGS-B (measured, not shipped: docs/embedding.md): two-loop
    L-BFGS (20 pairs) with a backtracking Armijo search; with ``extrapolate``, an accepted unit
    step is doubled while the loss alone (no gradient) keeps falling, and the gradient is taken at
    the point kept. ``evaluations`` counts loss + gradient calls; the loss-only calls show in the
    CPU time per evaluation."""
    from linestyle.embed import EmbedReport

    start = time.perf_counter()
    time_budget = None
    x = z0.astype(np.float64).copy()
    evals = 0
    best = {"loss": math.inf, "z": z0.copy()}

    def note(z, loss):
        if loss < best["loss"]:
            best["loss"], best["z"] = loss, z.astype(np.float32).copy()

    def fun(z):
        nonlocal evals
        evals += 1
        loss, grad = model.embed_loss_and_grad(g, z.astype(np.float32), target, maps)
        note(z, float(loss))
        return float(loss), np.asarray(grad, dtype=np.float64).reshape(-1)

    def value(z):
        loss = float(model.embed_loss(g, z.astype(np.float32), target, maps))
        note(z, loss)
        return loss

    fx, gx = fun(x)
    loss0 = fx
    curve, stamps, counts = [fx], [time.perf_counter() - start], [evals]
    pairs: list[tuple[np.ndarray, np.ndarray, float]] = []
    stopped, it = "steps", 0
    first = 0.05 * float(np.linalg.norm(x)) / max(float(np.linalg.norm(gx)), 1e-30)
    while it < int(steps):
        it += 1
        q = gx.copy()
        alphas = []
        for s_, y_, rho in reversed(pairs):
            a = rho * (s_ @ q)
            alphas.append(a)
            q -= a * y_
        if pairs:
            s_, y_, _ = pairs[-1]
            q *= (s_ @ y_) / (y_ @ y_)
        else:
            q *= first
        for (s_, y_, rho), a in zip(pairs, reversed(alphas), strict=True):
            q += (a - rho * (y_ @ q)) * s_
        d = -q
        slope = float(gx @ d)
        if slope >= 0:  # not a descent direction: forget the curvature pairs
            pairs, d = [], -first * gx
            slope = float(gx @ d)
        t = 1.0
        while True:
            xn = x + t * d
            fn, gn = fun(xn)
            if fn <= fx + 1e-4 * t * slope or t < 1e-6:
                break
            t *= 0.5
        if extrapolate and t == 1.0:
            tb, fb = 1.0, fn
            while tb < 16.0:
                fe = value(x + 2.0 * tb * d)
                if fe >= fb:
                    break
                tb, fb = 2.0 * tb, fe
            if tb > 1.0:
                xn = x + tb * d
                fn, gn = fun(xn)
        s_, y_ = xn - x, gn - gx
        sy = float(s_ @ y_)
        if sy > 1e-12 * float(np.linalg.norm(s_) * np.linalg.norm(y_)):
            pairs.append((s_, y_, 1.0 / sy))
            del pairs[:-20]
        change = (fx - fn) / max(abs(fx), 1e-30)
        if fn < fx:
            x, fx, gx = xn, fn, gn
        curve.append(best["loss"])
        stamps.append(time.perf_counter() - start)
        counts.append(evals)
        if time_budget is not None and time.perf_counter() - start > time_budget:
            stopped = "time budget"
            break
        if 0 <= change < tolerance:
            stopped = "converged"
            break
    report = EmbedReport(
        "armijo-extrapolate" if extrapolate else "armijo",
        loss0,
        best["loss"],
        curve,
        stamps,
        counts,
        evals,
        time.perf_counter() - start,
        it,
        stopped,
    )
    return report


def before_after_figure(path, seq, model, t, target, z0, z_star) -> None:
    """Rows: frame t-5, t, t+5. Columns: NPR of the label (the target at t: edited), G(g; z0),
    G(g; z*). Black on white, 2× enlarged."""
    import linestyle as ls
    from linestyle.dataset import compose
    from linestyle.imaging import to_uint8, write_png

    rows = []
    for tb in (t - 5, t, t + 5):
        tb = min(max(tb, seq.time_codes[0]), seq.time_codes[-1])
        m = ls.geometry_maps(seq, tb, size=model.size)
        g = model.encode_geometry(m)
        ref = target if tb == t else compose(ls.npr.layers(seq, tb, model.size), "sc1-rv1-ar1")
        from linestyle.selection import bands_for

        kw = bands_for(model, seq, tb)
        z0_full = model.full_code(z0, model.selection_weights(z_star))
        tiles = [
            ref,
            model.generate(g, z0_full, m.data, **kw),
            model.generate(g, z_star, m.data, **kw),
        ]
        pad = np.ones((model.size[1], 4), np.float32)
        row = np.concatenate([x for tile in tiles for x in (1 - tile, pad)][:-1], axis=1)
        rows.append(row)
        rows.append(np.ones((4, row.shape[1]), np.float32))
    image = np.concatenate(rows[:-1], axis=0)
    write_png(path, to_uint8(np.kron(image, np.ones((2, 2), np.float32))))
    print(
        f"figure {path}: rows frames {t - 5:g}, {t:g} (edited target), {t + 5:g}; columns NPR, "
        "StyleNet z0, optimised z*"
    )


def main(argv=None) -> None:
    import linestyle as ls

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bundle", type=Path, default=None)
    p.add_argument("--checkpoint", type=Path, default=None)
    p.add_argument("--shot", type=Path, default=ROOT / "examples/shots/spot_turntable.usdc")
    p.add_argument("--frame", type=float, default=40)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--budget", type=float, default=10.0, help="Interactive budget (s) [10].")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument(
        "--quiet-ms-per-eval",
        type=float,
        default=107.0,
        help="Quiet-machine cost of one loss + gradient evaluation of the old path (ms) [107, "
        "measured on 2 idle cores]: converts evaluation counts to quiet-machine seconds.",
    )
    p.add_argument(
        "--candidate-steps",
        type=int,
        default=100,
        help="Iterations of each candidate optimiser [100, about 10 quiet seconds].",
    )
    p.add_argument(
        "--quick", action="store_true", help="Only the old / new side-by-side (no torch, CMA-ES)."
    )
    p.add_argument(
        "--figure",
        type=Path,
        default=None,
        help="Also write a before/after figure (target, z0, z*, and both at frames ±5).",
    )
    args = p.parse_args(argv)
    bundle = args.bundle
    if bundle is None:
        default = ROOT / "sdk/linestyle/models/default"
        bundle = (
            default if (default / "manifest.json").is_file() else ROOT / "tests/data/tiny_model"
        )
    model = ls.load_model(bundle, threads=args.threads)
    named = model.manifest.get("provenance", {}).get("checkpoint", "")
    if isinstance(named, dict):  # the checkpoint's own provenance, which names the file
        named = named.get("checkpoint", "")
    ckpt = args.checkpoint or Path(named or "")
    seq = ls.open_stage(args.shot)
    maps = ls.geometry_maps(seq, args.frame, size=model.size)
    target = edited_npr(seq, args.frame, model.size)
    from linestyle.embed import prepare_drawing, training_stroke_width

    prepared = prepare_drawing(target, training_stroke_width(model.size))
    kw = {}
    if model.selection is not None:
        # a bundle with line selection embeds z against what the selected NPR bands leave
        # (linestyle.selection); the peers below optimise that same residual target
        from linestyle.selection import frame_bands

        kw = {"bands": frame_bands(seq, args.frame, model.size)}
        weights = model.selection.fit(prepared, kw["bands"])
        prepared = model.selection.residual(prepared, weights, kw["bands"])
        print(
            f"line selection: bands {np.flatnonzero(weights >= 0.5).tolist()} selected; z is "
            f"embedded against the residual ({100 * prepared.sum() / max(target.sum(), 1e-6):.0f} % "
            "of the ink)"
        )
    z0 = model.encode_style(prepared, maps.data, **kw)[: model.net_z_dim]
    # sessions created before anything is timed (their set-up is no part of an evaluation)
    g = model.encode_geometry(maps.data)
    model.embed_loss_and_grad(g, z0.reshape(-1), prepared, maps.data)
    model.embed_loss(g, z0.reshape(-1), prepared, maps.data)
    c0 = cpu_seconds()
    ref_z, ref = model.embed(target, maps, steps=300, tolerance=0.0, **kw)
    ref_cpu_ms = 1000 * (cpu_seconds() - c0) / max(ref.evaluations, 1)
    reference = ref.final_loss
    if args.figure is not None:
        before_after_figure(args.figure, seq, model, args.frame, target, z0, ref_z)
    budget = args.budget
    quiet = args.quiet_ms_per_eval
    # old and new optimiser side by side, each timed in CPU ms per evaluation in this same run (the
    # old path is the ratio peer: a shared machine inflates both alike)
    side = [("shipped: scipy L-BFGS-B", "scipy", ref, ref_cpu_ms)]
    for label, extrapolate in CANDIDATES:
        r, cpu_ms = measured(
            lambda e=extrapolate: armijo_lbfgs(
                model, g, z0.reshape(-1), prepared, maps.data, args.candidate_steps, e
            )
        )
        side.append((label, r.method, r, cpu_ms))
    base_cpu = side[0][3]
    print(
        f"bundle {bundle} ({model.size[0]}x{model.size[1]}, z {model.z_dim}); shot "
        f"{args.shot.name} frame {args.frame:g} (20 % of the strokes erased); z0 loss "
        f"{ref.z0_loss:.5f}; 300-iteration loss of the old path {reference:.5f} "
        f"({ref.evaluations} evaluations)"
    )
    print(
        f"{'path':<36}{'evals to 1 %':>13}{'CPU ms/eval':>12}{'wall s to 1 %':>14}"
        f"{f'quiet s ({quiet:g} ms)':>18}{'loss @95 ev':>12}{'loss 300 it':>12}"
    )
    summary = []
    for label, opt, r, cpu_ms in side:
        n = evaluations_to_converge(r, reference)
        wall = time_to_converge(r, reference)
        # the quiet-machine seconds: evaluations x the quiet per-evaluation cost, scaled by this
        # path's per-evaluation CPU relative to the old path's measured here
        q = n * quiet / 1000 * (cpu_ms / base_cpu) if n >= 0 else float("nan")
        at95 = loss_at_evaluations(r, 95)
        print(
            f"{label:<36}{n:>13d}{cpu_ms:>12.0f}{wall:>14.1f}{q:>18.1f}{at95:>12.5f}"
            f"{r.final_loss:>12.5f}"
        )
        summary.append(
            {
                "path": label,
                "optimizer": opt,
                "evaluations_to_converge": n,
                "cpu_ms_per_eval": cpu_ms,
                "wall_to_converge": wall,
                "quiet_seconds_to_converge": q,
                "loss_at_95_evaluations": at95,
                "final_loss": r.final_loss,
                "evaluations": r.evaluations,
            }
        )
    if args.quick:
        print(json.dumps({"reference": reference, "paths": summary}, default=float))
        return
    rows = []
    for name, run in [
        ("ORT gradient L-BFGS", lambda: ref),
        (
            "torch autograd L-BFGS",
            (lambda: torch_lbfgs(ckpt, maps, prepared, z0, 300)) if ckpt.is_file() else None,
        ),
        (
            "gradient-free CMA-ES",
            lambda: model.embed(target, maps, method="gradient-free", steps=60, **kw)[1],
        ),
    ]:
        if run is None:
            rows.append((name, *[float("nan")] * 5, "no checkpoint"))
            continue
        r = run()
        conv = time_to_converge(r, reference)
        per_eval = 1000 * r.seconds / max(r.evaluations, 1)
        rows.append(
            (
                name,
                conv,
                loss_at(r, 50),
                time_at(r, 50),
                r.final_loss,
                per_eval,
                f"{r.evaluations} evals in {r.seconds:.1f} s",
            )
        )
    # the interactive case: what a fixed budget reaches (median over repeats)
    at_budget = [
        model.embed(target, maps, steps=300, tolerance=0.0, time_budget=budget, **kw)[1]
        for _ in range(args.repeats)
    ]
    budget_loss = statistics.median(r.final_loss for r in at_budget)
    budget_evals = statistics.median(r.evaluations for r in at_budget)
    evals_needed = evaluations_to_converge(ref, reference)
    print(
        f"bundle {bundle} ({model.size[0]}x{model.size[1]}, z {model.z_dim}); shot "
        f"{args.shot.name} frame {args.frame:g} (20 % of the strokes erased); z0 loss "
        f"{ref.z0_loss:.5f}; 300-iteration loss {reference:.5f} ({ref.evaluations} evaluations)"
    )
    print(
        f"{'method':<24}{'converged s':>12}{'loss @50 it':>13}{'s @50 it':>10}{'final loss':>12}"
        f"{'ms/eval':>9}  note"
    )
    for name, conv, l50, t50, final, per_eval, note in rows:
        print(
            f"{name:<24}{conv:>12.2f}{l50:>13.5f}{t50:>10.2f}{final:>12.5f}{per_eval:>9.1f}  {note}"
        )
    ort, tch = rows[0][1], rows[1][1]
    if np.isfinite(ort) and np.isfinite(tch):
        print(f"ratio torch / ORT time to convergence: {tch / ort:.2f}")
    gap = budget_loss / reference - 1.0
    met = np.isfinite(ort) and ort <= budget
    print(
        f"\ntarget: converged (within 1 % of the 300-iteration loss) in <= {budget:g} s: "
        f"{ort:.1f} s ({evals_needed} evaluations) -> {'met' if met else 'NOT met'}; "
        f"a {budget:g}-s budget reaches {budget_loss:.5f} ({100 * gap:+.1f} % of the 300-iteration "
        f"loss, {budget_evals:g} evaluations, median of {args.repeats}); the paper's 50 "
        f"iterations take {rows[0][3]:.1f} s"
    )
    print(
        json.dumps(
            {
                "reference": reference,
                "evaluations_to_converge": evals_needed,
                "budget": budget,
                "budget_loss": budget_loss,
                "rows": rows,
                "curve": list(zip(ref.times, ref.losses, strict=False)),
            },
            default=float,
        )
    )


if __name__ == "__main__":
    main()
