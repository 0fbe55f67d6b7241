r"""Acoustic (linearised) Riemann solver for the Tait fluid.

With the impedances :math:`Z_K = \rho_K c_K`, :math:`c_K = c(\rho_K)` (Tait), the
star state of the linearised problem is

.. math::
    u^* = \frac{Z_L u_L + Z_R u_R + p_L - p_R}{Z_L + Z_R}, \qquad
    p^* = \frac{Z_R p_L + Z_L p_R + Z_L Z_R (u_L - u_R)}{Z_L + Z_R}.

Both are evaluated in the algebraically equivalent *mean plus jump* form

.. math::
    u^* = \tfrac12 (u_L + u_R) + \tfrac12 \frac{Z_L - Z_R}{Z_L + Z_R}(u_L - u_R)
          + \frac{p_L - p_R}{Z_L + Z_R}, \qquad
    p^* = \tfrac12 (p_L + p_R) + \tfrac12 \frac{Z_R - Z_L}{Z_L + Z_R}(p_L - p_R)
          + \frac{Z_L Z_R}{Z_L + Z_R}(u_L - u_R),

because, in floating point, (i) swapping L and R and negating the velocities
negates every term of :math:`u^*` and leaves every term of :math:`p^*` unchanged
*bitwise* (sums are commutative, ``a - b == -(b - a)``), which makes the SPH-ALE
pair fluxes antisymmetric to round-off; (ii) a uniform state returns
``(p, u)`` exactly (the jump terms are exact zeros and ``0.5*(a + a) == a``).
Both properties hold without ``fastmath`` (reassociation or FMA contraction
would break them).

References
----------
Toro, E. F. (2009). *Riemann Solvers and Numerical Methods for Fluid Dynamics*,
3rd ed., section 9.3 (linearised solver). https://doi.org/10.1007/b79761
"""
from .._numba import njit
from ..physics.eos import tait_c


@njit
def acoustic_solve(rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma):
    r"""Star pressure and normal velocity of the linearised Riemann problem.

    Parameters
    ----------
    rho_l, u_l, p_l : float
        Left state: density, velocity along ``n`` (from L to R), pressure.
    rho_r, u_r, p_r : float
        Right state.
    rho0, c0, gamma : float
        Tait parameters (reference density, sound speed, exponent).

    Returns
    -------
    p_star, u_star : float
        :math:`p^*` and :math:`u^*` of the module docstring.
    """
    return acoustic_star(rho_l, u_l, p_l, tait_c(rho_l, rho0, c0, gamma), rho_r, u_r, p_r,
                         tait_c(rho_r, rho0, c0, gamma))


@njit(inline="always")
def acoustic_star(rho_l, u_l, p_l, c_l, rho_r, u_r, p_r, c_r):
    """:func:`acoustic_solve` from states with their sound speeds (the flux loop has them)."""
    return star_state(rho_l, u_l, p_l, c_l, rho_r, u_r, p_r, c_r, 1.0)


@njit(inline="always")
def star_state(rho_l, u_l, p_l, c_l, rho_r, u_r, p_r, c_r, beta):
    """The acoustic star state with its dissipative pressure term scaled by ``beta`` (1: the
    acoustic solver; the low-dissipation solver's limiter otherwise): the one formula of
    both solvers and of both flux loops.

    One reciprocal of Z_L + Z_R; the mean-plus-jump form keeps the bitwise antisymmetry
    (a sign flip is exact, Z_L + Z_R is the same sum both ways); beta = 1.0 multiplies exactly.
    """
    z_l = rho_l * c_l
    z_r = rho_r * c_r
    inv_z = 1.0 / (z_l + z_r)
    du = u_l - u_r  # > 0: compression
    u_star = 0.5 * (u_l + u_r) + 0.5 * (z_l - z_r) * inv_z * du + (p_l - p_r) * inv_z
    p_star = 0.5 * (p_l + p_r) + 0.5 * (z_r - z_l) * inv_z * (p_l - p_r) + beta * (z_l * z_r * inv_z * du)
    return p_star, u_star
