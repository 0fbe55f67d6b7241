"""The laminar viscous term (fluxes/viscous.py), the no-slip ghosts and the keys that select them.

Given particles on a lattice or scattered, when the viscous pass runs over a half list, then it
gives the exact Laplacian of a quadratic field (interior particles), conserves momentum to
round-off, a no-slip wall's ghosts carry -v, and the keys refuse what is not supported.
"""
import numpy as np
import pytest

import sphale.api as sph
from sphale.boundaries import Boundaries, MirrorWall
from sphale.boundaries.ghosts import make_ghosts
from sphale.boundaries.walls import box_walls
from sphale.cases import get_case_module
from sphale.fluxes.viscous import add_viscous_rates, interact_viscous_pairs, viscous_columns
from sphale.kernels import KAPPA, KERNEL_NAMES
from sphale.neighbours import build_neighbours, plan_blocks
from sphale.particles.arrays import FLUID, GHOST_WALL, ParticleArrays
from sphale.solver import Solver

RHO0 = 1000.0


def viscous_rate(x, v, w, rho, h, nu, kernel="wendland_c2"):
    """d(w rho v)/dt of the viscous pass alone, all particles fluid, no ghosts."""
    dim, n = x.shape
    hh = np.full(n, h) if np.isscalar(h) else h
    skin = 0.1 * KAPPA * float(hh.max())
    nl = build_neighbours(x, hh, n, n, KAPPA, skin, half=True)
    bl = plan_blocks(nl)
    buf = np.zeros((bl.n_rows, viscous_columns(dim)))
    kind = np.full(n, FLUID, dtype=np.int8)
    interact_viscous_pairs(n, int(KERNEL_NAMES[kernel]), KAPPA, x, hh, w, rho, v, kind, np.zeros(n, np.int64),
                            np.zeros((dim, dim, 0)), False, nl.ptr, nl.idx, bl.start, bl.off, buf)
    dmv = np.zeros((dim, n))
    add_viscous_rates(n, kind, w, nu, bl.start, bl.off, bl.first, buf, dmv)
    return dmv


def lattice(dim, m, dx):
    axes = [dx * (np.arange(m) + 0.5)] * dim
    return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")])


@pytest.mark.parametrize("dim,kernel", [(2, "wendland_c2"), (2, "cubic_spline"), (3, "wendland_c2")])
def test_laplacian_of_a_quadratic_field_is_exact_on_a_lattice(dim, kernel):
    """nu lap(v) from the pass, for v quadratic (lap v constant), against the exact one: 0.2 %."""
    m = 24 if dim == 2 else 12
    dx = 1.0 / m
    h = 2.0 * dx
    x = lattice(dim, m, dx)
    n = x.shape[1]
    c = np.array([[0.7, -0.4, 0.3], [0.2, 0.5, -0.9], [-0.3, 0.8, 0.6]])[:dim, :dim]
    v = np.stack([(c[a][:, None] * x**2).sum(axis=0) + x[0] * x[dim - 1] for a in range(dim)])
    lap = 2.0 * c.sum(axis=1)  # x0 x_{d-1} has no Laplacian (d > 1)
    w = np.full(n, dx**dim)
    rho = np.full(n, RHO0)
    nu = 1e-3
    dmv = viscous_rate(x, v, w, rho, h, nu, kernel)
    est = dmv / (w * rho * nu)
    inner = np.all((x > 2 * h) & (x < 1 - 2 * h), axis=0)  # full supports only
    assert inner.sum() > 10
    err = np.abs(est[:, inner] - lap[:, None]).max() / np.abs(lap).max()
    assert err < 2e-3, err
    # a linear field has no viscous force at all (to round-off)
    v_lin = np.stack([0.3 + x[0] - 2.0 * x[dim - 1] for _ in range(dim)])
    dmv_lin = viscous_rate(x, v_lin, w, rho, h, nu, kernel)
    assert np.abs(dmv_lin[:, inner]).max() < 1e-9 * np.abs(dmv[:, inner]).max()


