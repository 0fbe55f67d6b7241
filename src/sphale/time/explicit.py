r"""Explicit Runge-Kutta schemes as Butcher tableaux (data plus a registry).

.. math:: \Psi^{n+1} = \Psi^n + \Delta t \sum_k b_k K_k,\qquad
          K_k = -\mathcal{H}\big(\Psi^n + \Delta t \textstyle\sum_{l<k} a_{kl} K_l\big)

SSP-RK3 is the Shu-Osher scheme (Shu & Osher 1988, doi:10.1016/0021-9991(88)90177-5)
written in Butcher form.
"""
from dataclasses import dataclass

import numpy as np

from .._numba import pnjit, prange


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


@pnjit
def _combine(n, y0, ks, coefs, n_k, dt, out):
    """out[:, i] = y0[:, i] + dt * sum_{l < n_k} coefs[l] * ks[l, :, i] for i < n."""
    nc = y0.shape[0]
    for i in prange(n):
        for c in range(nc):
            acc = 0.0
            for l in range(n_k):
                acc += coefs[l] * ks[l, c, i]
            out[c, i] = y0[c, i] + dt * acc
