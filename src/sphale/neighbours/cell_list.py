r"""O(N) cell-linked-list neighbour search producing a CSR list with a Verlet skin.

Particle j is a neighbour of query particle i (i < n_query, j < n_total, j != i) when

.. math:: |x_i - x_j| < \kappa h_{ij} + s, \qquad h_{ij} = (h_i + h_j)/2

where s is the skin length. A *half* list (``half=True``) keeps each unordered pair of
query particles once, in the row of its smaller index (j > i), and every query-ghost pair
(j >= n_query) in the row of the query particle: the pair-symmetric loops evaluate each
pair once (:func:`plan_blocks` prepares their deterministic partition). The list stays valid while no particle has moved more
than s/2 since it was built. Periodic boxes and walls are handled by ghost
particles placed in ``[n_query, n_total)`` before the build, so the search itself
is non-periodic. The list is a deterministic function of the positions and the
particle order (same input, same list), which is what a bit-for-bit restart needs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._numba import njit, pnjit, prange
from ..kernels.pair import pair_geometry


@dataclass
class NeighbourList:
    """CSR neighbour list: neighbours of i are ``idx[ptr[i]:ptr[i+1]]``."""

    ptr: np.ndarray  # (n_query + 1,) int64
    idx: np.ndarray  # (n_pairs,) int32
    n_query: int
    n_total: int
    skin: float
    half: bool = False  # rows hold j > i among query particles, plus every ghost j >= n_query

    @property
    def n_pairs(self) -> int:
        """Number of stored entries (a half list stores each query-query pair once)."""
        return int(self.ptr[-1])

    @property
    def n_interactions(self) -> int:
        """Number of ordered (i, j) entries of the equivalent full list over the query rows."""
        if not self.half:
            return self.n_pairs
        return 2 * self.n_pairs - _count_ghost_entries(self.ptr, self.idx, self.n_query)


def _offsets(dim):
    grids = np.meshgrid(*([np.array([-1, 0, 1])] * dim), indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1).astype(np.int64)


@njit(inline="always")
def cell_coord(xa, lo, cell, n):
    """The cell of coordinate ``xa`` along one axis: ``int((xa - lo) / cell)``, clamped to [0, n)."""
    c = int((xa - lo) / cell)
    if c < 0:
        return 0
    if c >= n:
        return n - 1
    return c


@njit
def bin_points(x, n_total, lo, cell, ncell):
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
            c = cell_coord(x[k, i], lo[k], cell, ncell[k])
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


@njit(inline="always")
def cell_run(cc, ncell, rows, o, start):
    """The candidates ``[lo, hi)`` of the cell order in row ``o`` of the 3^dim cells around cell
    ``cc``: the (up to) three cells along the first axis at the offsets ``rows[o]`` along the
    others, contiguous in the order of :func:`bin_points`; (0, 0) where the row leaves the grid."""
    dim = ncell.shape[0]
    a0 = cc[0] - 1 if cc[0] > 0 else 0
    b0 = cc[0] + 1 if cc[0] + 1 < ncell[0] else ncell[0] - 1
    f = 0
    stride = ncell[0]
    for k in range(1, dim):
        c = cc[k] + rows[o, k - 1]
        if c < 0 or c >= ncell[k]:
            return 0, 0
        f += c * stride
        stride *= ncell[k]
    return start[f + a0], start[f + b0 + 1]


#: the single-pass search's row slots may take this much memory (int32), else two passes: small
#: cases (2D up to ~30,000 particles, where a build weighs most) scan once; large ones keep the
#: two-scan build, whose peak memory is the list itself (the bench's bytes per particle)
SINGLE_PASS_BYTES = 8 * 2**20


@pnjit
def _search(x, h, order, n_query, ccoord, start, ncell, rows, kappa, skin, counts, ptr, idx, fill, half,
            row_cap):
    """Count (fill=False) or write (fill=True) the neighbours of each query particle.

    The candidates are read as contiguous runs of the cell order: the three cells along the
    first axis of each row of neighbour cells (``rows``: offsets along the other axes; :func:`cell_run`).
    ``half``: drop the query neighbours j < i (each query pair is kept in the row of its smaller index).
    ``row_cap > 0`` (with fill=False): also write the first ``row_cap`` neighbours of row i into
    ``idx[i * row_cap:]`` (the single-pass search of :func:`build_neighbours`).
    """
    dim = x.shape[0]
    for i in prange(n_query):
        cnt = 0
        pos = ptr[i] if fill else 0
        cc = ccoord[:, i]
        for o in range(rows.shape[0]):
            s0, s1 = cell_run(cc, ncell, rows, o, start)
            for s in range(s0, s1):
                j = order[s]
                if j == i or (half and j < i):
                    continue
                _, _, _, r2, _, reach2 = pair_geometry(x, h, i, j, kappa, skin, dim)
                if r2 < reach2:
                    if fill:
                        idx[pos + cnt] = j
                    elif cnt < row_cap:
                        idx[i * row_cap + cnt] = j
                    cnt += 1
        if not fill:
            counts[i] = cnt


@pnjit
def _pack_sorted_rows(scratch, row_cap, ptr, idx):
    """Row i of the CSR list from its slots ``scratch[i * row_cap:]``, sorted (as :func:`sort_rows`)."""
    for i in prange(ptr.shape[0] - 1):
        a = ptr[i]
        src = i * row_cap
        for k in range(ptr[i + 1] - a):
            j = scratch[src + k]
            m = a + k - 1
            while m >= a and idx[m] > j:
                idx[m + 1] = idx[m]
                m -= 1
            idx[m + 1] = j


@njit
def _max_candidates(start, ncell, rows):
    """The most particles in the 3^d cells around any cell: a bound on a row's length."""
    dim = ncell.shape[0]
    n_cells = start.shape[0] - 1
    best = 0
    cc = np.empty(dim, dtype=np.int64)
    for f in range(n_cells):
        rem = f  # the cell's coordinates
        for k in range(dim):
            cc[k] = rem % ncell[k]
            rem //= ncell[k]
        tot = 0
        for o in range(rows.shape[0]):
            s0, s1 = cell_run(cc, ncell, rows, o, start)
            tot += s1 - s0
        if tot > best:
            best = tot
    return best


