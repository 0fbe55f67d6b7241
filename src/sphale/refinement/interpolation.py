r"""Interpolating fields from donor particles at target points (HAPR refinement).

Two steps, both deterministic (same input, same output bit for bit, whatever the number
of threads: rows sorted by particle index, every sum taken along its row in that order).

1. :func:`cross_neighbours`: for each target k (particle ``targets[k]``) the donors j
   (from ``donors``) with :math:`|x_t - x_j| < R`, as a CSR list, by a cell list over the
   donors only. Pass :math:`R = \kappa \max_j h_j` (max over the donors) so that every
   donor whose kernel reaches the target is in its row.

2. :func:`interpolate`: with the donor weights

   .. math:: a_j = \omega_j W(|x_t - x_j|, h_j)

   (each donor's own smoothing length, so a coarse donor reaches as far as its own
   support), either

   * Shepard (method 0): :math:`\phi_t = \sum_j a_j \phi_j / \sum_j a_j` (exact for a
     constant field), or
   * first-order moving least squares, MLS-1 (method 1): the weighted least-squares fit
     :math:`\phi(x) \approx c_0 + c \cdot (x - x_t)`, whose value at the target is
     :math:`\phi_t = c_0`. With the scaled basis :math:`p_j = [1, (x_j - x_t)/h_s]`,

     .. math:: M = \sum_j a_j p_j p_j^T, \qquad r = \sum_j a_j p_j \phi_j, \qquad
        \phi_t = (M^{-1} r)_0

     exact for a linear field whatever the donor layout (one-sided donors at a
     refinement interface included), as long as M is invertible.

   The scale :math:`h_s = \max_j h_j` over the row is one number per target: a basis
   scaled by each donor's own :math:`h_j` would not be linear in x when the donors'
   smoothing lengths differ, and the linear field would no longer be reproduced. Any
   per-target constant leaves :math:`\phi_t` unchanged in exact arithmetic; this one keeps
   the entries of :math:`(x_j - x_t)/h_s` within [-2, 2] for every donor with
   :math:`a_j > 0`, so the moment matrix is well scaled.

Conditioning measure (MLS falls back to Shepard below ``cond_min``): with
:math:`\bar M = M / M_{00}` (:math:`M_{00} = \sum_j a_j`),

.. math:: \gamma = \det(M) / M_{00}^{d+1} = \det \bar M = \det C, \qquad
   C = \frac{\sum_j a_j (q_j - \bar q)(q_j - \bar q)^T}{\sum_j a_j}, \quad q_j = (x_j - x_t)/h_s

(Schur complement of :math:`\bar M_{00} = 1`): the determinant of the weighted covariance
of the scaled donor offsets. It does not depend on the kernel's normalisation, on the
donor volumes' scale or on the length unit; it is zero when the donors are collinear (2D)
or coplanar (3D). Since :math:`|q_j| < 2`, every eigenvalue of C is below 4, so
:math:`\gamma \ge` ``cond_min`` bounds the smallest one from below by
``cond_min`` / 4^(d-1): the fitted gradient cannot blow up.

:data:`DEFAULT_COND_MIN` = 1e-3, set from two measurements (2D and 3D, Wendland C2 and
cubic spline, equal donor h):

* noise amplification: writing :math:`\phi_t = \sum_j L_j \phi_j`, the Lebesgue
  constant :math:`\sum_j |L_j|` (1 for Shepard) over 20,000 random donor layouts (3 to
  40 donors, squashed along one axis by up to 1000, half of them one-sided) stays below
  11 in 2D and 6.3 in 3D where :math:`\gamma \ge 10^{-3}` (99th percentile 5.7 and 4.0);
  at :math:`10^{-4}` the maxima are 43 and 23;
* jittered lattices (jitter 0.25 dx, target anywhere in a cell), h/dx in [1.2, 3]:
  donors all around give :math:`\gamma` = 5e-2 to 0.15 (2D), 1e-2 to 4e-2 (3D): always
  MLS; donors on one side of a plane through the target (a guard at a refinement
  interface) 1.4e-3 to 0.1 (2D), 1.2e-3 to 1.5e-2 (3D): MLS, with little margin at
  h/dx = 1.2 (from h/dx = 1.5 on, at least 1.1e-2 in 2D and 3.3e-3 in 3D); donors in a
  quadrant (two planes, a corner of a refined box) 1.4e-7 to 1.6e-2: Shepard at times
  below h/dx = 1.5 in 2D and below h/dx = 2 in 3D (minima 1.1e-4 at h/dx = 1.2, 3.9e-4
  at 1.5, 1.1e-3 at 2);
* collinear (2D) or coplanar (3D) donors: 0 to round-off (below 1e-15).
"""
from __future__ import annotations

