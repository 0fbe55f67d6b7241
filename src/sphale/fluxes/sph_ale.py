r"""The SPH-ALE residual: the loop over the neighbour pairs (second pass of MUSCL).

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

Three loops compute the same rates:

* ``_interact_sph_ale_reference`` in ``tests/reference.py``, a gather over full
  neighbour rows that solves each pair's Riemann problem twice (the test reference);
* :func:`interact_sph_ale_pairs` + :func:`update_sph_ale_rates` (the solver's): each
  unordered pair of a *half* list is reconstructed and solved **once**; the interface
  state (rho_E, v_E, p_E) is combined with each particle's own kernel gradient, and the
  two contributions are summed into per-block buffers (``neighbours.plan_blocks``: no
  atomics, a fixed summation order whatever the thread count), then per particle. With
  the plain gradient the j term is the exact negative of the i term (the same floats
  negated), so the conservation of the reference is kept bit for bit pair by pair. Both
  particles also see the same v_E at an exact tie of the upwind test (u* = v0_ij.n, where a
  gather takes each side's own tangential velocity).

  Why buffers and not per-pair interface states gathered in a second pass: storing
  (rho_E, v_E, p_E) per half pair costs >= 4 doubles x 25 half pairs = 800 B per particle
  in 2D (plus a full list and an entry -> pair map), against the 1 kB per particle budget;
  the block buffers cost one row per particle plus short windows, and keep one parallel
  launch per pass;
* :func:`interact_sph_ale_batched`, the same pair sums in batches that the compiler
  vectorises, for the usual numerics (:func:`batched_supported`; 1.55x the scalar loop at
  N = 1e5, benchmarks/README.md), which the solver uses where it applies.

Kernel-gradient correction (docs/method.md, "Corrections"; ``grad_corr``):

.. math::
    \widetilde{\nabla W}_{ij} = \nabla_i W_{ij} - \beta_{ij} b_i,\qquad
    \beta_{ij} = \frac{W_{ij}}{\sum_{k \ne i} \omega_k W_{ik}},\qquad
    b_i = \sum_j \omega_j \nabla_i W_{ij}

so that :math:`\sum_j \omega_j \widetilde{\nabla W}_{ij} = 0`, for particles with a full
support only (:func:`restrict_correction`): at a free surface :math:`b_i` is the truncated
support itself, through which a uniform pressure pushes the surface particle outwards (the
weak free-surface condition p = 0); corrected away, the jet case loses its free surface
(measured at dx = B/10: e_cp 9, mass balance 7e-2). The Riemann problem
stays along :math:`n_{ij}`; the fluxes are :math:`F_E \cdot \widetilde{\nabla W}_{ij}`
with the full vector. The pair terms are no longer antisymmetric: mass and momentum
drift (measured in ``tests/consistency/test_pair_symmetric_flux.py``).

Special rules (both loops): inlet buffer particles (kind 1; their periodic images keep kind 1) get zero rates but act on
their fluid neighbours; a wall-ghost partner (kind 3) carries no mass flux; ``dm_in``
is the part of the mass rate received from inlet particles; gravity acts on
:math:`\omega_i\rho_i`.
"""
import math

import numpy as np

from .._numba import njit, pnjit, prange
from ..particles.arrays import FLUID, GHOST_WALL, INLET
from ..physics.eos import halley7_step, tait_arg, tait_pc, tait_rho
from ..kernels.ids import KernelId
from ..kernels.pair import kernel_pair, pair_geometry
from ..neighbours.blocks import block_totals, zero_rows
from ..reconstruction.limiters import LimiterId, limited_slope
from ..riemann import riemann_solve
from ..riemann.acoustic import acoustic_star, star_state
from ..riemann.low_dissipation import dissipation_factor, low_dissipation_star
from ..riemann.ids import RiemannId

_MINMOD = int(LimiterId.MINMOD)
_WENDLAND_C2 = int(KernelId.WENDLAND_C2)
_CUBIC = int(KernelId.CUBIC_SPLINE)
_ACOUSTIC = int(RiemannId.ACOUSTIC)
_LOW_DISSIPATION = int(RiemannId.LOW_DISSIPATION)


