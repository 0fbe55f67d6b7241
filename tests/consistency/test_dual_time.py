"""Dual-time stepping: conservation, stopping criteria, BDF2, large physical steps, restart."""
import numpy as np
import pytest

import sphale.api as sph
from sphale.io.hdf5 import read_checkpoint

TG = {"taylor_green.n": 12, "time.integrator": "dts", "time.cfl": 1.0}


def _run(over, out=None):
    return sph.run(sph.load_case("taylor-green", {**TG, **over}), out_dir=out)


@pytest.mark.parametrize("physical", ["bdf1", "bdf2"])
def test_conserves_mass_and_momentum_to_round_off(physical):
    s = _run({"time.max_steps": 40, "time.t_end": 10.0, "dual_time.physical": physical}).summary
    assert abs(s["mass_drift"]) < 1e-12
    assert abs(s["momentum_drift"]) < 1e-12
    assert 1 <= s["pseudo_iterations_per_step"] <= 50


def test_fixed_iterations_mode():
    s = _run({"time.max_steps": 10, "time.t_end": 10.0, "dual_time.fixed_iterations": 7}).summary
    assert s["pseudo_iterations_per_step"] == 7
    assert abs(s["mass_drift"]) < 1e-12


def test_tolerance_controls_the_iterations():
    loose = _run({"time.max_steps": 10, "time.t_end": 10.0, "dual_time.tol": 1e-1}).summary
    tight = _run({"time.max_steps": 10, "time.t_end": 10.0, "dual_time.tol": 1e-4,
                  "dual_time.max_iter": 200}).summary
    assert loose["pseudo_iterations_per_step"] < tight["pseudo_iterations_per_step"]
    assert tight["dts_steps_not_converged"] == 0


def test_large_physical_step_stays_stable():
    """K_CFL = 5: five times the acoustic limit of an explicit step."""
    s = _run({"time.cfl": 5.0, "time.t_end": 0.2}).summary
    assert np.isfinite(s["kinetic_energy_ratio"]) and 0.5 < s["kinetic_energy_ratio"] <= 1.0 + 1e-9
    assert abs(s["mass_drift"]) < 1e-12


def test_resume_is_bit_for_bit_with_bdf2(tmp_path):
    over = {"time.t_end": 0.05, "dual_time.physical": "bdf2", "output.vtk": False}
    sph.run(sph.load_case("taylor-green", {**TG, **over}), out_dir=tmp_path / "full")
    sph.run(sph.load_case("taylor-green", {**TG, **over, "time.max_steps": 3}), out_dir=tmp_path / "part")
    sph.resume(tmp_path / "part", {"time.max_steps": None})
    a, b = read_checkpoint(tmp_path / "full" / "checkpoint.h5"), read_checkpoint(tmp_path / "part" / "checkpoint.h5")
    assert a.step == b.step and a.t == b.t
    for k in a.particles:
        assert np.array_equal(a.particles[k], b.particles[k]), k


def test_progress_reports_pseudo_iterations():
    seen = []
    sph.run(sph.load_case("taylor-green", {**TG, "time.max_steps": 3, "time.t_end": 10.0}),
            progress=lambda p: seen.append(p.n_inner))
    steps = [k for k in seen if k]  # the last call (end of run) carries no step
    assert len(steps) == 3 and all(k >= 1 for k in steps)
