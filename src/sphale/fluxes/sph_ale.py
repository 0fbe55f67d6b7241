r"""The SPH-ALE residual: one gather loop over the neighbour pairs (second pass of MUSCL).

For every real particle i (Vila 1999; Marongiu 2007):

.. math::
    \frac{d\omega_i}{dt} &= \omega_i \sum_j \omega_j (v_{0,j} - v_{0,i})\cdot\nabla_i W_{ij}\\
    \frac{d(\omega\rho)_i}{dt} &= -2\omega_i \sum_j \omega_j\,
        \rho_E (v_E - v_{0,ij})\cdot\nabla_i W_{ij}\\
    \frac{d(\omega\rho v)_i}{dt} &= -2\omega_i \sum_j \omega_j
        \big[\rho_E v_E ((v_E - v_{0,ij})\cdot\nabla_i W_{ij}) + p_E \nabla_i W_{ij}\big]
        + \omega_i\rho_i g

where (rho_E, v_E, p_E) solve the 1D Riemann problem along
:math:`n_{ij} = (x_j - x_i)/|x_j - x_i|` between the MUSCL states reconstructed at
the pair midpoint, sampled on the ray moving with :math:`v_{0,ij}\cdot n_{ij}`.

The pair term is computed so that it is *bitwise* antisymmetric (i <-> j gives
the exact negative): with a pair-symmetric h_ij, total mass and momentum are
conserved to round-off.
"""
import math

from .._numba import njit, pnjit, prange
from ..kernels import kernel_fac
from ..physics.eos import tait_p, tait_rho
from ..reconstruction.limiters import limited_slope
from ..riemann import riemann_solve

FLUID = 0
GHOST_WALL = 3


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


@pnjit
def _interact_sph_ale(n_real, kid, rs_id, lim_id, x, h, w, rho, v, v0, kind,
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
            p_s, u_s = riemann_solve(rs_id, rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma, p0, eta)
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
