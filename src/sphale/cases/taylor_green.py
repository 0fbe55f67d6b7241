"""2D inviscid Taylor-Green vortex in a periodic box (Taylor & Green 1937).

u = U sin(kx) cos(ky), v = -U cos(kx) sin(ky), p = rho0 U^2/4 (cos 2kx + cos 2ky),
k = 2 pi / L. It is an exact steady solution of the Euler equations: the loss of
kinetic energy measures the numerical dissipation.
"""
from typing import Optional

import numpy as np

from ..boundaries import Boundaries, PeriodicBox
from ..config.schema import F, Section
from .lattice import lattice, lattice_count, particles_from_pressure

NAME = "taylor-green"
DESCRIPTION = "2D periodic inviscid Taylor-Green vortex: numerical dissipation, conservation"
SECTION = "taylor_green"


class TaylorGreenSection(Section):
    """Template taylor-green: decaying periodic vortices."""

    speed: float = F(1.0, "m/s", "velocity amplitude", gt=0)
    side: float = F(1.0, "m", "side of the periodic square", gt=0)
    n: Optional[int] = F(None, "", "particles per side; unset: side / discretisation.dx, or 50 "
                         "(16 in 3D) when neither is given (both given: they must agree)", ge=2)


SCHEMA = TaylorGreenSection

#: particles per side when neither taylor_green.n nor discretisation.dx is given
N_DEFAULT = 50


#: the refinement's interpolation when a zone is added and none is set (validated on this case)
INTERPOLATION = "mls2"


def resolve(cfg):
    """Derived values: n and dx = L/n (from n or dx: :func:`.lattice.lattice_count`), c0 = 10 U,
    t_end = 1 s, and with a ``[refinement]`` section the second-order interpolation (when unset)."""
    tg = cfg.taylor_green
    n = lattice_count(cfg, tg.side, tg.n, "taylor_green.n", N_DEFAULT)
    upd = {"discretisation.dx": tg.side / n, "taylor_green.n": n}
    if cfg.fluid.c0 is None:
        upd["fluid.c0"] = 10.0 * tg.speed
    if cfg.time.t_end is None:
        upd["time.t_end"] = 1.0
    if cfg.refinement is not None and cfg.refinement.interpolation is None:
        # vortices cross a zone's interfaces everywhere and the first-order fit smooths them: n = 50
        # to t = 1 across a box zone, KE(t=1)/KE0 0.972 with MLS-2 against 0.849 with MLS-1 (uniform
        # n = 50: 0.968); the jets keep MLS-1, which MLS-2 makes lose head (docs/validation.md)
        upd["refinement.interpolation"] = INTERPOLATION
    return cfg.with_updates(upd)


def estimate(cfg):
    """n^2 particles in the periodic square, its images within the ghost band (sphale.estimate)."""
    from ..estimate import count_lattice

    n = int(cfg.taylor_green.n)
    return count_lattice(cfg, (n, n), ("taylor_green.n", "discretisation.dx"), speed=cfg.taylor_green.speed)


def exact_velocity(x, cfg):
    tg = cfg.taylor_green
    k = 2.0 * np.pi / tg.side
    u = tg.speed * np.sin(k * x[0]) * np.cos(k * x[1])
    v = -tg.speed * np.cos(k * x[0]) * np.sin(k * x[1])
    return np.stack([u, v])


def make_particles(cfg):
    tg = cfg.taylor_green
    x = lattice([0.0, 0.0], [tg.side, tg.side], tg.side / tg.n)
    k = 2.0 * np.pi / tg.side
    p = cfg.fluid.rho0 * tg.speed**2 / 4.0 * (np.cos(2 * k * x[0]) + np.cos(2 * k * x[1])) + cfg.fluid.p0
    return particles_from_pressure(cfg, x, exact_velocity(x, cfg), p)


def boundaries(cfg):
    s = cfg.taylor_green.side
    return Boundaries(periodic=PeriodicBox(np.zeros(2), np.array([s, s]), (True, True)))


def kinetic_energy(pa):
    return 0.5 * float((pa.real("m") * (pa.real("v") ** 2).sum(axis=0)).sum())


def init_case_state(state, solver):
    return {"ke0": np.array([kinetic_energy(state.particles)])}


def _ke0(state, solver):
    return float(state.case_state["ke0"][0])


def summary(state, solver):
    pa = state.particles
    ke = kinetic_energy(pa)
    vel = pa.real("v")
    ex = exact_velocity(pa.real("x"), solver.cfg)
    err = float(np.sqrt(((vel - ex) ** 2).sum(axis=0)).mean() / solver.cfg.taylor_green.speed)
    return {"kinetic_energy_ratio": ke / _ke0(state, solver), "velocity_l1_error": err}


def live_metric(state, solver):
    return ("KE/KE0", kinetic_energy(state.particles) / _ke0(state, solver))
