r"""A preconditioner of Newton-Krylov's linear solves: the implicit step's acoustic part, solved.

Dual time's large-K_CFL steps (``dual_time.solver = "newton_krylov"``, :mod:`sphale.time.dual`)
solve :math:`J u = b`, with :math:`J = \beta [I - \tau \hat A]` in the scaled unknowns
:math:`z = (\delta x/h, \delta\omega/\omega^n, \delta m/m^n, \delta(mv)/(c_0 m^n))`,
:math:`\beta = h/(c_0\tau)`, :math:`\tau = \Delta t/\text{coef}` (BDF1: 1, BDF2: 3/2) and
:math:`\hat A` the scaled Jacobian of the rates. Unpreconditioned, GMRES needs about 20
iterations a decade at K_CFL 5: the spectrum of :math:`\tau\hat A` is the acoustic waves',
:math:`\pm i\,c_0 \tau k` (docs/validation.md). This module solves the acoustic part of that
system, the linearised rates of a Lagrangian particle with the central part of the Riemann
pressure :math:`p_E \approx (p_i + p_j)/2` and no dissipation, convection or kernel motion:

.. math::
    \hat A_{\omega}u = c_0 D u_{mv},\qquad \hat A_{mv}u = \frac{1}{c_0\rho} \hat G\psi,
    \qquad \hat A_x u = \frac{c_0}{h} u_{mv},\qquad \hat A_m u = 0,\qquad \psi = \rho c^2 u_\omega

with the SPH divergence and symmetric gradient over the neighbour list
:math:`(D u)_i = \sum_j \omega_j (u_j - u_i)\cdot\nabla_i W_{ij}`,
:math:`(\hat G\psi)_i = \sum_j \omega_j (\psi_i + \psi_j)\nabla_i W_{ij}` (wall ghosts carry
their source's :math:`\psi` and mirrored :math:`u`). Eliminating :math:`u_{mv}` leaves the
Schur system of the pressure perturbation,

.. math:: \big[I - \tau^2\rho c^2 D \rho^{-1}\hat G\big]\psi = \rho c^2 (\tilde b_\omega + \tau c_0 D\tilde b_{mv}),
          \qquad \tilde b = b/\beta,

a Helmholtz operator: :math:`D = -\hat G^*` in the inner product weighted by
:math:`\omega`, so its spectrum is real in :math:`[1, 1 + \tau^2\lambda_{max}]`. It is solved
by a fixed number of Chebyshev iterations (a fixed linear operator, as GMRES needs) with
:math:`\lambda_{max}` from a few power iterations; then
:math:`u_{mv} = \tilde b_{mv} + \tau/(c_0\rho)\,\hat G\psi`, :math:`u_\omega = \psi/(\rho c^2)`,
:math:`u_x = \tilde b_x + (\tau c_0/h) u_{mv}`, :math:`u_m = \tilde b_m`. The operator is frozen at
:math:`\Psi^n` (its neighbour list, kernel gradients, rho and c) for the whole step.

The implicit finite-volume codes' analogue is the pressure-correction (Schur) preconditioner of
low-Mach implicit schemes; the Chebyshev smoother follows Saad, *Iterative methods for sparse
linear systems*, 2nd ed., algorithm 12.1.
"""
from __future__ import annotations

import math

import numpy as np

from .._numba import pnjit, prange
from ..kernels import KAPPA
from ..kernels.pair import kernel_pair
from ..neighbours.blocks import block_totals, zero_rows

#: power iterations for the Schur operator's largest eigenvalue, and the safety factor on it
#: (Chebyshev amplifies the modes above its interval: an overestimate only slows it)
POWER_ITERATIONS = 8
LAMBDA_MARGIN = 1.2


@pnjit
def pair_gradients(n_real, kid, kappa, x, h, ptr, idx, g):
    """g[:, k] = grad_i W_ij of every entry k = (i, j) of the half list (0 outside the support)."""
    dim = x.shape[0]
    for i in prange(n_real):
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            r2 = 0.0
            for a in range(dim):
                d = x[a, i] - x[a, j]
                r2 += d * d
            hij = 0.5 * (h[i] + h[j])
            rc = kappa * hij
            if r2 >= rc * rc:
                for a in range(dim):
                    g[a, k] = 0.0
                continue
            _, fac = kernel_pair(kid, math.sqrt(r2), hij, dim)
            for a in range(dim):
                g[a, k] = fac * (x[a, i] - x[a, j])


