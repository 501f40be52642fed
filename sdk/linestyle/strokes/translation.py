"""K-nearest-neighbour style translation of lines (Freeman, Tenenbaum & Pasztor 2003, §2).

Each input line y (its B-spline control points, mean position subtracted: a 3N-vector) is fitted
as a least-squares combination of its K nearest training lines in the *source* style,
``x = pinv(A₁ʸ) y``, and the same weights applied to those lines drawn in the *target* style give
the translated line ``A₂ʸ x`` (plus y's mean position). The training lines are the style set's
lines amplified 96× (:func:`~linestyle.strokes.styleset.amplify_controls`).

Modes
-----
``"knn"`` (default, K = 6 as in the paper)
    The locally weighted combination above, solved with ``pinv``: scaled copies of one line are
    collinear after mean subtraction. Its tolerance ``rcond`` (singular values below ``rcond`` ×
    the largest are dropped) defaults to 1e-2, not to machine precision as in Matlab's ``pinv``:
    neighbours that are *nearly* collinear — the same straight run at two lengths differs only in
    its thickness-to-length ratio — otherwise get huge opposite weights that reproduce the input in
    the source style and explode in the target style (held-out jaggy error at K = 6: 90 px with
    1e-8, 3.9 px with 1e-2; the fit error moves from 2.5 to 2.6 px). An input that *is* a
    training line (distance ≈ 0) gets weight exactly 1 on it, so a training line translated into
    its own style comes back unchanged.
``"nearest"``
    The paired target line of the single nearest source line, *unscaled* (weight exactly 1): the
    paper's nearest-neighbour algorithm. (``mode="knn", k=1`` instead rescales it by least squares.)
``"all"``
    The plain linear combination of every training line (paper Fig. 4): fits well, translates badly.

Soft weighting (``soft=λ``)
    Hard KNN switches neighbours abruptly, so a stroke that moves slightly between animation frames
    can jump in style. With ``soft`` set, the 2K nearest lines are candidates, each with a locality
    weight ``w = (1 − d²/d_c²)²`` (d_c: distance to the (2K+1)-th nearest, so a line entering or
    leaving the candidate set has weight 0), and the weights solve the ridge problem
    ``min ‖y − A x‖² + λ‖y‖² Σ x_j² / w_j``: the output is a continuous function of the input.

Long lines
    Lines much longer, or turning much more, than the training lines cannot be fitted by them.
    Such a line is cut into overlapping pieces of bounded arc length and total turning, the pieces
    are translated together with all other lines, and rejoined by cross-fading over the overlaps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import StrokeError
from .bspline import (
    DEFAULT_N_CONTROL,
    DEFAULT_N_SAMPLES,
    Stroke,
    as_strokes,
    evaluate_bspline,
    fit_bspline,
    resample,
    turning_angles,
)
from .styleset import StyleSet, amplify_controls, load_style_set

__all__ = [
    "DEFAULT_RCOND",
    "MODES",
    "StyleTranslator",
    "get_translator",
    "line_vectors",
    "translate",
    "translate_controls",
]

MODES = ("knn", "nearest", "all")
DEFAULT_RCOND = 1e-2
_OVERLAP = 0.2  # fraction of a piece shared with each neighbouring piece when splitting


def _pinv_solve(basis: np.ndarray, vectors: np.ndarray, rcond: float) -> np.ndarray:
    """x = pinv(Aᵀ) y for each row: ``basis`` (q, K, D) holds the columns of A as rows.

    Singular values below ``rcond`` × the largest are dropped. For rcond ≥ 1e-6 this goes through
    the (K, K) Gram matrices (eigenvalues = squared singular values, cut at rcond²), several
    times cheaper than an SVD of each (D, K) matrix and equal to it (a test holds them equal);
    tighter tolerances use the SVD, where squaring would lose the small singular values.
    """
    if rcond < 1e-6:
        pinv = np.linalg.pinv(basis.transpose(0, 2, 1), rcond=rcond)  # (q, K, D)
        return (pinv @ vectors[:, :, None])[..., 0]
    gram = basis @ basis.transpose(0, 2, 1)  # (q, K, K)
    evals, evecs = np.linalg.eigh(gram)
    keep = evals > (rcond**2) * evals[:, -1:]
    inv = np.where(keep, 1.0 / np.where(keep, evals, 1.0), 0.0)
    rhs = basis @ vectors[:, :, None]  # (q, K, 1)
    return (evecs @ (inv[:, :, None] * (evecs.transpose(0, 2, 1) @ rhs)))[..., 0]


def line_vectors(control: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(k, N, 3) control points → mean-subtracted line vectors (k, 3N) and mean positions (k, 2).

    The mean is that of the control points' x and y (paper §3); thickness is not centred.
    """
    control = np.asarray(control, dtype=np.float64)
    mean = control[:, :, :2].mean(axis=1)
    centred = control.copy()
    centred[:, :, :2] -= mean[:, None, :]
    return centred.reshape(len(control), -1), mean


