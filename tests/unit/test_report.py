"""What a run says about itself (sphale.report): the warnings that make a status
``completed_with_warnings``, and a refined run's figures by level."""
import numpy as np
import pytest

import sphale.api as sph
from sphale.report import MOMENTUM_TOL, REFINED_MASS_TOL, run_warnings


@pytest.mark.parametrize("refined", [False, True])
def test_a_momentum_drift_beyond_round_off_is_a_warning(refined):
    base = {"steps": 10, "n_particles_by_level": [10, 40]} if refined else {"steps": 10}
    assert run_warnings({**base, "momentum_drift": 0.5 * MOMENTUM_TOL}) == []
    (w,) = run_warnings({**base, "momentum_drift": -3.0 * MOMENTUM_TOL})
    assert w.startswith("momentum_drift = -0.0003") and (("refinement" in w) == refined)


def test_mass_tolerance_still_applies():
    (w,) = run_warnings({"steps": 1, "mass_drift": 2.0 * REFINED_MASS_TOL})
    assert w.startswith("mass_drift")


def test_a_refined_run_reports_mass_and_steps_by_level():
    """mass_by_level sums to the material mass the balance counts; steps_by_level is the step
    count of every level (global steps), or 2^l of it (per-level steps)."""
    zone = {"refinement.zones": [{"shape": "box", "min": [0.2, 0.2], "max": [0.8, 0.8]}]}
    for stepping, factor in (("global", [1, 1]), ("per_level", [1, 2])):
        res = sph.run(sph.load_case("taylor-green", {"taylor_green.n": 24, "time.max_steps": 3, **zone,
                                                     "refinement.time_stepping": stepping}))
        s = res.summary
        f = res.fields
        mat = (f["kind"] == 0) & (f["role"] == 0)
        by = [float(f["m"][mat & (f["level"] == lv)].sum()) for lv in (0, 1)]
        assert s["mass_by_level"] == pytest.approx(by, rel=1e-15) and by[1] > 0.0
        assert np.isclose(sum(s["mass_by_level"]), float(f["m"][mat].sum()), rtol=1e-14)
        assert s["steps_by_level"] == [3 * k for k in factor]


def test_a_nan_figure_is_a_warning_naming_its_key():
    """Any figure of a summary that is NaN (or inf), at any depth, is a warning naming its key
    (issue 44: a metric that means nothing is no plain success)."""
    from sphale.report import nan_warnings, run_warnings

    out = {"steps": 10, "cp0": float("nan"), "ok": 1.0, "window": [0.0, float("inf")],
           "by": {"wall": float("nan")}, "none": None, "warnings": [float("nan")]}
    warn = nan_warnings(out)
    assert len(warn) == 3
    assert warn[0].startswith("cp0 = nan:") and warn[1].startswith("window.1 = inf:") and warn[2].startswith("by.wall = nan")
    assert any(w.startswith("cp0 = nan") for w in run_warnings(out))
    assert not nan_warnings({"a": 1.0, "b": [1, 2.0], "c": None, "d": "nan"})
