r"""Renormalised SPH gradients (first pass of MUSCL).

.. math::
    (\nabla\phi)_i = L_i \sum_j \omega_j (\phi_j - \phi_i) \nabla_i W_{ij},\qquad
    L_i = \Big[\sum_j \omega_j \nabla_i W_{ij} \otimes (x_j - x_i)\Big]^{-1}

exact for linear fields; L_i falls back to the identity where the matrix is
ill-conditioned (truncated support at a free surface: ``det M < det_min``).
The same pass gathers the two support diagnostics of the method:
:math:`b_i = \sum_j \omega_j \nabla_i W_{ij}` (zero for a full homogeneous
support) and the Shepard sum :math:`S_i = \sum_j \omega_j W_{ij} + \omega_i W(0)`, with
its neighbour part :math:`S'_i = \sum_{j \ne i} \omega_j W_{ij}` (the kernel-gradient
correction of the flux needs it).

Three loops compute the same thing, two of them in ``tests/reference.py`` (the solver never
calls them):

* ``_interact_gradients``, a gather over full neighbour rows (the test reference);
* ``interact_gradients_pairs``, the pair-symmetric form below as a plain loop (the reference of
  the batched one, bit for bit);
* :func:`interact_gradients_batched` + :func:`update_gradients` (the solver's): each unordered
  pair of a *half* list (``neighbours.cell_list``) is evaluated once, in batches whose kernel
  evaluations the compiler vectorises (8-9 % faster than the plain loop on one thread); both
  particles' sums are accumulated into per-block buffers
  (``neighbours.plan_blocks``: no atomics, no races, a fixed summation order whatever the
  thread count), then summed and finished per particle. With :math:`d = x_i - x_j` and
  :math:`t = \nabla_i W_{ij} = F_{ij}\, d` the pair adds

  .. math::
      b_i \mathrel{+}= \omega_j t,\ b_j \mathrel{-}= \omega_i t,\qquad
      M_{i|j} \mathrel{-}= \omega_{j|i}\, t \otimes d,\qquad
      G^\phi_{i|j} \mathrel{+}= \omega_{j|i}\, (\phi_j - \phi_i)\, t

  (M is symmetric: only its upper triangle is summed).
"""
import math

import numpy as np

from .._numba import njit, pnjit, prange
from ..kernels import kernel_w
from ..kernels.pair import kernel_pair, pair_geometry
from ..neighbours.blocks import block_totals, zero_rows


# ---------------------------------------------------------------------------
# Pair-symmetric form (half lists)
# ---------------------------------------------------------------------------
def gradient_columns(dim):
    """Columns of the gradient pass buffer: S', b (dim), grad rho (dim), grad v (dim^2), M (upper)."""
    return 1 + 2 * dim + dim * dim + dim * (dim + 1) // 2


@njit(inline="always")
def _pair_products(dim, fac, d0, d1, d2, dr, dv0, dv1, dv2):
    """A pair's products, shared by i and j: t = grad_i W_ij = F d, t d (upper: 00 01 11 02 12 22),
    dr t and dv t (row-major); the z terms only in 3D (0 otherwise)."""
    t0 = fac * d0
    t1 = fac * d1
    t2 = fac * d2
    q00 = t0 * d0
    q01 = t0 * d1
    q11 = t1 * d1
    r0 = dr * t0
    r1 = dr * t1
    p00 = dv0 * t0
    p01 = dv0 * t1
    p10 = dv1 * t0
    p11 = dv1 * t1
    q02 = q12 = q22 = r2_ = p02 = p12 = p20 = p21 = p22 = 0.0
    if dim > 2:
        q02 = t0 * d2
        q12 = t1 * d2
        q22 = t2 * d2
        r2_ = dr * t2
        p02 = dv0 * t2
        p12 = dv1 * t2
        p20 = dv2 * t0
        p21 = dv2 * t1
        p22 = dv2 * t2
    return t0, t1, t2, q00, q01, q11, q02, q12, q22, r0, r1, r2_, p00, p01, p02, p10, p11, p12, p20, p21, p22


