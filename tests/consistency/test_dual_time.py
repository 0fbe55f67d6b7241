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
    # every step reached tol = 1e-2, in a few iterations: measured 7.05 (BDF1) and 6.2 (BDF2)
    # per step against max_iter = 50 (k_pseudo 0.4 instead of 1: 10.1), so a smoother that
    # converges much slower, or not at all, fails here
    assert s["dts_steps_not_converged"] == 0
    assert 2 <= s["pseudo_iterations_per_step"] <= 10
    if physical == "bdf2":  # BDF2 from the second step on (the first is BDF1), never reset
        assert s["dts_bdf2_steps"] == 39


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


def test_stall_stops_only_near_the_tolerance():
    """The stall test: after 10 iterations, below FINAL_TOL r0, 5 iterations gained < (1 - stall)."""
    from types import SimpleNamespace

    from sphale.time.dual import DualTime

    d = SimpleNamespace(max_iter=100, min_iter=2, tol=1e-2, atol=0.0, k_pseudo=1.0, fixed_iterations=None,
                        physical="bdf1", predictor=True, stall=0.9, motion="frozen", solver="pseudo_time", krylov=20, eta=0.1)
    dt = DualTime(SimpleNamespace(dual_time=d))
    flat_low = [0.05] * 12  # stuck at 5 % of r0 = 1
    assert dt.converged(12, 0.05, 1.0, flat_low)
    assert not dt.converged(12, 0.5, 1.0, [0.5] * 12)  # stuck far from it: keep iterating
    assert not dt.converged(8, 0.05, 1.0, flat_low[:8])  # too early to call
    falling = list(0.09 * 0.95 ** np.arange(12))  # 5 iterations gain 23 %, still above tol
    assert not dt.converged(12, falling[-1], 1.0, falling)  # still converging
    d.stall = 0.0
    assert not DualTime(SimpleNamespace(dual_time=d)).converged(12, 0.05, 1.0, flat_low)


@pytest.mark.parametrize("motion", ["frozen", "iterated"])
def test_motion_correction_inside_dual_time_conserves(motion):
    s = _run({"time.max_steps": 20, "time.t_end": 10.0, "scheme.corrections": ["motion"],
              "dual_time.motion": motion}).summary
    assert abs(s["mass_drift"]) < 1e-12 and abs(s["momentum_drift"]) < 1e-12
    if motion == "frozen":
        assert s["dts_steps_not_converged"] == 0


def test_work_growth_inside_a_dual_time_step_changes_nothing(monkeypatch):
    """The neighbour refresh inside a dual-time step may add ghosts and grow the particle
    capacity, hence the Work arrays: the step must go on with the grown arrays (in place),
    bit for bit as without the growth."""
    from sphale.solver import Solver

    over = {"time.max_steps": 6, "time.t_end": 10.0, "dual_time.physical": "bdf2", "neighbours.skin": 0.0}
    plain = _run(over)
    grown = []
    build = Solver._build

    def growing_build(self, pa):
        if self.work is not None and self.dual.__dict__.get("_inside") and len(grown) < 4:
            pa.ensure_capacity(pa.capacity + 64)  # a refresh inside a step: force a capacity growth
            grown.append(pa.capacity)
        build(self, pa)

    refresh = Solver.refresh_if_moved

    def refresh_inside(self, pa):
        self.dual._inside = True
        try:
            refresh(self, pa)
        finally:
            self.dual._inside = False

    monkeypatch.setattr(Solver, "refresh_if_moved", refresh_inside)

    monkeypatch.setattr(Solver, "_build", growing_build)
    res = _run(over)
    assert len(grown) == 4  # refreshes inside the steps grew the arrays
    for k, v in plain.fields.items():
        assert np.array_equal(v, res.fields[k]), k


