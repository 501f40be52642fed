"""Raster drawing → vector strokes: thinning, skeleton-graph tracing, chaining, smoothing, widths.

A generated frame is a raster drawing; stroke translation (:func:`~linestyle.strokes.translate`)
and the SVG / USD outputs need its lines as strokes. :func:`vectorise` does

1. **Thinning** the ink (``ink >= threshold``) to an 8-connected one-pixel skeleton with the
   two-subiteration parallel algorithm of Guo & Hall (1989, "Parallel thinning with
   two-subiteration algorithms", algorithm A1) as two 256-entry lookup tables over the 3×3
   neighbourhood code (:func:`thin`; it equals ``skimage.morphology.thin``, which a test checks).
   Unlike Zhang–Suen it keeps two-pixel-thick diagonals.
2. **Tracing** the pixel graph. Skeleton pixels are nodes; 4-neighbours are joined, and diagonal
   neighbours only when no skeleton pixel is a 4-neighbour of both (so a staircase is a path, not
   a chain of triangles). Pixels of degree ≥ 3 are junction pixels; touching junction pixels form
   one junction. Removing the junctions leaves simple paths (and isolated loops) — the *branches*,
   ordered along their length with one multi-source shortest-path call (no per-pixel loop).
3. **Spur pruning**: a branch with a free end that leaves a junction of three or more branches
   and is shorter than ``spur_length`` plus the stroke radius there is a thinning artefact (the
   corner of a thick stroke) and is removed.
4. **Chaining through junctions by tangent continuity**: at each junction, branch tangents are
   measured a few pixels away from it (where the skeleton is no longer bent by the junction) and
   branches are paired greedily, straightest continuation first, while the turn is at most
   ``max_turn`` degrees. A T-junction therefore continues the bar and ends the stem at the bar.
5. **Smoothing** each stroke with a Gaussian along its length (odd reflection at the ends, so
   end points and straight runs stay put; periodic on closed strokes), moving no point by more
   than ¾ px: pixel staircases flatten, sharp corners stay sharp.
6. **Thickness** from the distance transform of the ink: the full width at a skeleton pixel is
   ``2·edt − 1`` (an anti-aliased line of width w thresholded at ½ covers pixel centres within
   w/2 of its axis, whose distance to the nearest paper pixel centre is about w/2 + ½), smoothed
   along the stroke like the positions.

NPR polylines (:mod:`linestyle.npr`) are vectors already and skip this (see
:func:`linestyle.strokes.pipeline.strokes_from_lines`).

Coordinates follow DESIGN §4: points in pixels, x right, y down, pixel (i, j) centre at
(j + ½, i + ½); the drawing is (H, W) float32 with ink = 1.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..errors import DrawingError
from .bspline import Stroke, same_point

__all__ = ["SkeletonGraph", "skeleton_graph", "thin", "vectorise"]

MAX_SHIFT = 0.75  # px: the most smoothing may move a skeleton point

# 3×3 neighbourhood code: bit 0 = E, then counter-clockwise (NE, N, NW, W, SW, S, SE).
_CODE_MASK = np.array([[8, 4, 2], [16, 0, 1], [32, 64, 128]], dtype=np.uint8)


@functools.lru_cache(maxsize=1)
def _thinning_luts() -> tuple[np.ndarray, np.ndarray]:
    """Deletion tables of Guo–Hall A1 for the two subiterations, indexed by neighbourhood code."""
    codes = np.arange(256)
    x = ((codes[:, None] >> np.arange(8)[None, :]) & 1).astype(bool)  # x[:, 0] = x1 = E
    # C(P): number of 8-connected components of ink among the neighbours.
    c = sum((~x[:, i]) & (x[:, i + 1] | x[:, (i + 2) % 8]) for i in (0, 2, 4, 6))
    n1 = sum(x[:, k] | x[:, k - 1] for k in (1, 3, 5, 7))
    n2 = sum(x[:, k] | x[:, (k + 1) % 8] for k in (1, 3, 5, 7))
    n = np.minimum(n1, n2)
    g12 = (c == 1) & (n >= 2) & (n <= 3)
    g3 = ~((x[:, 1] | x[:, 2] | ~x[:, 7]) & x[:, 0])
    g3p = ~((x[:, 5] | x[:, 6] | ~x[:, 3]) & x[:, 4])
    return g12 & g3, g12 & g3p


def thin(mask: np.ndarray, max_iter: int | None = None) -> np.ndarray:
    """Thin a binary image to an 8-connected one-pixel skeleton (Guo & Hall 1989, A1).

    Parameters
    ----------
    mask : (H, W) bool (anything non-zero is ink)
    max_iter : stop after this many passes (default: until nothing changes)

    Returns
    -------
    (H, W) bool skeleton.
    """
    mask = np.asarray(mask).astype(bool)
    out = np.zeros(mask.shape, bool)
    if not mask.any():
        return out
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    # Work on the bounding box with a one-pixel paper border (the image edge counts as paper),
    # and only on the ink pixels left: a drawing is mostly paper, and each pass deletes some
    # ink. The neighbourhood code of every remaining pixel is gathered from its 8 neighbours
    # (bit k = the k-th of E, NE, N, NW, W, SW, S, SE), all before any deletion (parallel).
    skel = np.pad(mask[r0:r1, c0:c1], 1).astype(np.uint8)
    w = skel.shape[1]
    flat = skel.reshape(-1)
    offsets = np.array([1, 1 - w, -w, -w - 1, -1, w - 1, w, w + 1], np.int64)
    idx = np.flatnonzero(flat)
    luts = _thinning_luts()
    passes = 0
    while max_iter is None or passes < max_iter:
        changed = False
        for lut in luts:
            code = np.zeros(len(idx), np.uint8)
            for bit, off in enumerate(offsets):
                code |= flat[idx + off] << np.uint8(bit)
            gone = lut[code]
            if gone.any():
                flat[idx[gone]] = 0
                idx = idx[~gone]
                changed = True
        passes += 1
        if not changed:
            break
    out[r0:r1, c0:c1] = skel[1:-1, 1:-1] > 0
    return out


@dataclass(frozen=True, eq=False)
class SkeletonGraph:
    """A skeleton as branches between junctions.

    Attributes
    ----------
    branches : list of (n_i, 2) int64 arrays of (row, col) pixels, ordered along the branch
    ends : (b, 2) int64 junction id at the start / end of each branch, −1 for a free end
    closed : (b,) bool, branch is an isolated loop (no junction, first pixel follows the last)
    junctions : (j, 2) float64 (row, col) centroid of each junction's pixels
    """

    branches: list
    ends: np.ndarray
    closed: np.ndarray
    junctions: np.ndarray


def _bbox(mask: np.ndarray, margin: int) -> tuple[int, int, int, int] | None:
    """(r0, r1, c0, c1) of the ink of ``mask`` grown by ``margin`` px (clipped to the image);
    None when there is none. Drawings are mostly paper: the per-pixel work runs on this box."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (
        max(int(rows[0]) - margin, 0),
        min(int(rows[-1]) + 1 + margin, h),
        max(int(cols[0]) - margin, 0),
        min(int(cols[-1]) + 1 + margin, w),
    )