def row_cap_hint(nl) -> int | None:
    """A ``row_cap`` for the next build of a list like ``nl``: its longest row, a quarter more."""
    if nl is None or nl.n_query == 0:
        return None
    return int(1.25 * int(np.diff(nl.ptr).max())) + 4


@pnjit
def sort_rows(ptr, idx):
    """Each row in increasing index: a canonical order, independent of the cell layout.

    Insertion sort: the rows come out of the search in runs of the cell order, mostly
    increasing already (dam break of 2,211 particles, 75,114 entries: 372 us against 640 us
    for ``row.sort()``, one thread).
    """
    for i in prange(ptr.shape[0] - 1):
        a = ptr[i]
        for k in range(a + 1, ptr[i + 1]):
            j = idx[k]
            m = k - 1
            while m >= a and idx[m] > j:
                idx[m + 1] = idx[m]
                m -= 1
            idx[m + 1] = j


def row_offsets(dim):
    """Offsets of the rows of neighbour cells along the axes after the first: (3^(dim-1), dim-1)."""
    if dim == 1:
        return np.zeros((1, 0), dtype=np.int64)
    return _offsets(dim - 1)


def cell_size(h, n_total, kappa, skin):
    return kappa * float(h[:n_total].max()) + skin


def _grid(xs, h, n, kappa, skin):
    """Lower corner, cell size and cell counts of the grid over the first n particles."""
    lo = xs.min(axis=1)
    hi = xs.max(axis=1)
    cell = cell_size(h, n, kappa, skin)
    ncell = np.maximum(((hi - lo) / cell).astype(np.int64) + 1, 1)
    # guard against a degenerate spread (one particle far away): cap the cell count
    while np.prod(ncell.astype(np.float64)) > 8 * n + 64:
        cell *= 1.5
        ncell = np.maximum(((hi - lo) / cell).astype(np.int64) + 1, 1)
    return lo, cell, ncell


