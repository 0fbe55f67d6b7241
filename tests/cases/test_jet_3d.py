"""3D jets on a plate (issue 14): the round inlet's flux, the configuration's refusals, and a few
steps of the 3D plane and round jets with an exact mass balance and their summary keys.

The validation runs (e_cp of the plane jet against the 2D run at the same dx, the round jet's
normal force and cp0) are long: ``validation/jet_3d.py``, figures in docs/validation.md.
"""
import math

import numpy as np
import pytest

import sphale.api as sph
from sphale.boundaries.inlet_outlet import InletBox, apply_inlets
from sphale.config.schema import ConfigError
from sphale.particles.arrays import INLET, ParticleArrays

B, U = 0.03, 10.0


@pytest.mark.parametrize("d_over_dx", [4, 6, 8, 10, 12, 16])
def test_round_inlet_tiles_the_disc(d_over_dx):
    """A row of the disc inlet holds N particles of lateral spacing s with N s^2 = pi R^2
    exactly; they lie within the disc (stretched by s/dx), are symmetric about the axis and none
    lies on it (a point there would stay there and stack up at the stagnation point)."""
    dx = B / d_over_dx
    r = 0.5 * B
    inlet = InletBox(np.array([-r, 0.1, -r]), np.array([r, 0.1 + 6 * dx, r]), np.array([0.0, -U, 0.0]),
                     radius=r)
    row = inlet.cross_section(dx)
    n = row.shape[1]
    s = inlet.lateral_spacing(dx)
    assert n * s * s == pytest.approx(math.pi * r * r, rel=1e-12)
    assert n * inlet.particle_volume(dx) == pytest.approx(math.pi * r * r * dx, rel=1e-12)
    # the cell-centred lattice's count is within 13 % of the area for R >= 2 dx (6 % at D = 6 dx),
    # within 3.7 % from R = 6 dx on (scanned over R/dx in [2, 60])
    assert abs(s / dx - 1.0) < (0.13 if d_over_dx < 12 else 0.037)
    rad = np.hypot(row[0], row[2])
    assert rad.max() <= r * s / dx * (1 + 1e-12)
    assert rad.min() == pytest.approx(s / math.sqrt(2.0), rel=1e-12)  # the four points around the axis
    assert np.allclose(row[1], 0.0) and abs(row[0].sum()) < 1e-12 and abs(row[2].sum()) < 1e-12
    # distinct lattice points, spacing s
    assert np.unique(np.round(row / s, 9), axis=1).shape[1] == n


def test_round_inlet_mass_flux_is_rho_pi_r2_u():
    """The buffer alone, moved at U and converted by ``apply_inlets`` over 20 rows: the mass that
    entered is rho0 pi R^2 U T (T a whole number of rows' transit), and it is a whole number of
    rows of N particles."""
    d_over_dx = 8
    dx = B / d_over_dx
    r = 0.5 * B
    rho0 = 1000.0
    inlet = InletBox(np.array([-r, 0.1, -r]), np.array([r, 0.1 + 5 * dx, r]), np.array([0.0, -U, 0.0]),
                     radius=r)
    xb = inlet.rows(dx)
    pa = ParticleArrays.empty(3, 40 * xb.shape[1])
    vb = np.zeros_like(xb)
    vb[1] = -U
    pa.add(xb, vb, inlet.particle_volume(dx), rho0, 0.0, 2 * dx, kind=INLET)
    counters = {}
    dt = 0.25 * dx / U
    steps = 80  # 20 rows
    for k in range(steps):
        n = pa.n_real
        mine = pa.kind[:n] == INLET
        pa.x[:, :n][:, mine] += dt * pa.v[:, :n][:, mine]
        apply_inlets(pa, [inlet], counters, dx, 2 * dx, rho0, 0.0, dt, (k + 1) * dt)
    n_row = inlet.cross_section(dx).shape[1]
    m = rho0 * inlet.particle_volume(dx)
    assert counters["mass_in"] == pytest.approx(20 * n_row * m, rel=1e-9)
    assert counters["mass_in"] == pytest.approx(rho0 * math.pi * r * r * U * steps * dt, rel=1e-9)
    assert (pa.kind[: pa.n_real] == INLET).sum() == xb.shape[1]  # the buffer keeps its rows


