"""Walls, inlet and outlet on whole runs: closed tanks, the hydrostatic tank, the jet."""
import math

import numpy as np
import pytest

import sphale.api as sph
from sphale.particles.arrays import FLUID


def _run(name, overrides):
    return sph.run(sph.load_case(name, overrides), out_dir=None)


def test_closed_tank_conserves_mass_and_keeps_particles_in():
    """A sloshing block in a box tank (no gravity): mass to round-off, nobody crosses a wall."""
    cfg = sph.load_case("hydrostatic", {"discretisation.dx": 0.1, "time.t_end": 0.3,
                                        "fluid.gravity": [0.0, 0.0], "fluid.c0": 10.0,
                                        "fluid_blocks": [{"shape": "box", "min": [0.0, 0.0], "max": [1.0, 1.0],
                                                          "velocity": [0.5, 0.2]}]})
    res = sph.run(cfg)
    s = res.summary
    assert abs(s["mass_drift"]) < 1e-13
    assert s["particles_outside_tank"] == 0 and s["wall_crossings"] == 0
    x = res.fields["x"]
    assert x.min() > 0.0 and x[0].max() < 1.0


def test_hydrostatic_quick():
    """Coarse and short: mass exact, pressure and spurious speed already small."""
    s = _run("hydrostatic", {"discretisation.dx": 0.1, "time.t_end": 1.0}).summary
    assert abs(s["mass_drift"]) < 1e-13
    assert abs(s["p_mid_depth_ratio"] - 1.0) < 0.03
    assert s["max_speed_over_sqrt_gh"] < 0.02
    assert s["particles_outside_tank"] == 0


@pytest.mark.slow
def test_hydrostatic_issue_figures():
    """docs/cases.md / issue 4: after 10 sqrt(H/g) at dx = H/30: p within 1 %, speed <= 0.01 sqrt(gH)."""
    s = _run("hydrostatic", {}).summary
    assert abs(s["p_mid_depth_ratio"] - 1.0) <= 0.01
    assert s["max_speed_over_sqrt_gh"] <= 0.01
    assert s["particles_outside_tank"] == 0
    assert abs(s["free_surface_drift_over_dx"]) < 0.1


def test_jet_quick_mass_balance_and_plate():
    """B/10 jet over 12 B/U: mass balance to round-off, no particle through the plate, a Cp peak."""
    res = _run("jet-plate", {"discretisation.dx": 0.003, "time.t_end": 0.036, "jet.average_from": 0.024})
    s = res.summary
    assert s["n_samples"] > 100
    assert abs(s["mass_balance"]) < 1e-9
    assert s["wall_crossings"] == 0
    assert 0.8 < s["force_ratio"] < 1.2
    assert 0.8 < s["cp0"] < 1.3
    assert res.fields["x"][1][res.fields["kind"] == FLUID].min() > 0.0


@pytest.fixture(scope="module")
def oblique_b10():
    """B/10 jet at 30 degrees, averaged over [10, 18] B/U (about 15 s)."""
    return _run("jet-plate", {"discretisation.dx": 0.003, "time.t_end": 0.054, "jet.angle": 30.0}).summary


def test_oblique_jet_plate_force_is_the_momentum_balance(oblique_b10):
    """The plate takes the jet's normal momentum flux, rho U^2 B cos 30: measured 1.0006 x (the
    probes' integral of Cp, force_ratio, gives 0.906 x: docs/validation.md, oblique jet)."""
    s = oblique_b10
    assert abs(s["mass_balance"]) < 1e-9
    assert s["wall_crossings"] == 0
    assert "e_cp" not in s
    assert abs(s["plate_force_n"] / math.cos(math.radians(30.0)) - 1.0) < 0.02


@pytest.mark.xfail(strict=True, reason="the wall pairs limit the MUSCL velocity per Cartesian component, which "
                   "on a rotated plate breaks the mirror symmetry of the pairs (i, ghost of j) and (j, ghost "
                   "of i): measured 0.034 rho U^2 B; 1e-17 with a rotation-invariant reconstruction "
                   "(docs/validation.md, oblique jet)")
