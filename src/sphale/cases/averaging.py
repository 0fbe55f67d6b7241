"""The mass bookkeeping of an open case's averaging window (jet-plate, jet-vane, pelton-2d).

At the window's start a case stores ``window_start(state)``: (t, material fluid mass, mass_in,
mass_out). At its end :func:`mass_balance` closes the balance over the window,

.. math:: (\\Delta m_{in} - \\Delta m_{out} - \\Delta m_{fluid}) / \\Delta m_{in},

which is round-off for a conservative scheme (HAPR: material particles only, whose
refinement is not conservative by construction).
"""
from __future__ import annotations

from ..refinement.hapr import material_mask


def fluid_mass(pa) -> float:
    """Mass of the material fluid (HAPR: role SPH, all levels; guards, hybrids and dormant
    mothers carry none of the flow's mass)."""
    return float(pa.m[: pa.n_real][material_mask(pa)].sum())


def window_start(state, allreduce=None) -> tuple[float, float, float, float]:
    """(t, fluid mass, mass_in, mass_out) now: the record a window starts from (``allreduce``:
    the sum over the ranks of a distributed run, ``Solver.allreduce``)."""
    c = state.counters
    m = fluid_mass(state.particles)
    if allreduce is not None:
        m = allreduce(m)
    return state.t, m, c.get("mass_in", 0.0), c.get("mass_out", 0.0)


def mass_balance(state, window) -> float | None:
    """The relative mass balance since ``window`` (its first four entries: :func:`window_start`);
    None when nothing entered."""
    _, m0, in0, out0 = window[:4]
    c = state.counters
    inflow = c.get("mass_in", 0.0) - in0
    outflow = c.get("mass_out", 0.0) - out0
    dm = fluid_mass(state.particles) - m0
    return float((inflow - outflow - dm) / inflow) if inflow > 0 else None
