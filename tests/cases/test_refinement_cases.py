"""HAPR on whole runs: the single-resolution path unchanged, still water, resume, conservation."""
import numpy as np
from pathlib import Path
import pytest

import sphale.api as sph
from sphale.io.hdf5 import read_checkpoint
from sphale.particles.arrays import FLUID, HYBRID, SPH


#: a generic still-water case (tests/data): the overrides give its blocks and walls
STILL = str(Path(__file__).resolve().parents[1] / "data" / "still_water.toml")

JET = {"discretisation.dx": 0.003, "time.t_end": 0.004, "jet.average_from": 0.001, "output.vtk": False}
#: the stagnation region only: the wall jets leave the zone and are de-refined
JET_BOX = {**JET, "refinement.zones": [{"shape": "box", "min": [-0.06, -0.01], "max": [0.06, 0.045]}]}


def _fields(res):
    return {k: v for k, v in res.fields.items()}


@pytest.mark.parametrize("case, over", [
    ("taylor-green", {"taylor_green.n": 16, "time.t_end": 0.05}),
    ("jet-plate", {**JET, "time.t_end": 0.002}),
])
def test_refinement_without_zone_is_the_single_resolution_run_bit_for_bit(case, over):
    plain = sph.run(sph.load_case(case, over))
    ref = sph.run(sph.load_case(case, {**over, "refinement.levels": 1}))
    assert plain.summary["steps"] == ref.summary["steps"]
    for k, v in _fields(plain).items():
        assert np.array_equal(v, ref.fields[k]), k
    assert plain.state.counters == {k: v for k, v in ref.state.counters.items()
                                    if k not in ("refinements", "derefinements", "interpolations",
                                                 "interpolation_misses")}
    for k in ("e_cp", "cp0", "cp_fluct", "kinetic_energy_ratio", "mass_drift"):
        if k in plain.summary:
            assert plain.summary[k] == ref.summary[k], k


def test_still_water_stays_still_across_a_refined_box():
    """Still water (no gravity) in a closed tank with a box zone: every level, guard and hybrid at rest."""
    over = {"fluid.c0": 20.0, "discretisation.dx": 0.025, "time.t_end": 0.02,
            "fluid_blocks": [{"min": [0.0, 0.0], "max": [1.0, 1.0]}],
            "walls": [{"shape": "box", "min": [0.0, 0.0], "max": [1.0, 1.0]}],
            "refinement.zones": [{"shape": "box", "min": [0.25, 0.25], "max": [0.75, 0.75]}]}
    res = sph.run(sph.load_case(STILL, over))
    s = res.summary
    assert s["n_particles_by_level"][1] > 0 and s["n_guards"] > 0 and s["n_hybrids"] > 0
    assert np.abs(res.fields["v"]).max() < 1e-9
    assert abs(s["mass_drift"]) < 1e-12


def test_refined_jet_runs_with_roles_and_reports_them():
    res = sph.run(sph.load_case("jet-plate", {**JET_BOX, "time.t_end": 0.006}))
    s = res.summary
    assert s["status"] == "completed"
    assert s["refinements"] > 0 and s["derefinements"] > 0
    assert s["n_particles_by_level"][1] > s["n_particles_by_level"][0] > 0
    assert s["n_guards"] > 0 and s["n_hybrids"] > 0 and s["n_dormant"] > 0
    assert s["n_particles"] == sum(s["n_particles_by_level"])
    # a guard that drifted out of the other level's fluid (the free surface) keeps its fields: rare
    assert s["wall_crossings"] == 0 and s["interpolation_misses"] <= 1e-3 * s["interpolations"]
    f = res.fields
    fluid = f["kind"] == FLUID
    assert f["x"][1][fluid].min() > 0.0  # nobody through the plate
    assert set(np.unique(f["role"][fluid]).tolist()) <= {SPH, HYBRID}


#: a third of a B/U (223 global steps, 56 per-level ones) over a plate of 2.3 B each side (1 B/U
#: over the default plate took 33-35 s a run in a fresh clone): the levels fill and the guards
#: find donors from the first steps on
T_NESTED = 0.001