def _total_turning(samples: np.ndarray) -> np.ndarray:
    """Sum of |turning| in degrees between consecutive segments, per line (k,)."""
    return turning_angles(samples, span=1).sum(axis=1)


def _lengths(samples: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(samples[..., :2], axis=1), axis=-1).sum(axis=1)


@dataclass(frozen=True, eq=False)
class StyleTranslator:
    """Amplified, fitted training lines of one (source, target) style pair, ready to translate.

    Build with :func:`get_translator` (cached) or :meth:`from_style_set`.

    Attributes
    ----------
    source, target : style names
    n_control : control points per line (N)
    source_vectors, target_vectors : (M, 3N) mean-subtracted training lines, paired row by row
    line_ids : (M,) the style-set line id each row was amplified from
    transform : (M,) amplification transform index (see ``amplification_transforms``)
    split_length : arc length (px) above which an input line is cut into pieces
    split_turning : total turning (degrees) above which an input line is cut into pieces
    """

    source: str
    target: str
    n_control: int
    source_vectors: np.ndarray
    target_vectors: np.ndarray
    line_ids: np.ndarray
    transform: np.ndarray
    split_length: float
    split_turning: float
    _sq_norms: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    _all_map: list = field(repr=False, default_factory=list)
    _pca: list = field(repr=False, default_factory=list)

    @classmethod
    def from_style_set(
        cls,
        style_set: StyleSet,
        source: str,
        target: str,
        n_control: int = DEFAULT_N_CONTROL,
    ) -> StyleTranslator:
        src_lines = style_set.style(source)
        tgt_lines = style_set.style(target)
        src_samples = resample(src_lines, DEFAULT_N_SAMPLES)
        src = amplify_controls(fit_bspline(src_samples, n_control))
        tgt = src if target == source else amplify_controls(fit_bspline(tgt_lines, n_control))
        src_vec, _ = line_vectors(src)
        tgt_vec, _ = line_vectors(tgt)
        n_copies = len(src) // len(src_lines)
        lengths = _lengths(src_samples)
        turning = _total_turning(src_samples)
        return cls(
            source=source,
            target=target,
            n_control=n_control,
            source_vectors=src_vec,
            target_vectors=tgt_vec,
            line_ids=np.repeat(np.array(style_set.ids, dtype=object), n_copies),
            transform=np.tile(np.arange(n_copies), len(src_lines)),
            # The amplified set reaches 2× the longest line; allow up to the longest line at 1.4×.
            split_length=float(1.4 * lengths.max()),
            split_turning=float(max(turning.max(), 360.0)),
            _sq_norms=(src_vec**2).sum(axis=1),
        )

    def __len__(self) -> int:
        return len(self.source_vectors)

    def neighbours(self, vectors: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Indices (q, k) and squared distances (q, k) of the k nearest source lines, nearest first.

        Exact search in two stages: a k-d tree over the training lines projected on their leading
        principal axes proposes candidates; exact distances rank them; a row is certified when its
        farthest candidate's projected distance (a lower bound of the true distance of every line
        not proposed) is at least its k-th exact distance. Uncertified rows are searched by brute
        force (BLAS: ‖y‖² − 2 y·a + ‖a‖²).
        """
        vectors = np.asarray(vectors, dtype=np.float64)
        k = int(min(max(k, 1), len(self)))
        n_cand = int(min(max(2 * k + 4, 12), len(self)))
        index = self._index()
        mean, axes, tree = index
        proj_d, cand = tree.query((vectors - mean) @ axes, n_cand)
        cand = cand.reshape(len(vectors), n_cand)
        proj_d = proj_d.reshape(len(vectors), n_cand)
        d2 = ((self.source_vectors[cand] - vectors[:, None, :]) ** 2).sum(-1)
        order = np.argsort(d2, axis=1, kind="stable")[:, :k]
        idx = np.take_along_axis(cand, order, axis=1)
        dist = np.take_along_axis(d2, order, axis=1)
        if n_cand < len(self):
            bad = np.flatnonzero(proj_d[:, -1] ** 2 < dist[:, -1] * (1 + 1e-9))
            if bad.size:
                idx[bad], dist[bad] = self._brute_force(vectors[bad], k)
        return idx, np.maximum(dist, 0.0)

    def _index(self) -> tuple[np.ndarray, np.ndarray, object]:
        if not self._pca:
            from scipy.spatial import cKDTree

            mean = self.source_vectors.mean(axis=0)
            centred = self.source_vectors - mean
            # Principal axes from the (D, D) scatter matrix: far cheaper than an SVD of (M, D).
            evals, evecs = np.linalg.eigh(centred.T @ centred)
            axes = evecs[:, ::-1][:, : min(16, len(evals))].copy()
            self._pca.append((mean, axes, cKDTree(centred @ axes)))
        return self._pca[0]

    def _brute_force(self, vectors: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Exact k nearest by one matrix product per chunk of queries."""
        idx = np.empty((len(vectors), k), np.int64)
        dist = np.empty((len(vectors), k))
        chunk = max(1, 2_000_000 // len(self))
        for start in range(0, len(vectors), chunk):
            y = vectors[start : start + chunk]
            d2 = (y**2).sum(1)[:, None] - 2.0 * (y @ self.source_vectors.T) + self._sq_norms[None]
            if k < d2.shape[1]:
                part = np.argpartition(d2, k - 1, axis=1)[:, :k]
            else:
                part = np.broadcast_to(np.arange(k), (len(y), k))
            pd = np.take_along_axis(d2, part, axis=1)
            order = np.argsort(pd, axis=1, kind="stable")
            idx[start : start + chunk] = np.take_along_axis(part, order, axis=1)
            dist[start : start + chunk] = np.take_along_axis(pd, order, axis=1)
        return idx, dist

    def weights(
        self,
        vectors: np.ndarray,
        k: int = 6,
        soft: float | None = None,
        rcond: float = DEFAULT_RCOND,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Neighbour indices (q, K') and least-squares weights (q, K') for each input vector."""
        vectors = np.asarray(vectors, dtype=np.float64)
        if soft is None:
            idx, d2 = self.neighbours(vectors, k)
            basis = self.source_vectors[idx]  # (q, K, D)
            x = _pinv_solve(basis, vectors, rcond)
            exact = d2[:, 0] <= 1e-18 * np.maximum((vectors**2).sum(1), 1e-300)
            x[exact] = 0.0
            x[exact, 0] = 1.0
            return idx, x
        if soft < 0:
            raise StrokeError(f"soft must be ≥ 0; got {soft}")
        n_cand = min(2 * k, len(self) - 1)
        idx, d2 = self.neighbours(vectors, n_cand + 1)
        cutoff = np.maximum(d2[:, -1:], 1e-300)
        idx, d2 = idx[:, :n_cand], d2[:, :n_cand]
        w = np.clip(1.0 - d2 / cutoff, 0.0, 1.0) ** 2
        basis = self.source_vectors[idx]  # (q, K', D)
        gram = basis @ basis.transpose(0, 2, 1)
        rhs = (basis @ vectors[:, :, None])[..., 0]
        lam = soft * np.maximum((vectors**2).sum(1), 1e-12)
        ridge = lam[:, None] / np.maximum(w, 1e-12)
        diag = np.arange(n_cand)
        gram[:, diag, diag] += ridge + 1e-12 * np.trace(gram, axis1=1, axis2=2)[:, None]
        return idx, np.linalg.solve(gram, rhs[..., None])[..., 0]

    def translate_vectors(
        self,
        vectors: np.ndarray,
        k: int = 6,
        mode: str = "knn",
        soft: float | None = None,
        rcond: float = DEFAULT_RCOND,
    ) -> np.ndarray:
        """Translate mean-subtracted line vectors (q, 3N) from the source to the target style."""
        vectors = np.asarray(vectors, dtype=np.float64)
        if mode not in MODES:
            raise StrokeError(
                f"unknown translation mode {mode!r}; choose one of: {', '.join(MODES)}"
            )
        if vectors.ndim != 2 or vectors.shape[1] != self.source_vectors.shape[1]:
            raise StrokeError(
                f"line vectors must be (q, {self.source_vectors.shape[1]}); got {vectors.shape}"
            )
        if mode == "nearest":
            idx, _ = self.neighbours(vectors, 1)
            return self.target_vectors[idx[:, 0]].copy()
        if mode == "all":
            if not self._all_map:
                # y ≈ Sᵀx, x = pinv(Sᵀ) y = S (SᵀS)⁺ y, out = Tᵀx: one (D, D) map for every input.
                src, tgt = self.source_vectors, self.target_vectors
                gram_pinv = np.linalg.pinv(src.T @ src, rcond=1e-12, hermitian=True)
                self._all_map.append((tgt.T @ src) @ gram_pinv)
            return vectors @ self._all_map[0].T
        if k < 1:
            raise StrokeError(f"k must be at least 1; got {k}")
        idx, x = self.weights(vectors, k, soft, rcond)
        return (x[:, None, :] @ self.target_vectors[idx])[:, 0]

    def translate_controls(
        self,
        control: np.ndarray,
        k: int = 6,
        mode: str = "knn",
        soft: float | None = None,
        rcond: float = DEFAULT_RCOND,
    ) -> np.ndarray:
        """Translate (q, N, 3) control points; the output keeps each input's mean position."""
        control = np.asarray(control, dtype=np.float64)
        vectors, mean = line_vectors(control)
        out = self.translate_vectors(vectors, k, mode, soft, rcond).reshape(control.shape)
        out[:, :, :2] += mean[:, None, :]
        return out


_CACHE: dict = {}


def get_translator(
    source: str = "generic",
    target: str = "brushy",
    style_set: StyleSet | str | None = None,
    n_control: int = DEFAULT_N_CONTROL,
) -> StyleTranslator:
    """A (cached) :class:`StyleTranslator` for a style set (default: the shipped set)."""
    if not isinstance(style_set, StyleSet):
        style_set = load_style_set(style_set)
    style_set.style(source)
    style_set.style(target)
    key = (id(style_set), source, target, n_control)
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is style_set:
        return hit[1]
    translator = StyleTranslator.from_style_set(style_set, source, target, n_control)
    if len(_CACHE) > 16:
        _CACHE.clear()
    _CACHE[key] = (style_set, translator)
    return translator


def translate_controls(
    control: np.ndarray,
    source: str = "generic",
    target: str = "brushy",
    k: int = 6,
    mode: str = "knn",
    style_set: StyleSet | str | None = None,
    soft: float | None = None,
    rcond: float = DEFAULT_RCOND,
) -> np.ndarray:
    """Translate fitted control points (q, N, 3) (see :func:`translate`)."""
    control = np.asarray(control, dtype=np.float64)
    translator = get_translator(source, target, style_set, control.shape[1])
    return translator.translate_controls(control, k, mode, soft, rcond)


# _lengths, _total_turning, _cut and _rejoin are also used by .pipeline (the frame-coherent
# restyler): keep their signatures.


def _cut(stroke: Stroke, pieces: int) -> tuple[list[Stroke], np.ndarray]:
    """Cut a stroke into ``pieces`` overlapping pieces; returns them and their arc intervals."""
    pts, thick = stroke.points, stroke.thickness
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    total = s[-1]
    core = total / pieces
    lap = _OVERLAP * core
    out, spans = [], []
    for i in range(pieces):
        a = max(0.0, i * core - lap)
        b = min(total, (i + 1) * core + lap)
        inner = (s > a) & (s < b)
        grid = np.concatenate([[a], s[inner], [b]])
        p = np.column_stack([np.interp(grid, s, pts[:, 0]), np.interp(grid, s, pts[:, 1])])
        out.append(Stroke(p, np.interp(grid, s, thick), id=stroke.id, family=stroke.family))
        spans.append((a, b))
    return out, np.array(spans)


def _rejoin(curves: np.ndarray, spans: np.ndarray, n_points: int) -> np.ndarray:
    """Cross-fade translated pieces (p, n, 3) laid on arc intervals ``spans`` into one polyline."""
    total = spans[-1, 1]
    lap = np.maximum(spans[:-1, 1] - spans[1:, 0], 1e-9)  # overlap between piece i and i+1
    grid = np.linspace(0.0, total, n_points)
    acc = np.zeros((n_points, 3))
    wsum = np.zeros(n_points)
    for i, (a, b) in enumerate(spans):
        piece = curves[i]
        arc = np.concatenate(
            [[0.0], np.cumsum(np.linalg.norm(np.diff(piece[:, :2], axis=0), axis=1))]
        )
        u = arc / max(arc[-1], 1e-12)
        where = (grid >= a) & (grid <= b)
        g = (grid[where] - a) / max(b - a, 1e-12)
        values = np.column_stack([np.interp(g, u, piece[:, c]) for c in range(3)])
        w = np.ones(where.sum())
        if i > 0:
            w = np.minimum(w, np.clip((grid[where] - a) / lap[i - 1], 0.0, 1.0))
        if i < len(spans) - 1:
            w = np.minimum(w, np.clip((b - grid[where]) / lap[i], 0.0, 1.0))
        w = np.maximum(w, 1e-6)
        acc[where] += w[:, None] * values
        wsum[where] += w
    return acc / np.maximum(wsum, 1e-12)[:, None]


def translate(
    strokes: Stroke | Sequence[Stroke],
    source: str = "generic",
    target: str = "brushy",
    k: int = 6,
    mode: str = "knn",
    style_set: StyleSet | str | None = None,
    soft: float | None = None,
    n_control: int = DEFAULT_N_CONTROL,
    n_points: int = 96,
    split: bool = True,
    rcond: float = DEFAULT_RCOND,
) -> list[Stroke]:
    """Redraw strokes drawn in style ``source`` in style ``target`` (Freeman 2003, K-NN).

    Parameters
    ----------
    strokes : the input lines, in image pixels
    source, target : style names of the style set
    k : number of nearest training lines (paper: 6)
    mode : ``"knn"``, ``"nearest"`` or ``"all"`` (see the module docstring)
    style_set : a :class:`StyleSet`, a path to one, or None for the shipped default set
    soft : ridge strength of soft neighbour weighting (None: hard K-NN as in the paper)
    n_control : B-spline control points per line (paper: 20)
    n_points : points per output stroke (evenly spaced in the spline parameter, so denser at
        bends); a line cut into p pieces gets ``n_points * p``
    split : cut lines longer / more winding than the training lines into pieces (see above)
    rcond : pinv tolerance of the K-NN weights (see ``"knn"`` above)

    Returns
    -------
    list of :class:`Stroke`, one per input, with the input's ``id`` and ``family``.
    """
    strokes = as_strokes(strokes)
    translator = get_translator(source, target, style_set, n_control)
    if mode not in MODES:
        raise StrokeError(f"unknown translation mode {mode!r}; choose one of: {', '.join(MODES)}")
    samples = resample(strokes, DEFAULT_N_SAMPLES)
    lengths = _lengths(samples)
    if split:
        turning = _total_turning(samples)
        pieces = np.maximum(
            np.ceil(lengths / translator.split_length), np.ceil(turning / translator.split_turning)
        ).astype(np.int64)
        pieces = np.maximum(pieces, 1)
    else:
        pieces = np.ones(len(strokes), np.int64)
    # Degenerate (zero-length) strokes pass through unchanged.
    live = lengths > 1e-9
    work = samples[live & (pieces == 1)]
    long_ids = np.flatnonzero(live & (pieces > 1))
    long_parts, long_spans = [], []
    for i in long_ids:
        parts, spans = _cut(strokes[i], int(pieces[i]))
        long_parts.extend(parts)
        long_spans.append(spans)
    if long_parts:
        work = np.concatenate([work, resample(long_parts, DEFAULT_N_SAMPLES)])
    out: list[Stroke | None] = [None] * len(strokes)
    if len(work):
        control = fit_bspline(work, n_control)
        curves = evaluate_bspline(
            translator.translate_controls(control, k, mode, soft, rcond), n_points
        )
        short_ids = np.flatnonzero(live & (pieces == 1))
        thick = np.maximum(curves[..., 2], 0.0)
        for j, i in enumerate(short_ids):
            src = strokes[i]
            out[i] = Stroke(curves[j, :, :2], thick[j], id=src.id, family=src.family)
        at = len(short_ids)
        for i, spans in zip(long_ids, long_spans):
            p = len(spans)
            joined = _rejoin(curves[at : at + p], spans, n_points * p)
            at += p
            src = strokes[i]
            out[i] = Stroke(
                joined[:, :2], np.maximum(joined[:, 2], 0.0), id=src.id, family=src.family
            )
    for i in np.flatnonzero(~live):
        out[i] = strokes[i]
    return out  # type: ignore[return-value]