def test_dual_time_alone_gives_the_validated_configuration():
    """`time.integrator = "dts"` and nothing else: BDF2, the motion correction, K_CFL 1
    (docs/validation.md); Runge-Kutta keeps K_CFL 0.3 and no correction; set values win."""
    dts = sph.load_case("jet-plate", {"time.integrator": "dts"})
    assert (dts.time.cfl, dts.scheme.corrections, dts.dual_time.physical) == (1.0, ("motion",), "bdf2")
    rk = sph.load_case("jet-plate", {})
    assert (rk.time.cfl, rk.scheme.corrections) == (0.3, ())
    own = sph.load_case("jet-plate", {"time.integrator": "dts", "time.cfl": 2.0, "scheme.corrections": []})
    assert (own.time.cfl, own.scheme.corrections) == (2.0, ())
    # refinement zones: no correction (HAPR-RK3 and HAPR-DTS as validated); a [refinement] section
    # without zones changes nothing
    ref = {"jet.refine_below": 0.051}
    assert sph.load_case("jet-plate", ref).scheme.corrections == ()
    assert sph.load_case("jet-plate", {**ref, "time.integrator": "dts"}).scheme.corrections == ()
    assert sph.load_case("jet-plate", {"refinement.levels": 1}).scheme.corrections == ()
    assert sph.load_case("jet-plate", {"refinement.levels": 1, "time.integrator": "dts"}).scheme.corrections == ("motion",)


def test_unconverged_steps_are_not_a_plain_success():
    """Every step stopped at max_iter far from tol: the status and the terminal say so."""
    from sphale.terminal import final_message as _final_message

    s = sph.run(sph.load_case("taylor-green", {**TG, "time.t_end": 0.02, "dual_time.tol": 1e-12,
                                               "dual_time.max_iter": 2, "dual_time.min_iter": 1})).summary
    assert s["dts_steps_not_converged"] == s["steps"] > 0
    assert s["status"] == "completed_with_warnings"
    assert any("dual-time steps ended without reaching dual_time.tol" in w for w in s["warnings"])
    assert "warning" in _final_message(s, None, "t_end", None) and "dual_time.tol" in _final_message(s, None, "t_end", None)
    # below the share: noted, not a warning
    from sphale.solver import DTS_UNCONVERGED_SHARE, Solver
    few = {"steps": 1000, "dts_steps_not_converged": int(DTS_UNCONVERGED_SHARE * 1000)}
    assert Solver.run_warnings(few) == []
    assert len(Solver.run_warnings({**few, "dts_steps_not_converged": few["dts_steps_not_converged"] + 1})) == 1


def test_a_step_that_cannot_converge_is_redone_in_halves():
    """K_CFL 8 with 10 iterations a step: the steps end far from converged and are redone as
    half (then quarter) steps, counted; each accepted sub-step ends with the conservative
    update, so mass is conserved to round-off. Without room to halve, the same run ends its
    steps with a pseudo-step and drifts (measured: 7.5e-4; KE ratio 0.55 against 0.36 halved
    and 0.42 at K_CFL 1)."""
    over = {"time.cfl": 8.0, "time.t_end": 1.0, "dual_time.max_iter": 10, "dual_time.stall": 0.0,
            "dual_time.solver": "pseudo_time"}
    s = _run(over).summary
    assert s["dts_substeps"] > 0
    assert abs(s["mass_drift"]) < 1e-12 and abs(s["momentum_drift"]) < 1e-12
    from sphale.time import dual as dual_mod

    old = dual_mod.DTS_MAX_HALVINGS
    try:
        dual_mod.DTS_MAX_HALVINGS = 0
        s0 = _run(over).summary
    finally:
        dual_mod.DTS_MAX_HALVINGS = old
    assert s0["dts_substeps"] == 0 and abs(s0["mass_drift"]) > 1e-5


def test_a_diverging_step_fails_the_run():
    """A step whose pseudo-iterations diverge (residual not finite), also when halved, is a
    failed step (StepStatus.ok false): the run stops as a blow-up naming the cause, instead
    of carrying NaN on. K_CFL 100 with k_pseudo 10: the first step (BDF1) converges, the
    second (BDF2) diverges."""
    with pytest.raises(sph.BlowUp, match="pseudo-iterations diverged") as e:
        _run({"time.cfl": 100.0, "dual_time.k_pseudo": 10.0, "time.max_steps": 3, "time.t_end": 10.0,
              "dual_time.solver": "pseudo_time"})
    assert e.value.step == 1