@pytest.mark.parametrize("stepping", ["global", "per_level"])
def test_two_nested_levels_run_on_the_jet(stepping):
    """B/10 -> B/20 -> B/40 (nested half-space zones): both refined levels populated, every guard
    and dormant mother finds donors (the dormant coarse mothers inside the level-2 zone take
    the level-2 fluid: from level 1 alone 13 % of the updates missed), nobody through the
    plate; per-level steps take a quarter of the global count. (Over so short a window the
    material mass moves by a coarse row at each rebuild as rows change role: no balance here.)"""
    over = {**JET, "time.t_end": T_NESTED, "jet.plate_half_length": 0.07, "refinement.levels": 2,
            "refinement.time_stepping": stepping,
            "refinement.zones": [{"shape": "half_space", "point": [0.0, 0.06], "normal": [0.0, -1.0], "level": 1},
                                 {"shape": "half_space", "point": [0.0, 0.03], "normal": [0.0, -1.0], "level": 2}]}
    res = sph.run(sph.load_case("jet-plate", over))
    s = res.summary
    by = s["n_particles_by_level"]
    assert len(by) == 3 and by[2] > by[1] > 0
    assert s["wall_crossings"] == 0 and s["interpolation_misses"] <= 1e-3 * s["interpolations"]
    assert res.fields["x"][1][res.fields["kind"] == FLUID].min() > 0.0
    if stepping == "per_level":
        dt0 = res.config.time.cfl * 2.0 * 0.003 / res.config.fluid.c0  # the coarse level's step
        assert s["steps"] == pytest.approx(T_NESTED / dt0, abs=1)


@pytest.mark.parametrize("integrator", ["rk3", "dts", "rk3-per-level"])
def test_refined_jet_resumed_is_identical(tmp_path, integrator):
    """Refinement and de-refinement between the checkpoint and the end: resumed bit for bit."""
    over = {**JET_BOX, "time.integrator": integrator.removesuffix("-per-level")}
    if integrator == "dts":
        # the correction-free configuration of the test's first version: with the motion correction
        # (the dual-time default now) HAPR-DTS halves many steps here and the test took 300 s
        over.update({"time.cfl": 1.0, "dual_time.physical": "bdf2", "scheme.corrections": []})
    if integrator == "rk3":
        # 167 steps: 476 refinements and 80 de-refinements by the checkpoint, 496 and 200 at the end
        over["time.t_end"] = 0.0015
    if integrator.endswith("per-level"):
        over.update({"refinement.time_stepping": "per_level", "time.t_end": 0.003})
    full = sph.run(sph.load_case("jet-plate", over), out_dir=tmp_path / "full")
    half = full.summary["steps"] // 2
    sph.run(sph.load_case("jet-plate", {**over, "time.max_steps": half}), out_dir=tmp_path / "part")
    mid = read_checkpoint(tmp_path / "part" / "checkpoint.h5").counters
    part = sph.resume(tmp_path / "part")
    end = full.state.counters
    assert end["refinements"] > mid["refinements"] and end["derefinements"] > mid["derefinements"]
    a, b = read_checkpoint(tmp_path / "full" / "checkpoint.h5"), read_checkpoint(tmp_path / "part" / "checkpoint.h5")
    assert a.step == b.step and a.t == b.t
    for k in a.particles:
        assert np.array_equal(a.particles[k], b.particles[k]), k
    assert a.counters == b.counters
    for k in a.case_state:
        assert np.array_equal(a.case_state[k], b.case_state[k]), k
    for k in ("cp0", "cp_fluct", "force_ratio", "mass_balance", "n_particles_by_level", "refinements"):
        assert full.summary[k] == part.summary[k], k


def test_per_level_still_water_stays_still_and_steps_each_level_at_its_own_dt():
    """Per-level time stepping: the coarse step is twice the global one (half the steps), the
    fine level sub-cycled; still water across the interface stays still to round-off."""
    over = {"fluid.c0": 20.0, "discretisation.dx": 0.025, "time.t_end": 0.02,
            "fluid_blocks": [{"min": [0.0, 0.0], "max": [1.0, 1.0]}],
            "walls": [{"shape": "box", "min": [0.0, 0.0], "max": [1.0, 1.0]}],
            "refinement.zones": [{"shape": "box", "min": [0.25, 0.25], "max": [0.75, 0.75]}]}
    glob = sph.run(sph.load_case(STILL, over)).summary
    res = sph.run(sph.load_case(STILL, {**over, "refinement.time_stepping": "per_level"}))
    s = res.summary
    assert s["steps"] == pytest.approx(glob["steps"] / 2, abs=1)
    assert np.abs(res.fields["v"]).max() < 1e-9
    assert abs(s["mass_drift"]) < 1e-12


