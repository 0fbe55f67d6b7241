"""The periodic cases: taylor-green-3d, gresho, riemann-tube (and taylor-green for conservation).

Given a tiny resolution, when the case runs through the Python solver, then its metrics are
finite, mass and momentum are conserved to round-off, and the initial state is the exact one.
The convergence studies are ``@pytest.mark.slow`` (``pytest -m slow tests/cases -s`` prints the
observed orders).
"""
import math

import numpy as np
import pytest

import sphale.api as sph
import sphale.cases as reg
from sphale.cases import get_case_module
from sphale.solver import Solver

CASES = ("taylor-green-3d", "gresho", "riemann-tube")

#: tiny resolutions: (overrides, metric keys the summary must hold)
TINY = {
    "taylor-green-3d": ({"taylor_green.n": 6}, ("kinetic_energy_ratio", "volume_drift")),
    "gresho": ({"gresho.n": 12}, ("l1_error_u_theta", "kinetic_energy_ratio", "volume_drift")),
    "riemann-tube": ({"riemann_problem.n": 40}, ("l1_error_rho", "l1_error_u", "volume_drift")),
}

needs = pytest.mark.skipif(any(c not in reg.BUILTIN for c in CASES), reason="case files missing")


def make(name, overrides):
    cfg = sph.load_case(name, overrides)
    solver = Solver(cfg, get_case_module(cfg.case.template))
    return cfg, solver, solver.initial_state()


def advance(solver, state, n_steps):
    for _ in range(n_steps):
        status = solver.step(state, solver.stable_dt(state))
        assert status.ok, status.message


def velocity_scale(cfg):
    """The velocity the momentum drift is measured against."""
    if cfg.case.template == "riemann_tube":
        return get_case_module("riemann_tube").ranges(cfg)[1]
    if cfg.taylor_green is not None:
        return cfg.taylor_green.speed
    return 1.0  # gresho: u_max


# ---------------------------------------------------------------------------
# Registry, smoke
# ---------------------------------------------------------------------------
@needs
@pytest.mark.parametrize("name", CASES)
def test_case_is_registered_with_its_protocol(name):
    mod = get_case_module(reg.BUILTIN[name])
    assert mod.NAME == name and mod.DESCRIPTION
    for fn in ("resolve", "make_particles", "boundaries", "summary", "exact"):
        assert callable(getattr(mod, fn)), fn
    cfg = sph.load_case(name)
    assert len(cfg.fluid.gravity) == cfg.case.dim
    assert cfg.discretisation.dx > 0 and cfg.fluid.c0 > 0 and cfg.time.t_end > 0


@needs
@pytest.mark.parametrize("name", CASES)
def test_few_steps_give_finite_metrics(name):
    overrides, keys = TINY[name]
    res = sph.run(sph.load_case(name, {**overrides, "time.max_steps": 3}))
    assert res.summary["status"] == "max_steps" and res.summary["steps"] == 3
    for k in keys + ("mass_drift", "momentum_drift"):
        assert math.isfinite(res.summary[k]), (k, res.summary[k])
    assert abs(res.summary["mass_drift"]) < 1e-13


@needs
@pytest.mark.parametrize("name,dim", [("taylor-green-3d", 2), ("gresho", 3), ("riemann-tube", 3)])
def test_wrong_dimension_is_a_config_error(name, dim):
    with pytest.raises(sph.ConfigError, match="case.dim"):
        sph.load_case(name, {"case.dim": dim})


def test_taylor_green_3d_defaults_are_3d():
    cfg = sph.load_case("taylor-green-3d")
    assert cfg.case.dim == 3 and cfg.taylor_green.n == 16 and cfg.fluid.gravity == (0.0, 0.0, 0.0)
    assert cfg.time.t_end == pytest.approx(0.2) and cfg.fluid.c0 == pytest.approx(10.0)
    # the 2D vortex's validated scheme, not the acoustic solver (KE(0.2)/KE0 0.118 -> 0.906 at n = 16)
    two = sph.load_case("taylor-green")
    assert (cfg.scheme.riemann, cfg.scheme.corrections, cfg.scheme.alpha) == \
        (two.scheme.riemann, two.scheme.corrections, two.scheme.alpha) == ("low_dissipation", ("motion",), -1.0)


def test_riemann_tube_derives_c0_and_t_end():
    cfg = sph.load_case("riemann-tube")
    assert cfg.fluid.c0 == 100.0 and cfg.time.t_end == pytest.approx(0.2 * 1.0 / 100.0)
    cfg = sph.load_case("riemann-tube", {"riemann_problem.u_l": 30.0, "riemann_problem.length": 2.0})
    assert cfg.fluid.c0 == 300.0 and cfg.time.t_end == pytest.approx(0.2 * 2.0 / 300.0)


