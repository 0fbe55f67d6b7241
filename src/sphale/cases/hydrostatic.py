r"""Still water in a closed tank under gravity (docs/cases.md, hydrostatic tank).

Reference: :math:`p = \rho_0 g (H - y)` (the Tait integral of dp/dy = -rho g differs by
O(gH/c0^2)); the spurious speed over :math:`\sqrt{gH}` must stay small and the free
surface must not drift. Built on the generic template: one hydrostatic fluid block
in a box tank 1.5 H tall.
"""
import math

import numpy as np

from ..boundaries.sampling import shepard_at
from ..config.schema import F, Section
from ..particles.arrays import FLUID
from . import generic

NAME = "hydrostatic"
DESCRIPTION = "still water in a closed tank under gravity: hydrostatic pressure, spurious currents"
SECTION = "hydrostatic"


class HydrostaticSection(Section):
    """Template hydrostatic: water at rest in a tank."""

    depth: float = F(1.0, "m", "water depth", gt=0)
    width: float = F(1.0, "m", "tank width", gt=0)


SCHEMA = HydrostaticSection

G = 9.81


def resolve(cfg):
    hs = cfg.hydrostatic
    upd = {}
    if cfg.fluid.c0 is None:
        upd["fluid.c0"] = 10.0 * math.sqrt(G * hs.depth)
    if cfg.discretisation.dx is None:
        upd["discretisation.dx"] = hs.depth / 30.0
    if cfg.time.t_end is None:
        upd["time.t_end"] = 10.0 * math.sqrt(hs.depth / G)
    if not any(cfg.fluid.gravity):
        upd["fluid.gravity"] = [0.0, -G] if cfg.case.dim == 2 else [0.0, 0.0, -G]
    dim = cfg.case.dim
    lo = [0.0] * dim
    top = [hs.width] * (dim - 1) + [hs.depth]
    tank = [hs.width] * (dim - 1) + [1.5 * hs.depth]
    if not cfg.fluid_blocks:
        upd["fluid_blocks"] = [{"shape": "box", "min": lo, "max": top, "hydrostatic": True}]
    if not cfg.walls:
        upd["walls"] = [{"shape": "box", "min": lo, "max": tank}]
    return generic.resolve(cfg.with_updates(upd))


make_particles = generic.make_particles
estimate = generic.estimate
boundaries = generic.boundaries


def init_case_state(state, solver):
    """The initial top row of particles (by gid): the free surface tracked for its drift."""
    pa = state.particles
    n = pa.n_real
    y = pa.x[-1, :n]
    top = (pa.kind[:n] == FLUID) & (y > y.max() - 0.5 * float(solver.cfg.discretisation.dx))
    return {"surface_gid": pa.gid[:n][top].astype(np.int64), "surface_y0": np.array([y[top].mean()])}


def _surface_height(state):
    pa = state.particles
    n = pa.n_real
    sel = np.isin(pa.gid[:n], state.case_state["surface_gid"])
    return float(pa.x[-1, :n][sel].mean())


def _probe_mid_depth(cfg):
    hs = cfg.hydrostatic
    dim = cfg.case.dim
    return np.array([0.5 * hs.width] * (dim - 1) + [0.5 * hs.depth])[:, None]


def summary(state, solver):
    cfg = solver.cfg
    hs = cfg.hydrostatic
    pa = state.particles
    n = pa.n_real
    fluid = np.flatnonzero(pa.kind[:n] == FLUID)
    g = abs(cfg.fluid.gravity[-1])
    p_mid, _ = shepard_at(_probe_mid_depth(cfg), pa.x, pa.w, pa.p, pa.h, fluid, solver.kid)
    p_ref = cfg.fluid.rho0 * g * 0.5 * hs.depth
    speed = np.sqrt((pa.v[:, :n] ** 2).sum(axis=0))
    dx = float(cfg.discretisation.dx)
    lo = np.zeros(cfg.case.dim)
    hi = np.array([hs.width] * (cfg.case.dim - 1) + [1.5 * hs.depth])
    outside = int((~np.all((pa.x[:, :n] >= lo[:, None]) & (pa.x[:, :n] <= hi[:, None]), axis=0)).sum())
    return {
        "p_mid_depth_ratio": float(p_mid[0] / p_ref),
        "max_speed_over_sqrt_gh": float(speed.max() / math.sqrt(g * hs.depth)),
        "free_surface_drift_over_dx": (_surface_height(state) - float(state.case_state["surface_y0"][0])) / dx,
        "particles_outside_tank": outside,
        "wall_crossings": int(state.counters.get("wall_crossings", 0)),
    }


def live_metric(state, solver):
    hs = solver.cfg.hydrostatic
    pa = state.particles
    speed = np.sqrt((pa.v[:, : pa.n_real] ** 2).sum(axis=0)).max(initial=0.0)
    return ("max|v|/sqrt(gH)", float(speed / math.sqrt(9.81 * hs.depth)))
