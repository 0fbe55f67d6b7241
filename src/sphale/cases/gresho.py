r"""Gresho vortex: a steady rotating flow in a periodic unit box (Gresho & Chan 1990).

Centre :math:`x_c = (0.5, 0.5)`, :math:`r = |x - x_c|`, azimuthal velocity only
(:math:`u_{\max} = 1` m/s at r = 0.2)::

    u_theta
      1 |      /\
        |     /  \
        |    /    \
      0 +---+------+---------- r
        0  0.2    0.4   0.5

.. math::
    u_\theta(r) = \begin{cases} 5r & r < 0.2\\ 2 - 5r & 0.2 \le r < 0.4\\
                  0 & r \ge 0.4 \end{cases}

The radial momentum balance :math:`dp/dr = \rho\,u_\theta^2/r` makes it an exact
steady solution of the Euler equations. With the incompressible potential

.. math::
    G(r) = \int_0^r \frac{u_\theta^2}{s}\,ds = \begin{cases}
        12.5 r^2 & r < 0.2\\
        4 + 4\ln(5r) - 20 r + 12.5 r^2 & 0.2 \le r < 0.4\\
        4\ln 2 - 2 & r \ge 0.4 \end{cases}

the balance is integrated *exactly for the Tait fluid* (the density depends on p):
writing :math:`B = \rho_0 c_0^2/\gamma` and :math:`s = 1 + (p - p_0)/B`, so that
:math:`\rho = \rho_0 s^{1/\gamma}`, the balance reads
:math:`B\,s^{-1/\gamma}\,ds = \rho_0\,dG` and

.. math::
    s(r) = \Big[1 + \frac{\gamma - 1}{\gamma}\,\frac{\rho_0}{B}\,\big(G(r) - G_\infty\big)
           \Big]^{\gamma/(\gamma - 1)},\qquad p = p_0 + B (s - 1),

with the constant chosen so that :math:`p \to p_0` (and :math:`\rho \to \rho_0`)
outside the vortex, :math:`r \ge 0.4`. As :math:`c_0 \to \infty` this is the
classical :math:`p = p_0 + \rho_0 (G(r) - G_\infty)`. Since the flow is purely
azimuthal and :math:`\rho = \rho(r)`, :math:`\nabla\cdot(\rho v) = 0`: the state is
an exact steady solution of the weakly compressible model itself, so any
departure from it is numerical error. The vortex fits inside the box (0.4 < 0.5),
the far field is at rest and uniform: the periodic images do not interact.

Metrics: ``l1_error_u_theta``, the volume-weighted mean of
:math:`|u_{\theta,i} - u_\theta(r_i)|` over all particles divided by
:math:`u_{\max} = 1`; ``kinetic_energy_ratio`` KE/KE0 (exact: 1); ``volume_drift``
:math:`\sum_i \omega_i - 1` (exact: 0, the particles tile the unit box).

References
----------
Gresho, P. M., & Chan, S. T. (1990). On the theory of semi-implicit projection
methods for viscous incompressible flow and its implementation via a finite element
method that also introduces a nearly consistent mass matrix. Part 2: Implementation.
*Int. J. Numer. Methods Fluids*, 11, 621-659. https://doi.org/10.1002/fld.1650110509

Liska, R., & Wendroff, B. (2003). Comparison of several difference schemes on 1D and
2D test problems for the Euler equations. *SIAM J. Sci. Comput.*, 25, 995-1017.
https://doi.org/10.1137/S1064827502402120
"""
import csv
from pathlib import Path
from typing import Optional

import numpy as np

from ..boundaries import Boundaries, PeriodicBox
from ..config.schema import ConfigError, F, Section
from .lattice import lattice, lattice_count, particles_from_pressure, read_profile_csv
from .taylor_green import kinetic_energy

NAME = "gresho"
DESCRIPTION = "Gresho vortex in a periodic unit box: steady rotating flow, L1 error of u_theta"
SECTION = "gresho"


class GreshoSection(Section):
    """Template gresho: the Gresho vortex."""

    n: Optional[int] = F(None, "", "particles per side of the unit box; unset: 1 / "
                         "discretisation.dx, or 50 when neither is given (both given: they must "
                         "agree)", ge=2)


SCHEMA = GreshoSection