def _one_step(over):
    """The state after 3 dual-time steps of the Taylor-Green vortex (n = 12) and its summary."""
    res = sph.run(sph.load_case("taylor-green", {**TG, "time.max_steps": 3, "time.t_end": 10.0, **over}))
    order = np.argsort(res.fields["gid"])
    return {k: res.fields[k][..., order] for k in ("x", "m", "mv", "w")}, res.summary


@pytest.mark.parametrize("cfl", [2.0, 5.0])
def test_newton_krylov_solves_the_same_implicit_step(cfl):
    """Two solvers of one implicit BDF2 step, Newton-GMRES and the pseudo-time iterations,
    both driven to a tight tolerance, reach the same state (the step's solution is unique);
    a loose Newton solve is further from it, and both conserve to round-off."""
    tight = {"time.cfl": cfl, "dual_time.tol": 1e-7, "dual_time.max_iter": 5000, "dual_time.stall": 0.0}
    ref, s_ref = _one_step({**tight, "dual_time.solver": "pseudo_time"})
    nk, s_nk = _one_step({**tight, "dual_time.solver": "newton_krylov"})
    loose, _ = _one_step({"time.cfl": cfl, "dual_time.solver": "newton_krylov", "dual_time.tol": 1e-1})
    assert s_ref["dts_steps_not_converged"] == 0 and s_nk["dts_steps_not_converged"] == 0
    scale = np.abs(ref["mv"]).max()
    err_tight = np.abs(nk["mv"] - ref["mv"]).max() / scale
    err_loose = np.abs(loose["mv"] - ref["mv"]).max() / scale
    assert err_tight < 1e-5
    assert err_loose > 10 * err_tight
    assert np.abs(nk["x"] - ref["x"]).max() < 1e-5 / 12  # dx = 1/12
    assert abs(s_nk["mass_drift"]) < 1e-12 and abs(s_nk["momentum_drift"]) < 1e-12
    # Newton needs far fewer residual evaluations than the pseudo-time iterations at this tolerance


def test_auto_finishes_unconverged_pseudo_time_steps_with_newton():
    """dual_time.solver = "auto" (the default): a step the pseudo-time iterations do not converge
    (here: pseudo-steps cut to 5 %: 2 of 4 steps stall or run out of iterations) is finished by
    Newton-Krylov from where they stopped, and converges; "pseudo_time" alone leaves it unconverged."""
    slow = {"time.max_steps": 4, "time.t_end": 10.0, "dual_time.k_pseudo": 0.05}
    alone = _run({**slow, "dual_time.solver": "pseudo_time"}).summary
    auto = _run(slow).summary
    assert alone["dts_steps_not_converged"] >= 2 and alone["dts_solver"] == "pseudo_time"  # measured: 2 of 4
    assert auto["dts_solver"] == "pseudo_time+newton_krylov"
    assert auto["dts_newton_fallbacks"] == alone["dts_steps_not_converged"] and auto["dts_steps_not_converged"] == 0
    assert not any("dual_time.tol" in w for w in auto["warnings"])
    assert any("dual_time.tol" in w for w in alone["warnings"])
    assert abs(auto["mass_drift"]) < 1e-12 and abs(auto["momentum_drift"]) < 1e-12


def test_auto_takes_newton_above_cfl_2_and_its_budget_grows_with_cfl():
    from sphale.time.dual import DualTime

    k5 = _run({"time.cfl": 5.0, "time.max_steps": 3, "time.t_end": 10.0}).summary
    assert k5["dts_solver"] == "newton_krylov" and k5["dts_steps_not_converged"] == 0
    cfg = sph.load_case("taylor-green", {**TG, "time.cfl": 10.0})
    assert DualTime(cfg).newton and DualTime(cfg).max_iter_nk == 200
    assert not DualTime(sph.load_case("taylor-green", TG)).newton  # K_CFL 1: pseudo-time
    # the tolerance each was validated with (docs/validation.md): Newton alone 0.05, the
    # pseudo-time iterations (and a Newton solve finishing their step) 0.01; a set one is kept
    assert DualTime(cfg).tol == 0.05 and DualTime(sph.load_case("taylor-green", TG)).tol == 0.01
    assert DualTime(sph.load_case("taylor-green", {**TG, "time.cfl": 10.0, "dual_time.tol": 0.02})).tol == 0.02
    with pytest.raises(sph.ConfigError, match="dual_time.fixed_iterations"):
        sph.load_case("taylor-green", {**TG, "dual_time.solver": "newton_krylov", "dual_time.fixed_iterations": 5})