def test_per_level_hydrostatic_tank_matches_the_global_step():
    """A hydrostatic tank with a refined box: per-level stepping (guards interpolated in time)
    keeps the pressure and the rest as the global step does, within 10 %% of its own error."""
    over = {"discretisation.dx": 1 / 20, "time.t_end": 0.2,
            "refinement.zones": [{"shape": "box", "min": [0.25, 0.2], "max": [0.75, 0.7]}]}
    glob = sph.run(sph.load_case("hydrostatic", over)).summary
    per = sph.run(sph.load_case("hydrostatic", {**over, "refinement.time_stepping": "per_level"})).summary
    assert per["steps"] < 0.6 * glob["steps"]
    assert abs(per["p_mid_depth_ratio"] - 1.0) <= 1.1 * abs(glob["p_mid_depth_ratio"] - 1.0) + 1e-4
    assert per["max_speed_over_sqrt_gh"] <= 1.25 * glob["max_speed_over_sqrt_gh"] + 1e-5
    assert abs(per["mass_drift"]) < 1e-5


def test_a_per_level_step_interpolates_each_level_once_per_new_state(monkeypatch):
    """Per-level steps: a level's guards and hybrids are interpolated once for each new state of it
    or of its donors: at every Runge-Kutta stage but the coarse level's first and the first of the
    finer level's first sub-step (the last step ended on those states: a second blend of a hybrid
    with the same interpolation pulls it further towards it), unless a build in between
    read the coarse level at its new state; then every level once at the end of the step."""
    import sphale.refinement.hapr as hapr_mod
    from sphale.simulation import Simulation

    cfg = sph.load_case("jet-plate", {**JET, "jet.refine_below": 0.051, "refinement.time_stepping": "per_level"})
    sim = Simulation(cfg)
    solver = sim.solver_cls(cfg, sim.case_module)
    state = solver.initial_state()
    assert solver.tableau.stages == 3 and list(solver.tableau.c) == [0.0, 1.0, 0.5]
    calls = []
    refresh = hapr_mod.Hapr.refresh

    def spy(self, pa, blend=True, dormant=True, level=None, donors=None):
        ctx = solver.levels.ctx
        theta = None
        if ctx is not None and ctx[1] is not None:
            _, _, _, _, start, frac, c_s = ctx[1]
            theta = start + frac * c_s
        calls.append((blend, level, theta))
        return refresh(self, pa, blend, dormant, level, donors)

    monkeypatch.setattr(hapr_mod.Hapr, "refresh", spy)
    later = [(1, 0.5), (1, 0.25), (1, 0.5), (1, 1.0), (1, 0.75), (None, None)]
    seen = {False: 0, True: 0}
    solver.begin_step = lambda st, f=type(solver).begin_step: (f(solver, st), calls.clear())
    due = type(solver).needs_rebuild
    for k in range(10):
        # the last steps with a build after the coarse level's step (rare on its own: the coarse
        # level's skin is twice the fine one's)
        solver.needs_rebuild = (lambda pa: solver.rows is not None or due(solver, pa)) if k >= 6 else \
            (lambda pa: due(solver, pa))
        solver.step(state, solver.stable_dt(state))
        built = any(not blend for blend, *_ in calls)  # a build between the coarse step and the fine
        got = [(level, None if theta is None else round(theta, 12)) for blend, level, theta in calls if blend]
        head = [(0, None), (0, None)] + ([(1, 0.0)] if built else [])
        assert got == head + later, got
        seen[built] += 1
    assert seen[False] > 0 and seen[True] > 0  # both paths taken


