"""The summary tables of docs/eval/selection/README.md, from the reports' results.json:

    python docs/eval/selection/summarise.py docs/eval/selection/results.json \
        docs/eval/selection/without/results.json docs/eval/lite/results.json \
        [docs/eval/selection/contours-off/results.json]

Columns: ours with line selection, ours without, the lite-vanilla baseline of docs/eval/lite (the same
held-out frames, test drawings and VGG: its "ours" rows equal the second report's bit for bit) and,
optionally, ours with line selection whose contours' band is never drawn (``contours="off"``)."""

import json
import sys

K = ("npr", "edited", "freehand")
TITLES = ("unseen NPR", "NPR w/ edits", "freehand-like")


def load(path):
    with open(path) as fh:
        return json.load(fh)


sel, plain, lite = (load(p) for p in sys.argv[1:4])
columns = [("ours + line selection", sel, "ours")]
if len(sys.argv) > 4:
    columns.append(("ours + line selection, contours off", load(sys.argv[4]), "ours"))
columns += [
    ("ours, no selection", plain, "ours"),
    ("lite-vanilla (docs/eval/lite)", lite, "baseline"),
]


def f(v, d=4):
    return "n/a" if v is None else f"{v:.{d}f}"


def mean(xs):
    xs = list(xs)
    return sum(xs) / len(xs)


def emb(r, role, k, m="pyramid"):
    e = r["embedding"][role][k]
    if m not in e[0]:
        return "—"
    return f"{mean(x[m]['l1'] for x in e):.4f} / {mean(x[m]['percep'] for x in e):.4f}"


def gen(r, role, which):
    g = r["generalisation"][role][which]
    return f"{g['l1']:.4f} / {g['percep']:.4f}"


T = list(sel["temporal"])
measures = []
for k, title in zip(K, TITLES):
    measures.append(
        (
            f"embedding of {title} drawings, L1 / P (pyramid L-BFGS; blank page "
            f"{emb(sel, 'ours', k, 'blank')}) [G alone from the same codes]",
            lambda r, role, k=k: (
                emb(r, role, k)
                + (
                    f" [{emb(r, role, k, 'pyramid_without_selection')}]"
                    if "pyramid_without_selection" in r["embedding"][role][k][0]
                    else ""
                )
            ),
            "—",
        )
    )
for stat, name in (("interp_normalised", "L_interp / d"), ("stroke_normalised", "L_stroke / s")):
    measures.append(
        (
            f"Table 1, {name} (NPR / edits / freehand)",
            lambda r, role, s=stat: " / ".join(f(r["interpolation"][role][k][s], 3) for k in K),
            "—",
        )
    )
for k in K:
    measures.append(
        (
            f"raw Table 1 ({k}): L_sparsity / L_interp / L_stroke / d(end points)",
            lambda r, role, k=k: " / ".join(
                f(r["interpolation"][role][k][s])
                for s in ("sparsity", "interp", "stroke", "endpoint_distance")
            ),
            "—",
        )
    )
measures += [
    (
        "across-frame interpolation flicker (NPR / edits / freehand)",
        lambda r, role: " / ".join(f(r["interpolation_frames"][role][k]["flicker"], 3) for k in K),
        "—",
    ),
    (
        "flicker at a constant style, per unit ink (" + " / ".join(T) + ")",
        lambda r, role: " / ".join(f(r["temporal"][t][role]["mean"], 3) for t in T),
        " / ".join(f(sel["temporal"][t]["npr"]["mean"], 3) for t in T),
    ),
    (
        "fidelity of those frames to the per-frame NPR drawings of the style, L1+P",
        lambda r, role: " / ".join(
            f(r["temporal"][t][role]["fidelity"]["l1+percep"], 3) for t in T
        ),
        "0",
    ),
    (
        "ink of those frames (mean)",
        lambda r, role: " / ".join(f(r["temporal"][t][role]["ink"]) for t in T),
        "—",
    ),
    (
        "generalisation: held-out frames vs other frames of the shot, L1 / P",
        lambda r, role: f"{gen(r, role, 'heldout')} vs {gen(r, role, 'training')}",
        "—",
    ),
    (
        "disentanglement, L1+P at frame a: z_a / z_b / z_c / other style z_y",
        lambda r, role: " / ".join(
            f(mean(x[k]["l1+percep"] for x in r["disentanglement"][role]))
            for k in ("same_frame", "from_b", "from_c", "other_style")
        ),
        "—",
    ),
]
print("| measure | " + " | ".join(c[0] for c in columns) + " | per-frame NPR |")
print("|---|" + "---|" * (len(columns) + 1))
for name, cell, npr in measures:
    print(f"| {name} | " + " | ".join(cell(r, role) for _, r, role in columns) + f" | {npr} |")
print()
print(
    "| test drawing | made from | bands fitted (w ≥ 0.5) | bands of that style at the frame | agree |"
)
print("|---|---|---|---|---|")
for k in K:
    for i, x in enumerate(sel["embedding"]["ours"][k]):
        s = x["selection"]
        print(
            f"| {k} {i + 1} | `{s['style']}` | {' '.join(s['selected']) or 'none'} | "
            f"{' '.join(s['style_bands']) or 'none'} | {s['bands_agreeing']} / "
            f"{s['bands_with_lines']} |"
        )