import math

import numpy as np

from .._numba import njit, pnjit, prange
from ..kernels import kernel_w
from ..kernels.pair import pair_offset
from ..neighbours.cell_list import bin_points, cell_coord, cell_run, row_offsets, sort_rows

#: method names (configuration strings) to the ids :func:`interpolate` takes
METHOD_NAMES = {"shepard": 0, "mls": 1, "mls2": 2}

#: default lower bound of det(M)/M00^(d+1) below which MLS falls back to Shepard
DEFAULT_COND_MIN = 1e-3

#: default upper bound of MLS-2's Lebesgue constant sum_j |L_j| above which it falls back to
#: MLS-1 (see :func:`interpolate`)
DEFAULT_LEBESGUE2_MAX = 3.0

#: status codes written by :func:`interpolate`
STATUS_MLS = 0
STATUS_SHEPARD = 1
STATUS_NO_DONOR = 2
STATUS_MLS2 = 3



# --------------------------------------------------------------------------------------
# cross neighbour search: targets against donors
# --------------------------------------------------------------------------------------


@pnjit
def _cross_search(x, targets, order, start, lo, cell, ncell, rows, r2max, counts, ptr, idx, fill):
    """Count (fill=False) or write (fill=True) the donors within reach of each target.

    The candidates are read as contiguous runs of the cell order, row by row of the neighbour
    cells (``rows``: offsets along the axes after the first; ``cell_list.cell_run``).
    """
    dim = x.shape[0]
    for k in prange(targets.shape[0]):
        t = targets[k]
        cc = np.empty(dim, dtype=np.int64)
        for a in range(dim):
            cc[a] = cell_coord(x[a, t], lo[a], cell, ncell[a])
        cnt = 0
        pos = ptr[k] if fill else 0
        for o in range(rows.shape[0]):
            s0, s1 = cell_run(cc, ncell, rows, o, start)
            for s in range(s0, s1):
                j = order[s]
                if j == t:
                    continue
                _, _, _, r2 = pair_offset(x, t, j, dim)
                if r2 < r2max:
                    if fill:
                        idx[pos + cnt] = j
                    cnt += 1
        if not fill:
            counts[k] = cnt


def cross_neighbours(x, targets, donors, radius):
    """Donors within ``radius`` of each target, as a CSR list.

    Parameters
    ----------
    x : (dim, cap) float64 positions of all particles
    targets : (n_targets,) int64 particle indices of the target points
    donors : (n_donors,) int64 particle indices of the candidate donors (no repeats)
    radius : float, the reach: donor j is in row k when |x[:, targets[k]] - x[:, j]| < radius.
        For :func:`interpolate` pass ``KAPPA * h[donors].max()``.

    Returns
    -------
    ptr : (n_targets + 1,) int64, idx : (ptr[-1],) int64 particle indices. The donors of
    target k are ``idx[ptr[k]:ptr[k+1]]``, sorted increasingly; the target itself is
    never in its own row, even when it is one of the donors.

    Cost O(n_targets + n_donors): a grid of cells of size ``radius`` over the bounding box
    of targets and donors holds the donors only (counting sort); each target scans the
    3^dim cells around its own, once to count and once to fill.
    """
    x = np.asarray(x, dtype=np.float64)
    targets = np.ascontiguousarray(targets, dtype=np.int64)
    donors = np.ascontiguousarray(donors, dtype=np.int64)
    radius = float(radius)
    if not math.isfinite(radius):
        raise ValueError(f"cross_neighbours: radius must be finite, got {radius}")
    n_t = targets.shape[0]
    n_d = donors.shape[0]
    ptr = np.zeros(n_t + 1, dtype=np.int64)
    if n_t == 0 or n_d == 0 or radius <= 0.0:
        return ptr, np.zeros(0, dtype=np.int64)
    dim = x.shape[0]
    xt = x[:, targets]
    xd = x[:, donors]
    lo = np.minimum(xt.min(axis=1), xd.min(axis=1))
    hi = np.maximum(xt.max(axis=1), xd.max(axis=1))
    # a hair over the radius: a pair just inside the radius can never be two cells apart
    # after the rounding of (x - lo)/cell
    cell = radius * (1.0 + 1e-9)
    ncell = np.maximum(((hi - lo) / cell).astype(np.int64) + 1, 1)
    # a sparse spread (a few points far apart) would make too many empty cells: cap the count
    while np.prod(ncell.astype(np.float64)) > 8 * (n_t + n_d) + 64:
        cell *= 1.5
        ncell = np.maximum(((hi - lo) / cell).astype(np.int64) + 1, 1)
    # the donors binned alone (a compact copy): cell_list's counting sort, mapped back to particles
    _, order_d, start = bin_points(np.ascontiguousarray(xd), n_d, lo, cell, ncell)
    order = donors[order_d]
    rows = row_offsets(dim)
    counts = np.zeros(n_t, dtype=np.int64)
    dummy = np.zeros(1, dtype=np.int64)
    r2max = radius * radius
    _cross_search(x, targets, order, start, lo, cell, ncell, rows, r2max, counts, ptr, dummy, False)
    np.cumsum(counts, out=ptr[1:])
    idx = np.empty(int(ptr[-1]), dtype=np.int64)
    _cross_search(x, targets, order, start, lo, cell, ncell, rows, r2max, counts, ptr, idx, True)
    sort_rows(ptr, idx)
    return ptr, idx


