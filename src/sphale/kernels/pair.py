"""One pair of particles: its geometry and support test, and the kernel and its gradient factor
fused: the forms every pair loop calls."""
import math

from .._numba import njit
from .ids import KernelId

_CUBIC = int(KernelId.CUBIC_SPLINE)


@njit(inline="always")
def pair_offset(x, i, j, dim):
    r"""(d0, d1, d2, r2): :math:`r_{ij} = x_i - x_j` (0 past ``dim``) and
    :math:`r^2 = |r_{ij}|^2 = d_0^2 + d_1^2 + d_2^2`."""
    d0 = x[0, i] - x[0, j]
    d1 = (x[1, i] - x[1, j]) if dim > 1 else 0.0
    d2 = (x[2, i] - x[2, j]) if dim > 2 else 0.0
    return d0, d1, d2, d0 * d0 + d1 * d1 + d2 * d2


@njit(inline="always")
def pair_geometry(x, h, i, j, kappa, skin, dim):
    r"""(d0, d1, d2, r2, h_ij, reach2): :func:`pair_offset`, :math:`h_{ij} = (h_i + h_j)/2` and the
    squared reach :math:`(\kappa h_{ij} + s)^2`.

    s = 0: the kernel's support (the pair loops skip ``r2 >= reach2``); s > 0: a Verlet list's
    reach (the search keeps ``r2 < reach2``). The distance stays squared: a pair outside takes no
    square root. The caller writes the comparison: the pair loops' ``>=`` and the search's ``<``
    differ where r2 is NaN (a blow-up), and each keeps its own.
    """
    d0, d1, d2, r2 = pair_offset(x, i, j, dim)
    h_ij = 0.5 * (h[i] + h[j])
    rc = kappa * h_ij
    if skin != 0.0:  # the pair loops' literal 0 folds away once inlined: no addition
        rc += skin
    return d0, d1, d2, r2, h_ij, rc * rc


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
