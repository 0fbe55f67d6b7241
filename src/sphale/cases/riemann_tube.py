r"""Tait Riemann problem in a periodic 2D strip (two Riemann problems back to back).

The strip :math:`[0, L] \times [0, H]` is periodic in x and y; H is a few particle
spacings, just enough for the periodic images to complete the kernel support, so
the flow is one-dimensional. The left state :math:`(\rho_L, u_L)` fills
:math:`x < L/2`, the right state :math:`(\rho_R, u_R)` fills :math:`x \ge L/2`;
periodicity in x adds a second, mirrored problem (R | L) at :math:`x = 0 \equiv L`::

        t
        |  \   |   /            \   |   /
        |   \  |  /              \  |  /
        |    \ | /                \ | /
        +-----\|/------------------\|/-----> x
        0    (R|L)   left   L/2   (L|R)  right   L

Each problem has the self-similar exact solution of the barotropic Tait fluid
(:func:`sphale.riemann.exact.sample_exact_solution`, :math:`\xi = (x - x_0)/t`): two
waves (shock or rarefaction) around a star state :math:`(p^*, u^*)`,
:math:`\rho^* = \rho(p^*)`, no contact wave. The fastest wave moves at about
:math:`c_0 (\rho/\rho_0)^{(\gamma-1)/2} + |u|`; until the waves of the two problems
meet at :math:`x = L/4, 3L/4` (:math:`t \approx 0.25 L/c_0` for weak waves) the exact
solution of the strip is the union of the two, which :func:`exact` returns. The
default ``t_end = 0.2 L/c0`` stays clear of that.

Metrics, on the particles of the half-domain :math:`|x - L/2| \le L/4` around the
central discontinuity (volume-weighted means):

.. math::
    \text{l1\_error\_rho} = \frac{\sum_i \omega_i |\rho_i - \rho(x_i, t)|}
        {\Delta\rho \sum_i \omega_i}, \qquad
    \text{l1\_error\_u} = \frac{\sum_i \omega_i |u_i - u(x_i, t)|}{\Delta u \sum_i \omega_i}

normalised by the ranges of the exact solution,
:math:`\Delta\rho = \max(\rho_L, \rho_R, \rho^*) - \min(\rho_L, \rho_R, \rho^*)` and the
same for u (so that a 1 % density jump does not give a deceptively tiny error); and
``volume_drift`` :math:`\sum_i \omega_i / (L H) - 1` (exact: 0).

References
----------
Toro, E. F. (2009). *Riemann Solvers and Numerical Methods for Fluid Dynamics*
(3rd ed.), ch. 4. Springer. https://doi.org/10.1007/b79761

Ivings, M. J., Causon, D. M., & Toro, E. F. (1998). On Riemann solvers for
compressible liquids. *Int. J. Numer. Methods Fluids*, 28, 395-418.
https://doi.org/10.1002/(SICI)1097-0363(19980915)28:3<395::AID-FLD718>3.0.CO;2-S
"""
import csv
import math
from pathlib import Path
from typing import Optional

import numpy as np

from ..boundaries import Boundaries, PeriodicBox
from ..config.schema import ConfigError, F, Section
from ..kernels import KAPPA
from ..riemann.exact import exact_solve, sample_exact_solution
from .lattice import lattice, lattice_count, particles_from_pressure, read_profile_csv

NAME = "riemann-tube"
DESCRIPTION = "Tait Riemann problem in a periodic strip: L1 errors of rho and u against the exact solution"
SECTION = "riemann_problem"


class RiemannProblemSection(Section):
    """Template riemann-tube: a 1D Riemann problem in a tube."""

    rho_l: float = F(1010.0, "kg/m^3", "left density", gt=0)
    u_l: float = F(0.0, "m/s", "left velocity")
    rho_r: float = F(1000.0, "kg/m^3", "right density", gt=0)
    u_r: float = F(0.0, "m/s", "right velocity")
    length: float = F(1.0, "m", "tube length", gt=0)
    n: Optional[int] = F(None, "", "particles along the tube; unset: length / discretisation.dx, "
                         "or 200 when neither is given (both given: they must agree)", ge=2)


