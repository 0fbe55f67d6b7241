r"""Laminar viscous term (optional: ``fluid.viscosity`` = nu > 0), added to the SPH-ALE momentum rate.

The viscous stress of a Newtonian fluid at low Mach number, :math:`\mu \nabla^2 v` with
:math:`\mu = \rho\nu`, in the form of Morris, Fox & Zhu (1997, J. Comput. Phys. 136, eq. 8)
written for the volume-weighted conserved variables of SPH-ALE (``m_j / rho_j = w_j``):

.. math::
    \frac{d(\omega\rho v)_i}{dt} \mathrel{+}= \sum_j \omega_i \omega_j (\mu_i + \mu_j)\,
        \frac{x_{ij}\cdot\nabla_i W_{ij}}{|x_{ij}|^2 + 0.01 h_{ij}^2}\,(v_i - v_j),
    \qquad x_{ij} = x_i - x_j,\quad \mu_i = \rho_i \nu .

It is Brookshaw's (1985) second-derivative estimate of :math:`\nabla^2 v` (a first derivative of
the kernel along the pair only, no second derivative, hence little sensitivity to disorder):
for a field with a full, regular support,
:math:`2\sum_j \omega_j (v_i - v_j)\, x_{ij}\cdot\nabla_i W_{ij}/|x_{ij}|^2 \to \nabla^2 v_i`
(the kernel gradient points from j to i, :math:`x_{ij}\cdot\nabla_i W_{ij} = r^2 W'(r)/r < 0`:
for :math:`v = |x|^2/2` the sum is :math:`-\int r W'(r)\, dV = d`, the exact Laplacian;
``tests/unit/test_viscous.py`` checks a quadratic field on a lattice: 0.1 % at h = 2 dx).
The regularisation eta^2 of the denominator is 1e-4 h^2 here, not Morris' 0.01 h^2: it only
keeps a near-coincident pair finite (a coincident one is skipped), and it scales every pair term
by r^2/(r^2 + eta^2). With h = 2 dx (sphale's default; Morris had h close to dx) the neighbours
lie at r = h/2 to 2 h, and 0.01 h^2 lowered the effective viscosity by about 1.3 %: the Poiseuille
profile came out 1.35 % of u_max too fast at every resolution (N = 20 and 40 across), the Laplacian
of a quadratic field 1.3 % low; with 1e-4 h^2, 0.84 % and 0.20 % (second order) and 0.1 %.
The (j, i) term is the exact negative of the (i, j) term, so the pass conserves momentum to
round-off.

Walls: a wall ghost g of source s carries v_g = A_g v_s (``_update_ghosts``): the mirrored
velocity, zero shear stress at the wall (free slip). A no-slip wall's ghosts carry
:math:`v^\nu_g = B_g v_s` instead (``boundaries.ghosts.make_ghosts``: -v for one wall), which
makes v vanish on the wall (at rest). The Riemann fluxes are not changed by the wall condition.

Stability of the explicit integrators: :math:`\Delta t \le 0.125\, h^2/\nu` (Morris 1997,
eq. 12), which the solver's ``stable_dt`` adds.

The loop is the pair-symmetric form of the flux pass (``fluxes/sph_ale.py``): each unordered
pair of the half list once, the two contributions summed into the block buffers
(``neighbours.plan_blocks``: no atomics, a fixed order whatever the thread count), then per
particle (:func:`add_viscous_rates`). Inlet buffer particles act on their fluid neighbours and
get no viscous rate, as in the flux pass.
"""
import math

import numpy as np

from .._numba import pnjit, prange
from ..kernels.pair import kernel_pair, pair_geometry
from ..neighbours.blocks import block_totals, zero_rows
from ..particles.arrays import FLUID

#: eta^2 / h^2 of the denominator |x_ij|^2 + eta^2 (Morris 1997 take 0.01: module docstring)
ETA2_OVER_H2 = 1e-4

#: the viscous step limit dt <= VISCOUS_DT_FACTOR h^2 / nu (Morris 1997)
VISCOUS_DT_FACTOR = 0.125


def viscous_columns(dim):
    """Columns of the viscous pass buffer: the momentum rate (dim components)."""
    return dim


def viscous_dt(h_min, nu):
    """The viscous step limit 0.125 h^2 / nu (inf for nu = 0)."""
    return VISCOUS_DT_FACTOR * h_min * h_min / nu if nu > 0.0 else math.inf