# --------------------------------------------------------------------------------------
# interpolation
# --------------------------------------------------------------------------------------


@njit
def _solve_first(m, b, n, nrhs, out):
    """Gaussian elimination with partial pivoting on the n x n system m X = b (in place).

    Writes the first row of X, ``out[c] = X[0, c]`` for each of the ``nrhs`` right-hand
    sides, and returns det(m) (0.0, out untouched, when a pivot is exactly zero).
    """
    det = 1.0
    for col in range(n):
        p = col
        big = abs(m[col, col])
        for i in range(col + 1, n):
            if abs(m[i, col]) > big:  # strict: the first largest wins, a fixed choice
                big = abs(m[i, col])
                p = i
        if big == 0.0:
            return 0.0
        if p != col:
            det = -det
            for c in range(n):
                tmp = m[col, c]
                m[col, c] = m[p, c]
                m[p, c] = tmp
            for c in range(nrhs):
                tmp = b[col, c]
                b[col, c] = b[p, c]
                b[p, c] = tmp
        piv = m[col, col]
        det *= piv
        for i in range(col + 1, n):
            f = m[i, col] / piv
            if f == 0.0:
                continue
            for c in range(col, n):
                m[i, c] -= f * m[col, c]
            for c in range(nrhs):
                b[i, c] -= f * b[col, c]
    for c in range(nrhs):  # back substitution down to row 0
        for i in range(n - 1, -1, -1):
            s = b[i, c]
            for jj in range(i + 1, n):
                s -= m[i, jj] * b[jj, c]
            b[i, c] = s / m[i, i]
        out[c] = b[0, c]
    return det


