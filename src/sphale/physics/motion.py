r"""Particle-motion correction of the transport velocity (docs/method.md, "Corrections").

.. math:: v_{0,i} = v_i + \delta v_{0,i},\qquad \delta v_{0,i} = \alpha\, c_0\, h_i\, b_i,
          \qquad b_i = \sum_j \omega_j \nabla_i W_{ij}

:math:`b_i` points towards the denser neighbours, so ``alpha < 0`` moves particles
down the concentration gradient and regularises the tiling (a particle shifting
written as an ALE transport velocity: the fluxes stay conservative). At a free
surface :math:`b_i` is dominated by the truncated support and is normal to the
surface; its normal component must go, so particles without a full support
(Shepard sum below ``full_support``) are not shifted.
"""
from .._numba import pnjit, prange
from ..particles.arrays import FLUID, GUARD

#: Shepard sum above which a particle has a full kernel support (not at a free surface)
FULL_SUPPORT = 0.98



@pnjit(size_arg=("lo", "hi"))
def update_motion_correction(lo, hi, kind, v0, b, shepard, h, alpha_c0, full_support, dv_max, dv0, guards=False):
    """Add the correction to v0 (fresh from the motion model: v, or 0 when Eulerian); dv0 = it.

    Fluid particles, and with ``guards`` the HAPR guards too (the correction of the guards'
    Lagrangian motion: their v0, the interpolated velocity, corrected over their own level's
    particles, so that a guard band stays a tiling of its level). Rows [lo, hi): every real
    particle, or one level's in a per-level HAPR step."""
    dim = v0.shape[0]
    for i in prange(lo, hi):
        for a in range(dim):
            dv0[a, i] = 0.0
        if kind[i] != FLUID and not (guards and kind[i] == GUARD):
            continue
        if shepard[i] < full_support:
            continue
        s = alpha_c0 * h[i]
        norm2 = 0.0
        for a in range(dim):
            norm2 += (s * b[a, i]) ** 2
        scale = 1.0
        if norm2 > dv_max * dv_max:
            scale = dv_max / norm2**0.5
        for a in range(dim):
            dv0[a, i] = scale * s * b[a, i]
            v0[a, i] += dv0[a, i]


@pnjit(size_arg="n_real")
def add_motion_correction(n_real, v0, dv0):
    """v0 += dv0: a correction computed earlier (frozen over a dual-time step)."""
    dim = v0.shape[0]
    for i in prange(n_real):
        for a in range(dim):
            v0[a, i] += dv0[a, i]
