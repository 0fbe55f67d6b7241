"""The kernel and its gradient factor of one pair, fused: the form the pair loops call."""
import math

from .._numba import njit
from .ids import KernelId

_CUBIC = int(KernelId.CUBIC_SPLINE)


@njit(inline="always")
def kernel_pair(kid, r, h, dim):
    """``(W(r, h), (1/r) dW/dr)`` with one division: the kernels of ``sphale.kernels`` fused.

    Equal to ``(kernel_w, kernel_fac)`` up to round-off (the constants are grouped
    differently); zero outside the support 2h.
    """
    inv_h = 1.0 / h
    q = r * inv_h
    if q >= 2.0:
        return 0.0, 0.0
    ih2 = inv_h * inv_h
    if kid == _CUBIC:
        if dim == 2:
            sig = 10.0 / (7.0 * math.pi) * ih2
        elif dim == 3:
            sig = 1.0 / math.pi * ih2 * inv_h
        else:
            sig = 2.0 / 3.0 * inv_h
        if q < 1.0:
            return sig * (1.0 - 1.5 * q * q + 0.75 * q * q * q), sig * (-3.0 + 2.25 * q) * ih2
        t = 2.0 - q
        if q == 0.0:
            return sig * 0.25 * t * t * t, 0.0
        return sig * 0.25 * t * t * t, -sig * 0.75 * t * t * ih2 / q
    t = 1.0 - 0.5 * q
    if dim == 2:
        sig = 7.0 / (4.0 * math.pi) * ih2
    elif dim == 3:
        sig = 21.0 / (16.0 * math.pi) * ih2 * inv_h
    else:
        sig = 5.0 / 8.0 * inv_h
        return sig * t * t * t * (1.0 + 1.5 * q), -sig * 3.75 * t * t * ih2
    t3 = t * t * t
    return sig * t3 * t * (1.0 + 2.0 * q), -sig * 5.0 * t3 * ih2
