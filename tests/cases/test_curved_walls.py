"""Curved and moving walls on whole runs (issue 14): the curved tank, loads in forces.csv, resume."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

import sphale.api as sph
from sphale.io.hdf5 import read_checkpoint
from sphale.io.tables import read_table
from sphale.report import MACHINE_FIELDS as MACHINE  # summary entries of the machine, not the flow

G = 9.81
#: a moving bowl: translation and rotation, ramped (R/10, 0.3 s)
MOVING = {"velocity": [0.2, 0.0], "omega": 0.3, "ramp_time": 0.1}


def _walls(extra, named=True):
    base = {"shape": "arc", "center": [0.0, 0.5], "radius": 0.5, "start_angle": 180.0, "end_angle": 360.0,
            "side": "inside"}
    if named:
        base["name"] = "bottom"
    return [{**base, **extra}]


@pytest.fixture(scope="module")
def still_tank(tmp_path_factory):
    """The curved tank at its defaults: R/20 (629 particles), 10 sqrt(R/g) (about 20 s)."""
    out = tmp_path_factory.mktemp("curved_tank")
    res = sph.run(sph.load_case("curved-tank", {"output.vtk": False}), out_dir=out)
    return res, out


def test_still_water_over_a_curved_bottom_stays_still(still_tank):
    """Issue 14, curved tank: pressure at mid-depth within 1 % of rho g R/2, speeds <= 0.01 sqrt(gR),
    no leak (measured: 1.0045, 2.8e-4 sqrt(gR), no particle through the arc). The ghosts' volumes scaled
    by the curvilinear mirror's Jacobian (curved.scale_ghost_volumes) matter: without it the maximum
    speed was 6.4e-3 sqrt(gR), above the bound asserted here."""
    s = still_tank[0].summary
    assert abs(s["p_mid_depth_ratio"] - 1.0) <= 0.01
    assert s["max_speed_over_sqrt_gh"] <= 1e-3
    assert s["particles_outside_tank"] == 0 and s["wall_crossings"] == 0
    assert abs(s["mass_drift"]) < 1e-13


def test_the_still_tank_presses_on_its_bottom_with_its_weight(still_tank):
    """forces.csv: the force of the water on the arc is its weight (downwards), no side force, no torque
    about the origin (the tank is symmetric about x = 0)."""
    res, out = still_tank
    tab = read_table(out / "forces.csv")
    assert list(tab) == ["t", "bottom_fx", "bottom_fy", "bottom_torque"]
    assert tab["t"].size > 100 and np.all(np.diff(tab["t"]) > 0)
    weight = res.summary["n_particles"] and float(read_checkpoint(out / "checkpoint.h5").particles["m"].sum()) * G
    late = tab["t"] > 0.5 * tab["t"][-1]
    assert abs(tab["bottom_fy"][late].mean() / -weight - 1.0) < 0.005
    assert np.abs(tab["bottom_fx"][late]).max() < 1e-3 * weight
    assert np.abs(tab["bottom_torque"][late]).max() < 1e-3 * weight * 0.5


def test_wall_loads_are_the_momentum_the_fluid_receives():
    """A bowl moving sideways (ramped): the water's momentum change along x is the time integral of the
    force of the wall on it (minus the sampled load), sampled every step (measured: 1.00002; 0.965 before
    the moving mirrors followed the stage times)."""
    cfg = sph.load_case("curved-tank", {"discretisation.dx": 0.05, "time.t_end": 0.25, "output.vtk": False,
                                        "walls": _walls({"velocity": [0.3, 0.0], "ramp_time": 0.2})})
    assert cfg.output.probe_every is not None
    cfg = cfg.with_updates({"output.probe_every": None})
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        res = sph.run(cfg, out_dir=d)
        tab = read_table(Path(d) / "forces.csv")
        hist = read_table(Path(d) / "history.csv")
    m = res.fields["m"].sum()
    px = (res.fields["m"] * res.fields["v"][0]).sum()
    impulse = -np.trapezoid(tab["bottom_fx"], tab["t"])
    assert px > 0.5 * m * 0.3 * 0.2  # the water was dragged along
    assert abs(impulse / px - 1.0) < 1e-3
    assert hist["t"].size == tab["t"].size


def test_a_subset_of_the_groups_gets_its_own_loads():
    """A case samples a subset of the groups that forces.csv samples (jet-vane's vane, pelton-2d's
    runner): each set of groups keeps its own sub-lists, whatever the order of the calls (the sets
    once shared one cache: the second call read the first one's sub-lists)."""
    from sphale.cases import get_case_module
    from sphale.loads import wall_groups, wall_loads
    from sphale.solver import Solver

    halves = [{**_walls({})[0], "name": "left", "end_angle": 270.0},
              {**_walls({})[0], "name": "right", "start_angle": 270.0}]
    cfg = sph.load_case("curved-tank", {"discretisation.dx": 0.05, "output.vtk": False, "walls": halves})
    solver = Solver(cfg, get_case_module(cfg.case.template))
    state = solver.initial_state()
    for _ in range(3):
        assert solver.step(state, solver.stable_dt(state)).ok
    both = wall_groups(solver.bnd)
    assert [g[0] for g in both] == ["left", "right"]
    left, right = ([g] for g in both)
    a = wall_loads(state, solver, left)
    ab = wall_loads(state, solver, both)
    b = wall_loads(state, solver, right)
    assert a[0, 1] < 0 and b[0, 1] < 0  # each half carries water
    np.testing.assert_array_equal(ab, np.concatenate([a, b]))
    np.testing.assert_array_equal(wall_loads(state, solver, left), a)
    # the two halves' torques about the origin cancel (the tank is symmetric about x = 0)
    assert abs(ab[0, 2] + ab[1, 2]) < 1e-9 * abs(ab[0, 2])


def test_load_sampling_leaves_the_run_unchanged():
    """The loads are computed on private copies: a named wall (forces.csv) and an unnamed one give the
    same particles, bit for bit."""
    import tempfile
    from pathlib import Path

    base = {"discretisation.dx": 0.05, "time.t_end": 0.05, "output.vtk": False, "output.probe_every": None}
    runs = []
    for named in (True, False):
        with tempfile.TemporaryDirectory() as d:
            runs.append(sph.run(sph.load_case("curved-tank", {**base, "walls": _walls({}, named)}), out_dir=d))
            assert (Path(d) / "forces.csv").exists() == named
    a, b = runs
    for k in ("x", "v", "p", "rho", "w", "m", "mv", "gid"):
        np.testing.assert_array_equal(a.fields[k], b.fields[k])




def test_moving_wall_resume_is_bit_for_bit(tmp_path):
    """A translating and rotating bowl stopped half-way and resumed: the checkpoint, summary.json and
    forces.csv are those of the run that never stopped."""
    full, part = tmp_path / "full", tmp_path / "part"
    cfg = sph.load_case("curved-tank", {"discretisation.dx": 0.05, "time.t_end": 0.3, "output.vtk": False,
                                        "walls": _walls(MOVING)})
    sph.run(cfg, out_dir=full)
    a = read_checkpoint(full / "checkpoint.h5")
    half = a.step // 2
    sph.run(cfg.with_updates({"time.max_steps": half}), out_dir=part)
    mid = read_checkpoint(part / "checkpoint.h5")
    assert mid.step == half
    sph.resume(part)
    b = read_checkpoint(part / "checkpoint.h5")
    assert (b.step, b.t) == (a.step, a.t)
    assert a.counters["rebuilds"] > mid.counters["rebuilds"]  # the moving wall forced rebuilds after the stop
    for k in a.particles:
        assert np.array_equal(a.particles[k], b.particles[k]), k
    assert a.counters == b.counters
    assert (full / "forces.csv").read_bytes() == (part / "forces.csv").read_bytes()
    sa = {k: v for k, v in json.loads((full / "summary.json").read_text()).items() if k not in MACHINE}
    sb = {k: v for k, v in json.loads((part / "summary.json").read_text()).items() if k not in MACHINE}
    assert json.dumps(sa, sort_keys=True) == json.dumps(sb, sort_keys=True)
    assert sa["wall_crossings"] == 0


def test_curved_walls_in_the_snapshot_series(tmp_path):
    """A fixed arc is drawn in snapshots/walls.vtu (normals into the fluid: towards the centre);
    a moving one at each snapshot's time, the pvd's last part, following its pose."""
    import meshio

    from sphale.io.vtk import read_pvd

    fixed, moving = tmp_path / "fixed", tmp_path / "moving"
    base = {"discretisation.dx": 0.05, "time.max_steps": 40, "output.snapshot_every": 0.005}
    sph.run(sph.load_case("curved-tank", {**base, "walls": _walls({})}), out_dir=fixed)
    mesh = meshio.read(fixed / "snapshots/walls.vtu")
    pts, nrm = mesh.points[:, :2], mesh.cell_data["normal"][0][:, :2]
    assert [c.type for c in mesh.cells] == ["line"] and len(mesh.cells[0].data) == 64
    assert np.allclose(np.hypot(pts[:, 0], pts[:, 1] - 0.5), 0.5)  # on the arc
    mid = 0.5 * (pts[mesh.cells[0].data[:, 0]] + pts[mesh.cells[0].data[:, 1]])
    inward = np.array([0.0, 0.5]) - mid
    assert np.all((nrm * inward).sum(axis=1) > 0.99 * np.hypot(*inward.T))  # unit, into the fluid
    assert read_pvd(fixed / "snapshots.pvd", part=2) == []

    sph.run(sph.load_case("curved-tank", {**base, "walls": _walls(MOVING)}), out_dir=moving)
    assert not (moving / "snapshots/walls.vtu").exists()  # its only wall moves
    parts = read_pvd(moving / "snapshots.pvd", part=1)
    snaps = read_pvd(moving / "snapshots.pvd")
    assert len(parts) == len(snaps) >= 3 and [t for t, _ in parts] == [t for t, _ in snaps]
    from sphale.cases import get_case_module

    cfg = sph.load_case("curved-tank", {**base, "walls": _walls(MOVING)})
    (bowl,) = get_case_module(cfg.case.template).boundaries(cfg).curved  # its pose at any t
    assert bowl.moving
    for t, f in parts[1:]:
        drawn = meshio.read(moving / f).points[:, :2]
        world = np.concatenate([w for w, _ in bowl.drawing(t)], axis=1).T
        assert np.allclose(drawn, world, atol=1e-12), t
    first, last = (meshio.read(moving / parts[k][1]).points for k in (0, -1))
    assert last[:, 0].mean() > first[:, 0].mean()  # translated along +x


def test_a_one_row_velocity_table_is_the_constant_motion_bit_for_bit():
    """`velocity_table = [[0, vx, vy, omega]]` and the keys velocity / omega without a ramp give the
    same pose at every time, so the same run, bit for bit; a table that changes the motion changes it."""
    base = {"discretisation.dx": 0.05, "time.t_end": 0.1, "output.vtk": False}
    keys = sph.run(sph.load_case("curved-tank", {**base, "walls": _walls({"velocity": [0.2, 0.0], "omega": 0.3})}))
    table = sph.run(sph.load_case("curved-tank", {**base, "walls": _walls({"velocity_table": [[0.0, 0.2, 0.0, 0.3]]})}))
    ramp = sph.run(sph.load_case("curved-tank", {**base, "walls": _walls(
        {"velocity_table": [[0.0, 0.0, 0.0, 0.0], [0.05, 0.2, 0.0, 0.3]]})}))
    for k in ("x", "mv", "m"):
        assert np.array_equal(keys.fields[k], table.fields[k]), k
    assert not np.array_equal(keys.fields["mv"], ramp.fields["mv"])


def test_loads_in_3d_are_the_weight_and_its_moment(tmp_path):
    """forces.csv in 3D: NAME_fx, NAME_fy, NAME_fz and the torque vector NAME_tx, NAME_ty, NAME_tz.
    Still water in a box tank off the origin: the tank carries the water's weight W along -z, and
    its torque about the origin is r_c x (0, 0, -W) = (-y_c W, x_c W, 0), r_c the water's centroid."""
    still = str(Path(__file__).resolve().parents[1] / "data" / "still_water.toml")
    over = {"case.dim": 3, "fluid.c0": 20.0, "fluid.gravity": [0.0, 0.0, -G], "discretisation.dx": 0.05,
            "time.t_end": 0.4, "output.vtk": False,
            "fluid_blocks": [{"min": [0.0, 0.0, 0.0], "max": [0.4, 0.3, 0.2], "hydrostatic": True}],
            "walls": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.4, 0.3, 0.5], "name": "tank"}]}
    res = sph.run(sph.load_case(still, over), out_dir=tmp_path)
    tab = read_table(tmp_path / "forces.csv")
    assert list(tab) == ["t", "tank_fx", "tank_fy", "tank_fz", "tank_tx", "tank_ty", "tank_tz"]
    pa = read_checkpoint(tmp_path / "checkpoint.h5").particles
    m = pa["m"]
    weight = float(m.sum()) * G
    xc, yc = (float((m * pa["x"][k]).sum() / m.sum()) for k in (0, 1))
    late = tab["t"] > 0.5 * tab["t"][-1]
    mean = {c: float(tab[f"tank_{c}"][late].mean()) for c in ("fx", "fy", "fz", "tx", "ty", "tz")}
    # measured: fz, tx, ty within 9e-5 of the statics, fx, fy, tz ~1e-14 W (the tank's symmetry)
    assert abs(mean["fz"] / -weight - 1.0) < 2e-3, mean
    assert abs(mean["fx"]) < 1e-6 * weight and abs(mean["fy"]) < 1e-6 * weight, mean
    assert abs(mean["tx"] / (-yc * weight) - 1.0) < 2e-3 and abs(mean["ty"] / (xc * weight) - 1.0) < 2e-3, mean
    assert abs(mean["tz"]) < 1e-6 * weight, mean
    assert res.summary["wall_crossings"] == 0