@pytest.mark.parametrize("guard_motion", [True, False])
def test_taylor_green_with_a_static_zone_conserves_closely(guard_motion):
    """Particles cross the interface both ways: the material mass drift is reported and small.
    The case has the motion correction, so its guards' motion is corrected too (the default).
    With the template's second-order interpolation the drift over these 67 steps is -4.4e-5
    (guards corrected) and -9.5e-5 (``refinement.guard_motion = false``); with MLS-1 the one-sided
    mass fluxes between the material particles and the corrected guards cost -9.5e-3 (uncorrected
    +6.8e-4; n = 50 to t = 1: -2.0 %, docs/validation.md)."""
    over = {"taylor_green.n": 20, "time.t_end": 0.1, "refinement.guard_motion": guard_motion,
            "refinement.zones": [{"shape": "box", "min": [0.25, 0.25], "max": [0.75, 0.75]}]}
    s = sph.run(sph.load_case("taylor-green", over)).summary
    assert s["status"] == "completed" and s["refinements"] > 0
    assert np.isfinite(s["kinetic_energy_ratio"]) and 0.5 < s["kinetic_energy_ratio"] <= 1.0 + 1e-9
    assert abs(s["mass_drift"]) < 1e-3 and abs(s["momentum_drift"]) < 2e-3


def test_second_order_interpolation_keeps_the_vortices_energy():
    """Taylor-Green across a static zone, n = 20 to t = 0.3, from the case's defaults (the zone
    only: its template sets MLS-2): the guards' and hybrids' fields no longer smooth the vortices
    where they cross the bands; kinetic energy and velocity error those of the uniform coarse run
    (measured 0.916 / 0.043 against uniform 0.929 / 0.038), where MLS-1 (the jets' default, set
    here by hand) loses energy (0.778 / 0.138)."""
    zone = {"refinement.zones": [{"shape": "box", "min": [0.25, 0.25], "max": [0.75, 0.75]}]}
    base = {"taylor_green.n": 20, "time.t_end": 0.3}
    s = sph.run(sph.load_case("taylor-green", {**base, **zone})).summary
    one = sph.run(sph.load_case("taylor-green", {**base, **zone, "refinement.interpolation": "mls"})).summary
    u = sph.run(sph.load_case("taylor-green", base)).summary
    assert s["refinements"] > 0 and s["derefinements"] > 0
    assert s["kinetic_energy_ratio"] >= u["kinetic_energy_ratio"] - 0.02
    assert s["velocity_l1_error"] <= 1.25 * u["velocity_l1_error"]
    assert abs(s["mass_drift"]) < 1.5e-2
    assert one["kinetic_energy_ratio"] < s["kinetic_energy_ratio"] - 0.1


@pytest.mark.slow
def test_the_taylor_green_defaults_meet_the_target():
    """Issue 12's Taylor-Green target, n = 50 to t = 1 with the box zone and nothing else set:
    KE(t = 1)/KE0 at least that of the uniform coarse run (measured with the template's MLS-2
    0.971 against 0.968; MLS-1 0.849)."""
    zone = {"refinement.zones": [{"shape": "box", "min": [0.25, 0.25], "max": [0.75, 0.75]}]}
    base = {"taylor_green.n": 50, "time.t_end": 1.0}
    s = sph.run(sph.load_case("taylor-green", {**base, **zone})).summary
    u = sph.run(sph.load_case("taylor-green", base)).summary
    assert s["kinetic_energy_ratio"] >= u["kinetic_energy_ratio"]
    assert s["velocity_l1_error"] <= 1.25 * u["velocity_l1_error"]


@pytest.mark.parametrize("interpolation", ["mls", "mls2"])
def test_three_dimensional_refinement_runs(interpolation):
    over = {"taylor_green.n": 12, "time.max_steps": 5, "discretisation.h_over_dx": 1.3,
            "refinement.hybrid_width": 0.5, "refinement.interpolation": interpolation,
            "refinement.zones": [{"shape": "box", "min": [0.15, 0.15, 0.15], "max": [0.85, 0.85, 0.85]}]}
    s = sph.run(sph.load_case("taylor-green-3d", over)).summary
    assert s["status"] == "max_steps" and s["n_particles_by_level"][1] > 0 and s["n_guards"] > 0
    assert abs(s["mass_drift"]) < 1e-2