@njit(inline="always")
def _riemann(rs_id, rho_l, u_l, p_l, c_l, rho_r, u_r, p_r, c_r, rho0, c0, gamma, p0, eta):
    """``riemann_solve`` with the two acoustic solvers inlined into the pair loop, from the
    states' sound speeds (computed with their pressures).

    The dispatcher is an out-of-line call that spills the pair's live state: measured 14 %
    (N = 1e4) to 30 % (N = 1e5) of the flux loop.
    """
    if rs_id == _LOW_DISSIPATION:
        return low_dissipation_star(rho_l, u_l, p_l, c_l, rho_r, u_r, p_r, c_r, eta)
    if rs_id == _ACOUSTIC:
        return acoustic_star(rho_l, u_l, p_l, c_l, rho_r, u_r, p_r, c_r)
    return riemann_solve(rs_id, rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma, p0, eta)


@njit(inline="always")
def _slope(lim_id, s, delta):
    """``limited_slope`` with a branch-free minmod (the default; equal to it bit for bit).

    minmod(s, d): the one of smaller magnitude when both have the same sign, else 0, as
    two selects (no data-dependent branch, which the pair loop's sign tests otherwise
    mispredict: measured 17 % of the flux loop). A zero argument gives 0 either way.
    """
    if lim_id != _MINMOD:
        return limited_slope(lim_id, s, delta)
    m = s if abs(s) < abs(delta) else delta
    return m if (s > 0.0) == (delta > 0.0) else 0.0


@njit(inline="always")
def _muscl_pair(lim_id, grad, a, i, j, phi_i, phi_j, e0, e1, e2, dim):
    """Limited extrapolations (phi_L, phi_R) of component a to the pair midpoint, with :func:`_slope`."""
    delta = phi_j - phi_i
    s_i = grad[a, 0, i] * e0
    s_j = grad[a, 0, j] * e0
    if dim > 1:
        s_i += grad[a, 1, i] * e1
        s_j += grad[a, 1, j] * e1
    if dim > 2:
        s_i += grad[a, 2, i] * e2
        s_j += grad[a, 2, j] * e2
    return phi_i + 0.5 * _slope(lim_id, s_i, delta), phi_j - 0.5 * _slope(lim_id, s_j, delta)


@njit(inline="always")
def _tait_rho_near(p, rho_guess, rho0, c0, gamma, p0):
    r"""``tait_rho(p)`` by Halley iterations from a nearby density (gamma = 7), to round-off.

    ``arg**(1/gamma)`` is a libm ``pow`` call that cost a third of the flux loop. The pair's
    interface density is close to the mean of its two states; Halley's iteration on
    :math:`f(y) = y^7 - a`, :math:`a = 1 + \gamma (p - p_0)/(\rho_0 c_0^2)`,

    .. math:: y \leftarrow y - y\,\frac{y^7 - a}{4 y^7 + 3 a}

    (integer power, one division) converges cubically, the error after a step being about
    ``4 e^3``: a step below 1e-6 (relative) leaves an error under 1e-17, so it stops there
    (two steps from a guess within 1e-3). A guess more than 5 % off, another gamma or a
    state near cavitation falls back to ``tait_rho``.
    """
    if gamma != 7.0:
        return tait_rho(p, rho0, c0, gamma, p0)
    arg = tait_arg(p, rho0, c0, gamma, p0)
    if arg < 0.5:
        return tait_rho(p, rho0, c0, gamma, p0)
    y = rho_guess * (1.0 / rho0)
    for _ in range(4):
        dy = halley7_step(y, arg)
        if abs(dy) > 0.05 * y:
            break
        y -= dy
        if abs(dy) < 1e-6 * y:
            return rho0 * y
    return tait_rho(p, rho0, c0, gamma, p0)


@njit(inline="always")
def _interface_motion(dim, v0i0, v0i1, v0i2, v0j0, v0j1, v0j2, n0, n1, n2):
    """(v0_ij . n, (v0_j - v0_i) . n): the interface moves with the pair midpoint (both loops)."""
    v0n = 0.5 * (v0i0 + v0j0) * n0
    dv0g = (v0j0 - v0i0) * n0
    if dim > 1:
        v0n += 0.5 * (v0i1 + v0j1) * n1
        dv0g += (v0j1 - v0i1) * n1
    if dim > 2:
        v0n += 0.5 * (v0i2 + v0j2) * n2
        dv0g += (v0j2 - v0i2) * n2
    return v0n, dv0g