# ---------------------------------------------------------------------------
# Conservation in a periodic box
# ---------------------------------------------------------------------------
CONSERVATION = [
    ("taylor-green", {"taylor_green.n": 12}, 1000),
    ("gresho", {"gresho.n": 12}, 1000),
    ("riemann-tube", {"riemann_problem.n": 24, "time.t_end": 10.0}, 1000),
    # 3D: about 30 ms a step at n = 6 (216 particles, 270 neighbours each): 300 steps
    ("taylor-green-3d", {"taylor_green.n": 6}, 300),
]


@pytest.mark.parametrize("motion", ["lagrangian", "eulerian"])
@pytest.mark.parametrize("name,overrides,n_steps", CONSERVATION, ids=[c[0] for c in CONSERVATION])
def test_mass_and_momentum_conserved_to_round_off(name, overrides, n_steps, motion):
    if name not in reg.BUILTIN:
        pytest.skip(f"case {name} not written yet")
    cfg, solver, state = make(name, {**overrides, "scheme.motion": motion, "time.t_end": 1e3})
    pa = state.particles
    m0 = pa.real("m").sum()
    q0 = pa.real("mv").sum(axis=1)
    advance(solver, state, n_steps)
    assert state.step == n_steps
    m = pa.real("m").sum()
    q = pa.real("mv").sum(axis=1)
    assert abs(m - m0) / m0 <= 1e-12
    assert np.abs(q - q0).max() / (m0 * velocity_scale(cfg)) <= 1e-12
    assert np.isfinite(pa.real("v")).all()


# ---------------------------------------------------------------------------
# Initial states
# ---------------------------------------------------------------------------
def _check_initial(cfg, state, ex, velocity):
    pa = state.particles
    fl = cfg.fluid
    rho_from_p = fl.rho0 * (1.0 + fl.gamma * (pa.real("p") - fl.p0) / (fl.rho0 * fl.c0**2)) ** (1 / fl.gamma)
    np.testing.assert_allclose(pa.real("rho"), rho_from_p, rtol=1e-13)
    np.testing.assert_allclose(pa.real("v"), velocity, rtol=0, atol=1e-13 * max(1.0, np.abs(velocity).max()))
    p_scale = max(np.abs(ex["p"]).max(), 1.0)
    np.testing.assert_allclose(pa.real("p"), ex["p"], rtol=0, atol=1e-10 * p_scale)
    np.testing.assert_allclose(pa.real("m"), pa.real("w") * pa.real("rho"), rtol=1e-15)
    np.testing.assert_allclose(pa.real("w"), cfg.discretisation.dx**cfg.case.dim, rtol=1e-15)


def _shepard(solver, state):
    solver.gradients(state.particles)
    return solver.work.shepard[: state.particles.n_real]


