"""Free-streamline theory of the plane jet on a plate (case J): table, force, inversion."""
import numpy as np
import pytest

from sphale.cases.jet_theory import (
    cp_axis,
    cp_plate,
    plate_cp_integral,
    plate_force_over_rho_u2_b,
    speed_ratio_plate,
    x_over_b_of_s,
)

# docs/cases.md, the jet's table
TABLE_X = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0]
TABLE_CP = [1.0, 0.975, 0.902, 0.782, 0.628, 0.461, 0.276, 0.148, 0.035, 0.007, 0.002]


def test_table_of_cases_md():
    np.testing.assert_allclose(cp_plate(np.array(TABLE_X)), TABLE_CP, rtol=0, atol=1e-3)


def test_half_pressure_point():
    assert cp_plate(0.95) == pytest.approx(0.5, abs=1e-2)
    assert cp_plate(-0.95) == pytest.approx(0.5, abs=1e-2)


def test_end_values():
    assert cp_plate(0.0) == 1.0
    assert speed_ratio_plate(0.0) == 0.0
    assert cp_plate(20.0) < 1e-25  # wall jet: Cp ~ 4 exp(pi/2 - pi x/B)
    assert cp_plate(20.0) == pytest.approx(4.0 * np.exp(0.5 * np.pi - 20.0 * np.pi), rel=1e-12)
    assert cp_plate(np.inf) == 0.0
    assert x_over_b_of_s(0.0) == 0.0 and x_over_b_of_s(1.0) == np.inf


def test_integral_is_two_b_and_force_is_momentum_flux():
    assert plate_cp_integral() == pytest.approx(2.0, abs=1e-6)
    assert plate_force_over_rho_u2_b() == pytest.approx(1.0, abs=1e-6)
    # independent check in x-space: trapezoid on a fine grid over the (symmetric) plate
    x = np.linspace(-15.0, 15.0, 300_001)
    cp = cp_plate(x)
    assert np.sum(0.5 * (cp[1:] + cp[:-1]) * np.diff(x)) == pytest.approx(2.0, abs=1e-6)