@njit(inline="always")
def _add_pair_row(buf, row, dim, o_b, o_r, o_v, o_m, wi, wk, t0, t1, t2, r0, r1, r2_, p00, p01, p02, p10, p11,
                  p12, p20, p21, p22, q00, q01, q11, q02, q12, q22):
    """The j side of a pair into its buffer row: i's products with t -> -t and d -> -d."""
    buf[row, 0] += wi * wk
    buf[row, o_b] -= wi * t0
    buf[row, o_r] += wi * r0
    buf[row, o_m] -= wi * q00
    if dim == 1:
        buf[row, o_v] += wi * p00
    elif dim == 2:
        buf[row, o_b + 1] -= wi * t1
        buf[row, o_r + 1] += wi * r1
        buf[row, o_v] += wi * p00
        buf[row, o_v + 1] += wi * p01
        buf[row, o_v + 2] += wi * p10
        buf[row, o_v + 3] += wi * p11
        buf[row, o_m + 1] -= wi * q01
        buf[row, o_m + 2] -= wi * q11
    else:
        buf[row, o_b + 1] -= wi * t1
        buf[row, o_b + 2] -= wi * t2
        buf[row, o_r + 1] += wi * r1
        buf[row, o_r + 2] += wi * r2_
        buf[row, o_v] += wi * p00
        buf[row, o_v + 1] += wi * p01
        buf[row, o_v + 2] += wi * p02
        buf[row, o_v + 3] += wi * p10
        buf[row, o_v + 4] += wi * p11
        buf[row, o_v + 5] += wi * p12
        buf[row, o_v + 6] += wi * p20
        buf[row, o_v + 7] += wi * p21
        buf[row, o_v + 8] += wi * p22
        buf[row, o_m + 1] -= wi * q01
        buf[row, o_m + 2] -= wi * q11
        buf[row, o_m + 3] -= wi * q02
        buf[row, o_m + 4] -= wi * q12
        buf[row, o_m + 5] -= wi * q22


@njit(inline="always")
def _add_own_row(buf, row, dim, o_b, o_r, o_v, o_m, sh, b0, b1, b2, gr0, gr1, gr2, g00, g01, g02, g10, g11, g12,
                 g20, g21, g22, m00, m01, m11, m02, m12, m22):
    """Particle i's sums over its row into its buffer row."""
    buf[row, 0] += sh
    buf[row, o_b] += b0
    buf[row, o_r] += gr0
    buf[row, o_m] += m00
    if dim == 1:
        buf[row, o_v] += g00
    elif dim == 2:
        buf[row, o_b + 1] += b1
        buf[row, o_r + 1] += gr1
        buf[row, o_v] += g00
        buf[row, o_v + 1] += g01
        buf[row, o_v + 2] += g10
        buf[row, o_v + 3] += g11
        buf[row, o_m + 1] += m01
        buf[row, o_m + 2] += m11
    else:
        buf[row, o_b + 1] += b1
        buf[row, o_b + 2] += b2
        buf[row, o_r + 1] += gr1
        buf[row, o_r + 2] += gr2
        buf[row, o_v] += g00
        buf[row, o_v + 1] += g01
        buf[row, o_v + 2] += g02
        buf[row, o_v + 3] += g10
        buf[row, o_v + 4] += g11
        buf[row, o_v + 5] += g12
        buf[row, o_v + 6] += g20
        buf[row, o_v + 7] += g21
        buf[row, o_v + 8] += g22
        buf[row, o_m + 1] += m01
        buf[row, o_m + 2] += m11
        buf[row, o_m + 3] += m02
        buf[row, o_m + 4] += m12
        buf[row, o_m + 5] += m22


#: scratch rows of :func:`interact_gradients_batched`: inputs d (3), h_ij, r^2, rho_j, v_j (3); then
#: W, F and the pair products t (3), t d (6: 00 01 11 02 12 22), dr t (3), dv t (9, row-major)
_G_D, _G_H, _G_R2, _G_RHO, _G_V = 0, 3, 4, 5, 6
_G_W, _G_F, _G_T, _G_Q, _G_DR, _G_P, _G_ROWS = 9, 10, 11, 14, 20, 23, 32
_G_CHUNK = 64


