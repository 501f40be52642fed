"""The summary tables of docs/eval/selection/README.md, from the reports' results.json:

    python docs/eval/selection/summarise.py docs/eval/selection/results.json \
        docs/eval/selection/without/results.json docs/eval/lite/results.json

(ours with line selection, ours without, and the lite-vanilla baseline of docs/eval/lite — the same
held-out frames, test drawings and VGG; its "ours" rows equal the second report's bit for bit)."""

import json
import sys

sel = json.load(open(sys.argv[1]))
plain = json.load(open(sys.argv[2]))
lite = json.load(open(sys.argv[3]))
K = ("npr", "edited", "freehand")


def f(v, d=4):
    return "n/a" if v is None else f"{v:.{d}f}"


def emb(r, role, k, m="pyramid"):
    e = r["embedding"][role][k]
    l1 = sum(x[m]["l1"] for x in e) / len(e)
    p = sum(x[m]["percep"] for x in e) / len(e)
    return f"{l1:.4f} / {p:.4f}"


def mean(xs):
    xs = list(xs)
    return sum(xs) / len(xs)


rows = []


def row(name, a, b, c, d="—"):
    rows.append(f"| {name} | {a} | {b} | {c} | {d} |")


for k, title in zip(K, ("unseen NPR", "NPR w/ edits", "freehand-like")):
    blank = emb(sel, "ours", k, "blank")
    row(
        f"embedding of {title} drawings, L1 / P (pyramid L-BFGS; blank page {blank})",
        emb(sel, "ours", k) + f" (G alone {emb(sel, 'ours', k, 'pyramid_without_selection')})",
        emb(plain, "ours", k),
        emb(lite, "baseline", k),
    )
row(
    "Table 1, L_interp / d (NPR / edits / freehand)",
    " / ".join(f(sel["interpolation"]["ours"][k]["interp_normalised"], 3) for k in K),
    " / ".join(f(plain["interpolation"]["ours"][k]["interp_normalised"], 3) for k in K),
    " / ".join(f(lite["interpolation"]["baseline"][k]["interp_normalised"], 3) for k in K),
)
row(
    "Table 1, L_stroke / s (NPR / edits / freehand)",
    " / ".join(f(sel["interpolation"]["ours"][k]["stroke_normalised"], 3) for k in K),
    " / ".join(f(plain["interpolation"]["ours"][k]["stroke_normalised"], 3) for k in K),
    " / ".join(f(lite["interpolation"]["baseline"][k]["stroke_normalised"], 3) for k in K),
)
for k in K:
    a, b, c = (
        r["interpolation"][role][k]
        for r, role in ((sel, "ours"), (plain, "ours"), (lite, "baseline"))
    )
    row(
        f"raw Table 1 ({k}): L_sparsity / L_interp / L_stroke / d",
        *[
            " / ".join(f(x[s]) for s in ("sparsity", "interp", "stroke", "endpoint_distance"))
            for x in (a, b, c)
        ],
    )
row(
    "across-frame interpolation flicker (NPR / edits / freehand)",
    *[
        " / ".join(f(r["interpolation_frames"][role][k]["flicker"], 3) for k in K)
        for r, role in ((sel, "ours"), (plain, "ours"), (lite, "baseline"))
    ],
)
T = list(sel["temporal"])
row(
    "flicker at a constant style per unit ink (" + " / ".join(T) + ")",
    *[
        " / ".join(f(r["temporal"][t][role]["mean"], 3) for t in T)
        for r, role in ((sel, "ours"), (plain, "ours"), (lite, "baseline"))
    ],
    " / ".join(f(sel["temporal"][t]["npr"]["mean"], 3) for t in T),
)
row(
    "fidelity of those frames to the per-frame NPR drawings of the style, L1+P",
    *[
        " / ".join(f(r["temporal"][t][role]["fidelity"]["l1+percep"], 3) for t in T)
        for r, role in ((sel, "ours"), (plain, "ours"), (lite, "baseline"))
    ],
    "0",
)
row(
    "ink of those frames (mean)",
    *[
        " / ".join(f(r["temporal"][t][role]["ink"]) for t in T)
        for r, role in ((sel, "ours"), (plain, "ours"), (lite, "baseline"))
    ],
    "—",
)


def gen(r, role, which):
    g = r["generalisation"][role][which]
    return f"{g['l1']:.4f} / {g['percep']:.4f}"


row(
    "generalisation: held-out vs training frames, L1 / P",
    *[
        f"{gen(r, role, 'heldout')} vs {gen(r, role, 'training')}"
        for r, role in ((sel, "ours"), (plain, "ours"), (lite, "baseline"))
    ],
)


def d(r, role, k):
    return mean(x[k]["l1+percep"] for x in r["disentanglement"][role])


row(
    "disentanglement, L1+P at frame a: z_a / z_b / z_c / other style z_y",
    *[
        " / ".join(f(d(r, role, k)) for k in ("same_frame", "from_b", "from_c", "other_style"))
        for r, role in ((sel, "ours"), (plain, "ours"), (lite, "baseline"))
    ],
)
print(
    "| measure | ours + line selection | ours, no selection | lite-vanilla baseline (docs/eval/lite) | per-frame NPR |"
)
print("|---|---|---|---|---|")
print("\n".join(rows))
print()
print(
    "| test drawing | made from | bands fitted (w ≥ 0.5) | bands of that style at the frame | agree |"
)
print("|---|---|---|---|---|")
for k in K:
    for i, x in enumerate(sel["embedding"]["ours"][k]):
        s = x["selection"]
        print(
            f"| {k} {i + 1} | `{s['style']}` | {' '.join(s['selected']) or 'none'} | {' '.join(s['style_bands']) or 'none'} | {s['bands_agreeing']} / {s['bands_with_lines']} |"
        )