@njit(inline="always")
def _interface_velocity(u_s, v0n, n0, n1, n2, vl0, vl1, vl2, u_l, vr0, vr1, vr2, u_r):
    """v_E = u* n + the tangential velocity of the side upwind of the moving interface (a
    select: both loops)."""
    up = u_s >= v0n
    t0 = (vl0 - u_l * n0) if up else (vr0 - u_r * n0)
    t1 = (vl1 - u_l * n1) if up else (vr1 - u_r * n1)
    t2 = (vl2 - u_l * n2) if up else (vr2 - u_r * n2)
    return u_s * n0 + t0, u_s * n1 + t1, u_s * n2 + t2


@njit(inline="always")
def _add_flux_row(buf, row, dim, o_w, mass, q0, q1, q2, vol):
    """buf[row] += (mass, momentum (dim components), volume): the common columns of a flux
    buffer row (the inlet column apart: each caller adds it under its own condition)."""
    buf[row, 0] += mass
    buf[row, 1] += q0
    if dim > 1:
        buf[row, 2] += q1
    if dim > 2:
        buf[row, 3] += q2
    buf[row, o_w] += vol


@pnjit(size_arg="n_real")
def restrict_correction(n_real, shepard, shepard_nb, full_support):
    """No kernel-gradient correction (S' = 0 reads as none) for particles without a full support."""
    for i in prange(n_real):
        if shepard[i] < full_support:
            shepard_nb[i] = 0.0


def flux_columns(dim):
    """Columns of the flux pass buffer: mass, momentum (dim), volume, mass from inlets."""
    return dim + 3