@pnjit
def _acoustic_pairs(n_real, n_own, mode, ptr, idx, src, ga, w, g, phi, u, bstart, boff, buf):
    """Pair-symmetric sums into the block buffers: mode 0, (G psi)_i in columns [0, dim) with
    psi = ``phi``; mode 1, (D u)_i in column 0. Entries j >= n_own (another rank's halo) count
    as zero perturbations; a ghost j < n_own carries its source's phi and its mirrored u."""
    dim = g.shape[0]
    for c in prange(bstart.shape[0] - 1):
        s0 = bstart[c]
        base = boff[c] - s0
        zero_rows(buf, boff[c], boff[c + 1])
        for i in range(s0, bstart[c + 1]):
            wi = w[i]
            a0 = a1 = a2 = 0.0
            for k in range(ptr[i], ptr[i + 1]):
                j = idx[k]
                if j >= n_own:
                    continue
                g0 = g[0, k]
                g1 = g[1, k] if dim > 1 else 0.0
                g2 = g[2, k] if dim > 2 else 0.0
                if g0 == 0.0 and g1 == 0.0 and g2 == 0.0:
                    continue
                s = j if j < n_real else src[j]
                wj = w[j]
                if mode == 0:
                    f = phi[i] + phi[s]
                    a0 += wj * f * g0
                    a1 += wj * f * g1
                    a2 += wj * f * g2
                    if j < n_real:
                        row = base + j
                        buf[row, 0] -= wi * f * g0
                        if dim > 1:
                            buf[row, 1] -= wi * f * g1
                        if dim > 2:
                            buf[row, 2] -= wi * f * g2
                else:
                    du = 0.0
                    for a in range(dim):
                        uj = u[a, j] if j < n_real else 0.0
                        if j >= n_real:
                            for b in range(dim):
                                uj += ga[a, b, j] * u[b, s]
                        gk = g0 if a == 0 else (g1 if a == 1 else g2)
                        du += (uj - u[a, i]) * gk
                    a0 += wj * du
                    if j < n_real:
                        buf[base + j, 0] += wi * du
            row = base + i
            buf[row, 0] += a0
            if mode == 0:
                if dim > 1:
                    buf[row, 1] += a1
                if dim > 2:
                    buf[row, 2] += a2


@pnjit
def _acoustic_totals(fluid, bstart, boff, bfirst, buf, out):
    """out[:, i] = particle i's totals of the buffer columns (0 for a particle not in ``fluid``)."""
    nc = out.shape[0]
    for c in prange(bstart.shape[0] - 1):
        tot = np.empty(buf.shape[1])
        for i in range(bstart[c], bstart[c + 1]):
            block_totals(buf, bstart, boff, bfirst, c, i, tot)
            for a in range(nc):
                out[a, i] = tot[a] if fluid[i] else 0.0