@needs
def test_taylor_green_3d_initial_state():
    cfg, solver, state = make("taylor-green-3d", {"taylor_green.n": 8})
    mod = get_case_module("taylor_green_3d")
    x = state.particles.real("x")
    ex = mod.exact(x, 0.0, cfg)
    _check_initial(cfg, state, ex, ex["v"])
    # the formulas themselves: divergence-free field, pressure at a few points
    k = 2 * np.pi
    pts = np.array([[0.0, 0.25, 0.1], [0.0, 0.0, 0.3], [0.0, 0.0, 0.0]])
    v, p = mod.exact_initial(pts, cfg)
    np.testing.assert_allclose(v[:, 1], [np.sin(k * 0.25), -0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(p[0], 1000.0 / 16 * 2 * 3, rtol=1e-14)
    assert state.particles.n_real == 8**3
    s = _shepard(solver, state)
    assert s.max() - s.min() < 1e-12 * s.mean()  # periodic images complete every support


@needs
def test_gresho_initial_state_and_exact_balance():
    cfg, solver, state = make("gresho", {"gresho.n": 20})
    mod = get_case_module("gresho")
    x = state.particles.real("x")
    ex = mod.exact(x, 0.0, cfg)
    _check_initial(cfg, state, ex, ex["v"])
    ut, r = mod.u_theta(x, state.particles.real("v"))
    np.testing.assert_allclose(ut, mod.u_theta_exact(r), atol=1e-14)
    assert mod.l1_error_u_theta(state.particles) < 1e-14
    # far field at rest at p0; peak 1 m/s at r = 0.2
    far = r > 0.4
    assert np.abs(state.particles.real("v")[:, far]).max() == 0.0
    np.testing.assert_allclose(state.particles.real("p")[far], cfg.fluid.p0, atol=1e-9)
    assert mod.u_theta_exact(0.2) == pytest.approx(1.0)
    # dp/dr = rho(p) u_theta^2 / r holds for the Tait pressure (centred differences)
    fl = cfg.fluid
    rr = np.linspace(0.01, 0.45, 2001)
    p = mod.pressure_exact(rr, fl.rho0, fl.c0, fl.gamma, fl.p0)
    rho = fl.rho0 * (1 + fl.gamma * (p - fl.p0) / (fl.rho0 * fl.c0**2)) ** (1 / fl.gamma)
    dpdr = np.gradient(p, rr)
    rhs = rho * mod.u_theta_exact(rr) ** 2 / rr
    kinks = (np.abs(rr - 0.2) < 1e-3) | (np.abs(rr - 0.4) < 1e-3)
    np.testing.assert_allclose(dpdr[1:-1][~kinks[1:-1]], rhs[1:-1][~kinks[1:-1]], rtol=0, atol=2e-3 * rhs.max())
    # and tends to the incompressible profile for a stiff fluid
    p_inc = fl.rho0 * (mod.potential(rr) - mod.G_FAR)
    p_stiff = mod.pressure_exact(rr, fl.rho0, 1e4, fl.gamma, fl.p0)
    np.testing.assert_allclose(p_stiff, p_inc, rtol=0, atol=1e-5 * np.abs(p_inc).max())
    s = _shepard(solver, state)
    assert s.max() - s.min() < 1e-12 * s.mean()


@needs
def test_riemann_tube_initial_state_and_exact():
    cfg, solver, state = make("riemann-tube", {"riemann_problem.n": 40})
    mod = get_case_module("riemann_tube")
    rp = cfg.riemann_problem
    pa = state.particles
    x = pa.real("x")
    ex = mod.exact(x, 0.0, cfg)
    vel = np.stack([ex["u"], np.zeros(pa.n_real)])
    _check_initial(cfg, state, ex, vel)
    np.testing.assert_allclose(pa.real("rho"), np.where(x[0] < 0.5, rp.rho_l, rp.rho_r), rtol=1e-14)
    assert pa.n_real == 40 * mod.strip_layers(cfg)
    assert mod.errors(x[0], pa.real("w"), pa.real("rho"), pa.real("v")[0], 0.0, cfg) == (0.0, 0.0)
    s = _shepard(solver, state)
    assert s.max() - s.min() < 1e-12 * s.mean()  # the strip is thick enough for its images
    # exact(): undisturbed states away from the waves, the star state at both discontinuities
    t = cfg.time.t_end
    p_s, u_s, rho_s = mod.star_state(cfg)
    e = mod.exact(np.array([0.5, 0.0, 0.999, 0.27, 0.73, 0.23]), t, cfg)
    np.testing.assert_allclose(e["u"][:3], [u_s, -u_s, -u_s], rtol=1e-12)
    np.testing.assert_allclose(e["rho"][:3], rho_s, rtol=1e-12)
    np.testing.assert_allclose(e["rho"][3:], [rp.rho_l, rp.rho_r, rp.rho_l], rtol=1e-12)
    assert rp.rho_r < rho_s < rp.rho_l and u_s > 0


@needs
@pytest.mark.parametrize("name,overrides,files", [
    ("riemann-tube", {"riemann_problem.n": 40}, ("riemann_profile.csv", "riemann_profile.png")),
    ("gresho", {"gresho.n": 12, "time.max_steps": 2}, ("gresho_profile.csv", "gresho_profile.png")),
])
def test_write_outputs_and_plot_redraws(tmp_path, name, overrides, files):
    cfg = sph.load_case(name, {**overrides, "output.vtk": False})
    res = sph.run(cfg, out_dir=tmp_path)
    csv_file, png = (tmp_path / f for f in files)
    assert csv_file.is_file() and png.stat().st_size > 0
    rows = csv_file.read_text().splitlines()
    assert rows[0].startswith("#") and len(rows) == 2 + res.summary["n_particles"]
    png.unlink()
    get_case_module(cfg.case.template).plot(tmp_path)
    assert png.stat().st_size > 0


# ---------------------------------------------------------------------------
# Convergence (slow)
# ---------------------------------------------------------------------------
def observed_order(dx, err):
    """Slope of polyfit(log dx, log err)."""
    return float(np.polyfit(np.log(dx), np.log(err), 1)[0])


@needs
@pytest.mark.slow
def test_gresho_l1_error_decreases_with_resolution():
    ns = (20, 40, 80)
    errs = []
    for n in ns:
        res = sph.run(sph.load_case("gresho", {"gresho.n": n, "time.t_end": 0.1}))
        errs.append(res.summary["l1_error_u_theta"])
    order = observed_order([1.0 / n for n in ns], errs)
    print(f"\ngresho t = 0.1: n = {ns}, L1(u_theta) = {errs}, observed order {order:.2f}")
    assert errs[0] > errs[1] > errs[2]
    assert order > 0.5


@needs
@pytest.mark.slow
def test_riemann_tube_l1_errors_decrease_with_resolution():
    ns = (100, 200, 400)
    e_rho, e_u = [], []
    for n in ns:
        res = sph.run(sph.load_case("riemann-tube", {"riemann_problem.n": n}))
        e_rho.append(res.summary["l1_error_rho"])
        e_u.append(res.summary["l1_error_u"])
    dx = [1.0 / n for n in ns]
    print(f"\nriemann-tube: n = {ns}, L1(rho) = {e_rho} (order {observed_order(dx, e_rho):.2f}), "
          f"L1(u) = {e_u} (order {observed_order(dx, e_u):.2f})")
    assert e_rho[0] > e_rho[1] > e_rho[2]
    assert e_u[0] > e_u[1] > e_u[2]