@pytest.mark.parametrize("dim", [2, 3])
def test_viscous_pass_conserves_momentum_and_dissipates(dim):
    """Scattered particles, random velocities, densities, volumes and smoothing lengths: the total
    momentum rate is zero to round-off, and the kinetic energy rate is negative."""
    rng = np.random.default_rng(7 + dim)
    n = 600 if dim == 2 else 900
    x = rng.random((dim, n))
    v = rng.normal(size=(dim, n))
    w = (1.0 / n) * (1.0 + 0.2 * rng.random(n))
    rho = RHO0 * (1.0 + 0.01 * rng.random(n))
    h = 1.3 * n ** (-1.0 / dim) * (1.0 + 0.1 * rng.random(n))
    dmv = viscous_rate(x, v, w, rho, h, 1e-2)
    scale = np.abs(dmv).sum(axis=1)
    assert np.all(np.abs(dmv.sum(axis=1)) < 1e-14 * scale)
    assert float((v * dmv).sum()) < 0.0  # d/dt sum m v^2 / 2 = sum v . d(mv)/dt at fixed m


def test_no_slip_ghosts_carry_minus_v_and_corners_plus_v():
    pa = ParticleArrays.empty(2, 8)
    pa.add(np.array([[0.05, 0.5, 0.05], [0.5, 0.05, 0.05]]), np.array([[1.0, 2.0, 3.0], [0.5, -1.0, 0.25]]),
           0.01, RHO0, 0.0, 0.05)
    gv = make_ghosts(pa, Boundaries(walls=box_walls([0.0, 0.0], [1.0, 1.0], no_slip=True)), 0.2)
    g = slice(pa.n_real, pa.n_total)
    assert np.all(pa.kind[g] == GHOST_WALL)
    assert gv is not None and gv.shape == (2, 2, pa.n_ghost)
    for k in range(pa.n_ghost):
        a = pa.ga[:, :, pa.n_real + k]
        n_refl = int(round((2 - np.trace(a)) / 2))  # reflections composed: 1 for a face, 2 for a corner
        assert np.allclose(gv[:, :, k], (-1.0) ** n_refl * np.eye(2))
    assert pa.n_ghost == 1 + 1 + 3  # one face each, the corner particle two faces and the corner
    # free-slip walls: no viscous matrices (the ghosts' own mirrored velocity is used)
    assert make_ghosts(pa, Boundaries(walls=[MirrorWall(np.zeros(2), np.array([0.0, 1.0]))]), 0.2) is None


POIS = "examples/poiseuille.toml"


def test_keys_refuse_what_the_viscous_term_does_not_support():
    with pytest.raises(sph.ConfigError, match="walls.0.slip") as e:
        sph.load_case(POIS, {"fluid.viscosity": 0.0})
    assert e.value.key == "walls.0.slip"
    with pytest.raises(sph.ConfigError, match="fluid.viscosity") as e:
        sph.load_case(POIS, {"time.integrator": "dts"})
    assert e.value.key == "fluid.viscosity"
    with pytest.raises(sph.ConfigError, match="fluid.viscosity"):
        sph.load_case(POIS, {"fluid.viscosity": -1.0})
    with pytest.raises(sph.ConfigError, match="slip"):
        sph.load_case(POIS, {"walls.0.slip": "partial"})


def test_stable_dt_takes_the_viscous_limit():
    cfg = sph.load_case(POIS)
    solver = Solver(cfg, get_case_module(cfg.case.template))
    state = solver.initial_state()
    h = 2.0 * cfg.discretisation.dx
    assert solver.stable_dt(state) == pytest.approx(0.125 * h * h / cfg.fluid.viscosity, rel=1e-12)
    inviscid = Solver(cfg.with_updates({"fluid.viscosity": 0.0, "walls.0.slip": "free", "walls.1.slip": "free"}),
                      get_case_module(cfg.case.template))
    assert inviscid.stable_dt(inviscid.initial_state()) == pytest.approx(0.3 * h / cfg.fluid.c0, rel=1e-12)
