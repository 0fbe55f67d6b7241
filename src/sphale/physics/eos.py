r"""Tait equation of state (weakly compressible, barotropic).

.. math::
    p(\rho) = \frac{\rho_0 c_0^2}{\gamma}\left[\left(\frac{\rho}{\rho_0}\right)^\gamma - 1\right] + p_0,
    \qquad c(\rho) = c_0 \left(\frac{\rho}{\rho_0}\right)^{(\gamma-1)/2},
    \qquad \rho(p) = \rho_0\left(1 + \gamma\frac{p - p_0}{\rho_0 c_0^2}\right)^{1/\gamma}

Point functions, compiled; they work on scalars and, being plain arithmetic, on arrays.
"""
import numpy as np

from .._numba import njit


@njit
def pow_ratio(r, e):
    # r**e with multiplications for the usual exponents of water (gamma = 7: e = 7 and 3);
    # pow() costs several times a pair's whole flux arithmetic
    if e == 7.0:
        r2 = r * r
        return r2 * r2 * r2 * r
    if e == 3.0:
        return r * r * r
    if e == 1.0:
        return r
    return r**e


@njit
def tait_p(rho, rho0, c0, gamma, p0):
    """Pressure p(rho)."""
    return rho0 * c0 * c0 / gamma * (pow_ratio(rho / rho0, gamma) - 1.0) + p0


@njit
def tait_c(rho, rho0, c0, gamma):
    """Sound speed c(rho) = sqrt(dp/drho)."""
    return c0 * pow_ratio(rho / rho0, 0.5 * (gamma - 1.0))


@njit(inline="always")
def tait_pc(rho, rho0, c0, gamma, p0):
    """(p(rho), c(rho)), bit for bit :func:`tait_p` and :func:`tait_c`; for gamma = 7 they
    share the ratio rho/rho0 and its square (one division instead of two: the flux loop
    calls it twice per pair)."""
    if gamma == 7.0:
        q = rho / rho0
        q2 = q * q
        return rho0 * c0 * c0 / gamma * (q2 * q2 * q2 * q - 1.0) + p0, c0 * (q2 * q)
    return tait_p(rho, rho0, c0, gamma, p0), tait_c(rho, rho0, c0, gamma)


@njit
def tait_rho(p, rho0, c0, gamma, p0):
    """Density rho(p), the inverse of :func:`tait_p`.

    Below the cavitation limit p < p0 - rho0 c0^2/gamma the density would vanish;
    the argument is clipped to a tiny positive value so callers see a huge but
    finite expansion instead of NaN.
    """
    arg = 1.0 + gamma * (p - p0) / (rho0 * c0 * c0)
    if arg < 1e-12:
        arg = 1e-12
    return rho0 * arg ** (1.0 / gamma)


@njit(inline="always")
def tait_arg(p, rho0, c0, gamma, p0):
    """a = (rho(p)/rho0)^gamma = 1 + gamma (p - p0)/(rho0 c0^2), the argument of rho(p)."""
    return 1.0 + gamma * (p - p0) * (1.0 / (rho0 * c0 * c0))


@njit(inline="always")
def halley7_step(y, arg):
    r"""The step of Halley's iteration on :math:`f(y) = y^7 - a` (rho(p)/rho0 for gamma = 7),
    :math:`y \leftarrow y - y (y^7 - a)/(4 y^7 + 3 a)`: integer powers and one division;
    returns the step (subtract it). Cubic: the error after a step is about ``4 e^3``."""
    pw = pow_ratio(y, 7.0)
    return y * (pw - arg) / (4.0 * pw + 3.0 * arg)


def tait_rho_array(p, rho0, c0, gamma, p0):
    """NumPy version of :func:`tait_rho` for arrays (set-up code, not hot loops)."""
    arg = np.maximum(1.0 + gamma * (np.asarray(p, float) - p0) / (rho0 * c0 * c0), 1e-12)
    return rho0 * arg ** (1.0 / gamma)