def build_neighbours(x, h, n_query, n_total, kappa, skin, half=False, row_cap=None) -> NeighbourList:
    """Build the CSR list of the ``n_query`` first particles among the ``n_total`` first ones.

    Parameters
    ----------
    x : (dim, cap) float64 positions; h : (cap,) smoothing lengths
    kappa : support radius in units of h; skin : absolute skin length
    half : keep each pair of query particles once, in the row of the smaller index
        (module docstring); query-ghost pairs are all kept
    row_cap : expected longest row (e.g. the last list's, with a margin: :func:`row_cap_hint`);
        None: the bound of the cell occupancy

    While ``n_query * row_cap`` slots fit in ``SINGLE_PASS_BYTES``, one scan of the cells writes
    every row into its slots and the rows are packed and sorted in one more pass; otherwise
    (or when a row overflows its slots) the scan counts, and a second one fills the CSR list.
    The two give the same list. Jet at dx = B/30 (7,600 particles with the ghosts), one
    thread: search 7.9 -> 4.6 ms, sort 1.6 ms -> in the packing pass.
    """
    dim = x.shape[0]
    xs = np.ascontiguousarray(x[:, :n_total])
    hs = np.ascontiguousarray(h[:n_total])
    if n_query == 0 or n_total == 0:
        return NeighbourList(np.zeros(n_query + 1, np.int64), np.zeros(0, np.int32), n_query, n_total, skin,
                             half)
    lo, cell, ncell = _grid(xs, hs, n_total, kappa, skin)
    ccoord, order, start = bin_points(xs, n_total, lo, cell, ncell)
    rows = row_offsets(dim)
    counts = np.zeros(n_query, dtype=np.int64)
    ptr = np.zeros(n_query + 1, dtype=np.int64)
    args = (xs, hs, order, n_query, ccoord, start, ncell, rows, kappa, skin, counts, ptr)
    if row_cap is None:
        row_cap = int(_max_candidates(start, ncell, rows))  # a bound: every particle of the 3^d cells
    if 0 < n_query * row_cap * 4 <= SINGLE_PASS_BYTES:
        # one scan into rows of row_cap slots; a row that overflows them was counted all the same
        scratch = np.empty(n_query * row_cap, dtype=np.int32)
        _search(*args, scratch, False, half, row_cap)
        if int(counts.max()) <= row_cap:
            np.cumsum(counts, out=ptr[1:])
            idx = np.empty(int(ptr[-1]), dtype=np.int32)
            _pack_sorted_rows(scratch, row_cap, ptr, idx)
            return NeighbourList(ptr, idx, n_query, n_total, skin, half)
        del scratch  # the hint was short: the counts are right, fill as below
    else:
        _search(*args, np.zeros(1, dtype=np.int32), False, half, 0)
    np.cumsum(counts, out=ptr[1:])
    del counts
    idx = np.empty(int(ptr[-1]), dtype=np.int32)
    _search(*args, idx, True, half, 0)
    del args, ccoord, order, start, xs, hs  # peak memory: the temporaries go before the sort
    sort_rows(ptr, idx)
    return NeighbourList(ptr, idx, n_query, n_total, skin, half)


def cell_order(x, h, n, kappa, skin) -> np.ndarray:
    """Permutation that sorts the first n particles by cell (stable), for cache locality."""
    if n == 0:
        return np.zeros(0, np.int64)
    xs = np.ascontiguousarray(x[:, :n])
    lo, cell, ncell = _grid(xs, h, n, kappa, skin)
    # the axis with the most cells varies slowest: a pair (i, j > i) then spans at most two
    # slabs across the narrow extent, which keeps the windows of the pair blocks short
    axes = np.argsort(ncell, kind="stable")
    xs = np.ascontiguousarray(xs[axes])
    _, order, _ = bin_points(xs, n, lo[axes], cell, ncell[axes])
    return order