@pnjit
def interact_sph_ale_pairs(n_real, kid, rs_id, lim_id, grad_corr, kappa, x, h, w, rho, v, v0, kind,
                            grad_rho, grad_v, b, shepard_nb, ptr, idx, bstart, boff,
                            rho0, c0, gamma, p0, eta, buf):
    """Pair-symmetric SPH-ALE sums into the block buffers (module docstring).

    ``ptr, idx``: a half list; ``bstart, boff``: its ``PairBlocks``; ``buf``: (rows,
    ``flux_columns(dim)``), columns: sum_j w_j rho_E (v_E - v0_ij).G, sum_j w_j
    [rho_E v_E ((v_E - v0_ij).G) + p_E G] (dim), sum_j w_j (v0_j - v0_i).G, and the
    mass part from inlet partners, with G the plain or (``grad_corr``) corrected gradient.
    ``b`` and ``shepard_nb`` (S') are read only with ``grad_corr``.
    """
    dim = x.shape[0]
    o_w = 1 + dim
    o_in = 2 + dim
    for c in prange(bstart.shape[0] - 1):
        s0 = bstart[c]
        base = boff[c] - s0  # buffer row of particle j: base + j
        zero_rows(buf, boff[c], boff[c + 1])
        for i in range(s0, bstart[c + 1]):
            fluid_i = kind[i] == FLUID
            inlet_i = kind[i] == INLET
            rhoi = rho[i]
            wi = w[i]
            acc_w = 0.0
            acc_m = 0.0
            acc_m_in = 0.0
            acc_q0 = 0.0
            acc_q1 = 0.0
            acc_q2 = 0.0
            binv_i = 0.0
            bi0 = bi1 = bi2 = 0.0
            if grad_corr:
                if shepard_nb[i] > 0.0:
                    binv_i = 1.0 / shepard_nb[i]
                bi0 = b[0, i]
                bi1 = b[1, i] if dim > 1 else 0.0
                bi2 = b[2, i] if dim > 2 else 0.0
            for k in range(ptr[i], ptr[i + 1]):
                j = idx[k]
                kj = kind[j]
                fluid_j = j < n_real and kj == FLUID
                if not (fluid_i or fluid_j):
                    continue
                e0, e1, e2, r2, hij, reach2 = pair_geometry(x, h, j, i, kappa, 0.0, dim)  # e = x_j - x_i
                if r2 >= reach2 or r2 == 0.0:
                    continue  # outside the support (a skin pair of the Verlet list), or coincident
                r = math.sqrt(r2)
                wk, fac = kernel_pair(kid, r, hij, dim)
                if fac == 0.0:
                    continue
                # grad_i W_ij = fac (x_i - x_j) = gn n, gn = -fac r > 0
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
                rho_l = rhoi + 0.5 * _slope(lim_id, s_i, delta)
                rho_r = rho[j] - 0.5 * _slope(lim_id, s_j, delta)
                vl0, vr0 = _muscl_pair(lim_id, grad_v, 0, i, j, v[0, i], v[0, j], e0, e1, e2, dim)
                vl1 = vr1 = vl2 = vr2 = 0.0
                if dim > 1:
                    vl1, vr1 = _muscl_pair(lim_id, grad_v, 1, i, j, v[1, i], v[1, j], e0, e1, e2, dim)
                if dim > 2:
                    vl2, vr2 = _muscl_pair(lim_id, grad_v, 2, i, j, v[2, i], v[2, j], e0, e1, e2, dim)
                p_l, c_l = tait_pc(rho_l, rho0, c0, gamma, p0)
                p_r, c_r = tait_pc(rho_r, rho0, c0, gamma, p0)
                u_l = vl0 * n0 + vl1 * n1 + vl2 * n2
                u_r = vr0 * n0 + vr1 * n1 + vr2 * n2
                # a wall pair is the wall's partial Riemann problem, p* = p + rho c (u - u_w): always the
                # full acoustic solver (a low-dissipation p* would let particles through the wall)
                rs_pair = 0 if kj == GHOST_WALL else rs_id
                p_s, u_s = _riemann(rs_pair, rho_l, u_l, p_l, c_l, rho_r, u_r, p_r, c_r, rho0, c0, gamma, p0, eta)
                rho_e = _tait_rho_near(p_s, 0.5 * (rho_l + rho_r), rho0, c0, gamma, p0)
                v0n, dv0g = _interface_motion(dim, v0[0, i], v0[1, i] if dim > 1 else 0.0,
                                              v0[2, i] if dim > 2 else 0.0, v0[0, j], v0[1, j] if dim > 1 else 0.0,
                                              v0[2, j] if dim > 2 else 0.0, n0, n1, n2)
                ve0, ve1, ve2 = _interface_velocity(u_s, v0n, n0, n1, n2, vl0, vl1, vl2, u_l, vr0, vr1, vr2, u_r)
                wall = kj == GHOST_WALL  # the interface is the wall itself: impermeable
                if not grad_corr:
                    # i term; the j term is its exact negative (volume: the same)
                    mflux = 0.0 if wall else rho_e * (u_s - v0n) * gn
                    f0 = ve0 * mflux + p_s * gn * n0
                    f1 = ve1 * mflux + p_s * gn * n1
                    f2 = ve2 * mflux + p_s * gn * n2
                    if fluid_i:
                        acc_m += wj * mflux
                        if kj == INLET:  # a buffer particle or its periodic image (ghosts keep INLET)
                            acc_m_in += wj * mflux
                        acc_q0 += wj * f0
                        acc_q1 += wj * f1
                        acc_q2 += wj * f2
                        acc_w += wj * dv0g * gn
                    if fluid_j:
                        row = base + j
                        _add_flux_row(buf, row, dim, o_w, -(wi * mflux), -(wi * f0), -(wi * f1), -(wi * f2),
                                      wi * dv0g * gn)
                        if inlet_i:
                            buf[row, o_in] -= wi * mflux
                    continue
                # corrected gradients: G_i = gn n - beta_ij b_i, G_j = -gn n - beta_ji b_j
                vr_0 = ve0 - 0.5 * (v0[0, i] + v0[0, j])
                vr_1 = (ve1 - 0.5 * (v0[1, i] + v0[1, j])) if dim > 1 else 0.0
                vr_2 = (ve2 - 0.5 * (v0[2, i] + v0[2, j])) if dim > 2 else 0.0
                dw0 = v0[0, j] - v0[0, i]
                dw1 = (v0[1, j] - v0[1, i]) if dim > 1 else 0.0
                dw2 = (v0[2, j] - v0[2, i]) if dim > 2 else 0.0
                if fluid_i:
                    beta = wk * binv_i
                    gi0 = gn * n0 - beta * bi0
                    gi1 = gn * n1 - beta * bi1
                    gi2 = gn * n2 - beta * bi2
                    mf = 0.0
                    if not wall:
                        mf = rho_e * ((u_s - v0n) * gn - beta * (vr_0 * bi0 + vr_1 * bi1 + vr_2 * bi2))
                    acc_m += wj * mf
                    if kj == INLET:  # a buffer particle or its periodic image (ghosts keep INLET)
                        acc_m_in += wj * mf
                    acc_q0 += wj * (ve0 * mf + p_s * gi0)
                    acc_q1 += wj * (ve1 * mf + p_s * gi1)
                    acc_q2 += wj * (ve2 * mf + p_s * gi2)
                    acc_w += wj * (dv0g * gn - beta * (dw0 * bi0 + dw1 * bi1 + dw2 * bi2))
                if fluid_j:
                    sj = shepard_nb[j]
                    beta = wk / sj if sj > 0.0 else 0.0
                    bj0 = b[0, j]
                    bj1 = b[1, j] if dim > 1 else 0.0
                    bj2 = b[2, j] if dim > 2 else 0.0
                    gj0 = -gn * n0 - beta * bj0
                    gj1 = -gn * n1 - beta * bj1
                    gj2 = -gn * n2 - beta * bj2
                    mf = rho_e * (-(u_s - v0n) * gn - beta * (vr_0 * bj0 + vr_1 * bj1 + vr_2 * bj2))
                    row = base + j
                    _add_flux_row(buf, row, dim, o_w, wi * mf, wi * (ve0 * mf + p_s * gj0),
                                  wi * (ve1 * mf + p_s * gj1), wi * (ve2 * mf + p_s * gj2),
                                  wi * (dv0g * gn + beta * (dw0 * bj0 + dw1 * bj1 + dw2 * bj2)))
                    if inlet_i:
                        buf[row, o_in] += wi * mf
            if fluid_i:
                row = base + i
                _add_flux_row(buf, row, dim, o_w, acc_m, acc_q0, acc_q1, acc_q2, acc_w)
                buf[row, o_in] += acc_m_in