@pnjit
def interpolate(method, kid, targets, ptr, idx, x, w, rho, v, h, cond_min, out_rho, out_v, status,
                lebesgue2_max=DEFAULT_LEBESGUE2_MAX):
    r"""Shepard (method 0), MLS-1 (method 1) or MLS-2 (method 2) values of rho and v at the targets.

    Target k sits at ``x[:, targets[k]]``; its donors are ``idx[ptr[k]:ptr[k+1]]``
    (particle indices, from :func:`cross_neighbours`), weighted by
    :math:`a_j = w_j W(|x_t - x_j|, h_j)` with kernel ``kid``. Writes ``out_rho[k]``,
    ``out_v[:, k]`` (indexed by the target's position k in ``targets``) and ``status[k]``:

    * 0: MLS-1 value (module docstring);
    * 1: Shepard value, requested (method 0) or MLS fallback where
      :math:`\det(M)/M_{00}^{d+1} <` ``cond_min`` (see :data:`DEFAULT_COND_MIN`);
    * 2: no donor within reach (:math:`\sum_j a_j = 0`): the values are NaN;
    * 3: MLS-2 value: the quadratic basis :math:`p_j = [1, q, q_a q_b (a \le b)]`, exact for a
      quadratic field, where its Lebesgue constant :math:`\sum_j |L_j|` (how much it can
      amplify the donors' noise: :math:`\phi_t = \sum_j L_j \phi_j`,
      :math:`L_j = a_j p_j^T M_2^{-1} e_0`) is at most ``lebesgue2_max``
      (:data:`DEFAULT_LEBESGUE2_MAX`); else MLS-1 (status 0), or Shepard (1), as above.

    The sums run along each row in its (sorted) order: the result does not depend on the
    number of threads.
    """
    dim = x.shape[0]
    n1 = dim + 1
    n = (dim + 1) * (dim + 2) // 2 if method == 2 else n1  # MLS-2: 1, q, q_a q_b (a <= b)
    nrhs = dim + 1  # rho, then the velocity components
    nb = n if method >= 1 else 1  # Shepard needs row 0 only (the sums of a_j and a_j phi_j)
    n_t = targets.shape[0]
    for chunk in prange((n_t + _CHUNK - 1) // _CHUNK):
        # the small work arrays once per chunk of targets (one allocation per target cost
        # about a third of the pass)
        m = np.empty((n, n))
        b = np.empty((n, nrhs + 1))  # MLS-2: one more column, e_0 (its Lebesgue constant)
        m1 = np.empty((n1, n1))
        b1 = np.empty((n1, nrhs))
        q = np.empty(n)
        phi = np.empty(nrhs)
        shep = np.empty(nrhs)
        sol = np.empty(nrhs + 1)
        for k in range(chunk * _CHUNK, min(n_t, (chunk + 1) * _CHUNK)):
            _interpolate_one(method, kid, k, targets, ptr, idx, x, w, rho, v, h, cond_min, lebesgue2_max, out_rho,
                             out_v, status, m, b, m1, b1, q, phi, shep, sol, dim, n, nrhs, nb)


#: targets per chunk of :func:`interpolate` (its work arrays are allocated once per chunk)
_CHUNK = 16


@njit(inline="always")
def _interpolate_one(method, kid, k, targets, ptr, idx, x, w, rho, v, h, cond_min, lebesgue2_max, out_rho, out_v,
                     status, m, b, m1, b1, q, phi, shep, sol, dim, n, nrhs, nb):
    """Target k of :func:`interpolate`, with the chunk's work arrays m, b (m1, b1: MLS-2's
    fallback), q, phi, shep, sol."""
    t = targets[k]
    m[:, :] = 0.0
    b[:, :] = 0.0
    lo = ptr[k]
    hi = ptr[k + 1]
    hs = 0.0  # one basis scale per target (module docstring): the largest donor h
    for s in range(lo, hi):
        if h[idx[s]] > hs:
            hs = h[idx[s]]
    if dim == 2 and method == 1:
        _moments_2d(kid, t, lo, hi, idx, x, w, rho, v, h, hs, m, b)
    else:
        _moments(kid, t, lo, hi, idx, x, w, rho, v, h, hs, m, b, q, phi, dim, n, nrhs, nb)
    s0 = m[0, 0]
    if not s0 > 0.0:
        status[k] = STATUS_NO_DONOR
        out_rho[k] = np.nan
        for a in range(dim):
            out_v[a, k] = np.nan
        return
    for c in range(nrhs):
        shep[c] = b[0, c] / s0
    if method >= 1:
        # normalise by M00 = s0: the determinant of the scaled matrix is the measure
        # det(M)/M00^(d+1) (module docstring); the solution is unchanged
        inv = 1.0 / s0
        for r in range(n):
            for c in range(r, n):
                m[r, c] *= inv
                m[c, r] = m[r, c]
            for c in range(nrhs):
                b[r, c] *= inv
    n1 = dim + 1
    mm, bb = m, b  # MLS-1's system: m, b themselves (method 1), their leading block (method 2)
    if method == 2:
        for r in range(n1):  # MLS-1's system is the leading block (the basis starts 1, q)
            for c in range(n1):
                m1[r, c] = m[r, c]
            for c in range(nrhs):
                b1[r, c] = b[r, c]
        mm, bb = m1, b1
        for r in range(n):
            b[r, nrhs] = 1.0 if r == 0 else 0.0
        det = _solve_first(m, b, n, nrhs + 1, sol)  # b[:, nrhs] then holds M2^-1 e_0
        if (det != 0.0 and _all_finite(sol, nrhs)
                and _lebesgue(kid, t, lo, hi, idx, x, w, h, hs, b, nrhs, q, dim, n) <= lebesgue2_max * s0):
            status[k] = STATUS_MLS2
            _write(k, sol, dim, out_rho, out_v)
            return
    if method >= 1:
        det = _solve_first(mm, bb, n1, nrhs, sol)
        # det == 0.0: a zero pivot, sol not written (matters with cond_min <= 0 only)
        if det != 0.0 and det >= cond_min and _all_finite(sol, nrhs):
            status[k] = STATUS_MLS
            _write(k, sol, dim, out_rho, out_v)
            return
    status[k] = STATUS_SHEPARD
    _write(k, shep, dim, out_rho, out_v)


@njit(inline="always")
def _lebesgue(kid, t, lo, hi, idx, x, w, h, hs, b, col, q, dim, n):
    """s0 times MLS-2's Lebesgue constant: sum_j a_j |p_j . c| with c = ``b[:, col]`` = M2^-1 e_0
    (M2 normalised by s0 = sum_j a_j), over the donors of target t (as :func:`_moments`)."""
    tot = 0.0
    for s in range(lo, hi):
        j = idx[s]
        _, _, _, r2 = pair_offset(x, j, t, dim)
        aj = w[j] * kernel_w(kid, math.sqrt(r2), h[j], dim)
        if aj == 0.0:
            continue
        _basis(q, x, j, t, hs, dim, n)
        pc = 0.0
        for r in range(n):
            pc += q[r] * b[r, col]
        tot += aj * abs(pc)
    return tot


@njit(inline="always")
def _basis(q, x, j, t, hs, dim, n):
    """q = (1, (x_j - x_t)/h_s[, the quadratic monomials q_a q_b, a <= b, when n > d + 1])."""
    q[0] = 1.0
    for a in range(dim):
        q[a + 1] = (x[a, j] - x[a, t]) / hs
    if n > dim + 1:
        c = dim + 1
        for a in range(dim):
            for a2 in range(a, dim):
                q[c] = q[a + 1] * q[a2 + 1]
                c += 1


@njit(inline="always")
def _all_finite(sol, nrhs):
    for c in range(nrhs):
        if not math.isfinite(sol[c]):
            return False
    return True


@njit(inline="always")
def _write(k, val, dim, out_rho, out_v):
    """out_rho[k], out_v[:, k] from val = (rho, v)."""
    out_rho[k] = val[0]
    for a in range(dim):
        out_v[a, k] = val[a + 1]


@njit(inline="always")
def _moments(kid, t, lo, hi, idx, x, w, rho, v, h, hs, m, b, q, phi, dim, n, nrhs, nb):
    """The weighted sums of target t (any dimension, either method): M (upper triangle of the
    first ``nb`` rows) += a_j q q^T, B += a_j q phi^T, a_j = w_j W_j, q = (1, (x_j - x_t)/h_s)."""
    for s in range(lo, hi):
        j = idx[s]
        _, _, _, r2 = pair_offset(x, j, t, dim)
        aj = w[j] * kernel_w(kid, math.sqrt(r2), h[j], dim)
        if aj == 0.0:
            continue
        phi[0] = rho[j]
        for a in range(dim):
            phi[a + 1] = v[a, j]
        _basis(q, x, j, t, hs, dim, n)
        # m[0, 0] = sum a_j; row 0 of b holds the Shepard numerators sum a_j phi_j
        for r in range(nb):
            aq = aj * q[r]
            for c in range(r, n):  # upper triangle, mirrored below
                m[r, c] += aq * q[c]
            for c in range(nrhs):
                b[r, c] += aq * phi[c]


@njit(inline="always")
def _moments_2d(kid, t, lo, hi, idx, x, w, rho, v, h, hs, m, b):
    """:func:`_moments` for MLS in 2D, the sums held in registers (the same products in the same
    order: the same bits; the array form cost twice as much)."""
    m00 = m01 = m02 = m11 = m12 = m22 = 0.0
    b00 = b01 = b02 = b10 = b11 = b12 = b20 = b21 = b22 = 0.0
    for s in range(lo, hi):
        j = idx[s]
        d0, d1, _, r2 = pair_offset(x, j, t, 2)
        aj = w[j] * kernel_w(kid, math.sqrt(r2), h[j], 2)
        if aj == 0.0:
            continue
        p0 = rho[j]
        p1 = v[0, j]
        p2 = v[1, j]
        q1 = d0 / hs
        q2 = d1 / hs
        aq = aj * 1.0  # row 0: q0 = 1
        m00 += aq * 1.0
        m01 += aq * q1
        m02 += aq * q2
        b00 += aq * p0
        b01 += aq * p1
        b02 += aq * p2
        aq = aj * q1  # row 1
        m11 += aq * q1
        m12 += aq * q2
        b10 += aq * p0
        b11 += aq * p1
        b12 += aq * p2
        aq = aj * q2  # row 2
        m22 += aq * q2
        b20 += aq * p0
        b21 += aq * p1
        b22 += aq * p2
    m[0, 0] = m00
    m[0, 1] = m01
    m[0, 2] = m02
    m[1, 1] = m11
    m[1, 2] = m12
    m[2, 2] = m22
    b[0, 0] = b00
    b[0, 1] = b01
    b[0, 2] = b02
    b[1, 0] = b10
    b[1, 1] = b11
    b[1, 2] = b12
    b[2, 0] = b20
    b[2, 1] = b21
    b[2, 2] = b22
