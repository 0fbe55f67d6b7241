"""Probes and gauges on real flows (sphale.measure): the hydrostatic tank, the dam break, a
probe in the air, and a resumed run whose CSV files match the run that never stopped."""
import math

import numpy as np
import pytest

import sphale.api as sph
from sphale.io.hdf5 import read_checkpoint

G, RHO = 9.81, 1000.0
H, W, DX = 0.5, 0.5, 0.025  # 20 particles over the depth, 400 in all
DEPTH = 0.25  # the probe's depth below the surface
TANK = {"hydrostatic.depth": H, "hydrostatic.width": W, "discretisation.dx": DX, "output.vtk": False,
        "probes": [{"name": "mid", "point": [0.5 * W, H - DEPTH]},
                   {"name": "air", "point": [0.5 * W, 1.35 * H]}],  # inside the tank, above the water
        "gauges": [{"name": "centre", "start": [0.5 * W, 0.0], "end": [0.5 * W, 1.4 * H]}]}


@pytest.fixture(scope="module")
def tank(tmp_path_factory):
    """Still water, 1 s (about 4.4 sqrt(H/g)), sampled every 5 ms."""
    out = tmp_path_factory.mktemp("tank")
    cfg = sph.load_case("hydrostatic", {**TANK, "time.t_end": 1.0, "output.probe_every": 0.005})
    res = sph.run(cfg, out_dir=out)
    return res, sph.load_run(out)


def test_hydrostatic_probe_and_gauge(tank):
    res, run = tank
    pr, ga = run.probes, run.gauges
    # one row at t = 0, then one per 5 ms, the last at t_end
    assert pr["t"][0] == 0.0 and pr["t"][-1] == 1.0 and np.all(np.diff(pr["t"]) > 0)
    assert 200 <= pr["t"].size <= 202 and np.array_equal(pr["t"], ga["t"])
    settled = pr["t"] >= 0.3
    p_ref = RHO * G * DEPTH
    err = np.abs(pr["mid_p"][settled] / p_ref - 1.0)
    assert err.max() < 0.02, err.max()
    speed = np.hypot(pr["mid_vx"], pr["mid_vy"])
    assert speed.max() < 0.01 * math.sqrt(G * H)
    # the level of still water: the block top H (the compression of the column is dx/50 here)
    lev = ga["centre_level"][ga["t"] >= 0.3]
    assert np.abs(lev - H).max() < 0.5 * DX, np.abs(lev - H).max()
    print(f"probe error max {err.max():.4f}, mean {err.mean():.4f}; gauge error max "
          f"{np.abs(lev - H).max() / DX:.3f} dx")


def test_probe_in_the_air_is_nan_and_warned(tank):
    res, run = tank
    assert np.isnan(run.probes["air_p"]).all() and np.isnan(run.probes["air_vy"]).all()
    n = run.probes["t"].size
    warn = [w for w in res.summary["warnings"] if "'air'" in w]
    assert warn == [f"probe 'air' was never wet: no fluid in reach in any of its {n} samples (its columns of "
                    "probes.csv are all NaN): move it into the flow"]
    assert not any("'mid'" in w for w in res.summary["warnings"])
    assert res.summary["status"] == run.summary["status"] == "completed_with_warnings"


def test_history_of_still_water(tank):
    res, run = tank
    h = run.history
    assert np.array_equal(h["t"], run.probes["t"])  # the same cadence
    assert np.all(h["n_particles"] == res.summary["n_particles"])
    assert np.abs(h["mass"] / h["mass"][0] - 1.0).max() < 1e-12  # a closed tank
    assert h["kinetic_energy"][0] == 0.0 and h["max_speed"].max() < 0.01 * math.sqrt(G * H)
    assert h["max_speed"][-1] / math.sqrt(G * H) == pytest.approx(res.summary["max_speed_over_sqrt_gh"], rel=1e-12)


