"""Reference implementations for the tests (and the benchmarks that time them against the solver's
loops: benchmarks/flux_before_after.py, float32_storage.py, gradient_pass.py).

The straightforward gather loops over *full* neighbour rows that the solver's
pair-symmetric loops (``sphale.fluxes.sph_ale``, ``sphale.reconstruction.gradients``)
must reproduce: each pair term is computed from both sides, independently of the block
buffers; the plain pair-symmetric gradient loop that the batched one reproduces bit for bit;
the O(N^2) neighbour search. Kept out of the package: the solver never calls them.
"""
import math

import numpy as np

from sphale._numba import njit, pnjit, prange
from sphale.fluxes.sph_ale import FLUID, GHOST_WALL, _tait_rho_near
from sphale.kernels import kernel_fac, kernel_w
from sphale.kernels.pair import kernel_pair, pair_geometry
from sphale.neighbours.blocks import zero_rows
from sphale.physics.eos import tait_p, tait_rho
from sphale.reconstruction.gradients import _add_own_row, _add_pair_row, _pair_products
from sphale.reconstruction.limiters import limited_slope
from sphale.riemann import riemann_solve

_CUBIC = 1


@pnjit
def _interact_gradients(n_real, kid, x, h, w, rho, v, ptr, idx, det_min,
                        grad_rho, grad_v, b, shepard, det_m):
    dim = x.shape[0]
    for i in prange(n_real):
        xi0 = x[0, i]
        xi1 = x[1, i] if dim > 1 else 0.0
        xi2 = x[2, i] if dim > 2 else 0.0
        vi0 = v[0, i]
        vi1 = v[1, i] if dim > 1 else 0.0
        vi2 = v[2, i] if dim > 2 else 0.0
        rhoi = rho[i]
        hi = h[i]
        m00 = m01 = m02 = m10 = m11 = m12 = m20 = m21 = m22 = 0.0
        gr0 = gr1 = gr2 = 0.0
        g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
        b0 = b1 = b2 = 0.0
        sh = w[i] * kernel_w(kid, 0.0, hi, dim)
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            d0 = xi0 - x[0, j]
            d1 = xi1 - x[1, j] if dim > 1 else 0.0
            d2 = xi2 - x[2, j] if dim > 2 else 0.0
            r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            hij = 0.5 * (hi + h[j])
            fac = kernel_fac(kid, r, hij, dim)
            if fac == 0.0:
                continue
            wj = w[j]
            sh += wj * kernel_w(kid, r, hij, dim)
            # grad_i W_ij = fac (x_i - x_j); weighted by w_j
            a0 = wj * fac * d0
            a1 = wj * fac * d1
            a2 = wj * fac * d2
            b0 += a0
            b1 += a1
            b2 += a2
            # M_ab = sum w_j gradW_a (x_j - x_i)_b ; (x_j - x_i) = -d
            m00 -= a0 * d0
            m01 -= a0 * d1
            m02 -= a0 * d2
            m10 -= a1 * d0
            m11 -= a1 * d1
            m12 -= a1 * d2
            m20 -= a2 * d0
            m21 -= a2 * d1
            m22 -= a2 * d2
            dr = rho[j] - rhoi
            gr0 += dr * a0
            gr1 += dr * a1
            gr2 += dr * a2
            dv0 = v[0, j] - vi0
            dv1 = (v[1, j] - vi1) if dim > 1 else 0.0
            dv2 = (v[2, j] - vi2) if dim > 2 else 0.0
            g00 += dv0 * a0
            g01 += dv0 * a1
            g02 += dv0 * a2
            g10 += dv1 * a0
            g11 += dv1 * a1
            g12 += dv1 * a2
            g20 += dv2 * a0
            g21 += dv2 * a1
            g22 += dv2 * a2
        # complete the unused dimensions so that the 3x3 algebra below is generic
        if dim < 3:
            m22 = 1.0
        if dim < 2:
            m11 = 1.0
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
        # grad = L raw (raw_b index is the derivative direction)
        c0 = l00 * gr0 + l01 * gr1 + l02 * gr2
        c1 = l10 * gr0 + l11 * gr1 + l12 * gr2
        c2 = l20 * gr0 + l21 * gr1 + l22 * gr2
        grad_rho[0, i] = c0
        b[0, i] = b0
        shepard[i] = sh
        grad_v[0, 0, i] = l00 * g00 + l01 * g01 + l02 * g02
        if dim > 1:
            grad_rho[1, i] = c1
            b[1, i] = b1
            grad_v[0, 1, i] = l10 * g00 + l11 * g01 + l12 * g02
            grad_v[1, 0, i] = l00 * g10 + l01 * g11 + l02 * g12
            grad_v[1, 1, i] = l10 * g10 + l11 * g11 + l12 * g12
        if dim > 2:
            grad_rho[2, i] = c2
            b[2, i] = b2
            grad_v[0, 2, i] = l20 * g00 + l21 * g01 + l22 * g02
            grad_v[1, 2, i] = l20 * g10 + l21 * g11 + l22 * g12
            grad_v[2, 0, i] = l00 * g20 + l01 * g21 + l02 * g22
            grad_v[2, 1, i] = l10 * g20 + l11 * g21 + l12 * g22
            grad_v[2, 2, i] = l20 * g20 + l21 * g21 + l22 * g22