def level_ranges(level, active, n):
    """[(l, a, d, b)] for particles ordered by level, each level's active ones first.

    Level l holds the particles [a, b), of which [a, d) are active (in the pair loops) and
    [d, b) not (HAPR's dormant mothers). Raises if the order is not of that form.
    """
    lv = np.asarray(level[:n])
    out = []
    a = 0
    for l in np.unique(lv):
        b = a + int((lv == l).sum())
        d = a + int(active[a:b].sum())
        if not (np.all(lv[a:b] == l) and np.all(active[a:d]) and not np.any(active[d:b])):
            raise ValueError("particles are not ordered by level, active first (rebuild order)")
        out.append((int(l), a, d, b))
        a = b
    return out


def level_cell_order(x, h, n, level, active, kappa, skins) -> np.ndarray:
    """Permutation of the first n particles by level, then active first, then cell of the level's grid.

    ``skins[l]``: the skin of level l (a grid per level: a fine particle never scans the
    coarse grid's 2^dim-times larger cells). One level, all active: :func:`cell_order`.
    """
    lv = np.asarray(level[:n])
    act = np.asarray(active[:n], dtype=bool)
    parts = []
    for l in np.unique(lv):
        on = np.flatnonzero((lv == l) & act)
        if on.size:
            xs = np.ascontiguousarray(x[:, on])
            hs = np.ascontiguousarray(h[on])
            parts.append(on[cell_order(xs, hs, on.size, kappa, skins[int(l)])])
        parts.append(np.flatnonzero((lv == l) & ~act))
    return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)


def build_level_neighbours(x, h, level, n_real, n_total, ranges, kappa, skins, half=True, kind=None, skip_kind=-1) -> NeighbourList:
    """Same-level neighbour lists (a grid and a skin per level), joined into one CSR list.

    ``ranges`` from :func:`level_ranges`: the rows of level l's active particles [a, d) hold
    their level-l neighbours among [a, d) and the ghosts of level l; inactive rows are empty.
    The pair loops then run per level unchanged, and no pair joins two levels. With a single
    level this is :func:`build_neighbours` itself (the same list, entry for entry). With
    ``kind``, the ghosts of kind ``skip_kind`` are left out (a distributed run's halo holds
    other ranks' dormant mothers, which take part in no pair loop).
    """
    counts = np.zeros(n_real, dtype=np.int64)
    pieces = []
    glevel = np.asarray(level[n_real:n_total])
    if kind is not None:
        glevel = np.where(np.asarray(kind[n_real:n_total]) == skip_kind, -1, glevel)
    for l, a, d, _ in ranges:
        if d == a:
            continue
        gidx = n_real + np.flatnonzero(glevel == l)
        if a == 0 and d == n_real and gidx.size == n_total - n_real:
            nl = build_neighbours(x, h, n_real, n_total, kappa, skins[l], half)
            counts[:] = np.diff(nl.ptr)
            pieces.append(nl.idx)
            continue
        sub = np.concatenate([np.arange(a, d), gidx])
        xs = np.ascontiguousarray(x[:, sub])
        hs = np.ascontiguousarray(h[sub])
        nl = build_neighbours(xs, hs, d - a, sub.size, kappa, skins[l], half)
        counts[a:d] = np.diff(nl.ptr)
        pieces.append(sub[nl.idx].astype(np.int32))
    ptr = np.zeros(n_real + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr[1:])
    idx = np.concatenate(pieces) if pieces else np.zeros(0, np.int32)
    return NeighbourList(ptr, idx, n_real, n_total, float(max(skins)), half)


