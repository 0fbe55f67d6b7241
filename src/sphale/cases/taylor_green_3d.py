r"""3D inviscid Taylor-Green vortex in a periodic cube (Taylor & Green 1937; Brachet et al. 1983).

Initial state, :math:`k = 2\pi/L`, on the cube :math:`[0, L]^3` periodic in x, y and z:

.. math::
    u &= U \sin kx \cos ky \cos kz, \qquad
    v = -U \cos kx \sin ky \cos kz, \qquad w = 0,\\
    p &= p_0 + \frac{\rho_0 U^2}{16}\,(\cos 2kx + \cos 2ky)(\cos 2kz + 2).

Unlike its 2D counterpart the flow is not steady: the vortex tubes stretch and the
velocity field evolves. For the inviscid (and smooth) flow the kinetic energy
:math:`\tfrac12\sum_i m_i |v_i|^2` is nevertheless an invariant, so at early time
(before the cascade reaches the particle scale, t U/L below about 1) the ratio
KE/KE0 still measures the numerical dissipation of the scheme. The periodic box
conserves total mass and momentum to round-off (both reported by the solver).

The default resolution, 16 particles per side (4096 particles, about 270 neighbours
each with h = 2 dx), keeps the case cheap; it is a 3D smoke and dissipation test, not
a converged computation.

References
----------
Taylor, G. I., & Green, A. E. (1937). Mechanism of the production of small eddies
from large ones. *Proc. R. Soc. Lond. A*, 158, 499-521.
https://doi.org/10.1098/rspa.1937.0036

Brachet, M. E., Meiron, D. I., Orszag, S. A., Nickel, B. G., Morf, R. H., & Frisch, U.
(1983). Small-scale structure of the Taylor-Green vortex. *J. Fluid Mech.*, 130,
411-452. https://doi.org/10.1017/S0022112083001159
"""
import numpy as np

from ..boundaries import Boundaries, PeriodicBox
from ..config.schema import ConfigError
from .lattice import lattice, lattice_count, particles_from_pressure
from .taylor_green import TaylorGreenSection, kinetic_energy

NAME = "taylor-green-3d"
DESCRIPTION = "3D periodic inviscid Taylor-Green vortex: early-time numerical dissipation, conservation"
SECTION = "taylor_green"
SCHEMA = TaylorGreenSection

#: end time when neither the case file nor --set gives one [s]
T_END_DEFAULT = 0.2
#: particles per side when neither taylor_green.n nor discretisation.dx is given (16^3 = 4096)
N_DEFAULT = 16


def resolve(cfg):
    """Derived values: n and dx = L/n (from n or dx: :func:`.lattice.lattice_count`), c0 = 10 U,
    t_end = 0.2 s (when unset)."""
    if cfg.case.dim != 3:
        raise ConfigError(f"bad value for case.dim = {cfg.case.dim}: template 'taylor-green-3d' is "
                          "3D (set case.dim = 3)", "case.dim")
    tg = cfg.taylor_green
    n = lattice_count(cfg, tg.side, tg.n, "taylor_green.n", N_DEFAULT)
    upd = {"discretisation.dx": tg.side / n, "taylor_green.n": n}
    if cfg.fluid.c0 is None:
        upd["fluid.c0"] = 10.0 * tg.speed
    if cfg.time.t_end is None:
        upd["time.t_end"] = T_END_DEFAULT
    return cfg.with_updates(upd)


def estimate(cfg):
    """n^3 particles in the periodic cube, its images within the ghost band (sphale.estimate)."""
    from ..estimate import count_lattice

    n = int(cfg.taylor_green.n)
    return count_lattice(cfg, (n, n, n), ("taylor_green.n", "discretisation.dx"), speed=cfg.taylor_green.speed)


def exact_initial(x, cfg):
    r"""The initial velocity and pressure at positions ``x``.

    Parameters
    ----------
    x : ndarray, shape (3, n)
        Positions.
    cfg : Config
        Resolved configuration (reads ``[taylor_green]`` and ``[fluid]``).

    Returns
    -------
    v : ndarray, shape (3, n)
        :math:`(U \sin kx \cos ky \cos kz, -U \cos kx \sin ky \cos kz, 0)`.
    p : ndarray, shape (n,)
        :math:`p_0 + \rho_0 U^2/16\,(\cos 2kx + \cos 2ky)(\cos 2kz + 2)`.
    """
    tg = cfg.taylor_green
    k = 2.0 * np.pi / tg.side
    u_amp = tg.speed
    cz = np.cos(k * x[2])
    v = np.stack([u_amp * np.sin(k * x[0]) * np.cos(k * x[1]) * cz,
                  -u_amp * np.cos(k * x[0]) * np.sin(k * x[1]) * cz,
                  np.zeros(x.shape[1])])
    p = (cfg.fluid.rho0 * u_amp**2 / 16.0 * (np.cos(2 * k * x[0]) + np.cos(2 * k * x[1]))
         * (np.cos(2 * k * x[2]) + 2.0) + cfg.fluid.p0)
    return v, p


def exact(x, t, cfg):
    """Reference fields: the initial state at t = 0 (the flow is unsteady; KE is the invariant).

    Returns a dict with ``v`` (3, n) and ``p`` (n,); ``t`` must be 0.
    """
    if t != 0.0:
        raise ValueError("the 3D Taylor-Green vortex has no closed-form solution for t > 0")
    v, p = exact_initial(x, cfg)
    return {"v": v, "p": p}


def make_particles(cfg):
    """A cell-centred cubic lattice of n^3 particles, density from the pressure (Tait)."""
    if cfg.case.dim != 3:
        raise ValueError(f"taylor-green-3d needs case.dim = 3, got {cfg.case.dim}")
    tg = cfg.taylor_green
    x = lattice([0.0] * 3, [tg.side] * 3, tg.side / tg.n)
    v, p = exact_initial(x, cfg)
    return particles_from_pressure(cfg, x, v, p)


def boundaries(cfg):
    s = cfg.taylor_green.side
    return Boundaries(periodic=PeriodicBox(np.zeros(3), np.full(3, s), (True, True, True)))


def init_case_state(state, solver):
    return {"ke0": np.array([kinetic_energy(state.particles)])}


def _ke_ratio(state):
    return kinetic_energy(state.particles) / float(state.case_state["ke0"][0])


def summary(state, solver):
    r"""``kinetic_energy_ratio`` KE(t)/KE(0) (1 for the exact inviscid flow) and ``volume_drift``
    :math:`\sum_i \omega_i / L^3 - 1` (0 for the exact flow: the particles tile the box)."""
    vol = float(state.particles.real("w").sum()) / solver.cfg.taylor_green.side**3
    return {"kinetic_energy_ratio": _ke_ratio(state), "volume_drift": vol - 1.0}


def live_metric(state, solver):
    return ("KE/KE0", _ke_ratio(state))
