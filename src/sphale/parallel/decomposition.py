r"""Domain decomposition by recursive coordinate bisection (RCB).

The ranks ``[0, P)`` are split into ``[0, P//2)`` and ``[P//2, P)``; the particles by a plane
normal to the longest axis of their bounding box, placed so that the weight on each side is in
proportion to its ranks (a weighted median, found by bisection on the coordinate); and so on
down to one rank per box. The weight of a particle is its number of neighbour pairs (the cost
of a step grows with the pairs, not the particles: refinement makes them uneven), or 1 before
any neighbour list exists.

The result, :class:`Decomposition`, is a tree of cuts (the same on every rank) and one box per
rank (the outer sides at +-inf: a particle leaving the particles' bounding box stays with the
rank at that side). ``owner(x)`` descends the tree. The bisection reads only sums of weights,
so it runs on the particles of one process (all of them, at the start of a run) or on the
particles spread over the ranks (``reduce`` = a sum over the ranks), with the same result.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: bisection steps of each cut: the cut position to 2^-48 of the box extent
_BISECTIONS = 48


@dataclass
class Decomposition:
    """RCB tree: node k splits along ``axis[k]`` at ``cut[k]`` (x < cut: child ``left[k]``);
    a leaf (``axis[k] = -1``) is rank ``leaf_rank[k]``. ``lo``, ``hi``: (size, dim) rank boxes."""

    axis: np.ndarray
    cut: np.ndarray
    left: np.ndarray
    right: np.ndarray
    leaf_rank: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def owner(self, x: np.ndarray) -> np.ndarray:
        """The rank whose box holds each position of ``x`` (dim, n)."""
        n = x.shape[1]
        node = np.zeros(n, dtype=np.int64)
        cols = np.arange(n)
        while True:
            ax = self.axis[node]
            inner = ax >= 0
            if not inner.any():
                return self.leaf_rank[node]
            k = node[inner]
            go_left = x[ax[inner], cols[inner]] < self.cut[k]
            node[inner] = np.where(go_left, self.left[k], self.right[k])


def rcb(x: np.ndarray, size: int, weight: np.ndarray | None = None, comm=None) -> Decomposition:
    """Recursive coordinate bisection of the positions ``x`` (dim, n) into ``size`` boxes.

    ``comm`` (a :class:`.comm.Comm`): the particles are spread over its ranks, and every rank
    gets the same tree; None: they are all here.
    """
    dim, n = x.shape
    w = np.ones(n) if weight is None else np.asarray(weight, float)

    def reduce(a):
        return np.asarray(a, float) if comm is None else comm.sum_array(a)

    def reduce_max(a):
        return np.asarray(a, float) if comm is None else comm.max_array(a)

    axis, cut, left, right, leaf_rank = [], [], [], [], []
    lo_box = np.full((size, dim), -np.inf)
    hi_box = np.full((size, dim), np.inf)

    def new_node():
        for lst in (axis, cut, left, right, leaf_rank):
            lst.append(-1)
        return len(axis) - 1

    # breadth first: every node of a level bisected at once (one reduction per bisection step)
    root = new_node()
    level = [(root, 0, size, np.full(dim, -np.inf), np.full(dim, np.inf), np.arange(n))]
    while level:
        split = [nd for nd in level if nd[2] - nd[1] > 1]
        for node, r0, r1, lo, hi, sel in level:
            if r1 - r0 == 1:
                leaf_rank[node] = r0
                lo_box[r0], hi_box[r0] = lo, hi
        if not split:
            break
        m = len(split)
        # bounding boxes of the nodes' particles: the axis to cut and the bisection's bracket
        bb = np.full((2, m, dim), -np.inf)  # (-min, max) of each node's particles
        for k, (_, _, _, _, _, sel) in enumerate(split):
            if sel.size:
                bb[0, k] = -x[:, sel].min(axis=1)
                bb[1, k] = x[:, sel].max(axis=1)
        bb = reduce_max(bb)
        b_lo, b_hi = -bb[0], bb[1]
        empty = ~np.isfinite(b_lo).all(axis=1)
        b_lo[empty], b_hi[empty] = 0.0, 0.0
        ax = np.argmax(b_hi - b_lo, axis=1)
        tot = reduce(np.array([w[sel].sum() for *_, sel in split]))
        frac = np.array([((r1 - r0) // 2) / (r1 - r0) for _, r0, r1, *_ in split])
        a = b_lo[np.arange(m), ax].copy()
        b = b_hi[np.arange(m), ax].copy()
        coords = [x[ax[k], sel] for k, (*_, sel) in enumerate(split)]
        for _ in range(_BISECTIONS):
            c = 0.5 * (a + b)
            below = reduce(np.array([w[sel][coords[k] < c[k]].sum() for k, (*_, sel) in enumerate(split)]))
            low = below < frac * tot
            a = np.where(low, c, a)
            b = np.where(low, b, c)
        # the cut on the upper bracket: the weight below it is at least the target
        c_final = b
        nxt = []
        for k, (node, r0, r1, lo, hi, sel) in enumerate(split):
            rm = r0 + (r1 - r0) // 2
            axis[node], cut[node] = int(ax[k]), float(c_final[k])
            lnode, rnode = new_node(), new_node()
            left[node], right[node] = lnode, rnode
            go = coords[k] < c_final[k]
            hi_l = hi.copy()
            hi_l[ax[k]] = c_final[k]
            lo_r = lo.copy()
            lo_r[ax[k]] = c_final[k]
            nxt.append((lnode, r0, rm, lo.copy(), hi_l, sel[go]))
            nxt.append((rnode, rm, r1, lo_r, hi.copy(), sel[~go]))
        level = nxt
    return Decomposition(np.array(axis, np.int64), np.array(cut, float), np.array(left, np.int64),
                         np.array(right, np.int64), np.array(leaf_rank, np.int64), lo_box, hi_box)