def rows_subset(nl: NeighbourList, a: int, d: int) -> NeighbourList:
    """The list ``nl`` with every row outside [a, d) emptied (HAPR's per-level time stepping:
    the pair loops of one level's step, unchanged, over that level's rows only).

    Same-level lists (:func:`build_level_neighbours`) hold, in the rows of level l, only
    level-l particles and level-l ghosts, so the subset is that level's complete computation.
    """
    ptr = np.empty_like(nl.ptr)
    ptr[: a + 1] = 0
    ptr[a : d + 1] = nl.ptr[a : d + 1] - nl.ptr[a]
    ptr[d + 1 :] = nl.ptr[d] - nl.ptr[a]
    return NeighbourList(ptr, nl.idx[nl.ptr[a] : nl.ptr[d]], nl.n_query, nl.n_total, nl.skin, nl.half)


@njit
def _count_ghost_entries(ptr, idx, n_query):
    c = 0
    for k in range(ptr[-1]):
        if idx[k] >= n_query:
            c += 1
    return c


@njit
def _expand_half(ptr, idx, n_query, ptr_full, idx_full):
    n = n_query
    counts = np.zeros(n, dtype=np.int64)
    for i in range(n):
        counts[i] += ptr[i + 1] - ptr[i]
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            if j < n:
                counts[j] += 1
    ptr_full[0] = 0
    for i in range(n):
        ptr_full[i + 1] = ptr_full[i] + counts[i]
    fill = ptr_full[:-1].copy()
    for i in range(n):  # mirrored entries j < i arrive in increasing i: rows stay sorted
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            if j < n:
                idx_full[fill[j]] = i
                fill[j] += 1
    for i in range(n):
        for k in range(ptr[i], ptr[i + 1]):
            idx_full[fill[i]] = idx[k]
            fill[i] += 1


def full_list(nl: NeighbourList) -> NeighbourList:
    """The full list (every ordered pair, sorted rows) equivalent to a half list; a full list as is."""
    if not nl.half:
        return nl
    n = nl.n_query
    n_full = nl.n_interactions
    ptr = np.zeros(n + 1, dtype=np.int64)
    idx = np.empty(n_full, dtype=np.int32)
    _expand_half(nl.ptr, nl.idx, n, ptr, idx)
    return NeighbourList(ptr, idx, n, nl.n_total, nl.skin, False)


@dataclass
class PairBlocks:
    """Deterministic partition of a half list for the pair-symmetric loops.

    Block c owns the rows (query particles) ``[start[c], start[c+1])`` and a private
    accumulation buffer of ``off[c+1] - off[c]`` rows for the particles
    ``[start[c], start[c] + off[c+1] - off[c])``: its own rows plus the *window* of later
    particles that its pairs reach (j > i, cell-sorted order keeps it short). A particle's
    total is the sum of the buffer rows of every block covering it, in increasing block
    order: a fixed summation order, whatever the number of threads. ``first[c]`` is the
    lowest block whose buffer reaches into block c.
    """

    start: np.ndarray  # (n_blocks + 1,) int64
    off: np.ndarray  # (n_blocks + 1,) int64
    first: np.ndarray  # (n_blocks,) int64

    @property
    def n_blocks(self) -> int:
        return self.first.size

    @property
    def n_rows(self) -> int:
        return int(self.off[-1])


@njit
def _row_reach(ptr, idx, lo, hi, n_query, reach):
    """reach[i]: the largest query index in row i (i itself when none is larger), lo <= i < hi."""
    for i in range(lo, hi):
        r = i
        for k in range(ptr[i + 1] - 1, ptr[i] - 1, -1):  # rows sorted: last query entry is the largest
            j = idx[k]
            if j < n_query:
                if j > r:
                    r = j
                break
        reach[i] = r


def _blocks_for(ptr, reach, lo, hi, n_blocks):
    """Blocks of rows [lo, hi) with about equal entry counts each."""
    total = int(ptr[hi] - ptr[lo])
    targets = ptr[lo] + (np.arange(1, n_blocks) * (total / n_blocks)).astype(np.int64)
    cuts = np.searchsorted(ptr[lo + 1:hi + 1], targets, side="left") + 1 + lo
    start = np.concatenate([[lo], np.clip(cuts, lo, hi), [hi]]).astype(np.int64)
    start = np.maximum.accumulate(start)
    ends = np.empty(n_blocks, dtype=np.int64)
    for c in range(n_blocks):
        a, b = start[c], start[c + 1]
        ends[c] = max(b, int(reach[a:b].max()) + 1) if b > a else b
    off = np.concatenate([[0], np.cumsum(ends - start[:-1])]).astype(np.int64)
    first = np.empty(n_blocks, dtype=np.int64)
    for c in range(n_blocks):
        cover = np.flatnonzero(ends[: c + 1] > start[c])
        first[c] = cover[0] if cover.size else c
    return PairBlocks(start, off, first)