SCHEMA = RiemannProblemSection

#: sound speed when unset: max(C0_DEFAULT, 10 max|u|) [m/s]
C0_DEFAULT = 100.0
#: end time when unset, in units of L / c0 (the waves of the two problems meet near 0.25)
T_END_FACTOR = 0.2
#: particles along the tube when neither riemann_problem.n nor discretisation.dx is given
N_DEFAULT = 200

PROFILE_FILE = "riemann_profile.csv"
PLOT_FILE = "riemann_profile.png"
OUTPUTS = (PROFILE_FILE, PLOT_FILE)  # a new run in the same folder removes them first


# ---------------------------------------------------------------------------
# Configuration and geometry
# ---------------------------------------------------------------------------
def resolve(cfg):
    """Derived values: n and dx = L/n (from n or dx: :func:`.lattice.lattice_count`),
    c0 = max(100, 10 max(|u_L|, |u_R|)) m/s, t_end = 0.2 L/c0 (when unset)."""
    if cfg.case.dim != 2:
        raise ConfigError(f"bad value for case.dim = {cfg.case.dim}: template 'riemann-tube' is "
                          "2D (set case.dim = 2)", "case.dim")
    rp = cfg.riemann_problem
    n = lattice_count(cfg, rp.length, rp.n, "riemann_problem.n", N_DEFAULT)
    upd = {"discretisation.dx": rp.length / n, "riemann_problem.n": n}
    c0 = cfg.fluid.c0
    if c0 is None:
        c0 = max(C0_DEFAULT, 10.0 * max(abs(rp.u_l), abs(rp.u_r)))
        upd["fluid.c0"] = c0
    if cfg.time.t_end is None:
        upd["time.t_end"] = T_END_FACTOR * rp.length / c0
    return cfg.with_updates(upd)


def strip_layers(cfg) -> int:
    """Particle layers across the strip: enough for one periodic image to complete the support.

    The ghost band is ``KAPPA h (1 + skin)`` wide; a periodic axis shorter than that would
    leave the supports incomplete (one image per side only), hence
    ``ceil(KAPPA h_over_dx (1 + skin)) + 1`` layers (6 with the defaults).
    """
    d = cfg.discretisation
    return int(math.ceil(KAPPA * d.h_over_dx * (1.0 + cfg.neighbours.skin) - 1e-9)) + 1


def strip(cfg):
    """(L, H): the strip length and height."""
    rp = cfg.riemann_problem
    dx = rp.length / rp.n
    return rp.length, strip_layers(cfg) * dx


def estimate(cfg):
    """n x layers particles in the periodic strip, its images within the ghost band (sphale.estimate)."""
    from ..estimate import count_lattice

    return count_lattice(cfg, (int(cfg.riemann_problem.n), strip_layers(cfg)),
                         ("riemann_problem.n", "discretisation.dx", "discretisation.h_over_dx"),
                         speed=max(abs(cfg.riemann_problem.u_l), abs(cfg.riemann_problem.u_r)))


def _tait_p(rho, fl):
    return fl.rho0 * fl.c0**2 / fl.gamma * ((np.asarray(rho, float) / fl.rho0) ** fl.gamma - 1.0) + fl.p0


def make_particles(cfg):
    """n x layers cell-centred lattice; left state for x < L/2, right state beyond."""
    if cfg.case.dim != 2:
        raise ValueError(f"riemann-tube is a 2D strip: case.dim = {cfg.case.dim}")
    rp = cfg.riemann_problem
    length, height = strip(cfg)
    x = lattice([0.0, 0.0], [length, height], length / rp.n)
    left = x[0] < 0.5 * length
    rho = np.where(left, rp.rho_l, rp.rho_r)
    v = np.zeros_like(x)
    v[0] = np.where(left, rp.u_l, rp.u_r)
    return particles_from_pressure(cfg, x, v, _tait_p(rho, cfg.fluid))


