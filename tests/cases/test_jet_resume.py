"""The jet stopped half-way and resumed gives, bit for bit, the run that never stopped.

The open case exercises what the periodic resume tests cannot: inlet rows spawned and
particles removed at the plate ends between the checkpoint and the end, the plate probes
sampling on both sides of it (case state), the solver's counters (mass in and out, the
inlet's row position, rebuilds, pseudo-iterations), and for dual time the BDF2 history
Psi^{n-1}, matched by particle id.
"""
import json

import numpy as np
import pytest

import sphale.api as sph
from sphale.io.hdf5 import read_checkpoint
from sphale.report import MACHINE_FIELDS as MACHINE  # summary entries of the machine, not the flow

B, U = 0.03, 10.0
#: B/10, 3 B/U (500 RK3 steps), averaging from B/U: the probes sample before the checkpoint
BASE = {"discretisation.dx": B / 10, "time.t_end": 3 * B / U, "jet.average_from": B / U,
        "output.vtk": False}
#: N-DTS as validated (BDF2, frozen motion correction) at K_CFL 1
DTS = {"time.integrator": "dts", "dual_time.physical": "bdf2", "time.cfl": 1.0,
       "scheme.corrections": ["motion"]}


def _summary(out):
    s = json.loads((out / "summary.json").read_text())
    return {k: v for k, v in s.items() if k not in MACHINE}


@pytest.mark.parametrize("over", [{}, DTS], ids=["rk3", "dts-bdf2"])
def test_jet_resume_is_bit_for_bit(tmp_path, over):
    full, part = tmp_path / "full", tmp_path / "part"
    cfg = sph.load_case("jet-plate", {**BASE, **over})
    sph.run(cfg, out_dir=full)
    a = read_checkpoint(full / "checkpoint.h5")
    half = a.step // 2
    sph.run(cfg.with_updates({"time.max_steps": half}), out_dir=part)
    mid = read_checkpoint(part / "checkpoint.h5")
    assert mid.step == half and mid.t < a.t
    sph.resume(part)
    b = read_checkpoint(part / "checkpoint.h5")

    # the second half is not trivial: rows spawned, particles removed, probes sampled on
    # both sides of the checkpoint
    c0, c1 = mid.counters, a.counters
    assert c1["mass_in"] > c0["mass_in"] and c1["n_removed"] > c0["n_removed"] > 0
    assert 0 < mid.case_state["n_samples"][0] < a.case_state["n_samples"][0]
    assert not np.array_equal(mid.particles["gid"], a.particles["gid"])
    if over:
        assert c1["dts_bdf2_steps"] > c0["dts_bdf2_steps"]

    assert (b.step, b.t) == (a.step, a.t)
    assert a.particles.keys() == b.particles.keys()
    for k in a.particles:
        assert a.particles[k].dtype == b.particles[k].dtype, k
        assert np.array_equal(a.particles[k], b.particles[k]), k
    assert a.counters == b.counters
    assert a.case_state.keys() == b.case_state.keys()
    for k in a.case_state:
        assert np.array_equal(a.case_state[k], b.case_state[k]), k
    sa, sb = _summary(full), _summary(part)
    assert sa["status"] == sb["status"] == "completed"
    assert json.dumps(sa, sort_keys=True) == json.dumps(sb, sort_keys=True)  # floats as repr: exact
    for k in ("e_cp", "cp0", "cp_fluct", "force_ratio", "mass_balance", "disorder"):
        assert k in sa, k
