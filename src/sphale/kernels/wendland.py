r"""Wendland C2 kernel, support 2h.

.. math::
    W(q) = \sigma_d (1 - q/2)^4 (1 + 2q), \quad q = r/h \le 2,\qquad
    \sigma_2 = \frac{7}{4\pi h^2},\ \sigma_3 = \frac{21}{16\pi h^3}

and :math:`\frac{1}{r}\frac{dW}{dr} = -\frac{5\sigma_d}{h^2}(1 - q/2)^3`, so that
:math:`\nabla_i W_{ij} = \frac{1}{r}\frac{dW}{dr}(x_i - x_j)` needs no division by r.

References: Wendland (1995), Adv. Comput. Math. 4, 389-396, doi:10.1007/BF02123482.
"""
import math

from .._numba import njit


@njit
def sigma(h, dim):
    """Normalisation constant sigma_d(h) (dim = 1, 2 or 3)."""
    if dim == 2:
        return 7.0 / (4.0 * math.pi * h * h)
    if dim == 3:
        return 21.0 / (16.0 * math.pi * h * h * h)
    return 5.0 / (8.0 * h)  # 1D Wendland C2 (1 - q/2)^3 (1 + 3q/2)


@njit
def w(r, h, dim):
    """W(r, h)."""
    q = r / h
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    if dim == 1:
        return sigma(h, dim) * t * t * t * (1.0 + 1.5 * q)
    return sigma(h, dim) * t * t * t * t * (1.0 + 2.0 * q)


@njit
def dwdr_over_r(r, h, dim):
    """(1/r) dW/dr: grad_i W_ij = dwdr_over_r * (x_i - x_j). Finite at r = 0."""
    q = r / h
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    if dim == 1:
        return -sigma(h, dim) * 3.75 * t * t / (h * h)
    return -sigma(h, dim) * 5.0 * t * t * t / (h * h)
