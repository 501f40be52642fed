"""Held-out drawings for evaluation: frames of a shot drawn on demand, and the three kinds of test
drawing of the supplementary (§3.2 there: *NPR*, *NPR w/ edits*, *Freehand*).

* **NPR** — NPR drawings with parameters outside the 64 training labels: contours plus a random subset
  of the three families (at least one family left out, so never a training label), each at a random
  level; written as a *spec* like ``"sc2-ar1"`` (``"sc2-rv0-ar1"`` would be a training label).
* **NPR w/ edits** — users erase strokes and add new ones: a random fraction of the strokes
  (8-connected ink components) removed, strokes of a richer NPR drawing of the same frame that the
  drawing lacks added, and one random arc over the figure.
* **Freehand-like** — no human drawings exist here, so an NPR drawing is perturbed the way a hand
  differs from a renderer: every stroke shifted by its own random offset, a smooth random
  displacement field over the whole image, and a few strokes dropped. Amplitudes are in pixels at
  256² and scale with the resolution.

Frames come from the shot's stage (the path stored in the dataset manifest), with the dataset's own
map normalisation and NPR thresholds, so a held-out frame is drawn exactly like a training frame.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from linestyle.dataset import NPR_LABELS, compose, read_manifest
from linestyle.errors import DatasetError

log = logging.getLogger(__name__)

__all__ = [
    "KINDS",
    "EvalFrame",
    "EvalShot",
    "compose_spec",
    "random_unseen_spec",
    "edit_strokes",
    "freehand_jitter",
    "training_times",
    "choose_frames",
]

KINDS = ("npr", "edited", "freehand")
KIND_TITLES = {
    "npr": "NPR (unseen parameters)",
    "edited": "NPR w/ edits",
    "freehand": "Freehand-like",
}
_SPEC = re.compile(r"^(sc[0-3])?-?(rv[0-3])?-?(ar[0-3])?$")


@dataclass
class EvalFrame:
    """One frame of a shot: maps (6,H,W), mask (H,W), the 13 NPR layers, its visibility buffer and
    its stage :class:`~linestyle.stage.Frame`."""

    time: float
    maps: np.ndarray
    mask: np.ndarray
    layers: dict
    visibility: object
    frame: object

    def drawing(self, spec: str) -> np.ndarray:
        """A training label (``sc1-rv2-ar0``) or an unseen spec (``sc1-ar0``), quantised to 8 bits."""
        return compose_spec(self.layers, spec)


def compose_spec(layers, spec: str) -> np.ndarray:
    """Contours ∪ the named family layers of ``spec`` (max), as float32 ink quantised like the data."""
    if spec in NPR_LABELS:
        ink = compose(layers, spec)
    else:
        m = _SPEC.match(spec)
        if not m:
            raise DatasetError(f"{spec!r} is not an NPR style spec like 'sc1-ar2' or 'sc0-rv1-ar3'")
        ink = np.asarray(layers["contours"], np.float32)
        for name in m.groups():
            if name:
                ink = np.maximum(ink, np.asarray(layers[name], np.float32))
    ink = np.clip(np.asarray(ink, np.float32), 0.0, 1.0)
    return np.round(ink * 255.0).astype(np.float32) / 255.0


def random_unseen_spec(rng: np.random.Generator) -> str:
    """Contours + 1 or 2 of (sc, rv, ar) at random levels: never one of the 64 training labels."""
    families = ["sc", "rv", "ar"]
    keep = sorted(rng.choice(3, size=int(rng.integers(1, 3)), replace=False))
    return "-".join(f"{families[i]}{int(rng.integers(0, 4))}" for i in keep)


def _components(ink: np.ndarray, threshold: float = 0.1):
    from scipy import ndimage

    labels, n = ndimage.label(ink > threshold, structure=np.ones((3, 3), bool))
    return labels, n


def _arc(shape, mask: np.ndarray, rng: np.random.Generator, width: float) -> np.ndarray:
    """One anti-aliased random circular arc centred inside ``mask`` (drawn at 4x, area-reduced)."""
    from PIL import Image, ImageDraw

    h, w = shape
    ys, xs = np.nonzero(mask) if mask.any() else (np.array([h // 2]), np.array([w // 2]))
    k = int(rng.integers(len(ys)))
    cy, cx = float(ys[k]), float(xs[k])
    r = float(rng.uniform(0.06, 0.15)) * min(h, w)
    start = float(rng.uniform(0, 360))
    s = 4
    img = Image.new("L", (w * s, h * s), 0)
    ImageDraw.Draw(img).arc(
        [(cx - r) * s, (cy - r) * s, (cx + r) * s, (cy + r) * s],
        start,
        start + float(rng.uniform(60, 140)),
        fill=255,
        width=max(1, int(round(width * s))),
    )
    return np.asarray(img.resize((w, h), Image.BOX), np.float32) / 255.0


def edit_strokes(
    drawing: np.ndarray,
    donor: np.ndarray,
    rng: np.random.Generator,
    remove: float = 0.3,
    add: float = 0.3,
    mask: np.ndarray | None = None,
    arcs: int = 1,
    protect: np.ndarray | None = None,
) -> np.ndarray:
    """ "NPR w/ edits": erase a fraction ``remove`` of the strokes, add a fraction ``add`` of the
    ``donor``'s strokes that the drawing lacks, and ``arcs`` random arcs over ``mask``.

    ``protect`` (e.g. the contour layer) is never erased: contours are one connected web, and
    erasing it whole is not an edit but a different drawing."""
    d = np.asarray(drawing, np.float32)
    keep = np.zeros_like(d) if protect is None else np.asarray(protect, np.float32)
    labels, n = _components(np.where(keep > 0.1, 0.0, d))
    out = d.copy()
    if n:
        drop = np.flatnonzero(rng.random(n) < remove) + 1
        out[np.isin(labels, drop)] = 0.0
    new = np.where(d > 0.1, 0.0, np.asarray(donor, np.float32))
    dl, dn = _components(new)
    if dn:
        take = np.flatnonzero(rng.random(dn) < add) + 1
        out = np.maximum(out, np.where(np.isin(dl, take), new, 0.0))
    width = max(1.0, d.shape[0] / 256.0 * 1.5)
    for _ in range(arcs):
        out = np.maximum(out, _arc(d.shape, mask if mask is not None else d > 0.1, rng, width))
    return np.round(np.clip(out, 0, 1) * 255.0).astype(np.float32) / 255.0


def freehand_jitter(
    drawing: np.ndarray,
    rng: np.random.Generator,
    stroke_shift: float = 1.5,  # px at 256², per stroke
    wobble: float = 1.5,  # px at 256², smooth field amplitude
    drop: float = 0.1,  # fraction of strokes left out
) -> np.ndarray:
    """ "Freehand-like": per-stroke random offsets + a smooth displacement field + dropped strokes,
    applied by forward bilinear splatting of every ink pixel (vectorised)."""
    from scipy import ndimage

    d = np.asarray(drawing, np.float32)
    h, w = d.shape
    scale = h / 256.0
    labels, n = _components(d, threshold=0.02)
    shift = rng.normal(0.0, stroke_shift * scale, size=(n + 1, 2))
    keep = np.concatenate([[False], rng.random(n) >= drop])
    sigma = max(h, w) / 12.0
    field = [ndimage.gaussian_filter(rng.normal(size=(h, w)), sigma, mode="wrap") for _ in range(2)]
    field = [f / (np.abs(f).max() + 1e-12) * wobble * scale for f in field]
    ys, xs = np.nonzero((d > 0) & keep[labels])
    v = d[ys, xs]
    lab = labels[ys, xs]
    ny = ys + shift[lab, 1] + field[1][ys, xs]
    nx = xs + shift[lab, 0] + field[0][ys, xs]
    out = np.zeros((h + 1) * (w + 1), np.float64)
    y0, x0 = np.floor(ny).astype(int), np.floor(nx).astype(int)
    fy, fx = ny - y0, nx - x0
    for dy, dx, wt in (
        (0, 0, (1 - fy) * (1 - fx)),
        (0, 1, (1 - fy) * fx),
        (1, 0, fy * (1 - fx)),
        (1, 1, fy * fx),
    ):
        yy, xx = y0 + dy, x0 + dx
        ok = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
        np.add.at(out, yy[ok] * (w + 1) + xx[ok], v[ok] * wt[ok])
    out = out.reshape(h + 1, w + 1)[:h, :w]
    return np.round(np.clip(out, 0, 1) * 255.0).astype(np.float32) / 255.0


class EvalShot:
    """Frames of one shot of a dataset, drawn from its stage on demand (cached).

    Parameters
    ----------
    data : an opened :class:`linestyle.dataset.Dataset`.
    shot : one of ``data.shots``.
    stage : the shot's USD file (default: the path stored in the manifest).
    renderer : visibility backend.
    """

    def __init__(self, data, shot: str, stage: str | None = None, renderer: str = "auto"):
        import linestyle as ls

        from linestyle_training.data.make import NPRSource

        if shot not in data.shots:
            raise DatasetError(
                f"{data.folders[0]}: no shot {shot!r}; the shots are {', '.join(data.shots)}"
            )
        info = data.manifest["shots"][shot]
        config = data.manifest["config"]
        path = Path(stage or info.get("stage", ""))
        if not path.is_file():
            raise DatasetError(
                f"{data.folders[0]}: the stage of shot {shot!r} ({path}) is not here; pass "
                "--stage PATH"
            )
        self.data = data
        self.shot = shot
        self.size = tuple(data.size)
        self.seq = ls.open_stage(
            path,
            camera=config.get("camera"),
            prim=config.get("prim"),
            subdivide=int(config.get("subdivide") or 0),
        )
        self.source = NPRSource(  # the dataset's own normalisation and NPR levels
            self.seq,
            self.size,
            renderer,
            info={k: info.get(k) for k in ("normalisation", "npr_thresholds")},
        )
        self.renderer = renderer
        self._frames: dict[float, EvalFrame] = {}

    @property
    def time_codes(self) -> list[float]:
        return list(self.seq.time_codes)

    def frame(self, t: float) -> EvalFrame:
        from linestyle import npr

        t = float(t)
        if t not in self._frames:
            maps = self.source.maker.maps(t)
            layers = npr.layers(
                self.seq, t, self.size, renderer=self.renderer, buffer=maps.visibility
            )
            self._frames[t] = EvalFrame(
                t, maps.data, maps.mask, dict(layers), maps.visibility, self.seq.frame(t)
            )
        return self._frames[t]

    def motion(self, t_previous: float, t: float) -> np.ndarray:
        """(H, W, 2) pixel motion from frame ``t`` back to ``t_previous`` (NaN off the mesh)."""
        from linestyle.raster import motion_vectors

        cur = self.frame(t)
        prev = self.frame(t_previous)
        return motion_vectors(cur.visibility, cur.frame, prev.frame, self.size)

    def close(self) -> None:
        self.source.close()


def training_times(provenance: dict, data, shot: str) -> list[float]:
    """Time codes of ``shot`` the run was trained on: from the datasets named in its provenance
    when they are readable; else none when the provenance names the run's shots and ``shot`` is
    not one of them; else every frame of ``data`` (the evaluation dataset).

    A checkpoint rebuilt from a bundle (``linestyle-train`` ``checkpoint-from-bundle``) keeps the
    training run's provenance under ``bundle_provenance``; that is read then."""
    provenance = provenance if isinstance(provenance, dict) else {}
    inner = provenance.get("bundle_provenance")
    if "data" not in provenance and "shots" not in provenance and isinstance(inner, dict):
        provenance = inner
    folders = provenance.get("data")
    times: set[float] = set()
    found = False
    if isinstance(folders, (list, tuple)):
        for folder in folders:
            try:
                manifest = read_manifest(folder)
            except Exception:  # noqa: BLE001 - another machine's path: fall back below
                continue
            found = True
            times.update(float(e["time"]) for e in manifest.get("frames", []) if e["shot"] == shot)
    if not found:
        shots = provenance.get("shots")
        if isinstance(shots, dict) and shots and shot not in shots:
            return []  # the run's own record of its shots: this one was held out
        times = {t for s, t in data.frames if s == shot}
    return sorted(times)


def choose_frames(
    time_codes: list[float], trained: list[float], count: int, frames: list[float] | None = None
) -> tuple[list[float], bool]:
    """Consecutive held-out time codes: ``frames`` if given, else the first run of ``count`` codes
    the run never saw, else (every frame seen) the last ``count`` codes. Returns (times, unseen)."""
    seen = set(trained)
    if frames:
        chosen = list(frames)[:count] if count else list(frames)
        return chosen, not any(t in seen for t in chosen)
    runs: list[list[float]] = [[]]
    for t in time_codes:  # runs of consecutive unseen time codes
        if t in seen:
            runs.append([])
        else:
            runs[-1].append(t)
    longest = max(runs, key=len)
    if len(longest) >= 2:
        return longest[:count], True
    return list(time_codes[-count:]), False
