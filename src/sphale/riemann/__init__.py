r"""Point-wise Riemann solvers for the Tait fluid, selected by an integer id.

All solvers share one signature and return the star pressure and normal
velocity :math:`(p^*, u^*)` of the 1D problem along ``n`` (from L to R). Each is
*bitwise antisymmetric*: ``riemann_solve(id, rho_r, -u_r, p_r, rho_l, -u_l, p_l, ...)``
returns exactly ``(p*, -u*)``, which the SPH-ALE flux loop relies on for
conservation to round-off. ``fastmath`` reassociation could break that.
"""
from .._numba import njit
from .acoustic import acoustic_solve
from .exact import exact_solve, sample_exact_solution
from .ids import RIEMANN_NAMES, RiemannId
from .low_dissipation import low_dissipation_solve

# plain ints, frozen into the compiled dispatcher
_EXACT = int(RiemannId.EXACT)
_LOW_DISSIPATION = int(RiemannId.LOW_DISSIPATION)


@njit
def riemann_solve(rs_id, rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma, p0, eta):
    """Star state :math:`(p^*, u^*)` of the solver ``rs_id`` (a :class:`RiemannId`).

    Parameters
    ----------
    rs_id : int
        Solver id; an unknown id falls back to the acoustic solver (compiled
        loops raise nothing: validate names with ``RIEMANN_NAMES`` in Python).
    rho_l, u_l, p_l, rho_r, u_r, p_r : float
        Left and right density, velocity along ``n``, pressure.
    rho0, c0, gamma, p0 : float
        Tait parameters.
    eta : float
        Dissipation coefficient of the low-dissipation solver (ignored by the others).

    Returns
    -------
    p_star, u_star : float
    """
    if rs_id == _EXACT:
        return exact_solve(rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma, p0)
    if rs_id == _LOW_DISSIPATION:
        return low_dissipation_solve(rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma, eta)
    return acoustic_solve(rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma)


__all__ = [
    "RIEMANN_NAMES",
    "RiemannId",
    "acoustic_solve",
    "exact_solve",
    "low_dissipation_solve",
    "riemann_solve",
    "sample_exact_solution",
]