#: box [0, SIDE]^2 and vortex centre
SIDE = 1.0
CENTRE = np.array([0.5, 0.5])
#: peak azimuthal speed (at r = 0.2) [m/s]
U_MAX = 1.0
#: sound speed when unset: 10 u_max [m/s]
C0_DEFAULT = 10.0
#: end time when unset [s]
T_END_DEFAULT = 0.5
#: G(r) for r >= 0.4
G_FAR = 4.0 * np.log(2.0) - 2.0
#: particles per side when neither gresho.n nor discretisation.dx is given
N_DEFAULT = 50

PROFILE_FILE = "gresho_profile.csv"
PLOT_FILE = "gresho_profile.png"
OUTPUTS = (PROFILE_FILE, PLOT_FILE)  # a new run in the same folder removes them first


def resolve(cfg):
    """Derived values: n and dx = 1/n (from n or dx: :func:`.lattice.lattice_count`),
    c0 = 10 u_max = 10 m/s, t_end = 0.5 s (when unset)."""
    if cfg.case.dim != 2:
        raise ConfigError(f"bad value for case.dim = {cfg.case.dim}: template 'gresho' is "
                          "2D (set case.dim = 2)", "case.dim")
    n = lattice_count(cfg, SIDE, cfg.gresho.n, "gresho.n", N_DEFAULT)
    upd = {"discretisation.dx": SIDE / n, "gresho.n": n}
    if cfg.fluid.c0 is None:
        upd["fluid.c0"] = C0_DEFAULT
    if cfg.time.t_end is None:
        upd["time.t_end"] = T_END_DEFAULT
    return cfg.with_updates(upd)


def estimate(cfg):
    """n^2 particles in the periodic unit box, its images within the ghost band (sphale.estimate)."""
    from ..estimate import count_lattice

    n = int(cfg.gresho.n)
    return count_lattice(cfg, (n, n), ("gresho.n", "discretisation.dx"), speed=1.0)


def u_theta_exact(r):
    r"""Azimuthal velocity :math:`u_\theta(r)` of the Gresho vortex (array in, array out)."""
    r = np.asarray(r, float)
    return np.where(r < 0.2, 5.0 * r, np.where(r < 0.4, 2.0 - 5.0 * r, 0.0))


def potential(r):
    r""":math:`G(r) = \int_0^r u_\theta^2(s)/s\,ds` (the incompressible p/rho0 up to a constant)."""
    r = np.asarray(r, float)
    rr = np.maximum(r, 1e-300)
    inner = 12.5 * r * r
    ring = 4.0 + 4.0 * np.log(5.0 * rr) - 20.0 * r + 12.5 * r * r
    return np.where(r < 0.2, inner, np.where(r < 0.4, ring, G_FAR))


def pressure_exact(r, rho0, c0, gamma, p0):
    r"""Pressure of the steady Tait-fluid vortex, :math:`p \to p_0` for r >= 0.4 (module docstring)."""
    b = rho0 * c0 * c0 / gamma
    e = (gamma - 1.0) / gamma
    s = (1.0 + e * rho0 / b * (potential(r) - G_FAR)) ** (1.0 / e)
    return p0 + b * (s - 1.0)


def _polar(x):
    """Offsets from the centre (wrapped into the periodic box), radius, unit azimuthal vector."""
    d = np.asarray(x, float) - CENTRE[:, None]
    d = d - SIDE * np.round(d / SIDE)  # a particle just past a periodic face before the wrap
    r = np.sqrt((d**2).sum(axis=0))
    safe = np.where(r > 0.0, r, 1.0)
    e_theta = np.stack([-d[1] / safe, d[0] / safe])
    return d, r, e_theta


def exact(x, t, cfg):
    r"""The steady exact state at positions ``x`` (any t).

    Parameters
    ----------
    x : ndarray, shape (2, n)
        Positions.
    t : float
        Time (unused: the vortex is steady).
    cfg : Config
        Resolved configuration (reads ``[fluid]``).

    Returns
    -------
    dict
        ``v`` (2, n) velocity :math:`u_\theta(r)\,e_\theta`, ``u_theta`` (n,),
        ``p`` (n,) and ``rho`` (n,) from the Tait EOS.
    """
    fl = cfg.fluid
    _, r, e_theta = _polar(x)
    ut = u_theta_exact(r)
    p = pressure_exact(r, fl.rho0, fl.c0, fl.gamma, fl.p0)
    rho = fl.rho0 * (1.0 + fl.gamma * (p - fl.p0) / (fl.rho0 * fl.c0**2)) ** (1.0 / fl.gamma)
    return {"v": ut * e_theta, "u_theta": ut, "p": p, "rho": rho}