@pnjit
def interact_viscous_pairs(n_real, kid, kappa, x, h, w, rho, v, kind, src, gv, no_slip, ptr, idx, bstart, boff,
                            buf):
    r"""Pair-symmetric sums :math:`S_i = \sum_j \omega_j (\rho_i + \rho_j) F_{ij} (v_i - v_j)` into the
    block buffers, with :math:`F_{ij} = x_{ij}\cdot\nabla_i W_{ij} / (|x_{ij}|^2 + 0.01 h_{ij}^2)`.

    ``ptr, idx``: a half list; ``bstart, boff``: its ``PairBlocks``; ``buf``: (rows, dim).
    ``no_slip``: ghost j carries ``gv[:, :, j - n_real] @ v[:, src[j]]`` (its viscous velocity)
    instead of ``v[:, j]``.
    """
    dim = x.shape[0]
    for c in prange(bstart.shape[0] - 1):
        s0 = bstart[c]
        base = boff[c] - s0  # buffer row of particle j: base + j
        zero_rows(buf, boff[c], boff[c + 1])
        for i in range(s0, bstart[c + 1]):
            fluid_i = kind[i] == FLUID
            wi = w[i]
            rhoi = rho[i]
            vi0 = v[0, i]
            vi1 = v[1, i] if dim > 1 else 0.0
            vi2 = v[2, i] if dim > 2 else 0.0
            acc0 = 0.0
            acc1 = 0.0
            acc2 = 0.0
            for k in range(ptr[i], ptr[i + 1]):
                j = idx[k]
                fluid_j = j < n_real and kind[j] == FLUID
                if not (fluid_i or fluid_j):
                    continue
                _, _, _, r2, hij, reach2 = pair_geometry(x, h, i, j, kappa, 0.0, dim)
                if r2 >= reach2 or r2 == 0.0:
                    continue  # outside the support (a skin pair of the Verlet list), or coincident
                _, fac = kernel_pair(kid, math.sqrt(r2), hij, dim)  # grad_i W_ij = fac x_ij
                if fac == 0.0:
                    continue
                if no_slip and j >= n_real:
                    g = j - n_real
                    s = src[j]
                    vj0 = 0.0
                    vj1 = 0.0
                    vj2 = 0.0
                    for b in range(dim):
                        vj0 += gv[0, b, g] * v[b, s]
                        if dim > 1:
                            vj1 += gv[1, b, g] * v[b, s]
                        if dim > 2:
                            vj2 += gv[2, b, g] * v[b, s]
                else:
                    vj0 = v[0, j]
                    vj1 = v[1, j] if dim > 1 else 0.0
                    vj2 = v[2, j] if dim > 2 else 0.0
                # (rho_i + rho_j) x_ij.grad_i W_ij / (r^2 + 0.01 h^2): the same for (j, i)
                coef = (rhoi + rho[j]) * (fac * r2) / (r2 + ETA2_OVER_H2 * hij * hij)
                t0 = coef * (vi0 - vj0)
                t1 = coef * (vi1 - vj1)
                t2 = coef * (vi2 - vj2)
                if fluid_i:
                    wj = w[j]
                    acc0 += wj * t0
                    acc1 += wj * t1
                    acc2 += wj * t2
                if fluid_j:
                    row = base + j
                    buf[row, 0] -= wi * t0
                    if dim > 1:
                        buf[row, 1] -= wi * t1
                    if dim > 2:
                        buf[row, 2] -= wi * t2
            if fluid_i:
                row = base + i
                buf[row, 0] += acc0
                if dim > 1:
                    buf[row, 1] += acc1
                if dim > 2:
                    buf[row, 2] += acc2


@pnjit(size_arg="n_real")
def add_viscous_rates(n_real, kind, w, nu, bstart, boff, bfirst, buf, dmv):
    r"""dmv_i += nu w_i S_i for the fluid particles (:func:`interact_viscous_pairs`' sums)."""
    dim = dmv.shape[0]
    nc = buf.shape[1]
    for c in prange(bstart.shape[0] - 1):
        tot = np.empty(nc)
        for i in range(bstart[c], bstart[c + 1]):
            if kind[i] != FLUID:
                continue
            block_totals(buf, bstart, boff, bfirst, c, i, tot)
            f = nu * w[i]
            for a in range(dim):
                dmv[a, i] += f * tot[a]
