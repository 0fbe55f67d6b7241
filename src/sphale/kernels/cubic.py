r"""Cubic B-spline kernel (Monaghan & Lattanzio 1985), support 2h.

.. math::
    W(q) = \sigma_d \begin{cases} 1 - \tfrac32 q^2 + \tfrac34 q^3 & 0 \le q < 1\\
    \tfrac14 (2 - q)^3 & 1 \le q < 2 \end{cases},\qquad
    \sigma_1 = \frac{2}{3h},\ \sigma_2 = \frac{10}{7\pi h^2},\ \sigma_3 = \frac{1}{\pi h^3}

References: Monaghan (1992), Annu. Rev. Astron. Astrophys. 30, 543-574,
doi:10.1146/annurev.aa.30.090192.002551.
"""
import math

from .._numba import njit


@njit
def sigma(h, dim):
    if dim == 2:
        return 10.0 / (7.0 * math.pi * h * h)
    if dim == 3:
        return 1.0 / (math.pi * h * h * h)
    return 2.0 / (3.0 * h)


@njit
def w(r, h, dim):
    q = r / h
    if q >= 2.0:
        return 0.0
    if q < 1.0:
        return sigma(h, dim) * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
    t = 2.0 - q
    return sigma(h, dim) * 0.25 * t * t * t


@njit
def dwdr_over_r(r, h, dim):
    """(1/r) dW/dr, finite at r = 0 (limit -3 sigma / h^2)."""
    q = r / h
    if q >= 2.0:
        return 0.0
    if q < 1.0:
        return sigma(h, dim) * (-3.0 + 2.25 * q) / (h * h)
    t = 2.0 - q
    if q == 0.0:
        return 0.0
    return -sigma(h, dim) * 0.75 * t * t / (q * h * h)