def boundaries(cfg):
    length, height = strip(cfg)
    return Boundaries(periodic=PeriodicBox(np.zeros(2), np.array([length, height]), (True, True)))


# ---------------------------------------------------------------------------
# Exact solution
# ---------------------------------------------------------------------------
def exact(x, t, cfg):
    r"""Exact density, x-velocity and pressure of the strip at abscissae ``x`` and time ``t``.

    The central problem (L | R) at :math:`x_0 = L/2` on :math:`L/4 \le x < 3L/4`, the
    mirrored one (R | L) at :math:`x_0 = 0 \equiv L` elsewhere (x taken modulo L);
    valid while the waves of the two problems have not met (module docstring).

    Parameters
    ----------
    x : array_like
        Abscissae (a 1D array, or positions (2, n), of which row 0 is used).
    t : float
        Time; at t = 0 the initial step profile.
    cfg : Config
        Resolved configuration (reads ``[riemann_problem]`` and ``[fluid]``).

    Returns
    -------
    dict
        ``rho``, ``u``, ``p`` (arrays shaped like the abscissae).
    """
    rp = cfg.riemann_problem
    fl = cfg.fluid
    xs = np.atleast_1d(np.asarray(x, float))
    if xs.ndim == 2:
        xs = xs[0]
    length = rp.length
    xm = np.mod(xs, length)
    centre = (xm >= 0.25 * length) & (xm < 0.75 * length)
    args = (fl.rho0, fl.c0, fl.gamma, fl.p0)
    if t <= 0.0:
        left = xm < 0.5 * length
        rho = np.where(left, rp.rho_l, rp.rho_r).astype(float)
        u = np.where(left, rp.u_l, rp.u_r).astype(float)
        return {"rho": rho, "u": u, "p": _tait_p(rho, fl)}
    rho = np.empty_like(xm)
    u = np.empty_like(xm)
    p = np.empty_like(xm)
    # central problem: left state on the left of L/2
    rho[centre], u[centre], p[centre] = sample_exact_solution(
        (xm[centre] - 0.5 * length) / t, rp.rho_l, rp.u_l, rp.rho_r, rp.u_r, *args)
    # outer problem at 0 = L: the right state is on its left
    out = ~centre
    xo = np.where(xm[out] >= 0.75 * length, xm[out] - length, xm[out])
    rho[out], u[out], p[out] = sample_exact_solution(xo / t, rp.rho_r, rp.u_r, rp.rho_l, rp.u_l, *args)
    return {"rho": rho, "u": u, "p": p}


def star_state(cfg):
    """(p*, u*, rho*) of the central problem."""
    rp = cfg.riemann_problem
    fl = cfg.fluid
    p_l, p_r = _tait_p(rp.rho_l, fl), _tait_p(rp.rho_r, fl)
    p_s, u_s = exact_solve(rp.rho_l, rp.u_l, float(p_l), rp.rho_r, rp.u_r, float(p_r),
                           fl.rho0, fl.c0, fl.gamma, fl.p0)
    rho_s = fl.rho0 * (1.0 + fl.gamma * (p_s - fl.p0) / (fl.rho0 * fl.c0**2)) ** (1.0 / fl.gamma)
    return float(p_s), float(u_s), float(rho_s)


def ranges(cfg):
    """(Delta rho, Delta u): the spread of the exact solution, the error scales."""
    rp = cfg.riemann_problem
    _, u_s, rho_s = star_state(cfg)
    rhos = (rp.rho_l, rp.rho_r, rho_s)
    us = (rp.u_l, rp.u_r, u_s)
    d_rho = max(rhos) - min(rhos)
    d_u = max(us) - min(us)
    # a trivial problem (equal states): fall back to absolute errors on the natural scales
    return (d_rho if d_rho > 0.0 else cfg.fluid.rho0), (d_u if d_u > 0.0 else cfg.fluid.c0)