def test_newton_steps_left_unconverged_are_halved_and_still_conserve():
    """K_CFL 8, Newton-Krylov with 30 residual evaluations a step: the full steps end
    unconverged and, with Newton in the loop, every such step is redone in halves (measured: 20
    sub-steps in 4 steps); all sub-steps converge and end with the conservative update: mass and
    momentum to round-off. With 10 evaluations even the quarter steps do not converge: counted
    and reported, not a plain success."""
    s = _run({"time.cfl": 8.0, "time.t_end": 0.5, "dual_time.max_iter": 30}).summary
    assert s["dts_solver"] == "newton_krylov"
    assert s["dts_substeps"] > 0 and s["dts_steps_not_converged"] == 0 and s["status"] == "completed"
    assert abs(s["mass_drift"]) < 1e-12 and abs(s["momentum_drift"]) < 1e-12
    few = _run({"time.cfl": 8.0, "time.t_end": 0.5, "dual_time.max_iter": 10}).summary
    assert few["dts_steps_not_converged"] > 0 and few["status"] == "completed_with_warnings"


@pytest.mark.parametrize("cfl", [5.0, 10.0])
def test_large_steps_in_a_periodic_box_conserve_mass(cfl):
    """A dual-time step moves its particles without wrapping them into the periodic box (its
    builds keep Psi^n and the BDF2 history as they are): the next step's start must wrap them,
    and shift the history's positions with them. Without the wrap they drifted out of the
    images' band (Taylor-Green n = 20, K_CFL 5: mass drift -7.4 % at t = 1); without the shift
    of x^{n-1}, BDF2 put a wrapped particle a third of a box length away."""
    over = {"taylor_green.n": 20, "time.cfl": cfl, "time.t_end": 1.0}
    s = _run(over).summary
    assert s["status"] == "completed" and s["dts_steps_not_converged"] == 0
    assert abs(s["mass_drift"]) < 1e-12 and abs(s["momentum_drift"]) < 1e-9
    assert s["rebuilds"] > 2  # the wraps happened (step-start builds)


def test_a_particle_born_since_the_last_step_advances_a_whole_bdf2_step(monkeypatch):
    """A fluid particle with no Psi^{n-1} (an inlet row become fluid, a HAPR guard become hybrid)
    must still advance one whole step. With Psi^{n-1} = Psi^n, BDF2's update (4 Psi^n -
    Psi^n)/3 + (2/3) dt R moved it two thirds of a step: where daughters become hybrids at every
    rebuild, that lost 8 % of the head (HAPR-DTS with the motion correction, B/10 -> B/20,
    docs/validation.md). Here a third of the Taylor-Green vortex loses its history at step 6:
    its displacement must match the one it makes with its history."""
    from sphale.time import dual

    over = {"time.max_steps": 6, "time.t_end": 10.0, "dual_time.physical": "bdf2"}
    before = _run({**over, "time.max_steps": 5}).fields
    plain = _run(over).fields
    calls = []
    index = dual.history_index

    def forgetting(prev_gid, gid):
        src, found = index(prev_gid, gid)
        calls.append(1)
        if len(calls) == 5:  # the history of step 6: every third particle has none
            found = found & (gid % 3 != 0)
        return src, found

    monkeypatch.setattr(dual, "history_index", forgetting)
    res = _run(over)
    assert len(calls) == 5

    def by_gid(f):
        return f["x"][:, np.argsort(f["gid"])]

    x0 = by_gid(before)
    d_plain, d_born = by_gid(plain) - x0, by_gid(res.fields) - x0
    sel = np.sort(res.fields["gid"]) % 3 == 0
    step = np.linalg.norm(d_plain[:, sel], axis=0)
    err = np.linalg.norm(d_born[:, sel] - d_plain[:, sel], axis=0)
    # measured: median 0.012 of the step, at most 0.028; with x^{n-1} = x^n, 0.34 and 0.35
    assert step.min() > 0.0
    assert np.median(err / step) < 0.05 and (err / step).max() < 0.1
