r"""Low-dissipation acoustic Riemann solver (Zhang, Hu & Adams 2017).

The acoustic star state (:mod:`sphale.riemann.acoustic`) with its dissipative
pressure term limited:

.. math::
    p^* = \frac{Z_R p_L + Z_L p_R + \beta Z_L Z_R (u_L - u_R)}{Z_L + Z_R},
    \qquad \beta = \min\left(\eta \frac{\max(u_L - u_R, 0)}{\bar c}, 1\right),
    \qquad \bar c = \tfrac12 (c_L + c_R),

:math:`u^*` unchanged. Expanding pairs (:math:`u_L < u_R`) get no numerical
dissipation at all, compressing pairs a dissipation growing with the
compression rate; :math:`\eta \approx 3`. Same mean-plus-jump evaluation as the
acoustic solver, hence the same bitwise antisymmetry and uniform-state exactness.

References
----------
Zhang, C., Hu, X. Y., & Adams, N. A. (2017). A weakly compressible SPH method
based on a low-dissipation Riemann solver. *J. Comput. Phys.*, 335, 605-620.
https://doi.org/10.1016/j.jcp.2017.01.027
"""
from .._numba import njit
from ..physics.eos import tait_c
from .acoustic import star_state


@njit
def low_dissipation_solve(rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma, eta):
    r"""Star pressure and normal velocity with limited acoustic dissipation.

    Parameters
    ----------
    rho_l, u_l, p_l : float
        Left state: density, velocity along ``n`` (from L to R), pressure.
    rho_r, u_r, p_r : float
        Right state.
    rho0, c0, gamma : float
        Tait parameters.
    eta : float
        Dissipation limiter coefficient :math:`\eta` (about 3); ``eta = 0``
        removes the dissipative term, large ``eta`` recovers the acoustic solver
        for compressions.

    Returns
    -------
    p_star, u_star : float
        :math:`p^*` and :math:`u^*` of the module docstring.
    """
    return low_dissipation_star(rho_l, u_l, p_l, tait_c(rho_l, rho0, c0, gamma), rho_r, u_r, p_r,
                                tait_c(rho_r, rho0, c0, gamma), eta)


@njit(inline="always")
def low_dissipation_star(rho_l, u_l, p_l, c_l, rho_r, u_r, p_r, c_r, eta):
    """:func:`low_dissipation_solve` from states with their sound speeds (the flux loop has them)."""
    return star_state(rho_l, u_l, p_l, c_l, rho_r, u_r, p_r, c_r, dissipation_factor(u_l, u_r, c_l, c_r, eta))


@njit(inline="always")
def dissipation_factor(u_l, u_r, c_l, c_r, eta):
    """beta = min(eta max(u_L - u_R, 0) / c_mean, 1), as a select (no branch: the batched flux
    loop vectorises through it)."""
    beta = eta * max(u_l - u_r, 0.0) / (0.5 * (c_l + c_r))
    return beta if beta < 1.0 else 1.0