def errors(x, w, rho, u, t, cfg):
    """(l1_error_rho, l1_error_u) on the half-domain |x - L/2| <= L/4 (module docstring)."""
    length = cfg.riemann_problem.length
    xm = np.mod(np.asarray(x, float), length)
    sel = np.abs(xm - 0.5 * length) <= 0.25 * length
    ex = exact(xm[sel], t, cfg)
    d_rho, d_u = ranges(cfg)
    ws = w[sel]
    e_rho = float((ws * np.abs(rho[sel] - ex["rho"])).sum() / (ws.sum() * d_rho))
    e_u = float((ws * np.abs(u[sel] - ex["u"])).sum() / (ws.sum() * d_u))
    return e_rho, e_u


# ---------------------------------------------------------------------------
# Reports
# ---------------------------------------------------------------------------
def summary(state, solver):
    pa = state.particles
    e_rho, e_u = errors(pa.real("x")[0], pa.real("w"), pa.real("rho"), pa.real("v")[0], state.t, solver.cfg)
    length, height = strip(solver.cfg)
    return {"l1_error_rho": e_rho, "l1_error_u": e_u,
            "volume_drift": float(pa.real("w").sum()) / (length * height) - 1.0}


def live_metric(state, solver):
    pa = state.particles
    return ("L1(rho)", errors(pa.real("x")[0], pa.real("w"), pa.real("rho"), pa.real("v")[0], state.t,
                              solver.cfg)[0])


def write_outputs(state, solver, out_dir):
    """``riemann_profile.csv`` (one row per particle, sorted by x, with the exact values) and its plot."""
    pa = state.particles
    cfg = solver.cfg
    x = np.mod(pa.real("x")[0], cfg.riemann_problem.length)
    ex = exact(x, state.t, cfg)
    order = np.argsort(x, kind="stable")
    cols = {"x": x, "y": pa.real("x")[1], "rho": pa.real("rho"), "u": pa.real("v")[0],
            "v": pa.real("v")[1], "p": pa.real("p"), "rho_exact": ex["rho"], "u_exact": ex["u"],
            "p_exact": ex["p"]}
    with open(Path(out_dir) / PROFILE_FILE, "w", newline="") as f:
        f.write(f"# riemann-tube at t = {state.t!r} s, {pa.n_real} particles\n")
        wr = csv.writer(f)
        wr.writerow(list(cols))
        for k in order:
            wr.writerow([f"{a[k]:.12g}" for a in cols.values()])
    plot(out_dir)


def plot(out_dir):
    """Redraw ``riemann_profile.png`` (rho and u against x, with the exact solution) from the CSV.

    The exact curves are drawn on a fine grid from the run's ``config.toml`` when present,
    else from the exact columns of the CSV.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    head, d = read_profile_csv(out_dir / PROFILE_FILE)
    try:
        t = float(head.split("t = ")[1].split()[0])
    except (IndexError, ValueError):
        t = None
    x_ex, rho_ex, u_ex = d["x"], d["rho_exact"], d["u_exact"]
    cfg_path = out_dir / "config.toml"
    if cfg_path.is_file() and t is not None:
        from .loading import Config

        cfg = Config.from_toml(cfg_path.read_text())
        x_ex = np.linspace(0.0, cfg.riemann_problem.length, 4001)
        ex = exact(x_ex, t, cfg)
        rho_ex, u_ex = ex["rho"], ex["u"]
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax[0].plot(d["x"], d["rho"], ".", ms=2, label="SPH-ALE")
    ax[0].plot(x_ex, rho_ex, "k-", lw=1, label="exact")
    ax[0].set_ylabel("rho [kg/m^3]")
    ax[0].legend()
    ax[1].plot(d["x"], d["u"], ".", ms=2, label="SPH-ALE")
    ax[1].plot(x_ex, u_ex, "k-", lw=1, label="exact")
    ax[1].set_ylabel("u [m/s]")
    ax[1].set_xlabel("x [m]")
    fig.suptitle(head.strip("# \n"))
    fig.tight_layout()
    fig.savefig(out_dir / PLOT_FILE, dpi=120)
    plt.close(fig)