@pnjit(size_arg="n_real")
def update_sph_ale_rates(n_real, kind, w, rho, v0, gravity, bstart, boff, bfirst, buf,
                          dw, dm, dmv, dm_in, dx):
    """Sum the block buffers of :func:`interact_sph_ale_pairs` into the rates of each particle.

    dw = w_i S_w, dm = -2 w_i S_m, dmv = -2 w_i S_q + w_i rho_i g, dm_in = -2 w_i S_in and
    dx = v0 (the position rate); zero rates (dx = v0) for non-fluid particles.
    """
    dim = dmv.shape[0]
    nc = buf.shape[1]
    o_w = 1 + dim
    o_in = 2 + dim
    for c in prange(bstart.shape[0] - 1):
        tot = np.empty(nc)
        for i in range(bstart[c], bstart[c + 1]):
            for a in range(dim):
                dx[a, i] = v0[a, i]
            if kind[i] != FLUID:
                dw[i] = 0.0
                dm[i] = 0.0
                dm_in[i] = 0.0
                for a in range(dim):
                    dmv[a, i] = 0.0
                continue
            block_totals(buf, bstart, boff, bfirst, c, i, tot)
            wi = w[i]
            mi = wi * rho[i]
            dw[i] = wi * tot[o_w]
            dm[i] = -2.0 * wi * tot[0]
            dm_in[i] = -2.0 * wi * tot[o_in]
            for a in range(dim):
                dmv[a, i] = -2.0 * wi * tot[1 + a] + mi * gravity[a]



#: rows of the per-pair scratch of :func:`interact_sph_ale_batched`: e (3), h_ij, rho_j, the
#: slope grad rho_j . e, v_j (3), the slopes grad v_j . e (3), v0_j (3), wall flag
_S_E, _S_H, _S_RHO, _S_SR, _S_V, _S_SV, _S_V0, _S_WALL, _S_ROWS = 0, 3, 4, 5, 6, 9, 12, 15, 16
#: pairs per batch (a compile-time constant: see the scratch in the loop)
_CHUNK = 64


