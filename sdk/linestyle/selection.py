"""Line selection: the part of a style code that says which line families a drawing has.

Issue 22 measured that the generator alone does not carry *line selection* from a keyframe to other
frames: whatever code the embedding finds, G draws nearly the same lines (style accuracy at chance on
unseen shots, 0.20–0.24). The project's NPR already finds, on every frame's 3D geometry, where each
family's lines are — contours, suggestive contours (``sc``), ridges and valleys (``rv``) and apparent
ridges (``ar``), each at four levels (0 = most lines … 3 = fewest; :func:`linestyle.npr.layers`). So a
style code of a bundle with line selection is

    code = [ z (the generator's code, z_dim values) | w (13 selection weights in [0, 1]) ]

``w`` has one weight per *band*: the contours, and for each family and level the lines of that level
that the next level drops (``sc0`` = suggestive contours of level 0 not of level 1, …, ``sc3`` = those of
level 3), so that "suggestive contours from level L" is ``w = 1`` on the bands L…3. The embedding fits
``w`` to the keyframe drawing by *coverage* (:meth:`Selection.fit`: the share of each band's pixels the
drawing inks, within a tolerance, after explaining away lines that other bands already draw, once the
drawing is registered to the frame's contours), and the generator's code z is embedded against what the
selected bands do not explain. Every frame is then drawn as

    drawing(t) = max(G(g_t; z), max_b w_b · band_b(t))

with the bands of frame t's own geometry: the keyframe's line selection carries to every frame because it
is re-evaluated on each frame's 3D lines, and G keeps drawing what the families do not (the stroke look,
freehand strokes). Codes interpolate between keyframes like any code — a weight fading from 1 to 0 fades
its lines. Bundles without a ``style_code.selection`` table in their manifest have codes of z alone and
draw G only (every older bundle).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .errors import BundleError

__all__ = [
    "BANDS",
    "FAMILIES",
    "add_selected",
    "bands_for",
    "generator_codes",
    "mask_bands",
    "Selection",
    "bands_from_layers",
    "frame_bands",
    "groups_for",
    "preset_weights",
    "register",
]

#: family prefixes of the leveled bands (see :data:`linestyle.npr.LAYERS`)
FAMILIES = ("sc", "rv", "ar")
#: the 13 bands, in code order: "contours", then sc0..sc3, rv0..rv3, ar0..ar3
BANDS: tuple[str, ...] = ("contours",) + tuple(f"{p}{lev}" for p in FAMILIES for lev in range(4))
_CACHE = "selection-bands"
_KEEP_BYTES = 256 * 2**20


def bands_from_layers(layers: Mapping[str, np.ndarray]) -> np.ndarray:
    """(13, H, W) float32 bands from the 13 nested layer drawings of :func:`linestyle.npr.layers`.

    Band ``fL`` keeps the ink of layer ``fL`` where layer ``f(L+1)`` has no line (ink < 0.5), so a
    family from level L is the pixelwise maximum of bands L…3."""
    first = np.asarray(layers["contours"], np.float32)
    out = np.zeros((len(BANDS),) + first.shape, np.float32)
    out[0] = first
    for fi, prefix in enumerate(FAMILIES):
        for lev in range(4):
            cur = np.asarray(layers[f"{prefix}{lev}"], np.float32)
            i = 1 + 4 * fi + lev
            if lev < 3:
                nxt = np.asarray(layers[f"{prefix}{lev + 1}"], np.float32)
                out[i] = np.where(nxt >= 0.5, 0.0, cur)
            else:
                out[i] = cur
    return out


GROUPS = ("contours",) + FAMILIES
#: how the contours' band is drawn (:meth:`Selection.apply`)
CONTOURS = ("fill", "on", "off")


def groups_for(weights, contours: bool = False) -> tuple[str, ...]:
    """The layer groups (``"contours"``, ``"sc"``, ``"rv"``, ``"ar"``) that codes with these
    weights (13,) or (B, 13) draw: only those need an NPR pass."""
    w = np.asarray(weights, np.float32).reshape(-1, len(BANDS)).max(axis=0)
    out = ["contours"] if contours and w[0] > 1e-4 else []
    out += [p for i, p in enumerate(FAMILIES) if w[1 + 4 * i : 5 + 4 * i].max() > 1e-4]
    return tuple(out)


def frame_bands(
    seq, t: float, size: tuple[int, int], renderer: str = "auto", groups=None, buffer=None
) -> np.ndarray:
    """The (13, H, W) bands of frame ``t`` at ``size`` (``(width, height)``), kept in ``seq.cache``;
    ``groups`` (default all, see :func:`groups_for`) limits the NPR pass to those families (the
    other bands are blank; ink in steps of 1/255). ``buffer``: the frame's face-id image at ``size`` when the caller has
    it (the maps' visibility buffer), so it is not rendered again."""
    from collections import OrderedDict

    from . import npr

    want = set(GROUPS if groups is None else groups)
    key = (float(t), tuple(int(s) for s in size), renderer)
    store = getattr(seq, "cache", None)
    # kept as 8-bit ink (the NPR's anti-aliasing in steps of 1/255) in a store bounded by bytes,
    # so a studio or add-on session keeps every frame of a shot warm across keyframe edits (a
    # 48-frame cap thrashed on a 48-frame shot plus its keyframe's frame)
    lru = store.setdefault(_CACHE, OrderedDict()) if store is not None else OrderedDict()
    hit = lru.get(key)
    if hit is not None and want <= hit[0]:
        lru.move_to_end(key)
        return hit[1].astype(np.float32) / np.float32(255.0)
    if hit is not None:
        want |= hit[0]
    out = bands_from_layers(
        npr.layers(seq, t, tuple(size), renderer=renderer, groups=want, buffer=buffer)
    )
    q = np.round(np.clip(out, 0.0, 1.0) * 255.0).astype(np.uint8)
    lru[key] = (frozenset(want), q)
    while len(lru) > 1 and sum(v[1].nbytes for v in lru.values()) > _KEEP_BYTES:
        lru.popitem(last=False)
    return q.astype(np.float32) / np.float32(255.0)


def preset_weights(name: str) -> np.ndarray:
    """Selection weights of a training-style preset named by its NPR levels, e.g. ``"sc0-rv2-ar1"``
    (contours plus each named family from that level); contours only for any other name (Canny
    drawings, ``"default"``)."""
    w = np.zeros(len(BANDS), np.float32)
    w[0] = 1.0
    for part in str(name).split("-"):
        prefix, level = part[:2], part[2:]
        if prefix in FAMILIES and level.isdigit() and 0 <= int(level) <= 3:
            start = 1 + 4 * FAMILIES.index(prefix)
            w[start + int(level) : start + 4] = 1.0
    return w


def _dilate(mask: np.ndarray, radius: float) -> np.ndarray:
    """Pixels within ``radius`` (Euclidean) of ``mask``."""
    from scipy import ndimage

    if not mask.any():
        return np.zeros_like(mask, bool)
    return ndimage.distance_transform_edt(~mask) <= radius


def register(drawing: np.ndarray, bands: np.ndarray, max_shift: int = 8) -> tuple[int, int]:
    """The integer shift ``(dy, dx)`` (|·| ≤ ``max_shift``) that best lays the drawing's ink on the
    frame's NPR lines (all bands, blurred by 1 px), by FFT cross-correlation; (0, 0) without lines.

    A keyframe drawn over a render is often a few pixels off; an offset that large would make every
    band's coverage look low."""
    from scipy import ndimage

    ink = (np.asarray(drawing) >= 0.5).astype(np.float64)
    # lines blurred (σ = 1 px) so the correlation peaks at the shift, not on a plateau around it
    lines = ndimage.gaussian_filter((bands.max(axis=0) >= 0.5).astype(np.float64), 1.0)
    if not ink.any() or not lines.any():
        return (0, 0)
    h, w = ink.shape
    fa = np.fft.rfft2(ink, s=(2 * h, 2 * w))
    fb = np.fft.rfft2(lines, s=(2 * h, 2 * w))
    corr = np.fft.irfft2(fa * np.conj(fb), s=(2 * h, 2 * w))
    best, score0 = (0, 0), corr[0, 0]
    shifts = range(-max_shift, max_shift + 1)
    sub = np.array([[corr[dy % (2 * h), dx % (2 * w)] for dx in shifts] for dy in shifts])
    i, j = np.unravel_index(int(np.argmax(sub)), sub.shape)
    # Keep (0, 0) unless another shift is clearly better (ties and noise stay put).
    if sub[i, j] > 1.05 * score0 + 1e-9:
        best = (int(i) - max_shift, int(j) - max_shift)
    return best


def _shift(img: np.ndarray, dy: int, dx: int) -> np.ndarray:
    """``img`` moved so that pixel (y, x) goes to (y - dy, x - dx), zero-filled."""
    if dy == 0 and dx == 0:
        return img
    out = np.zeros_like(img)
    h, w = img.shape
    ys, yd = (slice(dy, h), slice(0, h - dy)) if dy >= 0 else (slice(0, h + dy), slice(-dy, h))
    xs, xd = (slice(dx, w), slice(0, w - dx)) if dx >= 0 else (slice(0, w + dx), slice(-dx, w))
    out[yd, xd] = img[ys, xs]
    return out


def _monotone_levels(w: np.ndarray, evidence: np.ndarray) -> np.ndarray:
    """Per family, weights that never fall from a level to the next (a family "from level L" draws
    the bands L…3: the levels are thresholds on line strength, 3 = the strongest lines). A band
    with no evidence of its own (no pixel that no other drawn line explains, or none at all) takes
    the weight of the family's weaker levels that have evidence (0 when none has)."""
    w = w.copy()
    for fi in range(len(FAMILIES)):
        idx = list(range(1 + 4 * fi, 5 + 4 * fi))
        seen = [w[i] for i in idx if evidence[i]]
        run = 0.0
        for i in idx:
            if evidence[i]:
                run = max(run, float(w[i]))
            w[i] = run if seen else 0.0
    return w


@dataclass(frozen=True)
class Selection:
    """The selection part of a bundle's style code (manifest ``style_code.selection``).

    offset : where the weights start in a code (the generator's z_dim).
    tolerance : px; a band pixel counts as drawn when the drawing has ink ≥ 0.5 this close.
    low, high : coverage → weight ramp (≤ low: 0, ≥ high: 1, linear between).
    min_pixels : a band with fewer distinctive pixels than this keeps the weight of its raw coverage.
    """

    offset: int
    tolerance: float = 2.0
    low: float = 0.3
    high: float = 0.7
    min_pixels: int = 8
    max_shift: int = 8
    contours: str = "fill"

    @property
    def size(self) -> int:
        return len(BANDS)

    @property
    def code_dim(self) -> int:
        return self.offset + self.size

    def as_manifest(self) -> dict:
        return {
            "bands": list(BANDS),
            "offset": self.offset,
            "tolerance_px": self.tolerance,
            "ramp": [self.low, self.high],
            "min_pixels": self.min_pixels,
            "max_shift_px": self.max_shift,
            "contours": self.contours,
        }

    @classmethod
    def from_manifest(cls, table, z_dim: int, where: str = "the bundle") -> Selection | None:
        if table is None:
            return None
        try:
            bands = tuple(table["bands"])
            offset = int(table.get("offset", z_dim))
            low, high = (float(v) for v in table.get("ramp", (0.3, 0.7)))
            sel = cls(
                offset=offset,
                tolerance=float(table.get("tolerance_px", 2.0)),
                low=low,
                high=high,
                min_pixels=int(table.get("min_pixels", 8)),
                max_shift=int(table.get("max_shift_px", 8)),
                contours=str(table.get("contours", "fill")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise BundleError(
                f"{where}: manifest style_code.selection is malformed ({exc}); re-export the bundle"
            ) from None
        if sel.contours not in CONTOURS:
            raise BundleError(
                f"{where}: manifest style_code.selection.contours is {sel.contours!r}; this "
                f"linestyle reads {', '.join(CONTOURS)}; re-export the bundle"
            )
        if bands != BANDS or offset != int(z_dim) or not (0.0 <= low < high <= 1.0):
            raise BundleError(
                f"{where}: manifest style_code.selection has bands {list(bands)} at offset {offset}; "
                f"this linestyle reads {list(BANDS)} at offset {z_dim}; re-export the bundle"
            )
        return sel

    # -- fitting -------------------------------------------------------------------------------
    def _ramp(self, coverage: np.ndarray) -> np.ndarray:
        return np.clip((coverage - self.low) / (self.high - self.low), 0.0, 1.0)

    def fit(self, drawing: np.ndarray, bands: np.ndarray) -> np.ndarray:
        """(13,) weights: how much of each band the drawing draws (see the module doc)."""
        d = np.asarray(drawing, np.float32)
        bands = np.asarray(bands, np.float32)
        if bands.shape != (self.size,) + d.shape:
            raise BundleError(
                f"line-selection bands have shape {bands.shape}; expected {(self.size,) + d.shape}"
            )
        dy, dx = register(d, bands, self.max_shift)
        ink = _dilate(_shift(d, dy, dx) >= 0.5, self.tolerance)
        line = bands >= 0.5
        counts = line.reshape(self.size, -1).sum(1)
        hits = (line & ink).reshape(self.size, -1).sum(1)
        raw = np.where(counts > 0, hits / np.maximum(counts, 1), 0.0)
        w = self._ramp(raw)
        # Interior bands: judge each on the pixels no other drawn line explains (contours and the
        # other selected bands, within explain_px), so a ridge that runs along an apparent ridge
        # is not taken for it; two rounds settle mutual overlaps.
        near = np.stack([_dilate(line[b], self.explain_px) for b in range(self.size)])
        for _ in range(2):
            new = w.copy()
            evidence = np.zeros(self.size, bool)
            for b in range(1, self.size):
                if counts[b] == 0:
                    continue
                fam = (b - 1) // 4
                # the same family's other levels never explain a band away
                others = [o for o in range(self.size)
                          if o != b and w[o] >= 0.5 and (o == 0 or (o - 1) // 4 != fam)]  # fmt: skip
                own = line[b] & ~np.any(near[others], axis=0) if others else line[b]
                n = int(own.sum())
                if n >= self.min_pixels:
                    new[b] = float(self._ramp(np.array((own & ink).sum() / n)))
                    evidence[b] = True
            w = _monotone_levels(new, evidence)
        return w.astype(np.float32)

    def residual(self, drawing: np.ndarray, weights: np.ndarray, bands: np.ndarray) -> np.ndarray:
        """The drawing without the ink the selected interior bands draw, away from the contours
        (what G must still draw; the whole drawing if nothing would be left)."""
        d = np.asarray(drawing, np.float32)
        w = np.asarray(weights, np.float32)
        sel = [b for b in range(1, self.size) if w[b] >= 0.5]
        if not sel:
            return d
        dy, dx = register(d, bands, self.max_shift)
        # the contours stay G's to draw (its look of them is the style's), even where interior
        # lines meet or run along them
        explained = _dilate(np.any(bands[sel] >= 0.5, axis=0), self.tolerance)
        explained &= ~_dilate(bands[0] >= 0.5, self.tolerance)
        # the registration shift is undone so the mask sits on the drawing's own lines
        explained = _shift(explained.astype(np.float32), -dy, -dx) >= 0.5
        out = np.where(explained, 0.0, d).astype(np.float32)
        return out if float(out.max()) >= 0.05 else d

    # -- drawing -------------------------------------------------------------------------------
    def drawn(self, weights) -> np.ndarray:
        """The weights as drawn (clipped to [0, 1]; the contours' weight 0 with ``contours="off"``)."""
        w = np.clip(np.asarray(weights, np.float32), 0.0, 1.0)
        if self.contours == "off":
            w = w.copy()
            w[..., 0] = 0.0
        return w

    def groups(self, weights) -> tuple[str, ...]:
        """The NPR layer groups these weights draw (:func:`groups_for`)."""
        return groups_for(self.drawn(weights), self.contours != "off")

    @property
    def explain_px(self) -> float:
        """A band pixel this close to another selected line is explained by it (1.25 tolerances:
        2.5 px at 256²; measured: 4 px took a ridge running 3 px beside an apparent ridge for it,
        and a family missed on the frame it was drawn on was missing on every frame)."""
        return 1.25 * self.tolerance

    @property
    def fill_px(self) -> float:
        """``contours="fill"``: an NPR contour pixel is drawn only farther than this from G's ink
        ≥ 0.5 (Chebyshev distance: 1.5 px is the 3×3 neighbourhood)."""
        return max(1.0, 0.75 * self.tolerance)

    def apply(self, drawing: np.ndarray, weights: np.ndarray, bands: np.ndarray) -> np.ndarray:
        """``max(drawing, max_b w_b · band_b)``; one frame ``(H, W)``, ``(13,)``, ``(13, H, W)`` or a
        batch ``(B, H, W)``, ``(B, 13)``, ``(B, 13, H, W)``.

        The contours' band by :attr:`contours`: ``"fill"`` (default) only where G drew no line
        within :attr:`fill_px` — G's contours keep their learned look and are not doubled, the NPR
        fills the ones G draws faint or not at all; ``"on"`` everywhere; ``"off"`` never."""
        d = np.asarray(drawing, np.float32)
        w = self.drawn(weights)
        b = np.asarray(bands, np.float32)
        single = d.ndim == 2
        if single:
            d, w, b = d[None], w.reshape(1, -1), b[None]
        if w.ndim == 1:
            w = np.broadcast_to(w, (len(d), w.size))
        if b.shape[0] != d.shape[0] or b.shape[1:] != (self.size,) + d.shape[1:]:
            raise BundleError(
                f"line-selection bands have shape {b.shape}; expected "
                f"{(d.shape[0], self.size) + d.shape[1:]}"
            )
        lines = np.zeros_like(d)
        for k in range(1, self.size):  # only the bands some frame draws (no (B, 13, H, W) temp)
            if np.any(w[:, k] > 0):
                np.maximum(lines, w[:, k, None, None] * b[:, k], out=lines)
        if self.contours != "off":
            contour = w[:, 0, None, None] * b[:, 0]
            if self.contours == "fill":
                from scipy import ndimage

                # G's ink within fill_px (Chebyshev: the 3×3 neighbourhood at 1.5 px)
                size = 2 * int(np.floor(self.fill_px)) + 1
                for i in range(len(d)):
                    if w[i, 0] > 0 and (d[i] >= 0.5).any():
                        near = ndimage.maximum_filter((d[i] >= 0.5).view(np.uint8), size=size)
                        contour[i] *= near == 0
            np.maximum(lines, contour, out=lines)
        out = np.maximum(d, lines)
        return out[0] if single else out


def bands_for(model, seq, t: float, size: tuple[int, int] | None = None, renderer: str = "auto"):
    """``{"bands": frame_bands(...)}`` when ``model`` has line selection, else ``{}``: the keyword
    arguments :meth:`linestyle.Model.embed` / ``encode_style`` / ``generate`` need at frame ``t``."""
    if getattr(model, "selection", None) is None:
        return {}
    return {"bands": frame_bands(seq, t, tuple(size or model.size), renderer)}


def add_selected(model, drawings: np.ndarray, codes: np.ndarray, bands) -> np.ndarray:
    """``drawings`` (B, H, W) of the generator with the lines the ``codes`` (B, z_dim) select added;
    ``bands`` is the (B, 13, H, W) array or a callable returning it (called only when needed)."""
    if not getattr(model, "needs_bands", lambda c: False)(codes):
        return drawings
    d = np.asarray(drawings, np.float32)
    w = np.asarray(model.selection_weights(codes), np.float32).reshape(-1, model.selection.size)
    w = np.broadcast_to(w, (len(d), w.shape[1]))
    b = bands() if callable(bands) else bands
    return model.selection.apply(d, w, np.asarray(b, np.float32))


def generator_codes(model, codes: np.ndarray) -> np.ndarray:
    """The generator's part of style codes (codes as they are for a bundle without selection)."""
    c = np.asarray(codes, np.float32)
    n = getattr(model, "net_z_dim", c.shape[-1])
    return np.ascontiguousarray(c[..., :n])


def mask_bands(bands: np.ndarray, region: np.ndarray, reach: float = 2.0) -> np.ndarray:
    """Bands kept only within ``reach`` px of ``region`` (a line set's pixels)."""
    from scipy import ndimage

    # a square dilation (Chebyshev reach): cheaper than a distance transform, per set and frame
    r = max(1, int(np.ceil(reach)))
    near = ndimage.maximum_filter(np.asarray(region, np.uint8), size=2 * r + 1) > 0
    return (np.asarray(bands, np.float32) * near).astype(np.float32)
