"""Walls, inlet and outlet on whole runs: closed tanks, the hydrostatic tank, the jet."""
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


def test_oblique_jet_runs():
    s = _run("jet-plate", {"discretisation.dx": 0.003, "time.t_end": 0.03, "jet.average_from": 0.02,
                           "jet.angle": 30.0}).summary
    assert abs(s["mass_balance"]) < 1e-9
    assert s["wall_crossings"] == 0
    assert "e_cp" not in s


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
