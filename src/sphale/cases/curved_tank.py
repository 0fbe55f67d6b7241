r"""Still water in a half-circular basin under gravity: the curved-wall hydrostatic test
(docs/cases.md, curved tank; issue 14).

The bottom is the arc wall of radius R centred at (0, R) from 180 to 360 degrees (fluid inside);
the water fills it to the centre height y = R, its free surface. The particles lie on rings at
radii R - (k + 1/2) dx, each ring's half circle divided into n_k = round(pi r_k / dx) equal arcs
(a particle at the middle of each, volume pi r_k dx / n_k): every particle of the outer ring is
dx/2 from the wall and the surface rows dx/2 below the surface, as on a lattice in a box tank.
Reference: :math:`p = \rho_0 g (R - y)`; the spurious speed over :math:`\sqrt{gR}` must stay small;
the force of the water on the bottom is its weight :math:`\rho_0 g \pi R^2 / 2` per unit span.
"""
import math

import numpy as np

from ..boundaries import Boundaries
from ..boundaries.sampling import shepard_at
from ..config.schema import ConfigError, F, Section
from ..particles.arrays import FLUID, ParticleArrays
from . import generic

NAME = "curved-tank"
DESCRIPTION = "still water in a half-circular basin (arc wall): hydrostatic pressure, spurious currents"
SECTION = "curved_tank"


class CurvedTankSection(Section):
    """Template curved-tank: water at rest in a half-circular basin (an arc wall)."""

    radius: float = F(0.5, "m", "radius R of the circular bottom (a half circle, centre R above its lowest "
                      "point); the water fills it to the centre height: depth R", gt=0)


SCHEMA = CurvedTankSection

G = 9.81


def resolve(cfg):
    if cfg.case.dim != 2:
        raise ConfigError(f"bad value for case.dim = {cfg.case.dim}: template 'curved-tank' is 2D (an arc wall; "
                          "set case.dim = 2)", "case.dim")
    r = cfg.curved_tank.radius
    upd = {}
    if cfg.fluid.c0 is None:
        upd["fluid.c0"] = 10.0 * math.sqrt(G * r)
    if cfg.discretisation.dx is None:
        upd["discretisation.dx"] = r / 20.0
    if cfg.time.t_end is None:
        upd["time.t_end"] = 10.0 * math.sqrt(r / G)
    if not any(cfg.fluid.gravity):
        upd["fluid.gravity"] = [0.0, -G]
    if not cfg.walls:
        upd["walls"] = [{"shape": "arc", "center": [0.0, r], "radius": r, "start_angle": 180.0,
                         "end_angle": 360.0, "side": "inside", "name": "bottom"}]
    dx = float(upd.get("discretisation.dx", cfg.discretisation.dx))
    if dx > 0.5 * r:
        raise ConfigError(f"bad value for discretisation.dx = {dx!r}: the basin of curved_tank.radius = {r!r} needs at "
                          "least 2 rings of particles across its depth (dx <= radius/2)", "discretisation.dx")
    return cfg.with_updates(upd) if upd else cfg


def estimate(cfg):
    """The half disc's particles (its area over dx^2), the arc's mirrors of those within the ghost
    band (sphale.estimate)."""
    from .. import estimate as est

    r = float(cfg.curved_tank.radius)
    dx = float(cfg.discretisation.dx)
    n = 0.5 * math.pi * (r / dx) * (r / dx)
    ghosts = math.pi * (r / dx) * (min(est.ghost_band(cfg), r) / dx)
    return est.Count(material=n, ghosts=ghosts, initial=n, capacity=n + 256,
                     keys=("discretisation.dx", "curved_tank.radius"), loads=True, speed=0.0)


def ring_particles(radius, dx):
    """Positions (2, n) and volumes (n,) of the rings filling the lower half disc of ``radius``
    centred at the origin (module docstring)."""
    xs, ws = [], []
    k = 0
    while radius - (k + 0.5) * dx > 0.0:
        r = radius - (k + 0.5) * dx
        n = max(int(round(math.pi * r / dx)), 1)
        a = math.pi + (np.arange(n) + 0.5) * math.pi / n
        xs.append(np.stack([r * np.cos(a), r * np.sin(a)]))
        ws.append(np.full(n, math.pi * r * dx / n))
        k += 1
    return np.concatenate(xs, axis=1), np.concatenate(ws)


def make_particles(cfg):
    r = cfg.curved_tank.radius
    dx = float(cfg.discretisation.dx)
    h = float(cfg.discretisation.h_over_dx) * dx
    x, w = ring_particles(r, dx)
    x[1] += r
    p, rho = generic.hydrostatic_pressure(cfg, x, np.array([0.0, r]))
    pa = ParticleArrays.empty(2, x.shape[1] + 256)
    pa.add(x, np.zeros_like(x), w, rho, p, h, kind=FLUID)
    return pa


def boundaries(cfg):
    return Boundaries(walls=generic.boundaries(cfg).walls, curved=generic.boundaries(cfg).curved)


def summary(state, solver):
    cfg = solver.cfg
    r = cfg.curved_tank.radius
    pa = state.particles
    n = pa.n_real
    fluid = np.flatnonzero(pa.kind[:n] == FLUID)
    g = abs(cfg.fluid.gravity[-1])
    p_mid, _ = shepard_at(np.array([[0.0], [0.5 * r]]), pa.x, pa.w, pa.p, pa.h, fluid, solver.kid)
    speed = np.sqrt((pa.v[:, :n] ** 2).sum(axis=0))
    dist = np.hypot(pa.x[0, :n], pa.x[1, :n] - r)
    return {
        "p_mid_depth_ratio": float(p_mid[0] / (cfg.fluid.rho0 * g * 0.5 * r)),
        "max_speed_over_sqrt_gh": float(speed.max() / math.sqrt(g * r)),
        "particles_outside_tank": int(((dist > r) | (pa.x[1, :n] > 1.5 * r)).sum()),
        "wall_crossings": int(state.counters.get("wall_crossings", 0)),
    }


def live_metric(state, solver):
    r = solver.cfg.curved_tank.radius
    pa = state.particles
    speed = np.sqrt((pa.v[:, : pa.n_real] ** 2).sum(axis=0)).max(initial=0.0)
    return ("max|v|/sqrt(gR)", float(speed / math.sqrt(9.81 * r)))
