"""SPH smoothing kernels W(r, h) and their gradients, dispatched by integer id."""
from .._numba import njit
from . import cubic, wendland
from .ids import KAPPA, KERNEL_NAMES, KernelId


@njit
def kernel_w(kid, r, h, dim):
    """W(r, h) for kernel id ``kid``."""
    if kid == 1:
        return cubic.w(r, h, dim)
    return wendland.w(r, h, dim)


@njit
def kernel_fac(kid, r, h, dim):
    """(1/r) dW/dr, so that grad_i W_ij = kernel_fac * (x_i - x_j)."""
    if kid == 1:
        return cubic.dwdr_over_r(r, h, dim)
    return wendland.dwdr_over_r(r, h, dim)


__all__ = ["kernel_w", "kernel_fac", "KAPPA", "KERNEL_NAMES", "KernelId"]
