"""Riemann solvers for the Tait fluid: exact solver against an independent solution,
acoustic against exact, bitwise antisymmetry, uniform states, the self-similar sampler."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.optimize import brentq

from sphale.riemann import RIEMANN_NAMES, RiemannId, exact_solve, riemann_solve, sample_exact_solution
from sphale.riemann.ids import RiemannId as RiemannIdDirect

RHO0, C0, GAMMA, P0 = 1000.0, 100.0, 7.0, 0.0
ETA = 3.0
SOLVERS = sorted(RIEMANN_NAMES.items())
SOLVER_IDS = [name for name, _ in SOLVERS]


# ---------------------------------------------------------------------------
# Independent reference: the EOS written again, rarefactions by quadrature of
# dU = dp/(rho c), shocks by the raw Rankine-Hugoniot conditions, the star
# pressure by brentq.
# ---------------------------------------------------------------------------
def _p(rho, rho0=RHO0, c0=C0, gamma=GAMMA, p0=P0):
    return rho0 * c0**2 / gamma * ((rho / rho0) ** gamma - 1.0) + p0


def _rho(p, rho0=RHO0, c0=C0, gamma=GAMMA, p0=P0):
    return rho0 * (1.0 + gamma * (p - p0) / (rho0 * c0**2)) ** (1.0 / gamma)


def _c(rho, rho0=RHO0, c0=C0, gamma=GAMMA):
    return math.sqrt(c0**2 * (rho / rho0) ** (gamma - 1.0))  # sqrt(dp/drho)


def _u_behind_left_wave(p, rho_k, u_k):
    """Velocity behind a left-facing wave into state K at pressure p."""
    p_k = _p(rho_k)
    if p <= p_k:  # rarefaction: u + int dp/(rho c) is constant across it
        integral, _ = quad(lambda q: 1.0 / (_rho(q) * _c(_rho(q))), p_k, p, epsabs=0.0, epsrel=1e-13)
        return u_k - integral
    rho_s = _rho(p)

    # shock: mass  rho_k (u_k - S) = rho_s (u_s - S);  momentum  rho_k u_k (u_k - S) + p_k = rho_s u_s (u_s - S) + p
    def u_s_of(s):
        return s + rho_k * (u_k - s) / rho_s

    def momentum(s):
        u_s = u_s_of(s)
        return rho_k * u_k * (u_k - s) + p_k - rho_s * u_s * (u_s - s) - p

    c_k = _c(rho_k)
    s = brentq(momentum, u_k - 50.0 * c_k, u_k, xtol=1e-14, rtol=1e-15, maxiter=500)
    return u_s_of(s)


def reference_star(rho_l, u_l, rho_r, u_r):
    """(p*, u*) from brentq on u_behind_left(p) = u_behind_right(p)."""

    def gap(p):
        # the right wave is the mirror image of a left wave
        return _u_behind_left_wave(p, rho_l, u_l) + _u_behind_left_wave(p, rho_r, -u_r)

    p_vac = P0 - RHO0 * C0**2 / GAMMA
    p_star = brentq(gap, p_vac + 1e-3 * (P0 - p_vac), 1e8, xtol=1e-9, rtol=1e-15, maxiter=500)
    return p_star, _u_behind_left_wave(p_star, rho_l, u_l)


def _solve(rs_id, rho_l, u_l, rho_r, u_r):
    return riemann_solve(rs_id, rho_l, u_l, _p(rho_l), rho_r, u_r, _p(rho_r), RHO0, C0, GAMMA, P0, ETA)


# (rho_l, u_l, rho_r, u_r, wave types): shock-shock, rarefaction-rarefaction, shock-rarefaction
CASES = [
    (1000.0, 5.0, 1000.0, -5.0, "SS"),
    (1005.0, 3.0, 998.0, -4.0, "SS"),
    (1000.0, 20.0, 1000.0, -20.0, "SS"),  # strong: Ma 0.2 each side
    (1000.0, -5.0, 1000.0, 5.0, "RR"),
    (1002.0, -3.0, 999.0, 6.0, "RR"),
    (1000.0, -25.0, 1000.0, 25.0, "RR"),  # deep, close to cavitation
    (1020.0, 0.0, 1000.0, 0.0, "RS"),
    (1000.0, 2.0, 1030.0, 1.0, "SR"),
    (1100.0, 0.0, 1000.0, 0.0, "RS"),  # dam-break-like, p_L = 1.36e6
]


@pytest.mark.parametrize("rho_l,u_l,rho_r,u_r,waves", CASES)
def test_exact_against_independent_solution(rho_l, u_l, rho_r, u_r, waves):
    # Given two Tait states; When solved exactly; Then the independent star state is matched
    p_ref, u_ref = reference_star(rho_l, u_l, rho_r, u_r)
    p_s, u_s = _solve(RiemannId.EXACT, rho_l, u_l, rho_r, u_r)
    k_bulk = RHO0 * C0**2 / GAMMA
    assert abs(p_s - p_ref) <= 1e-12 * k_bulk  # measured <= 3e-14
    assert abs(u_s - u_ref) <= 1e-12 * C0
    # the claimed wave pattern really is the one solved
    assert ("S" if p_s > _p(rho_l) else "R") == waves[0]
    assert ("S" if p_s > _p(rho_r) else "R") == waves[1]


def _approx_errors(rs_id, eps, u_jump):
    """|p*, u* - exact| / (rho0 c0^2, c0) for density jump eps and velocity jump u_jump eps c0."""
    rho_l, rho_r = RHO0 * (1.0 + eps), RHO0 * (1.0 - 0.5 * eps)
    u_l, u_r = 0.3 * u_jump * eps * C0, (0.3 - 1.0) * u_jump * eps * C0
    p_a, u_a = _solve(rs_id, rho_l, u_l, rho_r, u_r)
    p_e, u_e = _solve(RiemannId.EXACT, rho_l, u_l, rho_r, u_r)
    return abs(p_a - p_e) / (RHO0 * C0**2), abs(u_a - u_e) / C0


def _assert_second_order(rs_id, u_jump):
    ep1, eu1 = _approx_errors(rs_id, 1e-2, u_jump)
    ep2, eu2 = _approx_errors(rs_id, 1e-3, u_jump)
    # measured (acoustic, u_jump = 1): 1.7e-4, 1.5e-4 at eps = 1e-2; ratios 100 (third order
    # for u* when u_jump = 0)
    assert ep1 < 5e-4 and eu1 < 5e-4  # O(eps^2) with a modest constant
    assert ep2 < 5e-6 and eu2 < 5e-6
    assert ep1 / ep2 > 30.0 and eu1 / eu2 > 30.0  # at least second order


@pytest.mark.parametrize("name,rs_id", [s for s in SOLVERS if s[0] != "exact"], ids=[n for n in SOLVER_IDS if n != "exact"])
def test_approximate_solvers_second_order_for_pressure_jumps(name, rs_id):
    # a small pressure jump, no velocity jump: every approximate solver is O(jump^2) off exact
    _assert_second_order(rs_id, 0.0)


@pytest.mark.parametrize("u_jump", [1.0, -1.0, 2.0])  # compression, expansion, stronger compression
def test_acoustic_second_order_for_any_small_jump(u_jump):
    _assert_second_order(RiemannId.ACOUSTIC, u_jump)


def test_low_dissipation_limits():
    rho, u = 1000.0, 2.0
    args = (rho, u, _p(rho), rho, -u, _p(rho), RHO0, C0, GAMMA, P0)
    ac = riemann_solve(RiemannId.ACOUSTIC, *args, ETA)
    assert riemann_solve(RiemannId.LOW_DISSIPATION, *args, 1e6) == ac  # beta clipped to 1
    p_nodiss, _ = riemann_solve(RiemannId.LOW_DISSIPATION, *args, 0.0)
    assert p_nodiss == _p(rho)  # no dissipation: mean pressure
    p_ld, _ = riemann_solve(RiemannId.LOW_DISSIPATION, *args, ETA)
    beta = ETA * 2.0 * u / C0
    assert p_ld == pytest.approx(_p(rho) + beta * (ac[0] - _p(rho)), rel=1e-14)


def test_ids_and_names_agree():
    assert RiemannId is RiemannIdDirect
    assert {m.name.lower(): int(m) for m in RiemannId} == RIEMANN_NAMES


# ---------------------------------------------------------------------------
# Properties of every solver (parametrised over the registry)
# ---------------------------------------------------------------------------
_factor = st.floats(0.7, 1.3)
_uf = st.floats(-1.0, 1.0)
_params = st.tuples(
    st.sampled_from([1.0, 1000.0]),  # rho0
    st.floats(1.0, 200.0),  # c0
    st.floats(1.2, 7.5),  # gamma
    st.sampled_from([0.0, 101325.0]),  # p0
    st.floats(0.0, 10.0),  # eta
)


def _state(rho0, c0, gamma, p0, factor, uf, dpf):
    rho = rho0 * factor
    # dpf != 0: pressure slightly inconsistent with rho, as a reconstruction may produce
    p = _p(rho, rho0, c0, gamma, p0) + dpf * rho0 * c0**2
    return rho, uf * c0, p


@pytest.mark.parametrize("name,rs_id", SOLVERS, ids=SOLVER_IDS)
@settings(max_examples=300, deadline=None)
@given(
    params=_params,
    fl=_factor, fr=_factor, ul=_uf, ur=_uf,
    dpl=st.sampled_from([0.0, 1e-9, -3e-4]), dpr=st.sampled_from([0.0, 2e-7]),
)
def test_bitwise_antisymmetry(name, rs_id, params, fl, fr, ul, ur, dpl, dpr):
    rho0, c0, gamma, p0, eta = params
    rho_l, u_l, p_l = _state(rho0, c0, gamma, p0, fl, ul, dpl)
    rho_r, u_r, p_r = _state(rho0, c0, gamma, p0, fr, ur, dpr)
    p_a, u_a = riemann_solve(rs_id, rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma, p0, eta)
    p_b, u_b = riemann_solve(rs_id, rho_r, -u_r, p_r, rho_l, -u_l, p_l, rho0, c0, gamma, p0, eta)
    assert math.isfinite(p_a) and math.isfinite(u_a)
    assert p_b == p_a
    assert u_b == -u_a


@pytest.mark.parametrize("name,rs_id", SOLVERS, ids=SOLVER_IDS)
@settings(max_examples=100, deadline=None)
@given(params=_params, f=_factor, uf=st.floats(-2.0, 2.0))
def test_uniform_state_is_exact(name, rs_id, params, f, uf):
    rho0, c0, gamma, p0, eta = params
    rho, u, p = _state(rho0, c0, gamma, p0, f, uf, 0.0)
    p_s, u_s = riemann_solve(rs_id, rho, u, p, rho, u, p, rho0, c0, gamma, p0, eta)
    assert p_s == p and u_s == u


@pytest.mark.parametrize("name,rs_id", SOLVERS, ids=SOLVER_IDS)
@settings(max_examples=100, deadline=None)
@given(fl=_factor, fr=_factor, ul=st.floats(-5.0, 5.0), ur=st.floats(-5.0, 5.0))
def test_finite_for_violent_data(name, rs_id, fl, fr, ul, ur):
    # strong shocks and cavitating rarefactions (|u| up to 5 c0): finite, never NaN
    p_s, u_s = _solve(rs_id, RHO0 * fl, ul * C0, RHO0 * fr, ur * C0)
    assert math.isfinite(p_s) and math.isfinite(u_s)
    if name == "exact":
        assert p_s >= P0 - RHO0 * C0**2 / GAMMA


def test_exact_vacuum():
    # u_R - u_L beyond 2 (c_L + c_R)/(gamma - 1): the cavitation pressure, a finite velocity
    p_s, u_s = _solve(RiemannId.EXACT, RHO0, -40.0, RHO0, 40.0)
    assert p_s == P0 - RHO0 * C0**2 / GAMMA
    assert u_s == 0.0


def test_exact_residual_is_tiny():
    # the returned p* zeroes the star-pressure function to the relative tolerance
    for rho_l, u_l, rho_r, u_r, _ in CASES:
        p_s, u_s = _solve(RiemannId.EXACT, rho_l, u_l, rho_r, u_r)
        gap = _u_behind_left_wave(p_s, rho_l, u_l) + _u_behind_left_wave(p_s, rho_r, -u_r)
        assert abs(gap) < 1e-8 * C0


# ---------------------------------------------------------------------------
# Self-similar solution
# ---------------------------------------------------------------------------
SAMPLE_CASES = [
    (1000.0, 5.0, 1000.0, -5.0),  # two shocks
    (1000.0, -5.0, 1000.0, 5.0),  # two rarefactions
    (1100.0, 0.0, 1000.0, 0.0),  # rarefaction + shock (dam-break-like)
    (1000.0, 0.0, 1040.0, 2.0),  # shock + rarefaction
]


def _trapezoid(f, x):
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))


@pytest.mark.parametrize("rho_l,u_l,rho_r,u_r", SAMPLE_CASES)
def test_self_similar_profile_conserves_mass_and_momentum(rho_l, u_l, rho_r, u_r):
    # For q(xi) solving q_t + F(q)_x = 0: int_a^b q dxi = [xi q - F(q)]_a^b over a fan
    # [a, b] holding every wave, shocks included (Rankine-Hugoniot).
    a, b = -3.0 * C0, 3.0 * C0
    xi = np.linspace(a, b, 600_001)
    rho, u, p = sample_exact_solution(xi, rho_l, u_l, rho_r, u_r, RHO0, C0, GAMMA, P0)
    assert np.all(np.isfinite(rho)) and np.all(np.isfinite(u)) and np.all(np.isfinite(p))
    p_l, p_r = _p(rho_l), _p(rho_r)
    # mass
    lhs = _trapezoid(rho, xi) - (b * rho_r - a * rho_l)
    rhs = rho_l * u_l - rho_r * u_r
    scale = RHO0 * C0  # flux scale
    assert abs(lhs - rhs) < 1e-4 * scale
    # momentum
    lhs = _trapezoid(rho * u, xi) - (b * rho_r * u_r - a * rho_l * u_l)
    rhs = (rho_l * u_l**2 + p_l) - (rho_r * u_r**2 + p_r)
    assert abs(lhs - rhs) < 1e-4 * scale * C0
    # pressure follows the EOS everywhere
    np.testing.assert_allclose(p, _p(rho), rtol=0, atol=1e-6 * RHO0 * C0**2)


@pytest.mark.parametrize("rho_l,u_l,rho_r,u_r", SAMPLE_CASES)
def test_self_similar_star_and_far_states(rho_l, u_l, rho_r, u_r):
    p_s, u_s = exact_solve(rho_l, u_l, _p(rho_l), rho_r, u_r, _p(rho_r), RHO0, C0, GAMMA, P0)
    rho, u, p = sample_exact_solution(np.array([-5 * C0, u_s, 5 * C0]), rho_l, u_l, rho_r, u_r, RHO0, C0, GAMMA, P0)
    assert (rho[0], u[0]) == (rho_l, u_l) and (rho[2], u[2]) == (rho_r, u_r)
    # the sampler evaluates the EOS with NumPy pow, the solver with the compiled fast path: same to round-off
    assert p[1] == pytest.approx(p_s, rel=1e-13) and u[1] == pytest.approx(u_s, rel=1e-13, abs=1e-12)


@pytest.mark.parametrize("rho_l,u_l,rho_r,u_r", [SAMPLE_CASES[1], SAMPLE_CASES[2], SAMPLE_CASES[3]])
def test_self_similar_continuous_across_fans(rho_l, u_l, rho_r, u_r):
    p_s, u_s = exact_solve(rho_l, u_l, _p(rho_l), rho_r, u_r, _p(rho_r), RHO0, C0, GAMMA, P0)
    c_s = _c(_rho(p_s))
    edges = []
    if p_s <= _p(rho_l):
        edges += [u_l - _c(rho_l), u_s - c_s]
    if p_s <= _p(rho_r):
        edges += [u_r + _c(rho_r), u_s + c_s]
    assert edges
    d = 1e-7 * C0
    for e in edges:
        rho, u, p = sample_exact_solution(np.array([e - d, e + d]), rho_l, u_l, rho_r, u_r, RHO0, C0, GAMMA, P0)
        # jumps are O(d): the fan matches both neighbours (no jump of order the wave strength)
        assert abs(rho[1] - rho[0]) < 1e-6 * RHO0
        assert abs(u[1] - u[0]) < 1e-6 * C0


def test_self_similar_vacuum_is_finite():
    xi = np.linspace(-200.0, 200.0, 2001)
    rho, u, p = sample_exact_solution(xi, RHO0, -40.0, RHO0, 40.0, RHO0, C0, GAMMA, P0)
    assert np.all(np.isfinite(rho)) and np.all(np.isfinite(u)) and np.all(np.isfinite(p))
    assert rho[1000] == 0.0 and rho.min() >= 0.0
    assert np.all(np.diff(rho[:1001]) <= 0.0)  # left fan empties monotonically


@pytest.mark.parametrize("gamma", [7.0, 7.15])
def test_tait_pc_is_tait_p_and_tait_c_bit_for_bit(gamma):
    """The flux loop's shared-power state equation (gamma = 7 fast path, and the general one)."""
    from sphale.physics.eos import tait_c, tait_p, tait_pc

    for rho in np.linspace(950.0, 1050.0, 41):
        p, c = tait_pc(rho, 1000.0, 100.0, gamma, 3.0)
        assert p == tait_p(rho, 1000.0, 100.0, gamma, 3.0)
        assert c == tait_c(rho, 1000.0, 100.0, gamma)
