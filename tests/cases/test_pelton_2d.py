"""The 2D Pelton-wheel analogue (issue 14): refusals, the geometry, a quick run, the summary's warnings,
and the speed-ratio sweep (slow)."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

import sphale.api as sph
from sphale.cases import get_case_module
from sphale.cases import averaging

B, U = 0.03, 10.0


@pytest.mark.parametrize("over,key", [
    ({"runner.buckets": 0}, "runner.buckets"),
    ({"runner.buckets": 80}, "runner.buckets"),  # neighbours closer than 2 dx
    ({"runner.pitch_radius": 0.15}, "runner.buckets"),  # neighbours cross
    ({"runner.speed_ratio": 0.0}, "runner.speed_ratio"),
    ({"runner.speed_ratio": 1.0}, "runner.speed_ratio"),
    ({"runner.speed_ratio": -0.3}, "runner.speed_ratio"),
    ({"runner.speed_ratio": None, "runner.omega": 40.0}, "runner.omega"),  # omega R / U = 1.2
    ({"runner.omega": 10.0}, "runner.omega"),  # with speed_ratio: not both
    ({"runner.bucket_radius": 0.03}, "runner.bucket_radius"),
    ({"runner.pitch_radius": 0.02}, "runner.pitch_radius"),
    ({"runner.angle": 60.0}, "runner.angle"),
    ({"runner.angle": 180.0}, "runner.angle"),
    ({"runner.thickness": -0.01}, "runner.thickness"),
    ({"runner.turn": "sideways"}, "runner.turn"),
    ({"time.t_end": 0.002}, "time.t_end"),  # the run ends before the jet reaches the wheel
    ({"runner.clearance": 0.3}, "runner.clearance"),  # the buckets lie outside the jet: it misses the wheel
    ({"time.t_end": 0.03, "jet.average_from": 0.04}, "time.t_end"),
    ({"jet.angle": 20.0}, "jet.angle"),
    ({"jet.start": "theory"}, "jet.start"),
    ({"jet.inlet_height": 0.1}, "jet.inlet_height"),
    ({"jet.ramp_time": 0.01}, "jet.ramp_time"),
])
def test_bad_runners_are_refused_with_their_key(over, key):
    with pytest.raises(sph.ConfigError) as e:
        sph.load_case("pelton-2d", over)
    assert e.value.key == key, (e.value.key, str(e.value))


def test_a_runner_section_in_another_case_is_refused():
    with pytest.raises(sph.ConfigError, match="read by the template"):
        sph.load_case("jet-vane", {"runner.buckets": 10})


def test_derived_values():
    cfg = sph.load_case("pelton-2d", {"runner.speed_ratio": 0.4})
    rn = cfg.runner
    assert rn.pitch_radius == pytest.approx(10 * B) and rn.bucket_radius == pytest.approx(3 * B)
    assert rn.omega == pytest.approx(0.4 * U / rn.pitch_radius)
    pm = get_case_module(cfg.case.template)
    period = 2 * math.pi / (rn.buckets * rn.omega)
    # the averaging window is a whole number of bucket periods, after the jet's arrival
    assert cfg.time.t_end - cfg.jet.average_from == pytest.approx(rn.average_periods * period)
    assert cfg.jet.average_from > pm.arrival_time(cfg)
    # omega instead of the ratio gives the same runner
    cfg2 = sph.load_case("pelton-2d", {"runner.speed_ratio": None, "runner.omega": rn.omega})
    assert cfg2.runner.speed_ratio == pytest.approx(0.4)


@pytest.mark.parametrize("turn,thickness", [("inward", 0.0), ("outward", 0.0), ("inward", 0.012),
                                            ("outward", 0.012)])
def test_bucket_face_is_tangent_to_the_jet_and_wet_inside(turn, thickness):
    """Bucket 0 at the bottom: its arc starts parallel to the jet, clearance beyond the jet's edge; a point
    inside the cup is on the fluid side, one just behind the arc is not; buckets turned by 2 pi / N."""
    cfg = sph.load_case("pelton-2d", {"runner.turn": turn, "runner.thickness": thickness})
    pm = get_case_module(cfg.case.template)
    rn = cfg.runner
    walls = pm.bucket_walls(cfg)
    assert len(walls) == rn.buckets and all(w.name == "runner" for w in walls)
    big_r, r = rn.pitch_radius, rn.bucket_radius
    sgn = 1.0 if turn == "inward" else -1.0  # the cup is above its face (towards the axis) for inward
    y_face = -big_r - sgn * (0.5 * B + rn.clearance)
    centre = np.array([0.0, y_face + sgn * r])
    eps = 1e-3
    inside = np.array([[0.0], [y_face + sgn * eps]])
    behind = np.array([[0.0], [y_face - sgn * eps]])
    q_in, q_out = walls[0].nearest(inside), walls[0].nearest(behind)
    assert q_in[4, 0] == pytest.approx(eps, abs=1e-12)
    assert q_out[4, 0] == pytest.approx(-eps, abs=1e-12)
    np.testing.assert_allclose(q_in[2:4, 0], [0.0, sgn], atol=1e-12)  # the normal across the jet
    # the deepest point of the cup: on the arc's circle, straight ahead along the jet
    deep = walls[0].nearest(np.array([[r - eps], [centre[1]]]))
    assert deep[4, 0] == pytest.approx(eps, abs=1e-9)
    # bucket 1 is bucket 0 turned by 2 pi / N about the axis
    a = 2 * math.pi / rn.buckets
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    np.testing.assert_allclose(walls[1].nearest(rot @ inside)[4], q_in[4], atol=1e-12)


def test_ideal_efficiency_of_a_small_bucket_on_a_large_wheel_is_the_textbook_one():
    """The lossless efficiency of the geometry (exit radius and direction, rothalpy) tends to
    2 s (1 - s)(1 - cos theta) when the bucket is small against the pitch radius."""
    pm = get_case_module("pelton_2d")
    for s in (0.3, 0.5, 0.7):
        cfg = sph.load_case("pelton-2d", {"runner.turn": "outward", "runner.clearance": 0.0, "runner.lead_out": 0.0,
                                          "runner.pitch_radius": 30.0, "runner.bucket_radius": 3e-4,
                                          "jet.width": 1e-4, "discretisation.dx": 1e-5, "runner.speed_ratio": s})
        assert pm.ideal_efficiency(cfg) == pytest.approx(2 * s * (1 - s) * (1 - math.cos(math.radians(165))),
                                                         abs=1e-4)
    # inward buckets of the default runner: the water cannot climb to the exit beyond V/U of about 1/2
    assert pm.ideal_efficiency(sph.load_case("pelton-2d", {"runner.speed_ratio": 0.6})) is None
    assert pm.ideal_efficiency(sph.load_case("pelton-2d")) > 0.99


def test_torque_of_the_runner_group_is_about_the_axis():
    cfg = sph.load_case("pelton-2d")
    pm = get_case_module(cfg.case.template)
    from sphale.loads import wall_groups

    groups = wall_groups(pm.boundaries(cfg))
    assert [g[0] for g in groups] == ["runner"]
    assert len(groups[0][1]) == cfg.runner.buckets
    np.testing.assert_array_equal(groups[0][2], [0.0, 0.0])


@pytest.fixture(scope="module")
def quick():
    """The default runner, to 0.036 s (the jet in the first buckets for about 0.014 s), averaging from
    0.026 s (about 15 s)."""
    return sph.run(sph.load_case("pelton-2d", {"time.t_end": 0.036, "jet.average_from": 0.026,
                                               "output.vtk": False}))


def test_quick_run_drives_the_runner(quick):
    s = quick.summary
    for key in ("mean_torque", "power", "efficiency", "speed_ratio", "efficiency_bound", "efficiency_theory",
                "mass_balance", "wall_crossings", "particles_removed", "jet_bypass_fraction",
                "fluid_behind_buckets", "average_window_s"):
        assert key in s, key
    assert s["n_samples"] > 50
    assert abs(s["mass_balance"]) < 1e-12
    # the jet pushes the buckets the way the runner turns: positive torque and power, below the bound
    assert s["mean_torque"] > 0.0
    assert s["power"] == pytest.approx(s["mean_torque"] * s["omega"])
    assert 0.0 < s["efficiency"] < s["efficiency_bound"]
    assert s["efficiency_bound"] == pytest.approx((1 - math.cos(math.radians(165.0))) / 2)
    assert s["efficiency_theory"] == pytest.approx(s["efficiency_bound"])  # V/U = 1/2


def _fake(torque, bypass=0.0, ratio=0.5):
    cfg = sph.load_case("pelton-2d", {"runner.speed_ratio": ratio})
    z = np.zeros
    cs = {"load": np.array([10.0, torque * 0.01, torque**2 * 0.01, 0.01, 0.0, bypass * 0.01 * 1000.0 * U * B]),
          "window": z(5), "back": z(2)}
    pa = SimpleNamespace(n_real=0, m=z(0), kind=z(0, np.int8), role=z(0, np.int8))
    state = SimpleNamespace(case_state=cs, counters={"mass_in": 1.0}, particles=pa, t=0.1)
    return get_case_module("pelton_2d"), state, SimpleNamespace(cfg=cfg)


@pytest.mark.parametrize("torque,bypass,match", [
    (-50.0, 0.0, "not positive"),
    (2000.0, 0.0, "above the theory's bound"),
    (300.0, 0.2, "misses the buckets"),
])
def test_summary_warns_where_the_answer_is_wrong(torque, bypass, match, monkeypatch):
    pm, state, solver = _fake(torque, bypass)
    monkeypatch.setattr(averaging, "fluid_mass", lambda pa: 0.0)
    s = pm.summary(state, solver)
    assert any(match in w for w in s["warnings"]), s.get("warnings")


def test_summary_does_not_warn_on_a_plausible_runner(monkeypatch):
    pm, state, solver = _fake(300.0)
    monkeypatch.setattr(averaging, "fluid_mass", lambda pa: 0.0)
    s = pm.summary(state, solver)
    assert "warnings" not in s
    assert s["efficiency"] == pytest.approx(300.0 * solver.cfg.runner.omega / (0.5 * 1000.0 * U**3 * B))


# ---------------------------------------------------------------------- the sweep (slow)
#: measured at the defaults (docs/validation.md, pelton-2d): the sweep's maximum (V/U, efficiency), the parabola
#: through the best three of V/U = 0.3 ... 0.7 (best run 0.40: 0.647)
MEASURED_PEAK = (0.428, 0.654)


@pytest.mark.slow
@pytest.mark.long
def test_sweep_peak_lies_where_a_pelton_wheel_peaks():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / "pelton_sweep.py"
    spec = importlib.util.spec_from_file_location("pelton_sweep", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        rows, (x_max, e_max) = mod.main(["--out", d])
    assert all(r["mean_torque"] > 0 and r["status"] == "completed" for r in rows)
    assert all(abs(r["mass_balance"]) < 1e-12 for r in rows)
    assert 0.42 <= x_max <= 0.52, (x_max, e_max, "measured before:", MEASURED_PEAK)
    assert e_max < rows[0]["efficiency_bound"]