class AcousticPreconditioner:
    """The approximate inverse of Newton's Jacobian described in the module doc, for one step.

    ``apply(b)`` maps a vector of the scaled unknowns (layout (2 dim + 2, n) flattened, as
    :mod:`sphale.time.dual`) to the approximate solution u of J u = b.
    """

    def __init__(self, solver, pa, n, tau, n_iter):
        self.dim = dim = pa.x.shape[0]
        self.n = n
        self.n_iter = int(n_iter)
        self.tau = float(tau)
        self.c0 = c0 = float(solver.c0)
        nl = solver.pairs
        n_total = pa.n_real + pa.n_ghost
        # frozen copies: a neighbour refresh inside the step replaces or refills these
        self.ptr, self.idx = nl.ptr.copy(), nl.idx.copy()
        self.bl = solver.blocks
        self.bstart, self.boff, self.bfirst = self.bl.start.copy(), self.bl.off.copy(), self.bl.first.copy()
        self.n_own = n_total - pa.n_halo
        self.src = pa.src[:n_total].copy()
        self.ga = pa.ga[:, :, :n_total].copy()
        self.w = pa.w[:n_total].copy()
        self.g = np.zeros((dim, self.idx.size))
        pair_gradients(n, solver.kid, KAPPA, pa.x, pa.h, self.ptr, self.idx, self.g)
        from ..particles.arrays import FLUID

        self.fluid = pa.kind[:n] == FLUID
        rho = pa.rho[:n].copy()
        # Tait: c^2 = dp/drho = c0^2 (rho/rho0)^(gamma - 1)
        c2 = c0 * c0 * (rho / solver.rho0) ** (solver.gamma - 1.0)
        self.rho, self.rc2 = rho, rho * c2
        self.h = pa.h[:n].copy()
        self.beta = self.h / (c0 * self.tau)
        self.buf = np.zeros((self.bl.n_rows, dim))
        self.buf1 = np.zeros((self.bl.n_rows, 1))
        self._u_zero = np.zeros((dim, n))
        self._phi_zero = np.zeros(n)
        self.lam_max = self._lambda_max()

    # the SPH operators of the module doc, each one pair pass and one totals pass
    def grad(self, psi):
        """(G psi)_i, (dim, n); psi is 0 outside the fluid."""
        _acoustic_pairs(self.n, self.n_own, 0, self.ptr, self.idx, self.src, self.ga, self.w, self.g, psi,
                        self._u_zero, self.bstart, self.boff, self.buf)
        out = np.empty((self.dim, self.n))
        _acoustic_totals(self.fluid, self.bstart, self.boff, self.bfirst, self.buf, out)
        return out

    def div(self, u):
        """(D u)_i, (n,); u is 0 outside the fluid."""
        _acoustic_pairs(self.n, self.n_own, 1, self.ptr, self.idx, self.src, self.ga, self.w, self.g, self._phi_zero,
                        u, self.bstart, self.boff, self.buf1)
        out = np.empty((1, self.n))
        _acoustic_totals(self.fluid, self.bstart, self.boff, self.bfirst, self.buf1, out)
        return out[0]

    def schur(self, psi):
        r"""S psi = -rho c^2 D (rho^{-1} G psi): the Helmholtz operator is I + tau^2 S."""
        return -self.rc2 * self.div(self.grad(psi) / self.rho)

    def _lambda_max(self):
        rng = np.random.default_rng(0)
        q = np.where(self.fluid, rng.standard_normal(self.n), 0.0)
        lam = 0.0
        for _ in range(POWER_ITERATIONS):
            nq = float(np.linalg.norm(q))
            if nq == 0.0:
                return 1.0
            q = q / nq
            s = self.schur(q)
            lam = float(q @ s)
            q = s
        return max(lam, 0.0) * LAMBDA_MARGIN * self.tau ** 2

    def helmholtz_solve(self, rhs):
        """psi ~ (I + tau^2 S)^{-1} rhs by n_iter Chebyshev iterations on [1, 1 + tau^2 lambda_max]."""
        lo, hi = 1.0, 1.0 + self.lam_max
        theta, delta = 0.5 * (hi + lo), 0.5 * (hi - lo)
        x = np.zeros(self.n)
        if delta <= 0.0:
            return rhs / theta
        sigma = theta / delta
        rho_k = 1.0 / sigma
        r = rhs.copy()
        d = r / theta
        t2 = self.tau ** 2
        for it in range(self.n_iter):
            x += d
            if it == self.n_iter - 1:
                break
            r -= d + t2 * self.schur(d)
            rho_new = 1.0 / (2.0 * sigma - rho_k)
            d = rho_new * rho_k * d + (2.0 * rho_new / delta) * r
            rho_k = rho_new
        return x

    def apply(self, b):
        dim, n, c0, tau = self.dim, self.n, self.c0, self.tau
        bt = b.reshape(2 * dim + 2, n) / self.beta
        u = np.zeros_like(bt)
        b_mv = bt[dim + 2:]
        b_mv[:, ~self.fluid] = 0.0
        rhs = self.rc2 * (bt[dim] + tau * c0 * self.div(b_mv))
        psi = np.where(self.fluid, self.helmholtz_solve(np.where(self.fluid, rhs, 0.0)), 0.0)
        u_mv = b_mv + (tau / (c0 * self.rho)) * self.grad(psi)
        u[dim + 2:] = u_mv
        u[dim] = psi / self.rc2
        u[:dim] = bt[:dim] + (tau * c0 / self.h) * u_mv
        u[dim + 1] = bt[dim + 1]
        u[:, ~self.fluid] = 0.0
        return u.ravel()