@njit(inline="always")
def _muscl_values(phi_i, phi_j, s_i, s_j):
    """Minmod-limited midpoint states from the two projected slopes (as :func:`_muscl_pair`)."""
    delta = phi_j - phi_i
    return phi_i + 0.5 * _slope(_MINMOD, s_i, delta), phi_j - 0.5 * _slope(_MINMOD, s_j, delta)


@njit(inline="always")
def _batched_pair(kid, low_dissipation, exact, dim, sc, m, rhoi, gi, vi, v0i, gvi, rho0, c0, p0, eta):
    """One pair term of :func:`interact_sph_ale_batched` from the scratch column ``m``:
    (mass flux, momentum flux (3), volume term, flag). ``gi``, ``vi``, ``v0i``: tuples of 3,
    ``gvi``: 9 (row-major). ``exact=False``: two Halley steps and a flag when they may not
    suffice; ``exact=True``: :func:`_tait_rho_near` with its fallback (the flagged pairs)."""
    e0 = sc[_S_E, m]
    e1 = sc[_S_E + 1, m]
    e2 = sc[_S_E + 2, m]
    hij = sc[_S_H, m]
    r = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    _, fac = kernel_pair(kid, r, hij, dim)  # (1/r) dW/dr
    inv_r = 1.0 / r
    n0 = e0 * inv_r
    n1 = e1 * inv_r
    n2 = e2 * inv_r
    gn = -fac * r
    # MUSCL: slopes projected on e = x_j - x_i (those of j projected in the compaction pass)
    rho_l, rho_r = _muscl_values(rhoi, sc[_S_RHO, m], gi[0] * e0 + gi[1] * e1 + gi[2] * e2, sc[_S_SR, m])
    vl0, vr0 = _muscl_values(vi[0], sc[_S_V, m], gvi[0] * e0 + gvi[1] * e1 + gvi[2] * e2, sc[_S_SV, m])
    vl1 = vr1 = vl2 = vr2 = 0.0
    if dim > 1:
        vl1, vr1 = _muscl_values(vi[1], sc[_S_V + 1, m], gvi[3] * e0 + gvi[4] * e1 + gvi[5] * e2,
                                 sc[_S_SV + 1, m])
    if dim > 2:
        vl2, vr2 = _muscl_values(vi[2], sc[_S_V + 2, m], gvi[6] * e0 + gvi[7] * e1 + gvi[8] * e2,
                                 sc[_S_SV + 2, m])
    # Tait, gamma = 7 (the constant folds tait_pc's branch away)
    p_l, c_l = tait_pc(rho_l, rho0, c0, 7.0, p0)
    p_r, c_r = tait_pc(rho_r, rho0, c0, 7.0, p0)
    u_l = vl0 * n0 + vl1 * n1 + vl2 * n2
    u_r = vr0 * n0 + vr1 * n1 + vr2 * n2
    # acoustic star state; low dissipation limits its jump term (a wall pair: the full one)
    wall = sc[_S_WALL, m] != 0.0
    beta = 1.0
    if low_dissipation:
        bl = dissipation_factor(u_l, u_r, c_l, c_r, eta)
        beta = 1.0 if wall else bl
    p_s, u_s = star_state(rho_l, u_l, p_l, c_l, rho_r, u_r, p_r, c_r, beta)
    # interface density rho(p*): two Halley steps on y^7 = arg from the mean (_tait_rho_near)
    bad = False
    if exact:
        rho_e = _tait_rho_near(p_s, 0.5 * (rho_l + rho_r), rho0, c0, 7.0, p0)
    else:
        arg = tait_arg(p_s, rho0, c0, 7.0, p0)
        y = 0.5 * (rho_l + rho_r) * (1.0 / rho0)
        dy = halley7_step(y, arg)
        # the error after two steps is about 256 e0^9 (e0: the guess's): below 1e-17 for a first
        # step under 5e-3; larger steps (strong compressions), or near cavitation: the exact rule
        bad = abs(dy) > 5e-3 * y or arg < 0.5
        y -= dy
        y -= halley7_step(y, arg)
        rho_e = rho0 * y
    v0n, dv0g = _interface_motion(dim, v0i[0], v0i[1], v0i[2], sc[_S_V0, m], sc[_S_V0 + 1, m], sc[_S_V0 + 2, m],
                                  n0, n1, n2)
    ve0, ve1, ve2 = _interface_velocity(u_s, v0n, n0, n1, n2, vl0, vl1, vl2, u_l, vr0, vr1, vr2, u_r)
    mflux = 0.0 if wall else rho_e * (u_s - v0n) * gn
    return (mflux, ve0 * mflux + p_s * gn * n0, ve1 * mflux + p_s * gn * n1, ve2 * mflux + p_s * gn * n2,
            dv0g * gn, bad)