def plan_blocks(nl: NeighbourList, max_blocks: int = 64, max_extra: float = 0.25,
                rows: tuple[int, int] | None = None) -> PairBlocks:
    """Split the rows of a half list into a power-of-two number of blocks of equal entry counts.

    The number of blocks is the largest power of two <= ``max_blocks`` whose windows add at
    most ``max_extra * n_query`` (at least 4096) buffer rows, and at most one block per 256
    rows; it depends on the list only (never on the thread count), so results are bitwise
    the same on any number of threads. ``rows`` = (lo, hi): the blocks cover those rows only
    (HAPR's per-level step, :func:`rows_subset`): the per-particle passes that loop over the
    blocks then visit one level's rows, not every particle's.
    """
    lo, hi = (0, nl.n_query) if rows is None else (int(rows[0]), int(rows[1]))
    n = hi - lo
    reach = np.arange(nl.n_query, dtype=np.int64)
    _row_reach(nl.ptr, nl.idx, lo, hi, nl.n_query, reach)
    n_blocks = 1
    while 2 * n_blocks <= max_blocks and 2 * n_blocks * 256 <= n:
        n_blocks *= 2
    budget = max(max_extra * n, 4096)
    while True:
        blocks = _blocks_for(nl.ptr, reach, lo, hi, n_blocks)
        if n_blocks == 1 or blocks.n_rows - n <= budget:
            return blocks
        n_blocks //= 2


@pnjit
def _count_in_support(x, h, n_query, ptr, idx, kappa, margin, half, counts):
    dim = x.shape[0]
    for i in prange(n_query):
        c = 0
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            _, _, _, r2, _, reach2 = pair_geometry(x, h, i, j, kappa, margin, dim)
            if r2 < reach2:
                c += 2 if (half and j < n_query) else 1
        counts[i] = c


def count_interactions(nl: NeighbourList, x, h, kappa) -> int:
    """Ordered (i, j) pairs with i a query particle and r_ij < kappa h_ij at positions ``x``.

    The number of pair terms a residual evaluation sums (a full list counts each query pair
    from both sides; a half list stores it once): the denominator of the benchmarks'
    ns per pair and pair interactions per second.
    """
    counts = np.zeros(nl.n_query, dtype=np.int64)
    _count_in_support(x, h, nl.n_query, nl.ptr, nl.idx, kappa, 0.0, nl.half, counts)
    return int(counts.sum())


@pnjit(size_arg="n")
def _max_displacement2(x, x_ref, n, parts):
    """max_i |x_i - x_ref,i|^2 over the first n particles (``parts``: one partial max per chunk)."""
    dim = x.shape[0]
    n_parts = parts.shape[0]
    for c in prange(n_parts):
        lo = c * n // n_parts
        hi = (c + 1) * n // n_parts
        m = 0.0
        for i in range(lo, hi):
            d2 = 0.0
            for a in range(dim):
                d = x[a, i] - x_ref[a, i]
                d2 += d * d
            if d2 > m:
                m = d2
        parts[c] = m
    m = 0.0
    for c in range(n_parts):
        if parts[c] > m:
            m = parts[c]
    return m


def max_displacement(x, x_ref, n) -> float:
    """Largest distance moved since the last build (the Verlet list holds while it is under skin/2)."""
    if n == 0:
        return 0.0
    parts = np.zeros(min(64, max(1, n // 1024)))
    return math.sqrt(_max_displacement2(x, x_ref, n, parts))