REFUSED = [
    ({"jet.shape": "round"}, "jet.shape", "round jet is 3D"),
    ({"jet.span": 0.03}, "jet.span", "periodic extent of a 3D plane jet"),
    ({"case.dim": 3, "jet.shape": "round", "jet.span": 0.03}, "jet.span", "no periodic span"),
    ({"case.dim": 3, "discretisation.dx": B / 8, "jet.span": 4 * B / 8}, "jet.span", "shorter than the ghost band"),
    ({"case.dim": 3, "discretisation.dx": B / 8, "jet.span": 6.5 * B / 8}, "jet.span", "whole number"),
    ({"case.dim": 3, "jet.angle": 30.0}, "jet.angle", "normal to the plate"),
    ({"case.dim": 3, "jet.refine_below": 0.05}, "jet.refine_below", "2D only"),
    ({"case.dim": 3, "jet.shape": "round", "jet.start": "theory"}, "jet.start", "plane jet's"),
    ({"case.dim": 3, "jet.shape": "round", "discretisation.dx": B / 3}, "discretisation.dx", "at least 4"),
]


@pytest.mark.parametrize("over,key,text", REFUSED, ids=[r[1] + ":" + r[2] for r in REFUSED])
def test_3d_jet_keys_refused(over, key, text):
    with pytest.raises(ConfigError, match=text) as e:
        sph.load_case("jet-plate", over)
    assert e.value.key == key
    assert key in str(e.value)


@pytest.mark.parametrize("shape", ["plane", "round"])
def test_show_3d_jet_is_a_valid_case_file(tmp_path, shape):
    text = sph.show("jet-plate", {"case.dim": 3, "jet.shape": shape})
    f = tmp_path / "jet3d.toml"
    f.write_text(text)
    cfg = sph.load_case(str(f))
    assert cfg.case.dim == 3 and cfg.jet.shape == shape
    if shape == "plane":
        assert cfg.discretisation.dx == pytest.approx(B / 8)
        assert cfg.jet.span == pytest.approx(6 * B / 8)  # 6 dx: above the 4.6 dx ghost band
        assert cfg.jet.start == "theory"
        # the window of its validation against the 2D run, [6, 20] B/U
        assert cfg.time.t_end == pytest.approx(20 * B / U) and cfg.jet.average_from == pytest.approx(6 * B / U)
        assert cfg.jet.inlet_height == pytest.approx(3 * B)
    else:
        # the round jet's validated configuration (validation/jet_3d.py's round_d12)
        assert cfg.discretisation.dx == B / 12  # bit for bit the validation's dx
        assert cfg.jet.span is None and cfg.jet.start == "soft"
        assert cfg.jet.plate_half_length == pytest.approx(2 * B) and cfg.jet.inlet_height == pytest.approx(1.5 * B)
        assert cfg.time.t_end == pytest.approx(18 * B / U) and cfg.jet.average_from == pytest.approx(10 * B / U)
    # the derived span follows dx (derived again when the file loads)
    assert sph.load_case(str(f), {"discretisation.dx": B / 10}).jet.span == (pytest.approx(6 * B / 10)
                                                                             if shape == "plane" else None)


KEYS_3D = {"cp0", "cp_fluct", "probe_force_ratio", "probe_force_fluct", "mass_balance", "disorder", "plate_force_n",
           "plate_force_t", "normal_force_N", "normal_force_theory_N", "cp0_theory", "jet_area_m2",
           "wall_crossings", "n_samples"}