def batched_supported(kid, rs_id, lim_id, gamma, grad_corr):
    """Whether :func:`interact_sph_ale_batched` covers these numerics (else the scalar loop)."""
    return (not grad_corr and lim_id == _MINMOD and rs_id in (_ACOUSTIC, _LOW_DISSIPATION)
            and gamma == 7.0 and kid in (_WENDLAND_C2, _CUBIC))


@pnjit(error_model="numpy")
def interact_sph_ale_batched(n_real, kid, low_dissipation, kappa, x, h, w, rho, v, v0, kind,
                              grad_rho, grad_v, ptr, idx, bstart, boff,
                              rho0, c0, p0, eta, buf):
    """:func:`interact_sph_ale_pairs` for its common numerics, in batches the compiler vectorises.

    Same sums into the same buffers in the same order, for minmod, the acoustic or
    low-dissipation solver, gamma = 7 and no kernel-gradient correction
    (:func:`batched_supported`). Per particle i, three passes over its row:

    1. the pairs inside the support, compacted: the geometry, the partner's fields and its
       slopes projected on e are copied into a contiguous scratch (the compiler does not
       vectorise gathers);
    2. the pair terms (:func:`_batched_pair`) over the scratch, without a data-dependent
       branch: the wall's full acoustic solver, the upwind tangential velocity and the
       limiter are selects, and the interface density takes two Halley steps from the mean
       density (the scalar loop's early exit and fallback stop the vectorisation). A pair
       whose first step exceeds 5e-3 (two steps would not reach round-off), or near
       cavitation, is flagged and recomputed with :func:`_tait_rho_near`;
    3. the sums of i in row order and the terms of j into the block buffer (the scalar
       loop's order, so the conservation and thread-count independence are the same).

    ``error_model="numpy"``: a division by zero gives inf/NaN instead of raising; Numba's
    zero test before every division would stop the vectorisation (the divisors are r > 0,
    h_ij > 0, Z_L + Z_R > 0 and c > 0 here).
    """
    dim = x.shape[0]
    o_w = 1 + dim
    o_in = 2 + dim
    o = _S_ROWS  # first output row of the scratch
    for c in prange(bstart.shape[0] - 1):
        s0 = bstart[c]
        base = boff[c] - s0
        zero_rows(buf, boff[c], boff[c + 1])
        jj = np.empty(_CHUNK, dtype=np.int64)
        # one scratch of constant shape for the inputs and outputs of pass 2: the compiler
        # then proves its rows independent (separate arrays need run-time overlap checks, too
        # many of them here, and it gives up vectorising); the rows of absent dimensions stay 0
        sc = np.zeros((_S_ROWS + 6, _CHUNK))
        for i in range(s0, bstart[c + 1]):
            fluid_i = kind[i] == FLUID
            inlet_i = kind[i] == INLET
            wi = w[i]
            rhoi = rho[i]
            gi = (grad_rho[0, i], grad_rho[1, i] if dim > 1 else 0.0, grad_rho[2, i] if dim > 2 else 0.0)
            vi = (v[0, i], v[1, i] if dim > 1 else 0.0, v[2, i] if dim > 2 else 0.0)
            v0i = (v0[0, i], v0[1, i] if dim > 1 else 0.0, v0[2, i] if dim > 2 else 0.0)
            g1 = dim > 1
            g2 = dim > 2
            gvi = (grad_v[0, 0, i], grad_v[0, 1, i] if g1 else 0.0, grad_v[0, 2, i] if g2 else 0.0,
                   grad_v[1, 0, i] if g1 else 0.0, grad_v[1, 1, i] if g1 else 0.0,
                   grad_v[1, 2, i] if g2 else 0.0, grad_v[2, 0, i] if g2 else 0.0,
                   grad_v[2, 1, i] if g2 else 0.0, grad_v[2, 2, i] if g2 else 0.0)
            acc_w = 0.0
            acc_m = 0.0
            acc_m_in = 0.0
            acc_q0 = 0.0
            acc_q1 = 0.0
            acc_q2 = 0.0
            k = ptr[i]
            k_end = ptr[i + 1]
            while k < k_end:
                # 1. compaction and copy, up to _CHUNK pairs
                cnt = 0
                while k < k_end and cnt < _CHUNK:
                    j = idx[k]
                    k += 1
                    if not (fluid_i or (j < n_real and kind[j] == FLUID)):
                        continue
                    e0, e1, e2, r2, hij, reach2 = pair_geometry(x, h, j, i, kappa, 0.0, dim)
                    if r2 >= reach2 or r2 == 0.0:
                        continue
                    jj[cnt] = j
                    sc[_S_E, cnt] = e0
                    sc[_S_E + 1, cnt] = e1
                    sc[_S_E + 2, cnt] = e2
                    s_r = 0.0
                    for a in range(dim):
                        s_r += grad_rho[a, j] * sc[_S_E + a, cnt]
                        sc[_S_V + a, cnt] = v[a, j]
                        sc[_S_V0 + a, cnt] = v0[a, j]
                    sc[_S_SR, cnt] = s_r
                    for a in range(dim):
                        s_v = 0.0
                        for b in range(dim):
                            s_v += grad_v[a, b, j] * sc[_S_E + b, cnt]
                        sc[_S_SV + a, cnt] = s_v
                    sc[_S_H, cnt] = hij
                    sc[_S_RHO, cnt] = rho[j]
                    sc[_S_WALL, cnt] = 1.0 if kind[j] == GHOST_WALL else 0.0
                    cnt += 1
                # 2. pair terms (vectorised), up to a multiple of 8: the columns past cnt hold
                # finite values of earlier pairs or zeros (inf/NaN there is harmless and unused),
                # and the 8-wide vector loop then has no scalar remainder (measured: 16 and 32 slower)
                for m in range(min((cnt + 7) & ~7, _CHUNK)):
                    mf, f0, f1, f2, dwg, bad = _batched_pair(kid, low_dissipation, False, dim, sc, m, rhoi, gi,
                                                             vi, v0i, gvi, rho0, c0, p0, eta)
                    sc[o, m] = mf
                    sc[o + 1, m] = f0
                    sc[o + 2, m] = f1
                    sc[o + 3, m] = f2
                    sc[o + 4, m] = dwg
                    sc[o + 5, m] = 1.0 if bad else 0.0
                # 3. sums of i (row order), terms of j
                for m in range(cnt):
                    j = jj[m]
                    if sc[o + 5, m] != 0.0:  # rare: the exact interface density
                        sc[o, m], sc[o + 1, m], sc[o + 2, m], sc[o + 3, m], sc[o + 4, m], _ = _batched_pair(
                            kid, low_dissipation, True, dim, sc, m, rhoi, gi, vi, v0i, gvi, rho0, c0, p0, eta)
                    kj = kind[j]
                    mflux = sc[o, m]
                    wj = w[j]
                    if fluid_i:
                        acc_m += wj * mflux
                        if kj == INLET:  # a buffer particle or its periodic image (ghosts keep INLET)
                            acc_m_in += wj * mflux
                        acc_q0 += wj * sc[o + 1, m]
                        acc_q1 += wj * sc[o + 2, m]
                        acc_q2 += wj * sc[o + 3, m]
                        acc_w += wj * sc[o + 4, m]
                    if j < n_real and kj == FLUID:
                        row = base + j
                        _add_flux_row(buf, row, dim, o_w, -(wi * mflux), -(wi * sc[o + 1, m]), -(wi * sc[o + 2, m]),
                                      -(wi * sc[o + 3, m]), wi * sc[o + 4, m])
                        if inlet_i:
                            buf[row, o_in] -= wi * mflux
            if fluid_i:
                row = base + i
                _add_flux_row(buf, row, dim, o_w, acc_m, acc_q0, acc_q1, acc_q2, acc_w)
                buf[row, o_in] += acc_m_in