def test_dam_break_wall_probe_peaks_after_the_front_arrives(tmp_path):
    """A probe on the far wall is dry until the surge front gets there; its pressure peak comes
    after the front (the case's own record, front.csv) reaches the wall: the impact."""
    width, dx = 4.0, 0.1  # the tank of the built-in case, a coarse spacing (200 particles)
    cfg = sph.load_case("dam-break", {"discretisation.dx": dx, "time.t_end": 1.1, "output.vtk": False,
                                      "probes": [{"name": "far_wall", "point": [width, 2 * dx]}]})
    res = sph.run(cfg, out_dir=tmp_path)
    pr = sph.load_run(tmp_path).probes
    cs = read_checkpoint(tmp_path / "checkpoint.h5").case_state  # front.csv, unrounded
    t_front, x_front = cs["front_t"], cs["front_x"]
    # arrival: the front (the outermost bed particle) within one spacing of the wall, its first
    # row's place; the time interpolated between the case's records (every t_end / 200)
    reached = np.flatnonzero(x_front >= width - dx)
    assert reached.size and reached[0] > 0, x_front.max()
    i = int(reached[0])
    t_arrival = float(np.interp(width - dx, x_front[i - 1: i + 1], t_front[i - 1: i + 1]))
    p = pr["far_wall_p"]
    wet = np.isfinite(p)
    assert not wet[0] and wet[-1]  # dry at the start, wet at the end
    assert pr["t"][np.flatnonzero(wet)[0]] < t_arrival  # in reach (2 h) before the contact
    t_peak = float(pr["t"][np.nanargmax(p)])
    assert t_arrival <= t_peak < t_arrival + 0.1, (t_arrival, t_peak)
    assert np.nanmax(p) > RHO * G * 2 * dx  # more than the film's hydrostatic pressure
    assert any("probe 'far_wall' had no fluid in reach" in w for w in res.summary["warnings"])
    print(f"front at the wall t = {t_arrival:.4f} s, pressure peak t = {t_peak:.4f} s, "
          f"{np.nanmax(p):.0f} Pa")


def test_resume_with_probes_gives_the_same_files(tmp_path):
    full, part = tmp_path / "full", tmp_path / "part"
    cfg = sph.load_case("hydrostatic", {**TANK, "time.t_end": 0.2, "output.probe_every": 0.004,
                                        "output.checkpoint_every_steps": 40})
    sph.run(cfg, out_dir=full)
    n = read_checkpoint(full / "checkpoint.h5").step
    sph.run(cfg.with_updates({"time.max_steps": n // 2 + 7}), out_dir=part)
    # the rows written after the last checkpoint (here: the stop) must not come twice, and a
    # row a killed run wrote after its checkpoint is cut back: append a stray one
    with open(part / "probes.csv", "a") as f:
        f.write("9.0,1.0,1.0,1.0,1.0,1.0,1.0\n")
    sph.resume(part)
    for name in ("probes.csv", "gauges.csv", "history.csv"):
        assert (full / name).read_bytes() == (part / name).read_bytes(), name
    a, b = read_checkpoint(full / "checkpoint.h5"), read_checkpoint(part / "checkpoint.h5")
    assert np.array_equal(a.particles["x"], b.particles["x"])


def test_refined_tank_probes_read_the_material_particles_of_both_levels(tmp_path):
    """HAPR: a refined box across the free surface. The probes and the gauge read the material
    particles of both levels only (guards and dormant mothers counted too would put the level
    0.012 m = dx/2 too high, where both levels overlap)."""
    zone = {"shape": "box", "min": [0.1, 0.25], "max": [0.4, 0.7]}
    cfg = sph.load_case("hydrostatic", {**TANK, "time.t_end": 0.1, "output.probe_every": 0.01,
                                        "refinement.zones": [zone],
                                        "probes": [{"name": "fine", "point": [0.25, 0.35]},
                                                   {"name": "coarse", "point": [0.05, 0.1]}]})
    res = sph.run(cfg, out_dir=tmp_path)
    assert res.summary["status"] == "completed" and min(res.summary["n_particles_by_level"]) > 0
    run = sph.load_run(tmp_path)
    assert np.abs(run.probes["fine_p"] / (RHO * G * (H - 0.35)) - 1.0).max() < 0.02
    assert np.abs(run.probes["coarse_p"] / (RHO * G * (H - 0.1)) - 1.0).max() < 0.02
    assert np.abs(run.gauges["centre_level"] - H).max() < 0.25 * DX  # half the fine spacing


def test_a_probe_on_a_periodic_face_sums_over_the_images(tmp_path):
    """Taylor-Green (a template's own periodic box): at t = 0, u = sin(2 pi x) cos(2 pi y) is odd
    about x = 0 and x = 1/2, v even. A probe on the face x = 0 must see the fluid on both sides
    (its periodic images): u = 0 there as at x = 1/2, v that of x = 1/2 with the opposite sign.
    Without the images the one-sided sum would give u of the order of its amplitude."""
    cfg = sph.load_case("taylor-green", {"taylor_green.n": 20, "time.max_steps": 1, "output.vtk": False,
                                         "probes": [{"name": "face", "point": [0.0, 0.1]},
                                                    {"name": "mid", "point": [0.5, 0.1]}]})
    sph.run(cfg, out_dir=tmp_path)
    pr = sph.load_run(tmp_path).probes
    assert abs(pr["face_vx"][0]) < 1e-12 and abs(pr["mid_vx"][0]) < 1e-12
    assert abs(pr["mid_vy"][0]) > 0.5
    assert pr["face_vy"][0] == pytest.approx(-pr["mid_vy"][0], rel=1e-9)
    assert pr["face_p"][0] == pytest.approx(pr["mid_p"][0], rel=1e-9)
