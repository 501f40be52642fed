"""Chain unordered segments that share end nodes into ordered polylines, vectorised.

Segments come from faces (zero crossings, nodes = the mesh edges their ends lie on) or from mesh edges
(boundaries, creases; nodes = vertices). A node with exactly two segments joins them; a node with one
segment, or with three or more (non-manifold edges, crease corners), ends every chain through it.

No Python loop over segments: each segment is split into two directed half-segments, the successor of
a half-segment arriving at a degree-2 node is the other half-segment leaving it, and pointer jumping
(list ranking, log₂ s rounds of numpy gathers) gives every half-segment its chain's last half-segment
and its distance to it. Cycles are cut at their smallest half-segment id (found by the same doubling)
and marked closed. Of the two directions of every chain the one whose last half-segment id is smaller
is kept, so the result is deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Chains", "chain_segments"]


@dataclass(frozen=True, eq=False)
class Chains:
    """Ordered chains of segments.

    Attributes
    ----------
    segment : (s,) int64
        Segment indices in chain order, chains one after another.
    reversed : (s,) bool
        True where the segment is walked from its end 1 to its end 0.
    offsets : (c + 1,) int64
        Chain ``i`` is ``segment[offsets[i]:offsets[i + 1]]``.
    closed : (c,) bool
        Chains whose last segment ends where the first begins.
    """

    segment: np.ndarray
    reversed: np.ndarray
    offsets: np.ndarray
    closed: np.ndarray

    def __len__(self) -> int:
        return len(self.closed)

    def point_ends(self) -> tuple[np.ndarray, np.ndarray]:
        """Where each polyline point comes from: ``(segment (p,), end (p,))`` with ``end`` 0 or 1.

        A chain of k segments has k + 1 points (for a closed chain the last repeats the first):
        the start end of every segment, then the finishing end of the last one.
        """
        n_chain = len(self.closed)
        counts = np.diff(self.offsets)
        start_end = self.reversed.astype(np.int64)  # end the walk leaves from
        last = self.offsets[1:] - 1
        # insert the last segment's finishing end after each chain
        total = len(self.segment) + n_chain
        seg = np.empty(total, np.int64)
        end = np.empty(total, np.int64)
        point_offsets = self.offsets + np.arange(n_chain + 1)
        is_last_point = np.zeros(total, bool)
        is_last_point[point_offsets[1:] - 1] = True
        seg[~is_last_point] = self.segment
        end[~is_last_point] = start_end
        seg[is_last_point] = self.segment[last]
        end[is_last_point] = 1 - start_end[last]
        del counts
        return seg, end

    @property
    def point_offsets(self) -> np.ndarray:
        """``(c + 1,)`` offsets of each chain's points in :meth:`point_ends` order."""
        return self.offsets + np.arange(len(self.closed) + 1)


def _jump_to_end(nxt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For successor array ``nxt`` (−1 = end), the last element and distance to it of every element.

    Elements on cycles get a last element that is not an end (``nxt[last] >= 0``).
    """
    h = len(nxt)
    idx = np.arange(h)
    ends = nxt < 0
    ptr = np.where(ends, idx, nxt)
    dist = (~ends).astype(np.int64)
    rounds = max(1, int(np.ceil(np.log2(max(h, 2)))) + 1)
    for _ in range(rounds):
        dist = dist + dist[ptr]
        ptr = ptr[ptr]
        # cycles never reach a fixed point; their distances are meaningless and recomputed later
    return ptr, dist


def chain_segments(nodes: np.ndarray) -> Chains:
    """Chain segments given the node ids of their two ends, ``nodes (s, 2)`` (any integers)."""
    nodes = np.asarray(nodes, dtype=np.int64)
    s = len(nodes)
    if s == 0:
        z = np.zeros(0, np.int64)
        return Chains(z, np.zeros(0, bool), np.zeros(1, np.int64), np.zeros(0, bool))
    # half-segment 2i leaves end 0 of segment i (towards end 1); 2i+1 leaves end 1.
    leave_node = nodes.ravel()  # node each half-segment leaves from
    order = np.argsort(leave_node, kind="stable")
    sorted_nodes = leave_node[order]
    first = np.ones(2 * s, bool)
    first[1:] = sorted_nodes[1:] != sorted_nodes[:-1]
    starts = np.flatnonzero(first)
    degree = np.diff(np.append(starts, 2 * s))
    pair = starts[degree == 2]
    h_a, h_b = order[pair], order[pair + 1]
    nxt = np.full(2 * s, -1, np.int64)
    # arriving at the node through h_a's segment is the reverse of h_a (h ^ 1); continue with h_b
    nxt[h_a ^ 1] = h_b
    nxt[h_b ^ 1] = h_a
    # segments whose two ends share a node (degenerate) must not link to themselves
    self_loop = nxt == (np.arange(2 * s) ^ 1)
    nxt[self_loop] = -1

    last, dist = _jump_to_end(nxt)
    on_cycle = nxt[last] >= 0
    closed_half = np.zeros(2 * s, bool)
    if on_cycle.any():
        # the smallest half-segment id of each cycle, by doubling min over successors
        idx = np.arange(2 * s)
        low = np.where(on_cycle, idx, -1)
        ptr = np.where(on_cycle, nxt, idx)
        rounds = max(1, int(np.ceil(np.log2(max(2 * s, 2)))) + 1)
        for _ in range(rounds):
            low = np.where(on_cycle, np.minimum(low, low[ptr]), low)
            ptr = ptr[ptr]
        # cut every cycle before its smallest element
        cut = on_cycle & (nxt == low)
        nxt = nxt.copy()
        nxt[cut] = -1
        closed_half = on_cycle
        last, dist = _jump_to_end(nxt)
    # keep the direction whose last half-segment id is smaller
    keep = last < last[np.arange(2 * s) ^ 1]
    h = np.flatnonzero(keep)
    order = np.lexsort((-dist[h], last[h]))
    h = h[order]
    chain_id = last[h]
    new_chain = np.ones(len(h), bool)
    new_chain[1:] = chain_id[1:] != chain_id[:-1]
    offsets = np.append(np.flatnonzero(new_chain), len(h)).astype(np.int64)
    closed = closed_half[h[offsets[:-1]]]
    return Chains(segment=h >> 1, reversed=(h & 1).astype(bool), offsets=offsets, closed=closed)