def make_particles(cfg):
    """A cell-centred n x n lattice on the unit box with the exact velocity and pressure."""
    if cfg.case.dim != 2:
        raise ValueError(f"gresho is a 2D case: case.dim = {cfg.case.dim}")
    x = lattice([0.0, 0.0], [SIDE, SIDE], SIDE / cfg.gresho.n)
    ex = exact(x, 0.0, cfg)
    return particles_from_pressure(cfg, x, ex["v"], ex["p"])


def boundaries(cfg):
    return Boundaries(periodic=PeriodicBox(np.zeros(2), np.full(2, SIDE), (True, True)))


def u_theta(x, v):
    r"""Azimuthal component :math:`v\cdot e_\theta` of velocities ``v`` at positions ``x``."""
    _, r, e_theta = _polar(x)
    return (v * e_theta).sum(axis=0), r


def l1_error_u_theta(pa):
    r""":math:`\sum_i \omega_i |u_{\theta,i} - u_\theta(r_i)| / (u_{\max}\sum_i \omega_i)`."""
    ut, r = u_theta(pa.real("x"), pa.real("v"))
    w = pa.real("w")
    return float((w * np.abs(ut - u_theta_exact(r))).sum() / (w.sum() * U_MAX))


def init_case_state(state, solver):
    return {"ke0": np.array([kinetic_energy(state.particles)])}


def summary(state, solver):
    pa = state.particles
    return {"l1_error_u_theta": l1_error_u_theta(pa),
            "kinetic_energy_ratio": kinetic_energy(pa) / float(state.case_state["ke0"][0]),
            "volume_drift": float(pa.real("w").sum()) / SIDE**2 - 1.0}


def live_metric(state, solver):
    return ("L1(u_theta)", l1_error_u_theta(state.particles))


def write_outputs(state, solver, out_dir):
    """``gresho_profile.csv`` (r, u_theta, u_r, p, exact) per particle, and its plot."""
    pa = state.particles
    x, v = pa.real("x"), pa.real("v")
    ut, r = u_theta(x, v)
    d, _, _ = _polar(x)
    ur = (v * d).sum(axis=0) / np.where(r > 0, r, 1.0)
    ex = exact(x, state.t, solver.cfg)
    order = np.argsort(r)
    path = Path(out_dir) / PROFILE_FILE
    with open(path, "w", newline="") as f:
        f.write(f"# gresho vortex at t = {state.t!r} s, {pa.n_real} particles\n")
        wr = csv.writer(f)
        wr.writerow(["r", "u_theta", "u_r", "p", "u_theta_exact", "p_exact"])
        for k in order:
            wr.writerow([f"{r[k]:.9g}", f"{ut[k]:.9g}", f"{ur[k]:.9g}", f"{pa.p[k]:.9g}",
                         f"{ex['u_theta'][k]:.9g}", f"{ex['p'][k]:.9g}"])
    plot(out_dir)


def plot(out_dir):
    """Redraw ``gresho_profile.png`` (u_theta and p against r) from ``gresho_profile.csv``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    head, d = read_profile_csv(out_dir / PROFILE_FILE)
    r_fine = np.linspace(0.0, 0.5 * np.sqrt(2.0), 600)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(d["r"], d["u_theta"], ".", ms=2, label="SPH-ALE")
    ax[0].plot(r_fine, u_theta_exact(r_fine), "k-", lw=1, label="exact")
    ax[0].set_xlabel("r [m]")
    ax[0].set_ylabel("u_theta [m/s]")
    ax[0].legend()
    ax[1].plot(d["r"], d["p"], ".", ms=2, label="SPH-ALE")
    ax[1].plot(d["r"], d["p_exact"], "k-", lw=1, label="exact")
    ax[1].set_xlabel("r [m]")
    ax[1].set_ylabel("p [Pa]")
    ax[1].legend()
    fig.suptitle(head.strip("# \n"))
    fig.tight_layout()
    fig.savefig(out_dir / PLOT_FILE, dpi=120)
    plt.close(fig)