@pnjit(error_model="numpy")
def interact_gradients_batched(n_real, kid, kappa, x, h, w, rho, v, ptr, idx, bstart, boff, buf):
    """Pair-symmetric raw sums into the block buffers (module docstring), in batches the compiler
    vectorises: the plain loop's sums (``interact_gradients_pairs``, ``tests/reference.py``) into
    the same buffer rows in the same order, bit for bit.

    ``ptr, idx``: a half list; ``bstart, boff``: its ``PairBlocks``; ``buf``: (rows, columns).
    Columns (``gradient_columns``): 0 S'; b; raw grad rho; raw grad v (row-major); M upper
    triangle (00, 01, 11, 02, 12, 22).

    Per particle i, three passes over its row, as in ``fluxes.sph_ale.interact_sph_ale_batched``:
    the pairs inside the support compacted into a contiguous scratch (d, h_ij, r^2 and the
    partner's rho and v); the kernel and the pair products of each (vectorised: the scalar loop's
    ``continue`` stops that); the sums of i in row order and the terms of j into the block buffer.
    ``error_model="numpy"``: no zero test before the kernel's division by h_ij > 0.
    """
    dim = x.shape[0]
    o_b = 1
    o_r = 1 + dim
    o_v = 1 + 2 * dim
    o_m = 1 + 2 * dim + dim * dim
    for c in prange(bstart.shape[0] - 1):
        s0 = bstart[c]
        base = boff[c] - s0  # buffer row of particle j: base + j
        zero_rows(buf, boff[c], boff[c + 1])
        jj = np.empty(_G_CHUNK, dtype=np.int64)
        sc = np.zeros((_G_ROWS, _G_CHUNK))
        for i in range(s0, bstart[c + 1]):
            vi0 = v[0, i]
            vi1 = v[1, i] if dim > 1 else 0.0
            vi2 = v[2, i] if dim > 2 else 0.0
            rhoi = rho[i]
            wi = w[i]
            sh = 0.0
            b0 = b1 = b2 = 0.0
            gr0 = gr1 = gr2 = 0.0
            g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
            m00 = m01 = m11 = m02 = m12 = m22 = 0.0
            k = ptr[i]
            k_end = ptr[i + 1]
            while k < k_end:
                # 1. the pairs inside the support, compacted
                cnt = 0
                while k < k_end and cnt < _G_CHUNK:
                    j = idx[k]
                    k += 1
                    d0, d1, d2, r2, hij, reach2 = pair_geometry(x, h, i, j, kappa, 0.0, dim)
                    if r2 >= reach2:
                        continue  # outside the support (a skin pair of the Verlet list)
                    jj[cnt] = j
                    sc[_G_D, cnt] = d0
                    sc[_G_D + 1, cnt] = d1
                    sc[_G_D + 2, cnt] = d2
                    sc[_G_H, cnt] = hij
                    sc[_G_R2, cnt] = r2
                    cnt += 1
                # 2. the kernel (vectorised; the columns past cnt hold finite values of earlier pairs
                # or zeros, unused)
                for m in range(min((cnt + 7) & ~7, _G_CHUNK)):
                    wk, fac = kernel_pair(kid, math.sqrt(sc[_G_R2, m]), sc[_G_H, m], dim)
                    sc[_G_W, m] = wk
                    sc[_G_F, m] = fac
                # 3. the pair products, the sums of i (row order) and the terms of j
                for m in range(cnt):
                    fac = sc[_G_F, m]
                    if fac == 0.0:
                        continue
                    j = jj[m]
                    wk = sc[_G_W, m]
                    d0 = sc[_G_D, m]
                    d1 = sc[_G_D + 1, m]
                    d2 = sc[_G_D + 2, m]
                    wj = w[j]
                    dr = rho[j] - rhoi
                    dv0 = v[0, j] - vi0
                    dv1 = (v[1, j] - vi1) if dim > 1 else 0.0
                    dv2 = (v[2, j] - vi2) if dim > 2 else 0.0
                    (t0, t1, t2, q00, q01, q11, q02, q12, q22, r0, r1, r2_, p00, p01, p02, p10, p11, p12, p20, p21,
                     p22) = _pair_products(dim, fac, d0, d1, d2, dr, dv0, dv1, dv2)
                    if dim > 2:
                        m02 -= wj * q02
                        m12 -= wj * q12
                        m22 -= wj * q22
                        b2 += wj * t2
                        gr2 += wj * r2_
                        g02 += wj * p02
                        g12 += wj * p12
                        g20 += wj * p20
                        g21 += wj * p21
                        g22 += wj * p22
                    sh += wj * wk
                    b0 += wj * t0
                    b1 += wj * t1
                    m00 -= wj * q00
                    m01 -= wj * q01
                    m11 -= wj * q11
                    gr0 += wj * r0
                    gr1 += wj * r1
                    g00 += wj * p00
                    g01 += wj * p01
                    g10 += wj * p10
                    g11 += wj * p11
                    if j >= n_real:
                        continue  # a ghost: only i's sums are wanted
                    _add_pair_row(buf, base + j, dim, o_b, o_r, o_v, o_m, wi, wk, t0, t1, t2, r0, r1, r2_, p00, p01,
                                  p02, p10, p11, p12, p20, p21, p22, q00, q01, q11, q02, q12, q22)
            _add_own_row(buf, base + i, dim, o_b, o_r, o_v, o_m, sh, b0, b1, b2, gr0, gr1, gr2, g00, g01, g02,
                         g10, g11, g12, g20, g21, g22, m00, m01, m11, m02, m12, m22)