def test_free_slip_oblique_plate_takes_no_tangential_force(oblique_b10):
    assert abs(oblique_b10["plate_force_t"]) < 1e-6


def test_plate_load_sampling_leaves_the_run_unchanged():
    """The plate load is computed on private copies (ghosts, gradients): sampling from t = 0
    (the soft start's column on the plate: wall pairs from the first step) gives the same
    particles, bit for bit, as not sampling at all."""
    over = {"discretisation.dx": 0.003, "jet.angle": 30.0, "time.t_end": 0.003}
    a = _run("jet-plate", {**over, "jet.average_from": 0.0})
    b = _run("jet-plate", {**over, "jet.average_from": 1.0})
    assert a.summary["n_samples"] > 100 and b.summary["n_samples"] == 0
    assert "plate_force_n" in a.summary and "plate_force_n" not in b.summary
    for k in ("x", "v", "p", "rho", "w", "m", "mv", "gid"):
        np.testing.assert_array_equal(a.fields[k], b.fields[k])


@pytest.mark.slow
def test_oblique_jet_plate_force_b20():
    """Issue 11: the normal force on the 30-degree plate within 1.5 % of rho U^2 B cos 30 at
    dx = B/20 over [10, 30] B/U (measured 1.0016 x; about 3 min on 1 thread)."""
    s = _run("jet-plate", {"discretisation.dx": 0.0015, "jet.angle": 30.0}).summary
    assert abs(s["mass_balance"]) < 1e-12
    assert s["wall_crossings"] == 0
    assert abs(s["plate_force_n"] / math.cos(math.radians(30.0)) - 1.0) <= 0.015


def test_jet_starts_from_the_free_streamline_field():
    """jet.start = theory (the default for a normal jet): Bernoulli pressure, steady from step 0."""
    import sphale.api as sph
    from sphale.cases import get_case_module, jet_theory

    cfg = sph.load_case("jet-plate", {"discretisation.dx": 0.003})
    assert cfg.jet.start == "theory" and cfg.jet.ramp_time == 0.0
    pa = get_case_module(cfg.case.template).make_particles(cfg)
    n = pa.n_real
    fl = pa.kind[:n] == FLUID
    x, y = pa.x[0, :n][fl], pa.x[1, :n][fl]
    assert jet_theory.inside(x, y, cfg.jet.width).all()
    vx, vy, cp = jet_theory.flow_field(x, y, cfg.jet.width, cfg.jet.speed)
    np.testing.assert_allclose(pa.p[:n][fl], 0.5 * cfg.fluid.rho0 * cfg.jet.speed**2 * cp, rtol=1e-12)
    np.testing.assert_allclose(pa.v[0, :n][fl], vx)
    assert np.abs(x).max() > 3.5 * cfg.jet.width  # wall jets filled out to the plate ends
    assert sph.load_case("jet-plate", {"jet.angle": 30.0}).jet.start == "soft"
    assert sph.load_case("jet-plate", {"jet.ramp_time": 0.0}).jet.start == "impulsive"
    with pytest.raises(sph.ConfigError, match="jet.start"):
        sph.load_case("jet-plate", {"jet.angle": 30.0, "jet.start": "theory"})


def test_jet_dual_time_bdf2_keeps_its_history_across_rebuilds():
    """Open case, K_CFL 2: the inlet adds rows and every rebuild reorders; BDF2 follows particle ids."""
    res = _run("jet-plate", {"discretisation.dx": 0.003, "time.t_end": 0.006, "jet.average_from": 0.003,
                             "time.integrator": "dts", "time.cfl": 2.0, "dual_time.physical": "bdf2",
                             "scheme.corrections": ["motion"]})
    s = res.summary
    assert s["rebuilds"] >= 5
    # every step but the first (no history) and the last (shortened to t_end: another dt)
    assert s["dts_bdf2_steps"] >= s["steps"] - 2
    assert s["dts_steps_not_converged"] == 0
    assert abs(s["mass_balance"]) < 1e-12
    assert s["wall_crossings"] == 0