def _pixel_edges(skel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Skeleton pixel flat indices and graph edges (a, b) between them (no triangle shortcuts)."""
    h, w = skel.shape
    pad = np.pad(skel, 1)
    core = pad[1:-1, 1:-1]

    def at(di: int, dj: int) -> np.ndarray:
        return pad[1 + di : 1 + di + h, 1 + dj : 1 + dj + w]

    ii, jj = np.nonzero(core)
    heads, tails = [], []
    # East and south: always joined.
    for di, dj, ok in ((0, 1, at(0, 1)), (1, 0, at(1, 0))):
        sel = ok[ii, jj]
        heads.append((ii[sel], jj[sel]))
        tails.append((ii[sel] + di, jj[sel] + dj))
    # Diagonals: only when the two pixels share no skeleton 4-neighbour.
    se = at(1, 1) & ~at(0, 1) & ~at(1, 0)
    sw = at(1, -1) & ~at(0, -1) & ~at(1, 0)
    for di, dj, ok in ((1, 1, se), (1, -1, sw)):
        sel = ok[ii, jj]
        heads.append((ii[sel], jj[sel]))
        tails.append((ii[sel] + di, jj[sel] + dj))
    a = np.concatenate([r * w + c for r, c in heads])
    b = np.concatenate([r * w + c for r, c in tails])
    return ii * w + jj, a, b


def skeleton_graph(skel: np.ndarray) -> SkeletonGraph:
    """Trace a one-pixel skeleton (H, W) bool into branches between junctions."""
    from scipy import sparse
    from scipy.sparse import csgraph

    skel = np.asarray(skel, bool)
    empty = SkeletonGraph([], np.zeros((0, 2), np.int64), np.zeros(0, bool), np.zeros((0, 2)))
    box = _bbox(skel, 0)
    if box is None:
        return empty
    # On the skeleton's bounding box (the same graph; row-major node order is kept), offset back.
    r_off, c_off = box[0], box[2]
    skel = skel[box[0] : box[1], box[2] : box[3]]
    h, w = skel.shape
    pix, a, b = _pixel_edges(skel)
    n = len(pix)
    if n == 0:
        return empty
    node = np.full(h * w, -1, np.int64)
    node[pix] = np.arange(n)
    a, b = node[a], node[b]
    degree = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    is_junction = degree >= 3
    rows, cols = pix // w + r_off, pix % w + c_off

    # Junctions: connected groups of junction pixels.
    jj_edge = is_junction[a] & is_junction[b]
    jgraph = sparse.coo_matrix(
        (np.ones(int(jj_edge.sum())), (a[jj_edge], b[jj_edge])), shape=(n, n)
    ).tocsr()
    _, jlabel_all = csgraph.connected_components(jgraph, directed=False)
    junction_pixels = np.flatnonzero(is_junction)
    _, jlabel = np.unique(jlabel_all[junction_pixels], return_inverse=True)
    n_junctions = int(jlabel.max()) + 1 if junction_pixels.size else 0
    junction_of = np.full(n, -1, np.int64)
    junction_of[junction_pixels] = jlabel
    counts = np.maximum(np.bincount(jlabel, minlength=n_junctions), 1)
    junctions = np.column_stack(
        [
            np.bincount(jlabel, weights=rows[junction_pixels], minlength=n_junctions) / counts,
            np.bincount(jlabel, weights=cols[junction_pixels], minlength=n_junctions) / counts,
        ]
    )

    # Branches: connected groups of the remaining (degree ≤ 2) pixels.
    path = ~is_junction
    pp_edge = path[a] & path[b]
    pa, pb = a[pp_edge], b[pp_edge]
    pgraph = sparse.coo_matrix((np.ones(len(pa)), (pa, pb)), shape=(n, n)).tocsr()
    _, comp = csgraph.connected_components(pgraph, directed=False)
    path_nodes = np.flatnonzero(path)
    if path_nodes.size == 0:
        return SkeletonGraph([], np.zeros((0, 2), np.int64), np.zeros(0, bool), junctions)
    _, branch_of_node = np.unique(comp[path_nodes], return_inverse=True)
    n_branches = int(branch_of_node.max()) + 1
    branch = np.full(n, -1, np.int64)
    branch[path_nodes] = branch_of_node
    sub_degree = np.bincount(pa, minlength=n) + np.bincount(pb, minlength=n)
    # Start of each branch: its lowest-index pixel of sub-degree ≤ 1; loops have none.
    key = np.where(sub_degree[path_nodes] <= 1, path_nodes, n + path_nodes)
    order = np.lexsort((key, branch_of_node))
    first = np.flatnonzero(np.r_[True, np.diff(branch_of_node[order]) != 0])
    start = path_nodes[order[first]]
    closed = sub_degree[start] == 2
    # Cut each loop open at its start: drop one of the start's two edges.
    keep = np.ones(len(pa), bool)
    loop_starts = start[closed]
    if loop_starts.size:
        is_loop_start = np.zeros(n, bool)
        is_loop_start[loop_starts] = True
        touches = np.flatnonzero(is_loop_start[pa] | is_loop_start[pb])
        owner = np.where(is_loop_start[pa[touches]], pa[touches], pb[touches])
        _, first_edge = np.unique(owner, return_index=True)
        keep[touches[first_edge]] = False
    cut = sparse.coo_matrix((np.ones(int(keep.sum())), (pa[keep], pb[keep])), shape=(n, n)).tocsr()
    dist = csgraph.dijkstra(cut, directed=False, indices=start, unweighted=True, min_only=True)
    order = np.lexsort((dist[path_nodes], branch_of_node))
    ordered = path_nodes[order]
    bounds = np.searchsorted(branch_of_node[order], np.arange(n_branches + 1))
    branches_nodes = [ordered[bounds[i] : bounds[i + 1]] for i in range(n_branches)]

    # Which junction each branch end touches (path–junction edges).
    ends = np.full((n_branches, 2), -1, np.int64)
    pj = path[a] != path[b]
    p_side = np.where(path[a[pj]], a[pj], b[pj])
    j_side = np.where(path[a[pj]], b[pj], a[pj])
    for p_node, j_node in zip(p_side.tolist(), j_side.tolist()):
        k = branch[p_node]
        nodes = branches_nodes[k]
        j = junction_of[j_node]
        if nodes[0] == p_node and ends[k, 0] == -1:
            ends[k, 0] = j
        elif nodes[-1] == p_node and ends[k, 1] == -1:
            ends[k, 1] = j
    branches = [np.column_stack([rows[nodes], cols[nodes]]) for nodes in branches_nodes]
    return SkeletonGraph(branches, ends, closed, junctions)


def _odd_reflect_smooth(values: np.ndarray, sigma: float, closed: bool) -> np.ndarray:
    """Gaussian smoothing along axis 0; odd reflection at open ends (keeps ends and lines)."""
    if sigma <= 0 or len(values) < 3:
        return values
    from scipy import ndimage

    if closed:
        return ndimage.gaussian_filter1d(values, sigma, axis=0, mode="wrap")
    r = min(int(np.ceil(4 * sigma)), len(values) - 1)
    head = 2 * values[:1] - values[r:0:-1]
    tail = 2 * values[-1:] - values[-2 : -r - 2 : -1]
    padded = np.concatenate([head, values, tail])
    return ndimage.gaussian_filter1d(padded, sigma, axis=0, mode="nearest")[r : r + len(values)]


def _smooth_all(values: list, sigma: float, closed: list) -> list:
    """:func:`_odd_reflect_smooth` of every array of ``values`` (each (n, c)), in one filter
    call: each is padded as that function pads it (odd reflection, then the filter's "nearest"
    extension; periodic when closed) to the kernel's reach and all are filtered end to end,
    so no kernel reaches into a neighbour. Equal to smoothing one by one."""
    if sigma <= 0 or not values:
        return list(values)
    from scipy import ndimage

    reach = int(4.0 * float(sigma) + 0.5)  # gaussian_filter1d's kernel radius (truncate = 4)
    blocks, where = [], []
    at = 0
    for v, is_closed in zip(values, closed):
        n = len(v)
        if n < 3:
            where.append(None)
            continue
        if is_closed:
            pad = reach
            block = v[np.arange(-pad, n + pad) % n]
        else:
            r = min(int(np.ceil(4 * sigma)), n - 1)
            pad = max(r, reach)
            head = 2 * v[:1] - v[r:0:-1]
            tail = 2 * v[-1:] - v[-2 : -r - 2 : -1]
            block = np.concatenate(
                [
                    np.repeat(head[:1], pad - r, axis=0),
                    head,
                    v,
                    tail,
                    np.repeat(tail[-1:], pad - r, axis=0),
                ]
            )
        blocks.append(block)
        where.append((at + pad, n))
        at += len(block)
    if not blocks:
        return list(values)
    out = ndimage.gaussian_filter1d(np.concatenate(blocks), sigma, axis=0, mode="nearest")
    return [v if w is None else out[w[0] : w[0] + w[1]] for v, w in zip(values, where)]


def _tangent(points: np.ndarray, near: float, far: float) -> np.ndarray:
    """Unit direction leaving ``points[0]`` along the polyline, measured between arc ``near..far``."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 1e-9:
        return np.zeros(2)
    far = min(far, s[-1])
    near = min(near, 0.5 * far)
    p0 = np.array([np.interp(near, s, points[:, c]) for c in range(2)])
    p1 = np.array([np.interp(far, s, points[:, c]) for c in range(2)])
    d = p1 - p0
    length = np.linalg.norm(d)
    return d / length if length > 1e-9 else np.zeros(2)


def _interp_rows(x: np.ndarray, xp: np.ndarray, fp: np.ndarray, n: np.ndarray) -> np.ndarray:
    """``np.interp(x[m], xp[m, :n[m]], fp[m, :n[m]])`` for every row m at once, with the same
    arithmetic as ``np.interp`` (the same bits); ``xp[m]`` non-decreasing, padded after ``n[m]``
    with anything, and ``0 <= x[m] <= xp[m, n[m] - 1]`` (no extrapolation here)."""
    rows = np.arange(len(x))
    col = np.arange(xp.shape[1])[None, :]
    j = ((xp <= x[:, None]) & (col < n[:, None])).sum(axis=1) - 1  # xp[j] <= x < xp[j + 1]
    last = j >= n - 1
    j1 = np.minimum(j + 1, xp.shape[1] - 1)
    x0, x1, y0, y1 = xp[rows, j], xp[rows, j1], fp[rows, j], fp[rows, j1]
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = (y1 - y0) / (x1 - x0)
        out = slope * (x - x0) + y0
        bad = np.isnan(out)
        if bad.any():  # np.interp then tries the other end, then a flat segment's value
            out = np.where(bad, slope * (x - x1) + y1, out)
            out = np.where(np.isnan(out) & (y0 == y1), y0, out)
    return np.where(last | (x0 == x), y0, out)


def _tangents(polylines: list[np.ndarray], near: float, far: float) -> np.ndarray:
    """:func:`_tangent` of every polyline at once, (m, 2) (the same bits as one call each)."""
    m = len(polylines)
    if m == 0:
        return np.zeros((0, 2))
    n = np.array([len(p) for p in polylines])
    width = int(n.max())
    pts = np.empty((m, width, 2))
    for i, p in enumerate(polylines):
        pts[i, : n[i]] = p
        pts[i, n[i] :] = p[-1]
    seg = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    s = np.concatenate([np.zeros((m, 1)), np.cumsum(seg, axis=1)], axis=1)
    total = s[np.arange(m), n - 1]
    f = np.minimum(far, total)
    a = np.minimum(near, 0.5 * f)
    p0 = np.column_stack([_interp_rows(a, s, pts[:, :, c], n) for c in range(2)])
    p1 = np.column_stack([_interp_rows(f, s, pts[:, :, c], n) for c in range(2)])
    d = p1 - p0
    # np.linalg.norm of one vector is sqrt(v.dot(v)) (BLAS: not the bits of a row-wise norm).
    length = np.sqrt(np.array([v.dot(v) for v in d]))
    ok = (length > 1e-9) & (total > 1e-9)
    out = np.zeros((m, 2))
    out[ok] = d[ok] / length[ok, None]
    return out


@functools.lru_cache(maxsize=64)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.triu_indices(n, 1)`` (read-only, cached: every junction asks for a small n)."""
    iu, ju = np.triu_indices(n, 1)
    iu.setflags(write=False)
    ju.setflags(write=False)
    return iu, ju


def _centres(pixels: np.ndarray) -> np.ndarray:
    """(row, col) → (x, y) pixel-centre coordinates."""
    return np.column_stack([pixels[:, 1] + 0.5, pixels[:, 0] + 0.5]).astype(np.float64)


def _half_widths(
    ink: np.ndarray, mask: np.ndarray, skel: np.ndarray, extra: np.ndarray | None = None
) -> np.ndarray:
    """Half stroke width (px) on the skeleton pixels (and the ``extra`` (n, 2) (row, col)
    pixels); 0.5 elsewhere.

    The distance transform gives ``edt − ½`` (see the module docstring), but thresholding loses
    the sub-pixel part: a 1.2 px and a 1.9 px line both threshold to two pixel rows. An
    anti-aliased stroke of width w deposits w units of ink per pixel of length, so the ink in a
    window divided by the skeleton length in it measures w to a fraction of a pixel; it is
    trusted within ±½ px of the distance-transform estimate (ends, junctions and neighbouring
    strokes disturb it).

    Only the pixels asked for are evaluated (a drawing is mostly paper): the distance to the
    nearest paper pixel by a k-d tree of the paper pixels that touch ink (the nearest paper
    pixel of an ink pixel always does), the window sums from summed-area tables of the ink's
    box (``uniform_filter``'s reflection at the frame's edges included).
    """
    from scipy import ndimage
    from scipy.spatial import cKDTree

    out = np.full(mask.shape, 0.5)
    box = _bbox(mask, 1)
    if box is None:
        return out
    hh, ww = mask.shape
    sk_r, sk_c = np.nonzero(skel)
    q_r, q_c = sk_r, sk_c
    if extra is not None and len(extra):
        q_r = np.concatenate([sk_r, np.asarray(extra)[:, 0]]).astype(np.int64)
        q_c = np.concatenate([sk_c, np.asarray(extra)[:, 1]]).astype(np.int64)
    if q_r.size == 0:
        return out
    # Distance to the nearest paper pixel (centre to centre), as distance_transform_edt(mask).
    r0, r1, c0, c1 = box
    sub = mask[r0:r1, c0:c1]
    near = np.zeros_like(sub)  # paper with an ink 4-neighbour (inside the frame)
    near[1:, :] |= sub[:-1, :]
    near[:-1, :] |= sub[1:, :]
    near[:, 1:] |= sub[:, :-1]
    near[:, :-1] |= sub[:, 1:]
    near &= ~sub
    pr, pc = np.nonzero(near)
    if pr.size:
        tree = cKDTree(np.column_stack([pr + r0, pc + c0]).astype(np.float64))
        edt, _ = tree.query(np.column_stack([q_r, q_c]).astype(np.float64))
        edt = np.where(mask[q_r, q_c], edt, 0.0)
    else:  # no paper at all: the frame is ink
        edt = ndimage.distance_transform_edt(mask)[q_r, q_c]
    coarse = np.maximum(edt - 0.5, 0.5)
    on = coarse[: sk_r.size]
    win = int(2 * np.ceil(np.median(on) if on.size else 1.0) + 5)
    half = win // 2
    # Window sums at the query pixels: ink on the mask grown by one pixel (4-neighbours), and
    # skeleton length (½ of each incident edge). Box with ``half`` px of margin, reflected
    # ("reflect": d c b a | a b c d) where it meets the frame's edge, then integral images.
    r0, r1, c0, c1 = _bbox(mask, half + 2)
    m = mask[r0:r1, c0:c1]
    grown = m.copy()
    grown[1:, :] |= m[:-1, :]
    grown[:-1, :] |= m[1:, :]
    grown[:, 1:] |= m[:, :-1]
    grown[:, :-1] |= m[:, 1:]
    # the frame's edge is not dilated across (binary_dilation's border is paper)
    mass = np.where(grown, ink[r0:r1, c0:c1], 0.0)
    sk = skel[r0:r1, c0:c1]
    h, w = sk.shape
    pix, a, b = _pixel_edges(sk)
    seg = np.where((a // w != b // w) & (a % w != b % w), np.sqrt(2.0), 1.0)
    length = np.bincount(a, 0.5 * seg, minlength=h * w) + np.bincount(b, 0.5 * seg, minlength=h * w)
    lonely = np.bincount(np.concatenate([a, b]), minlength=h * w)[pix] == 0
    length[pix[lonely]] = 1.0
    pads = (
        (half if r0 == 0 else 0, half if r1 == hh else 0),
        (half if c0 == 0 else 0, half if c1 == ww else 0),
    )

    def window_sums(values: np.ndarray) -> np.ndarray:
        v = np.asarray(values, dtype=np.float64)
        v = np.pad(v, pads, mode="symmetric") if any(map(any, pads)) else v
        sat = np.zeros((v.shape[0] + 1, v.shape[1] + 1))
        np.cumsum(np.cumsum(v, axis=0), axis=1, out=sat[1:, 1:])
        y = q_r - r0 + pads[0][0]
        x = q_c - c0 + pads[1][0]
        ya, yb = y - half, y + half + 1
        xa, xb = x - half, x + half + 1
        return sat[yb, xb] - sat[ya, xb] - sat[yb, xa] + sat[ya, xa]

    fine = 0.5 * window_sums(mass) / np.maximum(window_sums(length.reshape(h, w)), 1e-6 * win * win)
    out[q_r, q_c] = np.clip(fine, np.maximum(coarse - 0.5, 0.5), coarse + 0.5)
    return out


def vectorise(
    drawing: np.ndarray,
    threshold: float = 0.5,
    spur_length: float = 2.0,
    max_turn: float = 50.0,
    smooth: float = 1.5,
    min_length: float = 3.0,
    tangent_span: tuple[float, float] = (2.0, 8.0),
) -> list[Stroke]:
    """Vector strokes of a raster line drawing.

    Parameters
    ----------
    drawing : (H, W) float, ink = 1 (DESIGN §4)
    threshold : ink level that counts as line
    spur_length : branches with a free end shorter than this (px) plus the local stroke radius,
        hanging off a junction of three or more branches, are removed
    max_turn : largest turn (degrees) a stroke may take through a junction of three or more
        branches (where only two branches meet they are always joined: a corner)
    smooth : Gaussian sigma (in skeleton pixels) of position and width smoothing; 0 disables
    min_length : strokes shorter than this (px) are dropped
    tangent_span : arc range (px from the junction) over which a branch's tangent is measured

    Returns
    -------
    list of :class:`Stroke` (``family="vectorised"``, ``id`` "v0", "v1", … in tracing order);
    closed strokes repeat their first point at the end.

    Raises
    ------
    DrawingError : the drawing is not (H, W), or has no ink above ``threshold``.
    """

    ink = np.asarray(drawing, dtype=np.float32)
    if ink.ndim != 2:
        raise DrawingError(f"a drawing is an (H, W) array; got shape {ink.shape}")
    mask = ink >= threshold
    if not mask.any():
        raise DrawingError(
            f"the drawing has no ink at or above {threshold:g} (max {float(ink.max()):.3g}); "
            "nothing to vectorise — check the file or lower the threshold"
        )
    skel = thin(mask)
    graph = skeleton_graph(skel)
    jpix = (
        np.column_stack(
            [
                np.clip(np.rint(graph.junctions[:, 0]).astype(int), 0, ink.shape[0] - 1),
                np.clip(np.rint(graph.junctions[:, 1]).astype(int), 0, ink.shape[1] - 1),
            ]
        )
        if len(graph.junctions)
        else None
    )
    half_width = _half_widths(ink, mask, skel, jpix)
    edt = half_width  # junction radii below use the same estimate
    # Every branch's pixel centres and radii at once (split back per branch: views).
    if graph.branches:
        pixels = np.concatenate(graph.branches)
        cut = np.cumsum([len(p) for p in graph.branches])[:-1]
        branches = np.split(_centres(pixels), cut)
        radius = np.split(half_width[pixels[:, 0], pixels[:, 1]], cut)
    else:
        branches, radius = [], []
    ends = graph.ends.copy()
    ends_of = ends.tolist()  # [[start junction, end junction], ...] as Python ints (−1: free)
    closed = graph.closed
    n_junctions = len(graph.junctions)
    jxy = graph.junctions[:, ::-1] + 0.5 if n_junctions else np.zeros((0, 2))
    jr = (
        np.maximum(
            edt[
                np.clip(np.rint(graph.junctions[:, 0]).astype(int), 0, ink.shape[0] - 1),
                np.clip(np.rint(graph.junctions[:, 1]).astype(int), 0, ink.shape[1] - 1),
            ],
            0.5,
        )
        if n_junctions
        else np.zeros(0)
    )
    alive = np.ones(len(branches), bool)

    def valence() -> np.ndarray:
        live_ends = ends[alive].ravel()
        return np.bincount(live_ends[live_ends >= 0], minlength=n_junctions)

    pruned: dict[int, list[np.ndarray]] = {}  # junction → free ends of its removed spurs
    joint = jxy.copy()  # where strokes passing a junction go through it
    # Spur pruning (two passes: removing a spur can expose no new one of the same junction).
    one_free = (ends[:, 0] >= 0) != (ends[:, 1] >= 0)
    for _ in range(2):
        val = valence()
        removed = False
        for k in np.flatnonzero(alive & one_free & ~closed).tolist():  # branches with one free end
            e0, e1 = ends_of[k]
            j = e0 if e0 >= 0 else e1
            if val[j] < 3:
                continue
            pts = branches[k]
            length = float(np.linalg.norm(np.diff(np.vstack([pts, jxy[j]]), axis=0), axis=1).sum())
            if length < spur_length + jr[j]:
                alive[k] = False
                val[j] -= 1
                removed = True
                pruned.setdefault(int(j), []).append(pts[-1] if e0 >= 0 else pts[0])
        if not removed:
            break

    # Tangent-continuity pairing at every junction: link[(branch, side)] = (branch, side).
    link: dict[tuple[int, int], tuple[int, int]] = {}
    cos_max = np.cos(np.radians(max_turn))
    by_junction: dict[int, list[tuple[int, int]]] = {}
    for k in np.flatnonzero(alive).tolist():
        for side in (0, 1):
            j = ends_of[k][side]
            if j >= 0:
                by_junction.setdefault(j, []).append((k, side))
    paired = [(j, members) for j, members in by_junction.items() if len(members) >= 2]
    # Every branch's tangent leaving its junction, in one batch. Only a branch's first pixels
    # are read: consecutive pixels are ≥ 1 px apart, so ``reach`` of them span more than the
    # tangent's far end (the arc is cut at its length when shorter, the same either way).
    reach = int(np.ceil(tangent_span[1])) + 2
    legs = [
        np.vstack([jxy[j], branches[k][:reach] if side == 0 else branches[k][::-1][:reach]])
        for j, members in paired
        for k, side in members
    ]
    all_dirs = _tangents(legs, *tangent_span)
    first_leg = np.cumsum([0] + [len(members) for _, members in paired])
    for (j, members), d0 in zip(paired, first_leg[:-1]):
        dirs = all_dirs[d0 : d0 + len(members)]
        straight = -(dirs @ dirs.T)  # 1 = straight through the junction
        iu, ju = _pairs(len(members))
        score = straight[iu, ju]
        used = [False] * len(members)
        # Two branches left (after pruning) meet at a corner, not a junction: always joined.
        # A spur pruned there that points out of the corner is its tip (thinning pulls a sharp
        # corner's skeleton inwards and leaves the tip as a spur): the stroke goes through it.
        limit = cos_max if len(members) > 2 else -np.inf
        if len(members) == 2 and j in pruned:
            inward = dirs.sum(axis=0)
            if np.linalg.norm(inward) > 1e-6:
                inward /= np.linalg.norm(inward)
                tips = np.array(pruned[j])
                out = tips - jxy[j]
                norm = np.maximum(np.linalg.norm(out, axis=1), 1e-9)
                along = -(out @ inward) / norm
                best = int(np.argmax(along))
                if along[best] > 0.5:
                    joint[j] = tips[best]
        iu_, ju_, score_ = iu.tolist(), ju.tolist(), score.tolist()
        for p in np.argsort(-score, kind="stable").tolist():
            if score_[p] < limit:
                break
            u, v = iu_[p], ju_[p]
            if used[u] or used[v]:
                continue
            used[u] = used[v] = True
            link[members[u]] = members[v]
            link[members[v]] = members[u]

    # Walk the linked branches into strokes.
    visited = np.zeros(len(branches), bool)
    walks: list[tuple[list[tuple[int, bool]], bool]] = []

    def walk(k: int, forward: bool) -> tuple[list[tuple[int, bool]], bool]:
        seq = []
        cur, fwd = k, forward
        while True:
            visited[cur] = True
            seq.append((cur, fwd))
            nxt = link.get((cur, 1 if fwd else 0))
            if nxt is None:
                return seq, False
            nk, nside = nxt
            if visited[nk]:
                return seq, nk == k
            cur, fwd = nk, nside == 0

    # Open walks start at branch ends with no link.
    for k in np.flatnonzero(alive).tolist():
        if visited[k]:
            continue
        for side in (0, 1):
            if (k, side) not in link:
                walks.append(walk(k, side == 0))
                break
    for k in np.flatnonzero(alive & ~visited).tolist():  # what remains: closed through junctions
        walks.append(walk(k, True))

    strokes: list[Stroke] = []
    chains: list[tuple[np.ndarray, bool]] = []
    for seq, through_loop in walks:
        pts_parts, rad_parts = [], []
        for k, fwd in seq:
            pts, rad = branches[k], radius[k]
            if not fwd:
                pts, rad = pts[::-1], rad[::-1]
            j_in = ends_of[k][0 if fwd else 1]
            if j_in >= 0:
                pts_parts.append(joint[j_in][None])
                rad_parts.append(jr[j_in : j_in + 1])
            pts_parts.append(pts)
            rad_parts.append(rad)
        k_last, fwd_last = seq[-1]
        j_out = ends_of[k_last][1 if fwd_last else 0]
        if j_out >= 0 and not through_loop:
            pts_parts.append(joint[j_out][None])
            rad_parts.append(jr[j_out : j_out + 1])
        pts = np.vstack(pts_parts)
        rad = np.concatenate(rad_parts)
        is_closed = through_loop or (len(seq) == 1 and closed[seq[0][0]])
        if is_closed and len(pts) > 1 and same_point(pts[0], pts[-1]):
            pts, rad = pts[:-1], rad[:-1]
        chains.append((np.column_stack([pts, rad]), bool(is_closed)))
    # Smoothing of positions and widths, all strokes in one filter call (_smooth_all).
    smoothed_all = _smooth_all([c for c, _ in chains], smooth, [z for _, z in chains])
    for (raw, is_closed), smoothed in zip(chains, smoothed_all):
        pts, rad = raw[:, :2], smoothed[:, 2]
        # Move no point by more than MAX_SHIFT: enough to flatten pixel staircases (≤ ½ px),
        # not enough to round off a sharp corner.
        shift = smoothed[:, :2] - pts
        norm = np.linalg.norm(shift, axis=1, keepdims=True)
        pts = pts + shift * np.minimum(1.0, MAX_SHIFT / np.maximum(norm, 1e-12))
        if is_closed:
            pts, rad = np.vstack([pts, pts[:1]]), np.concatenate([rad, rad[:1]])
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 0
        if length < min_length:
            continue
        strokes.append(Stroke(pts, 2.0 * rad, id=f"v{len(strokes)}", family="vectorised"))
    return strokes