@pnjit
def interact_gradients_pairs(n_real, kid, kappa, x, h, w, rho, v, ptr, idx, bstart, boff, buf):
    """Pair-symmetric raw sums into the block buffers (``sphale.reconstruction.gradients``'s module
    docstring): ``interact_gradients_batched`` as a plain loop, the same sums bit for bit (the pair
    geometry's own arithmetic: ``tests/unit/test_kernels.py``).

    ``ptr, idx``: a half list; ``bstart, boff``: its ``PairBlocks``; ``buf``: (rows, columns).
    Columns (``gradient_columns``): 0 S'; b; raw grad rho; raw grad v (row-major); M upper
    triangle (00, 01, 11, 02, 12, 22).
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
            for k in range(ptr[i], ptr[i + 1]):
                j = idx[k]
                d0, d1, d2, r2, hij, reach2 = pair_geometry(x, h, i, j, kappa, 0.0, dim)
                if r2 >= reach2:
                    continue  # outside the support (a skin pair of the Verlet list)
                wk, fac = kernel_pair(kid, math.sqrt(r2), hij, dim)
                if fac == 0.0:
                    continue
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
                # i side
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
                _add_pair_row(buf, base + j, dim, o_b, o_r, o_v, o_m, wi, wk, t0, t1, t2, r0, r1, r2_, p00, p01, p02,
                              p10, p11, p12, p20, p21, p22, q00, q01, q11, q02, q12, q22)
            _add_own_row(buf, base + i, dim, o_b, o_r, o_v, o_m, sh, b0, b1, b2, gr0, gr1, gr2, g00, g01, g02, g10,
                         g11, g12, g20, g21, g22, m00, m01, m11, m02, m12, m22)


@njit(inline="always")
def _muscl_component(lim_id, grad, a, i, j, phi_i, phi_j, e0, e1, e2, dim):
    """Limited extrapolations (phi_L, phi_R) of component a to the midpoint of the pair."""
    delta = phi_j - phi_i
    s_i = grad[a, 0, i] * e0
    s_j = grad[a, 0, j] * e0
    if dim > 1:
        s_i += grad[a, 1, i] * e1
        s_j += grad[a, 1, j] * e1
    if dim > 2:
        s_i += grad[a, 2, i] * e2
        s_j += grad[a, 2, j] * e2
    return phi_i + 0.5 * limited_slope(lim_id, s_i, delta), phi_j - 0.5 * limited_slope(lim_id, s_j, delta)


@njit  # serial: a test reference compiles faster without parallel=True
def _interact_sph_ale_reference(n_real, kid, rs_id, lim_id, x, h, w, rho, v, v0, kind,
                      grad_rho, grad_v, ptr, idx, rho0, c0, gamma, p0, eta, gravity,
                      dw, dm, dmv, dm_in):
    dim = x.shape[0]
    for i in prange(n_real):
        if kind[i] != FLUID:
            # inlet buffer: state imposed, moves with v0
            dw[i] = 0.0
            dm[i] = 0.0
            dm_in[i] = 0.0
            for a in range(dim):
                dmv[a, i] = 0.0
            continue
        hi = h[i]
        rhoi = rho[i]
        acc_w = 0.0
        acc_m = 0.0
        acc_m_in = 0.0  # the part exchanged with inlet buffer particles (mass balance)
        acc_q0 = 0.0
        acc_q1 = 0.0
        acc_q2 = 0.0
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            # geometry: e = x_j - x_i (exact negative of the j-side value)
            e0 = x[0, j] - x[0, i]
            e1 = (x[1, j] - x[1, i]) if dim > 1 else 0.0
            e2 = (x[2, j] - x[2, i]) if dim > 2 else 0.0
            r = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            if r == 0.0:
                continue
            hij = 0.5 * (hi + h[j])
            fac = kernel_fac(kid, r, hij, dim)
            if fac == 0.0:
                continue
            # grad_i W_ij = fac (x_i - x_j) = -fac e ; its size along n: gn = -fac r > 0
            inv_r = 1.0 / r
            n0 = e0 * inv_r
            n1 = e1 * inv_r
            n2 = e2 * inv_r
            gn = -fac * r
            wj = w[j]
            # MUSCL: limited extrapolation of rho and v to the midpoint
            delta = rho[j] - rhoi
            s_i = grad_rho[0, i] * e0
            s_j = grad_rho[0, j] * e0
            if dim > 1:
                s_i += grad_rho[1, i] * e1
                s_j += grad_rho[1, j] * e1
            if dim > 2:
                s_i += grad_rho[2, i] * e2
                s_j += grad_rho[2, j] * e2
            rho_l = rhoi + 0.5 * limited_slope(lim_id, s_i, delta)
            rho_r = rho[j] - 0.5 * limited_slope(lim_id, s_j, delta)
            vl0, vr0 = _muscl_component(lim_id, grad_v, 0, i, j, v[0, i], v[0, j], e0, e1, e2, dim)
            vl1 = vr1 = vl2 = vr2 = 0.0
            if dim > 1:
                vl1, vr1 = _muscl_component(lim_id, grad_v, 1, i, j, v[1, i], v[1, j], e0, e1, e2, dim)
            if dim > 2:
                vl2, vr2 = _muscl_component(lim_id, grad_v, 2, i, j, v[2, i], v[2, j], e0, e1, e2, dim)
            p_l = tait_p(rho_l, rho0, c0, gamma, p0)
            p_r = tait_p(rho_r, rho0, c0, gamma, p0)
            u_l = vl0 * n0 + vl1 * n1 + vl2 * n2
            u_r = vr0 * n0 + vr1 * n1 + vr2 * n2
            rs_pair = 0 if kind[j] == GHOST_WALL else rs_id  # wall: partial Riemann problem, full acoustic
            p_s, u_s = riemann_solve(rs_pair, rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma, p0, eta)
            rho_e = tait_rho(p_s, rho0, c0, gamma, p0)
            # interface moves with the pair midpoint
            v0n = 0.5 * (v0[0, i] + v0[0, j]) * n0
            dv0g = (v0[0, j] - v0[0, i]) * n0
            if dim > 1:
                v0n += 0.5 * (v0[1, i] + v0[1, j]) * n1
                dv0g += (v0[1, j] - v0[1, i]) * n1
            if dim > 2:
                v0n += 0.5 * (v0[2, i] + v0[2, j]) * n2
                dv0g += (v0[2, j] - v0[2, i]) * n2
            # tangential velocity upwinded with respect to the moving interface
            if u_s >= v0n:
                t0 = vl0 - u_l * n0
                t1 = vl1 - u_l * n1
                t2 = vl2 - u_l * n2
            else:
                t0 = vr0 - u_r * n0
                t1 = vr1 - u_r * n1
                t2 = vr2 - u_r * n2
            ve0 = u_s * n0 + t0
            ve1 = u_s * n1 + t1
            ve2 = u_s * n2 + t2
            if kind[j] == GHOST_WALL:
                mflux = 0.0  # the interface is the wall itself: impermeable, only pressure acts
            else:
                mflux = rho_e * (u_s - v0n) * gn  # rho_E (v_E - v0_ij) . gradW
            acc_m += wj * mflux
            if kind[j] == 1:
                acc_m_in += wj * mflux
            acc_q0 += wj * (ve0 * mflux + p_s * gn * n0)
            acc_q1 += wj * (ve1 * mflux + p_s * gn * n1)
            acc_q2 += wj * (ve2 * mflux + p_s * gn * n2)
            acc_w += wj * dv0g * gn
        wi = w[i]
        mi = wi * rhoi
        dw[i] = wi * acc_w
        dm[i] = -2.0 * wi * acc_m
        dm_in[i] = -2.0 * wi * acc_m_in
        dmv[0, i] = -2.0 * wi * acc_q0 + mi * gravity[0]
        if dim > 1:
            dmv[1, i] = -2.0 * wi * acc_q1 + mi * gravity[1]
        if dim > 2:
            dmv[2, i] = -2.0 * wi * acc_q2 + mi * gravity[2]


def enforce_walls_numpy(pa, walls):
    """The wall safety net as the NumPy loop over walls it was (boundaries.inlet_outlet.enforce_walls
    now runs it compiled): returns (fluid, guard, dormant) mirror counts."""
    from sphale.particles.arrays import DORMANT, GUARD

    n = pa.n_real
    counts = [0, 0, 0]
    for wall in walls:
        if not wall.enforce:
            continue
        x = pa.x[:, :n]
        d = wall.signed_distance(x)
        movable = (pa.kind[:n] == FLUID) | (pa.kind[:n] == GUARD) | (pa.kind[:n] == DORMANT)
        behind = (d < 0.0) & (d > -0.5 * float(pa.h[:n].max())) & wall.covers(x, 0.0) & movable
        if not behind.any():
            continue
        idx = np.flatnonzero(behind)
        nrm = wall.normal[:, None]
        pa.x[:, idx] -= 2.0 * d[idx] * nrm
        vn = np.einsum("k,kn->n", wall.normal, pa.v[:, idx])
        pa.v[:, idx] -= 2.0 * np.minimum(vn, 0.0) * nrm
        pa.mv[:, idx] = pa.m[idx] * pa.v[:, idx]
        for slot, kind in enumerate((FLUID, GUARD, DORMANT)):
            counts[slot] += int((pa.kind[idx] == kind).sum())
    return tuple(counts)


def brute_force_neighbours(x, h, n_query, n_total, kappa, skin):
    """O(N^2) neighbour search: the sorted neighbour arrays, with the cell list's criterion."""
    xs = x[:, :n_total]
    out = []
    for i in range(n_query):
        r2 = ((xs - xs[:, i : i + 1]) ** 2).sum(axis=0)
        rc = kappa * 0.5 * (h[i] + h[:n_total]) + skin
        nb = np.flatnonzero(r2 < rc * rc)
        out.append(nb[nb != i])
    return out