@pnjit(size_arg="n_real")
def update_gradients(n_real, kid, h, w, det_min, bstart, boff, bfirst, buf,
                      grad_rho, grad_v, b, shepard, shepard_nb, det_m):
    """Sum the block buffers of :func:`interact_gradients_batched` and finish each particle:
    L = M^-1 (identity where det M <= det_min), grad = L raw, S = S' + w_i W(0)."""
    dim = grad_rho.shape[0]
    nc = buf.shape[1]
    o_b = 1
    o_r = 1 + dim
    o_v = 1 + 2 * dim
    o_m = 1 + 2 * dim + dim * dim
    for c in prange(bstart.shape[0] - 1):
        tot = np.empty(nc)
        for i in range(bstart[c], bstart[c + 1]):
            block_totals(buf, bstart, boff, bfirst, c, i, tot)
            shepard_nb[i] = tot[0]
            shepard[i] = w[i] * kernel_w(kid, 0.0, h[i], dim) + tot[0]
            m00 = tot[o_m]
            m01 = m10 = m02 = m20 = m12 = m21 = 0.0
            m11 = m22 = 1.0  # unused dimensions completed so that the 3x3 algebra is generic
            gr0 = tot[o_r]
            gr1 = gr2 = 0.0
            g00 = tot[o_v]
            g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
            if dim == 2:
                m01 = m10 = tot[o_m + 1]
                m11 = tot[o_m + 2]
                gr1 = tot[o_r + 1]
                g01 = tot[o_v + 1]
                g10 = tot[o_v + 2]
                g11 = tot[o_v + 3]
            elif dim == 3:
                m01 = m10 = tot[o_m + 1]
                m11 = tot[o_m + 2]
                m02 = m20 = tot[o_m + 3]
                m12 = m21 = tot[o_m + 4]
                m22 = tot[o_m + 5]
                gr1 = tot[o_r + 1]
                gr2 = tot[o_r + 2]
                g01 = tot[o_v + 1]
                g02 = tot[o_v + 2]
                g10 = tot[o_v + 3]
                g11 = tot[o_v + 4]
                g12 = tot[o_v + 5]
                g20 = tot[o_v + 6]
                g21 = tot[o_v + 7]
                g22 = tot[o_v + 8]
            det = (m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20)
                   + m02 * (m10 * m21 - m11 * m20))
            det_m[i] = det
            if det > det_min:
                inv = 1.0 / det
                l00 = (m11 * m22 - m12 * m21) * inv
                l01 = (m02 * m21 - m01 * m22) * inv
                l02 = (m01 * m12 - m02 * m11) * inv
                l10 = (m12 * m20 - m10 * m22) * inv
                l11 = (m00 * m22 - m02 * m20) * inv
                l12 = (m02 * m10 - m00 * m12) * inv
                l20 = (m10 * m21 - m11 * m20) * inv
                l21 = (m01 * m20 - m00 * m21) * inv
                l22 = (m00 * m11 - m01 * m10) * inv
            else:
                l00 = l11 = l22 = 1.0
                l01 = l02 = l10 = l12 = l20 = l21 = 0.0
            for a in range(dim):
                b[a, i] = tot[o_b + a]
            grad_rho[0, i] = l00 * gr0 + l01 * gr1 + l02 * gr2
            grad_v[0, 0, i] = l00 * g00 + l01 * g01 + l02 * g02
            if dim > 1:
                grad_rho[1, i] = l10 * gr0 + l11 * gr1 + l12 * gr2
                grad_v[0, 1, i] = l10 * g00 + l11 * g01 + l12 * g02
                grad_v[1, 0, i] = l00 * g10 + l01 * g11 + l02 * g12
                grad_v[1, 1, i] = l10 * g10 + l11 * g11 + l12 * g12
            if dim > 2:
                grad_rho[2, i] = l20 * gr0 + l21 * gr1 + l22 * gr2
                grad_v[0, 2, i] = l20 * g00 + l21 * g01 + l22 * g02
                grad_v[1, 2, i] = l20 * g10 + l21 * g11 + l22 * g12
                grad_v[2, 0, i] = l00 * g20 + l01 * g21 + l02 * g22
                grad_v[2, 1, i] = l10 * g20 + l11 * g21 + l12 * g22
                grad_v[2, 2, i] = l20 * g20 + l21 * g21 + l22 * g22