def test_a_refined_run_that_loses_mass_says_so(monkeypatch):
    """A refined run whose material mass balance is off by more than 1 % must not end as a plain
    success: the warnings, and the status, in summary.json (the rule, then a real run with the
    tolerance lowered below what it measures)."""
    from sphale import report as report_mod, solver as solver_mod

    w = solver_mod.Solver.run_warnings({"mass_balance": 0.34, "interpolations": 10, "interpolation_misses": 0})
    assert len(w) == 1 and w[0].startswith("mass_balance = 0.34")
    assert solver_mod.Solver.run_warnings({"mass_balance": 1e-4, "interpolations": 10}) == []
    monkeypatch.setattr(report_mod, "REFINED_MASS_TOL", 1e-9)
    s = sph.run(sph.load_case("jet-plate", {**JET_BOX, "time.t_end": 0.0015})).summary
    assert abs(s["mass_balance"]) > 1e-9
    assert s["status"] == "completed_with_warnings"
    assert any(x.startswith("mass_balance") for x in s["warnings"])


def test_refined_dual_time_converges_and_takes_its_validated_scheme():
    """HAPR with dual time: the material particles' residual is what converges (the hybrids,
    blended with the other level after each pseudo-step, keep a residual at the fixed point:
    counted, they held all of it and no step converged, 350 evaluations per step over these 4
    steps); no motion correction by default with refinement (with it the box jet blew up)."""
    over = {**JET_BOX, "time.integrator": "dts", "time.max_steps": 4, "time.t_end": 1.0}
    cfg = sph.load_case("jet-plate", over)
    assert cfg.scheme.corrections == () and cfg.time.cfl == 1.0
    s = sph.run(cfg).summary
    assert s["n_hybrids"] > 0
    assert s["dts_steps_not_converged"] == 0 and s["dts_substeps"] == 0
    assert s["pseudo_iterations_per_step"] < 15  # measured 9.25 (max_iter is 50)


@pytest.mark.slow
def test_the_box_zone_jet_with_the_motion_correction_runs_when_its_guards_are_corrected():
    """B/10 -> B/20 in the stagnation box with the motion correction: with the guards moving by
    their interpolated velocity alone it blew up at 5.4 B/U (t = 0.0163 s, step 1814, in a
    de-refined wall jet); with the correction of the guards' Lagrangian motion (the default) it
    runs (to 20 B/U: e_cp 0.0050, cp_fluct 0.032 against 0.055 without any correction, docs/validation.md)."""
    over = {**JET_BOX, "time.t_end": 0.02, "jet.average_from": 0.012, "scheme.corrections": ["motion"]}
    s = sph.run(sph.load_case("jet-plate", over)).summary
    # (over this early window [4, 6.7] B/U the material mass balance is about 1e-2, past the 1 %
    # that makes the status completed_with_warnings: the wall jets are still leaving the box)
    assert s["status"] in ("completed", "completed_with_warnings") and s["steps"] > 2000
    assert s["refinements"] > 0 and s["derefinements"] > 0
    assert s["wall_crossings"] == 0 and s["guard_wall_crossings"] == 0  # guards obey the approach limiter
    assert abs(s["plate_force_n"] - 1.0) < 0.03 and abs(s["mass_balance"]) < 2e-2


@pytest.mark.slow
def test_the_low_interface_jet_keeps_its_material_mass():
    """The RB jet (B/10 -> B/20 below H_a = 0.7 B, 30 B/U averaged from 10 B/U), where the
    pressure rises most along the daughters' way into the zone: the material mass balance within
    the issue's 1e-3 (measured -4.7e-4; -1.5e-3 when guards kept their volume instead of their
    mass, docs/validation.md). About 5 minutes on one core."""
    over = {"discretisation.dx": 0.003, "jet.refine_below": 0.021, "output.vtk": False}
    s = sph.run(sph.load_case("jet-plate", over)).summary
    assert s["status"] == "completed" and s["wall_crossings"] == 0
    assert abs(s["mass_balance"]) < 1e-3
    assert abs(s["plate_force_n"] - 1.0) < 0.01
