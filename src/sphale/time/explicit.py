r"""Explicit Runge-Kutta schemes as Butcher tableaux (data plus a registry).

.. math:: \Psi^{n+1} = \Psi^n + \Delta t \sum_k b_k K_k,\qquad
          K_k = -\mathcal{H}\big(\Psi^n + \Delta t \textstyle\sum_{l<k} a_{kl} K_l\big)

SSP-RK3 is the Shu-Osher scheme (Shu & Osher 1988, doi:10.1016/0021-9991(88)90177-5)
written in Butcher form.
"""
from dataclasses import dataclass

import numpy as np

from .._numba import njit, pnjit, prange
from ..physics.variables import primitives_of


@dataclass(frozen=True)
class Tableau:
    name: str
    a: np.ndarray  # (s, s) strictly lower triangular
    b: np.ndarray  # (s,)
    c: np.ndarray  # (s,)

    @property
    def stages(self) -> int:
        return self.b.size


SCHEMES: dict[str, Tableau] = {}


def add_scheme(tab: Tableau) -> Tableau:
    SCHEMES[tab.name] = tab
    return tab


add_scheme(Tableau("euler", np.zeros((1, 1)), np.array([1.0]), np.array([0.0])))
add_scheme(Tableau(
    "rk3",
    np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.25, 0.25, 0.0]]),
    np.array([1.0 / 6.0, 1.0 / 6.0, 2.0 / 3.0]),
    np.array([0.0, 1.0, 0.5]),
))
add_scheme(Tableau(
    "rk4",
    np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]], dtype=float),
    np.array([1.0, 2.0, 2.0, 1.0]) / 6.0,
    np.array([0.0, 0.5, 0.5, 1.0]),
))


@njit(inline="always")
def _axpy(i, y0, ks, coefs, n_k, dt, out):
    for c in range(y0.shape[0]):
        acc = 0.0
        for l in range(n_k):
            acc += coefs[l] * ks[l, c, i]
        out[c, i] = y0[c, i] + dt * acc


@pnjit(size_arg=("lo", "hi"))
def combine(lo, hi, y0_x, y0_w, y0_m, y0_mv, k_x, k_w, k_m, k_mv, coefs, n_k, dt, x, w, m, mv,
             kind, rho, v, v0, p, motion_id, rho0, c0, gamma, p0):
    """Psi_i = Psi0_i + dt sum_{l < n_k} coefs[l] K_l,i for lo <= i < hi, then the primitives of i.

    One fused pass (a parallel region costs ~0.1 ms to launch on a loaded machine). The
    rows [lo, hi): every real particle, or one level's in a per-level HAPR step.
    """
    for i in prange(lo, hi):
        _axpy(i, y0_x, k_x, coefs, n_k, dt, x)
        _axpy(i, y0_w, k_w, coefs, n_k, dt, w)
        _axpy(i, y0_m, k_m, coefs, n_k, dt, m)
        _axpy(i, y0_mv, k_mv, coefs, n_k, dt, mv)
        primitives_of(i, kind, w[0], m[0], mv, rho, v, v0, p, motion_id, rho0, c0, gamma, p0)
