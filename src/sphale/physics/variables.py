"""Conserved <-> primitive variables of the SPH-ALE state Psi = (x, w, w rho, w rho v)."""
from .._numba import njit, pnjit, prange
from ..particles.arrays import FLUID
from .eos import tait_p

MOTION_NAMES = {"lagrangian": 0, "eulerian": 1}


@njit(inline="always")
def primitives_of(i, kind, w, m, mv, rho, v, v0, p, motion_id, rho0, c0, gamma, p0):
    """Primitives of particle i: rho = (w rho)/w, v = (w rho v)/(w rho), p = p(rho), and v0."""
    dim = v.shape[0]
    if kind[i] == FLUID:
        rho[i] = m[i] / w[i]
        inv_m = 1.0 / m[i]
        for a in range(dim):
            v[a, i] = mv[a, i] * inv_m
        p[i] = tait_p(rho[i], rho0, c0, gamma, p0)
        for a in range(dim):
            v0[a, i] = v[a, i] if motion_id == 0 else 0.0
    else:
        for a in range(dim):
            v0[a, i] = v[a, i]


@pnjit(size_arg="n_real")
def update_primitives(n_real, kind, w, m, mv, rho, v, v0, p, motion_id, rho0, c0, gamma, p0):
    """Primitives and transport velocity of every real particle (see :func:`primitives_of`)."""
    for i in prange(n_real):
        primitives_of(i, kind, w, m, mv, rho, v, v0, p, motion_id, rho0, c0, gamma, p0)
