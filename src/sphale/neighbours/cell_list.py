r"""O(N) cell-linked-list neighbour search producing a CSR list with a Verlet skin.

Particle j is a neighbour of query particle i (i < n_query, j < n_total, j != i) when

.. math:: |x_i - x_j| < \kappa h_{ij} + s, \qquad h_{ij} = (h_i + h_j)/2

where s is the skin length. The list stays valid while no particle has moved more
than s/2 since it was built. Periodic boxes and walls are handled by ghost
particles placed in ``[n_query, n_total)`` before the build, so the search itself
is non-periodic. The list is a deterministic function of the positions and the
particle order (same input, same list), which is what a bit-for-bit restart needs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._numba import njit, pnjit, prange


@dataclass
class NeighbourList:
    """CSR neighbour list: neighbours of i are ``idx[ptr[i]:ptr[i+1]]``."""

    ptr: np.ndarray  # (n_query + 1,) int64
    idx: np.ndarray  # (n_pairs,) int32
    n_query: int
    n_total: int
    skin: float

    @property
    def n_pairs(self) -> int:
        return int(self.ptr[-1])


def _offsets(dim):
    grids = np.meshgrid(*([np.array([-1, 0, 1])] * dim), indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1).astype(np.int64)


@njit
def _bin(x, n_total, lo, cell, ncell):
    """Counting sort of particles into cells. Returns (cell coordinate per particle, sorted ids, cell starts)."""
    dim = x.shape[0]
    ccoord = np.empty((dim, n_total), dtype=np.int64)
    flat = np.empty(n_total, dtype=np.int64)
    n_cells = 1
    for k in range(dim):
        n_cells *= ncell[k]
    counts = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(n_total):
        f = 0
        stride = 1
        for k in range(dim):
            c = int((x[k, i] - lo[k]) / cell)
            if c < 0:
                c = 0
            elif c >= ncell[k]:
                c = ncell[k] - 1
            ccoord[k, i] = c
            f += c * stride
            stride *= ncell[k]
        flat[i] = f
        counts[f + 1] += 1
    for c in range(n_cells):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    order = np.empty(n_total, dtype=np.int64)
    for i in range(n_total):  # stable: particles keep their order inside a cell
        order[fill[flat[i]]] = i
        fill[flat[i]] += 1
    return ccoord, order, counts


@pnjit
def _search(x, h, n_query, ccoord, order, start, ncell, offsets, kappa, skin, counts, ptr, idx, fill):
    """Count (fill=False) or write (fill=True) the neighbours of each query particle."""
    dim = x.shape[0]
    n_off = offsets.shape[0]
    for i in prange(n_query):
        cnt = 0
        pos = ptr[i] if fill else 0
        for o in range(n_off):
            f = 0
            stride = 1
            inside = True
            for k in range(dim):
                c = ccoord[k, i] + offsets[o, k]
                if c < 0 or c >= ncell[k]:
                    inside = False
                    break
                f += c * stride
                stride *= ncell[k]
            if not inside:
                continue
            for s in range(start[f], start[f + 1]):
                j = order[s]
                if j == i:
                    continue
                r2 = 0.0
                for k in range(dim):
                    d = x[k, i] - x[k, j]
                    r2 += d * d
                rc = kappa * 0.5 * (h[i] + h[j]) + skin
                if r2 < rc * rc:
                    if fill:
                        idx[pos + cnt] = j
                    cnt += 1
        if not fill:
            counts[i] = cnt


@njit
def _sort_rows(ptr, idx):
    # neighbours in increasing index: a canonical order, independent of the cell layout
    for i in range(ptr.shape[0] - 1):
        row = idx[ptr[i] : ptr[i + 1]]
        row.sort()


def cell_size(h, n_total, kappa, skin):
    return kappa * float(h[:n_total].max()) + skin


def build_neighbours(x, h, n_query, n_total, kappa, skin) -> NeighbourList:
    """Build the CSR list of the ``n_query`` first particles among the ``n_total`` first ones.

    Parameters
    ----------
    x : (dim, cap) float64 positions; h : (cap,) smoothing lengths
    kappa : support radius in units of h; skin : absolute skin length
    """
    dim = x.shape[0]
    xs = np.ascontiguousarray(x[:, :n_total])
    hs = np.ascontiguousarray(h[:n_total])
    if n_query == 0 or n_total == 0:
        return NeighbourList(np.zeros(n_query + 1, np.int64), np.zeros(0, np.int32), n_query, n_total, skin)
    lo = xs.min(axis=1)
    hi = xs.max(axis=1)
    cell = cell_size(hs, n_total, kappa, skin)
    ncell = np.maximum(((hi - lo) / cell).astype(np.int64) + 1, 1)
    # guard against a degenerate spread (one particle far away): cap the cell count
    while np.prod(ncell.astype(np.float64)) > 8 * n_total + 64:
        cell *= 1.5
        ncell = np.maximum(((hi - lo) / cell).astype(np.int64) + 1, 1)
    ccoord, order, start = _bin(xs, n_total, lo, cell, ncell)
    offsets = _offsets(dim)
    counts = np.zeros(n_query, dtype=np.int64)
    ptr = np.zeros(n_query + 1, dtype=np.int64)
    dummy = np.zeros(1, dtype=np.int32)
    _search(xs, hs, n_query, ccoord, order, start, ncell, offsets, kappa, skin, counts, ptr, dummy, False)
    np.cumsum(counts, out=ptr[1:])
    idx = np.empty(int(ptr[-1]), dtype=np.int32)
    _search(xs, hs, n_query, ccoord, order, start, ncell, offsets, kappa, skin, counts, ptr, idx, True)
    _sort_rows(ptr, idx)
    return NeighbourList(ptr, idx, n_query, n_total, skin)


def cell_order(x, h, n, kappa, skin) -> np.ndarray:
    """Permutation that sorts the first n particles by cell (stable), for cache locality."""
    if n == 0:
        return np.zeros(0, np.int64)
    xs = np.ascontiguousarray(x[:, :n])
    lo = xs.min(axis=1)
    hi = xs.max(axis=1)
    cell = cell_size(h, n, kappa, skin)
    ncell = np.maximum(((hi - lo) / cell).astype(np.int64) + 1, 1)
    while np.prod(ncell.astype(np.float64)) > 8 * n + 64:
        cell *= 1.5
        ncell = np.maximum(((hi - lo) / cell).astype(np.int64) + 1, 1)
    _, order, _ = _bin(xs, n, lo, cell, ncell)
    return order


@pnjit
def _count_close(x, h, n_query, ptr, idx, kappa, margin, counts):
    dim = x.shape[0]
    for i in prange(n_query):
        c = 0
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            r2 = 0.0
            for a in range(dim):
                d = x[a, i] - x[a, j]
                r2 += d * d
            rc = kappa * 0.5 * (h[i] + h[j]) + margin
            if r2 < rc * rc:
                c += 1
        counts[i] = c


@pnjit
def _fill_close(x, h, n_query, ptr, idx, kappa, margin, ptr2, idx2):
    dim = x.shape[0]
    for i in prange(n_query):
        c = ptr2[i]
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            r2 = 0.0
            for a in range(dim):
                d = x[a, i] - x[a, j]
                r2 += d * d
            rc = kappa * 0.5 * (h[i] + h[j]) + margin
            if r2 < rc * rc:
                idx2[c] = j
                c += 1


def close_pairs(nl: NeighbourList, x, h, kappa, margin) -> NeighbourList:
    """The sub-list of pairs closer than ``kappa h_ij + margin`` at positions ``x``.

    Built once per time step with ``margin`` >= twice the largest displacement
    within the step, it holds every pair that can interact during the step and
    spares the Verlet skin's extra pairs to each of the step's passes.
    """
    n = nl.n_query
    counts = np.zeros(n, dtype=np.int64)
    _count_close(x, h, n, nl.ptr, nl.idx, kappa, margin, counts)
    ptr2 = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr2[1:])
    idx2 = np.empty(int(ptr2[-1]), dtype=np.int32)
    _fill_close(x, h, n, nl.ptr, nl.idx, kappa, margin, ptr2, idx2)
    return NeighbourList(ptr2, idx2, n, nl.n_total, margin)
