"""Plane Poiseuille flow (examples/poiseuille.toml): the viscous term and the no-slip walls.

Given the generic case at 20 particles across the channel, when it runs from rest to
t = 0.6 L^2/nu, then the velocity profile is within 2 % of u_max of the steady parabola
u = g/(2 nu) y (L - y) (measured: 0.84 %; 0.20 % at 40 across, validation/poiseuille.py),
Lagrangian and Eulerian, and the transient follows the series of Morris et al. (1997).
"""
import math

import numpy as np
import pytest

import sphale.api as sph

CASE = "examples/poiseuille.toml"


def series(y, t, g, nu, L, terms=100):
    """Morris, Fox & Zhu (1997), eq. 21: start-up from rest."""
    u = g / (2.0 * nu) * y * (L - y)
    for n in range(terms):
        k = 2 * n + 1
        u -= 4.0 * g * L**2 / (nu * math.pi**3 * k**3) * np.sin(math.pi * y * k / L) * math.exp(
            -(k * math.pi) ** 2 * nu * t / L**2)
    return u


@pytest.mark.parametrize("motion", ["lagrangian", "eulerian"])
def test_poiseuille_steady_profile_within_2_percent(motion):
    cfg = sph.load_case(CASE, {"discretisation.dx": 5e-5, "scheme.motion": motion})
    res = sph.run(cfg)
    s = res.summary
    g, nu = cfg.fluid.gravity[0], cfg.fluid.viscosity
    L = cfg.periodic.max[1]
    u_max = g * L**2 / (8.0 * nu)
    y = res.fields["x"][1]
    u, v = res.fields["v"]
    err_steady = np.abs(u - g / (2.0 * nu) * y * (L - y)).max() / u_max
    assert err_steady < 0.02, err_steady
    assert np.abs(u - series(y, s["t"], g, nu, L)).max() / u_max < 0.02
    assert np.abs(v).max() < 1e-3 * u_max
    assert abs(s["mass_drift"]) < 1e-13 and s["wall_crossings"] == 0
    assert y.min() > 0.0 and y.max() < L


def test_poiseuille_transient_follows_the_series():
    """At t = 0.1 L^2/nu (u at 60 % of its steady value): within 2 % of u_max of the series,
    and far from the steady profile (the comparison can tell them apart)."""
    cfg = sph.load_case(CASE, {"discretisation.dx": 5e-5, "time.t_end": 0.1})
    res = sph.run(cfg)
    g, nu, L = cfg.fluid.gravity[0], cfg.fluid.viscosity, cfg.periodic.max[1]
    u_max = g * L**2 / (8.0 * nu)
    y = res.fields["x"][1]
    u = res.fields["v"][0]
    assert np.abs(u - series(y, 0.1, g, nu, L)).max() / u_max < 0.02
    assert np.abs(u - g / (2.0 * nu) * y * (L - y)).max() / u_max > 0.2


def test_free_slip_walls_give_a_plug_flow():
    """The same channel with free-slip walls: no wall shear, the whole column accelerates as g t
    (the viscous term of a uniform flow is zero): the wall condition is what shapes the profile."""
    cfg = sph.load_case(CASE, {"discretisation.dx": 1e-4, "time.t_end": 0.1, "walls.0.slip": "free",
                               "walls.1.slip": "free"})
    res = sph.run(cfg)
    u = res.fields["v"][0]
    g = cfg.fluid.gravity[0]
    assert np.abs(u - g * 0.1).max() < 1e-6 * g * 0.1


def test_poiseuille_resume_is_bit_for_bit(tmp_path):
    """Stopped half-way and resumed: the no-slip ghosts' viscous velocities come from the stored
    state (rebuilt with the ghosts), so the run continues bit for bit."""
    from sphale.io.hdf5 import read_checkpoint

    full, part = tmp_path / "full", tmp_path / "part"
    cfg = sph.load_case(CASE, {"discretisation.dx": 1e-4, "time.t_end": 0.2, "output.vtk": False})
    sph.run(cfg, out_dir=full)
    a = read_checkpoint(full / "checkpoint.h5")
    sph.run(cfg.with_updates({"time.max_steps": a.step // 2}), out_dir=part)
    sph.resume(part)
    b = read_checkpoint(part / "checkpoint.h5")
    assert (b.step, b.t) == (a.step, a.t) and a.step > 20
    for k in a.particles:
        assert np.array_equal(a.particles[k], b.particles[k]), k


@pytest.mark.parametrize("stepping", ["global", "per_level"])
def test_poiseuille_with_a_refined_layer_at_the_wall(stepping):
    """HAPR: the lower 0.3 L of the channel refined once (dx/2, the no-slip wall inside the zone):
    the material particles of both levels within 2 % of u_max of the steady profile (measured:
    0.81 % global, 0.95 % per level; uniform 0.84 %)."""
    zone = {"shape": "box", "min": [-1e-3, -1e-3], "max": [2e-3, 3e-4]}
    cfg = sph.load_case(CASE, {"discretisation.dx": 5e-5, "output.vtk": False,
                               "refinement": {"time_stepping": stepping, "zones": [zone]}})
    res = sph.run(cfg)
    f = res.fields
    mat = f["role"] == 0
    g, nu, L = cfg.fluid.gravity[0], cfg.fluid.viscosity, cfg.periodic.max[1]
    u_max = g * L**2 / (8.0 * nu)
    y = f["x"][1][mat]
    err = np.abs(f["v"][0][mat] - g / (2.0 * nu) * y * (L - y)) / u_max
    assert (f["level"][mat] == 1).sum() > 100 and (f["level"][mat] == 0).sum() > 100
    assert err.max() < 0.02, err.max()
    assert res.summary["warnings"] == []