@pytest.mark.parametrize("shape", ["plane", "round"])
def test_3d_jet_steps_with_exact_mass_balance(tmp_path, shape):
    """A few steps at a very coarse dx (B/4): the inflow starts at once (theory start for the plane
    jet, impulsive for the round one), particles are converted and removed, the mass balance is
    round-off, nothing crosses the plate, and summary.json has the 3D keys."""
    steps = 40 if shape == "plane" else 120  # the round jet's front lands on the plate at B/U: 67 steps
    over = {"case.dim": 3, "jet.shape": shape, "discretisation.dx": B / 4, "time.max_steps": steps,
            "jet.average_from": 0.0, "output.vtk": False}
    if shape == "round":
        over.update({"jet.start": "impulsive", "jet.ramp_time": 0.0, "jet.inlet_height": 2 * B})
    res = sph.run(sph.load_case("jet-plate", over), out_dir=tmp_path / shape)
    s = res.summary
    assert s["steps"] == steps and s["status"] == "max_steps"
    assert KEYS_3D <= s.keys()
    # the probes' integral is not the load on a 3D plate: not under the name a reader looks for (issue 44)
    assert "force_ratio" not in s and "force_fluct" not in s
    assert abs(s["mass_balance"]) < 1e-12
    assert s["wall_crossings"] == 0
    area = B * 6 * B / 4 if shape == "plane" else math.pi * B * B / 4
    assert s["jet_area_m2"] == pytest.approx(area)
    assert s["normal_force_theory_N"] == pytest.approx(1000.0 * U * U * area)
    assert s["normal_force_N"] == pytest.approx(s["plate_force_n"] * s["normal_force_theory_N"])
    assert abs(s["plate_force_t"]) < 1e-6 * max(abs(s["plate_force_n"]), 1.0)
    assert (tmp_path / shape / "plate_cp.csv").is_file() and (tmp_path / shape / "cp.png").is_file()
    if shape == "plane":
        assert "e_cp" in s
        head = (tmp_path / shape / "plate_cp.csv").read_text().splitlines()[0]
        assert head == "x_over_B,cp_mean,cp_std,cp_theory"
        assert s["particles_removed"] > 0
    else:
        assert "e_cp" not in s
        head = (tmp_path / shape / "plate_cp.csv").read_text().splitlines()[0]
        assert head == "r_over_D,cp_mean,cp_std,n_probes"
        # the jet hit the plate: the stagnation pressure is up
        assert s["cp0"] > 0.1


@pytest.mark.slow
@pytest.mark.long
def test_3d_plane_jet_e_cp_within_1_5_of_2d():
    """Issue 14: the 3D plane jet (span 6 dx) at dx = B/8 against the 2D run at the same dx, the
    configuration of validation/jet_3d.py (about 12 minutes on one thread of the 2-core VM;
    measured e_cp 0.0538 against 0.0558, docs/validation.md "3D jets")."""
    over = {"jet.start": "theory", "time.t_end": 20 * B / U, "jet.average_from": 6 * B / U,
            "discretisation.dx": B / 8, "output.vtk": False}
    s2 = sph.run(sph.load_case("jet-plate", over)).summary
    s3 = sph.run(sph.load_case("jet-plate", {**over, "case.dim": 3})).summary
    assert s3["e_cp"] <= 1.5 * s2["e_cp"]
    assert abs(s3["plate_force_n"] - 1.0) < 0.02
    assert abs(s3["mass_balance"]) < 1e-12 and s3["wall_crossings"] == 0


@pytest.mark.slow
@pytest.mark.long
def test_round_jet_stagnation_pressure_and_normal_force_d12():
    """Issue 14: the round jet from its defaults, dx = D/12 (inlet at 1.5 D, plate 4 D x 4 D, averaged
    over [10, 18] D/U: validation/jet_3d.py's round_d12, about 10 minutes on two threads): cp0 >= 0.97
    and the wall pairs' normal force within 2 % of rho U^2 pi D^2 / 4 (measured: cp0 1.042, force
    0.992; cp0 was 0.879 while the inlet's lattice had a point on the axis)."""
    over = {"case.dim": 3, "jet.shape": "round", "output.vtk": False}  # its defaults: D/12, inlet 1.5 D, ...
    s = sph.run(sph.load_case("jet-plate", over), threads=2).summary
    assert s["cp0"] >= 0.97
    assert abs(s["plate_force_n"] - 1.0) < 0.02
    assert abs(s["mass_balance"]) < 1e-12 and s["wall_crossings"] == 0