def test_inversion_accuracy():
    s = np.concatenate([np.linspace(0.0, 0.999, 2001), 1.0 - np.logspace(-3, -12, 50)])
    x = x_over_b_of_s(s)
    np.testing.assert_allclose(cp_plate(x), 1.0 - s**2, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(speed_ratio_plate(x), s, rtol=0, atol=1e-10)


def test_symmetry_and_monotonicity():
    x = np.linspace(0.0, 6.0, 601)
    cp = cp_plate(x)
    np.testing.assert_array_equal(cp_plate(-x), cp)
    assert np.all(np.diff(cp) < 0.0)
    assert np.all((cp > 0.0) & (cp <= 1.0))
    assert np.all(np.diff(x_over_b_of_s(np.linspace(0.0, 0.99, 100))) > 0.0)


def test_axis_law_against_the_field():
    """On the jet axis x = 0 the flow field itself follows y/B = (2/pi)(artanh s + arctan s),
    Cp = 1 - s^2, with the flow going down (s = |v|/U); cp_axis gives the same Cp."""
    s = np.linspace(0.0, 0.995, 60)
    y = B * (2.0 / np.pi) * (np.arctanh(s) + np.arctan(s))  # the law, written out here
    vx, vy, cp = flow_field(np.zeros_like(y), y, B, U)
    np.testing.assert_allclose(cp, 1.0 - s**2, rtol=0, atol=1e-10)
    np.testing.assert_allclose(vy, -U * s, rtol=0, atol=1e-9)
    assert np.abs(vx).max() < 1e-12
    np.testing.assert_allclose(cp_axis(y / B), cp, rtol=0, atol=1e-10)
    assert cp_axis(3.0) == pytest.approx(0.0016, abs=1e-4)  # the inlet of case J: nearly uniform


def test_flow_field_satisfies_the_hodograph_map():
    """z(zeta) = (2B/pi)(artanh zeta + arctan zeta) = x + iy, zeta = (vx - i vy)/U from the field,
    at points of the quarter x >= 0 on both sides of the diagonal and on the axis (flow_field
    solves only y <= x and maps the rest by symmetry: this checks that map too)."""
    x, y = _grid()
    right = x >= 0.0
    x = np.concatenate([x[right], np.zeros(30)])
    y = np.concatenate([y[right], np.linspace(0.01 * B, 3 * B, 30)])
    vx, vy, cp = flow_field(x, y, B, U)
    zeta = (vx - 1j * vy) / U
    z = (2.0 * B / np.pi) * (np.arctanh(zeta) + np.arctan(zeta))
    np.testing.assert_allclose(z.real, x, rtol=0, atol=1e-9 * B)
    np.testing.assert_allclose(z.imag, y, rtol=0, atol=1e-9 * B)
    np.testing.assert_allclose(cp, 1.0 - np.abs(zeta) ** 2, rtol=0, atol=1e-12)  # Bernoulli
    assert ((y > x) & (x > 0)).sum() > 100 and ((y < x) & (y > 0)).sum() > 100


def test_scalar_in_scalar_out():
    assert isinstance(cp_plate(0.5), float)
    assert isinstance(x_over_b_of_s(0.5), float)
    assert cp_plate([0.0, 1.0]).shape == (2,)


# ---------------------------------------------------------------------- the whole flow field
from sphale.cases.jet_theory import flow_field, inside  # noqa: E402

B, U = 0.03, 10.0


def _grid():
    xs = np.linspace(-4 * B, 4 * B, 81)
    ys = np.linspace(1e-4, 3 * B, 61)
    x, y = (a.ravel() for a in np.meshgrid(xs, ys))
    keep = inside(x, y, B)
    return x[keep], y[keep]


def test_flow_field_is_exact_on_the_plate_and_the_axis():
    xp = np.linspace(-4 * B, 4 * B, 41)
    vx, vy, cp = flow_field(xp, np.zeros_like(xp), B, U)
    np.testing.assert_allclose(cp, cp_plate(xp / B), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.abs(vx), U * speed_ratio_plate(xp / B), rtol=0, atol=1e-9)
    assert np.abs(vy).max() < 1e-9  # the plate is a streamline
    assert (np.sign(vx[xp != 0]) == np.sign(xp[xp != 0])).all()  # the wall jets leave both ways
    yp = np.linspace(0.0, 3 * B, 31)
    vx, vy, cp = flow_field(np.zeros_like(yp), yp, B, U)
    np.testing.assert_allclose(cp, cp_axis(yp / B), rtol=0, atol=1e-12)
    assert np.abs(vx).max() < 1e-12 and (vy <= 0).all()


def test_flow_field_free_streamline_has_zero_pressure_and_speed_u():
    th = np.linspace(0.02, 0.5 * np.pi - 0.02, 25)
    xf = 0.5 * B + B / np.pi * np.arctanh(np.cos(th))
    yf = 0.5 * B + B / np.pi * np.arctanh(np.sin(th))
    vx, vy, cp = flow_field(xf, yf, B, U)
    assert np.abs(cp).max() < 1e-9
    np.testing.assert_allclose(np.hypot(vx, vy), U, rtol=1e-9)
    # just outside the free streamline is outside the flow, just inside is inside
    assert inside(0.999 * xf, 0.999 * yf, B).all() and not inside(1.001 * xf, 1.001 * yf, B).any()


def test_flow_field_is_divergence_free_and_irrotational():
    x, y = _grid()
    x, y = x[::7], y[::7]
    e = 1e-7 * B
    u_px, v_px, _ = flow_field(x + e, y, B, U)
    u_mx, v_mx, _ = flow_field(x - e, y, B, U)
    u_py, v_py, _ = flow_field(x, y + e, B, U)
    u_my, v_my, _ = flow_field(x, y - e, B, U)
    div = (u_px - u_mx + v_py - v_my) / (2 * e)
    curl = (v_px - v_mx - (u_py - u_my)) / (2 * e)
    assert np.abs(div).max() < 1e-5 * U / B
    assert np.abs(curl).max() < 1e-5 * U / B


def test_flow_field_refuses_points_outside_the_flow():
    with pytest.raises(ValueError, match="outside the jet"):
        flow_field(np.array([0.1]), np.array([0.08]), B, U)
