"""Numbered Riemann solvers: the config string maps to an int that compiled loops branch on.

Functions are never passed into compiled loops (Numba may fail to cache a function that
takes another function as an argument);
a loop receives ``rs_id`` and calls :func:`sphale.riemann.riemann_solve`.
"""
from enum import IntEnum


class RiemannId(IntEnum):
    """Integer ids of the Riemann solvers understood by ``riemann_solve``."""

    ACOUSTIC = 0  # linearised (default)
    EXACT = 1  # exact Tait solver, Newton on the star pressure
    LOW_DISSIPATION = 2  # acoustic with limited dissipation (Zhang, Hu & Adams 2017)


# config name -> id; tests parametrise over this table, so a new solver is tested automatically
RIEMANN_NAMES = {"acoustic": 0, "exact": 1, "low_dissipation": 2}
