"""The pair-symmetric loops (each pair evaluated once) against the reference gather loops.

Given a solver state (Taylor-Green, a jet with inlet buffer and plate walls, a tank under
gravity), when the solver's half-list loops and the reference full-row loops run on the
same state, then gradients and rates agree to round-off; the plain flux conserves mass and
momentum to round-off over hundreds of steps; runs are bitwise reproducible, on 1 or 2
threads; the kernel-gradient correction satisfies sum_j w_j gradW~_ij = 0 and matches an
independent Python implementation, and its conservation drift stays within the measured
bound.
"""
import math

import numba
import numpy as np
import pytest

import sphale.api as sph
from sphale.boundaries.ghosts import update_ghost_gradients
from sphale.cases import get_case_module
from reference import _interact_gradients, _interact_sph_ale_reference
from sphale.fluxes.sph_ale import _slope, _tait_rho_near
from sphale.kernels import KAPPA, kernel_fac, kernel_w
from sphale.solver import FULL_SUPPORT
from sphale.neighbours import build_neighbours, full_list, plan_blocks
from sphale.physics.eos import tait_p, tait_rho
from sphale.kernels.pair import kernel_pair
from sphale.reconstruction.limiters import LIMITER_NAMES, limited_slope
from sphale.riemann import riemann_solve
from sphale.riemann.ids import RIEMANN_NAMES
from sphale.solver import Solver


def make(name, overrides, steps=2):
    cfg = sph.load_case(name, overrides)
    solver = Solver(cfg, get_case_module(cfg.case.template))
    state = solver.initial_state()
    for _ in range(steps):
        solver.step(state, solver.stable_dt(state))
    return solver, state


def rel(a, b):
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def new_rates(solver, state):
    """The solver's rates of stage 0 at the current state (pair-symmetric loops)."""
    pa = state.particles
    solver.update_primitives(pa)
    solver.select_pairs(pa)
    solver.rates(pa, 0)
    n = pa.n_real
    k = solver.work.k
    return {"w": k["w"][0, 0, :n].copy(), "m": k["m"][0, 0, :n].copy(), "mv": k["mv"][0][:, :n].copy(),
            "m_in": solver.work.m_in[0, :n].copy()}


def reference_rates(solver, state):
    """The reference gather loop on the equivalent full list, with the solver's gradients."""
    pa = state.particles
    n, cap, dim = pa.n_real, pa.capacity, pa.dim
    full = full_list(solver.pairs)
    out = [np.zeros(cap), np.zeros(cap), np.zeros((dim, cap)), np.zeros(cap)]
    wk = solver.work
    _interact_sph_ale_reference(n, solver.kid, solver.rs_id, solver.lim_id, pa.x, pa.h, pa.w, pa.rho, pa.v, pa.v0,
                                pa.kind, wk.grad_rho, wk.grad_v, full.ptr, full.idx, solver.rho0, solver.c0,
                                solver.gamma, solver.p0, solver.eta, solver.gravity, *out)
    return {"w": out[0][:n], "m": out[1][:n], "mv": out[2][:, :n], "m_in": out[3][:n]}


# ---------------------------------------------------------------------------
# Building blocks
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_half_list_expands_to_the_full_list(dim):
    rng = np.random.default_rng(dim)
    n = {1: 300, 2: 1500, 3: 2000}[dim]
    x = rng.random((dim, n))
    h = rng.uniform(0.01, 0.03, n) * (1 if dim < 3 else 3)
    n_query = n - 150
    full = build_neighbours(x, h, n_query, n, KAPPA, 0.01)
    half = build_neighbours(x, h, n_query, n, KAPPA, 0.01, half=True)
    assert half.half and half.n_interactions == full.n_pairs
    back = full_list(half)
    assert np.array_equal(back.ptr, full.ptr) and np.array_equal(back.idx, full.idx)


@pytest.mark.parametrize("max_blocks", [1, 4, 64])
def test_blocks_cover_every_pair_target(max_blocks):
    rng = np.random.default_rng(5)
    n = 5000
    x = rng.random((2, n))
    order = np.lexsort((x[0], np.floor(x[1] / 0.05)))  # roughly cell-sorted
    x = x[:, order]
    half = build_neighbours(x, np.full(n, 0.012), n, n, KAPPA, 0.0, half=True)
    bl = plan_blocks(half, max_blocks=max_blocks)
    assert bl.start[0] == 0 and bl.start[-1] == n and np.all(np.diff(bl.start) >= 0)
    assert bl.n_blocks & (bl.n_blocks - 1) == 0 and bl.n_blocks <= max_blocks
    for c in range(bl.n_blocks):
        rows = bl.off[c + 1] - bl.off[c]
        a, b = bl.start[c], bl.start[c + 1]
        for i in range(a, b):  # every partner j of block c's rows has a buffer row in block c
            nb = half.idx[half.ptr[i]:half.ptr[i + 1]]
            assert np.all(nb[nb < n] < a + rows)
        # first[c] is the lowest block whose buffer reaches into block c
        reach = bl.start[:c + 1] + np.diff(bl.off)[:c + 1]
        assert bl.first[c] == np.flatnonzero(reach > a)[0] if b > a else True


def test_kernel_pair_equals_the_kernels():
    for kid in (0, 1):
        for dim in (1, 2, 3):
            for r in np.linspace(0.0, 2.1, 97):
                w, fac = kernel_pair(kid, r, 1.3 * 1.0, dim)
                assert w == pytest.approx(kernel_w(kid, r, 1.3, dim), rel=1e-14, abs=1e-300)
                assert fac == pytest.approx(kernel_fac(kid, r, 1.3, dim), rel=1e-14, abs=1e-300)


def test_branch_free_minmod_is_the_minmod_bit_for_bit():
    rng = np.random.default_rng(0)
    vals = np.concatenate([rng.normal(size=2000) * 10.0 ** rng.integers(-300, 300, 2000),
                           [0.0, -0.0, 5e-324, -5e-324, 1.0, -1.0]])
    s = rng.permutation(np.concatenate([vals, vals]))
    d = rng.permutation(np.concatenate([vals, -vals]))
    for lim in LIMITER_NAMES.values():
        for a, b in zip(s, d):
            x, y = _slope(lim, a, b), limited_slope(lim, a, b)
            assert x == y and math.copysign(1, x) == math.copysign(1, y) or x == y == 0.0


def test_interface_density_to_round_off():
    rng = np.random.default_rng(1)
    rho0, c0, gamma, p0 = 1000.0, 10.0, 7.0, 0.0
    for spread in (1e-8, 1e-4, 1e-2, 0.2):
        for _ in range(500):
            guess = rho0 * (1.0 + rng.uniform(-0.05, 0.05))
            p = tait_p(guess * (1.0 + rng.uniform(-spread, spread)), rho0, c0, gamma, p0)
            exact = tait_rho(p, rho0, c0, gamma, p0)
            assert abs(_tait_rho_near(p, guess, rho0, c0, gamma, p0) - exact) <= 4e-16 * exact
    # another gamma: the exact formula
    assert _tait_rho_near(5.0, 1000.0, rho0, c0, 1.4, p0) == tait_rho(5.0, rho0, c0, 1.4, p0)


# ---------------------------------------------------------------------------
# Against the reference loops
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name,overrides", [
    ("taylor-green", {"taylor_green.n": 30}),
    ("taylor-green-3d", {"taylor_green.n": 8}),
    ("hydrostatic", {"discretisation.dx": 0.05}),
])
def test_gradients_equal_the_gather_loop(name, overrides):
    solver, state = make(name, overrides)
    pa = state.particles
    n, cap, dim = pa.n_real, pa.capacity, pa.dim
    full = full_list(solver.pairs)
    gr, gv, b, sh, det = np.zeros((dim, cap)), np.zeros((dim, dim, cap)), np.zeros((dim, cap)), np.zeros(cap), \
        np.zeros(cap)
    _interact_gradients(n, solver.kid, pa.x, pa.h, pa.w, pa.rho, pa.v, full.ptr, full.idx, solver.det_min,
                        gr, gv, b, sh, det)
    update_ghost_gradients(n, pa.n_ghost, pa.src, pa.ga, pa.kind, pa.rho, solver.gravity, solver.rho0, solver.c0,
                            solver.gamma, gr, gv)
    solver.gradients(pa)
    wk = solver.work
    nt = pa.n_total
    assert rel(wk.grad_rho[:, :nt], gr[:, :nt]) < 1e-12
    assert rel(wk.grad_v[..., :nt], gv[..., :nt]) < 1e-12
    assert rel(wk.shepard[:n], sh[:n]) < 1e-13
    assert np.abs(wk.b[:, :n] - b[:, :n]).max() < 1e-12 * np.abs(b[:, :n]).max() + 1e-13 / solver.h0
    assert np.abs(wk.det_m[:n] - det[:n]).max() < 1e-12 * np.abs(det[:n]).max()
    w0 = np.array([kernel_w(solver.kid, 0.0, hh, dim) for hh in pa.h[:n]])
    assert rel(wk.shepard_nb[:n] + pa.w[:n] * w0, sh[:n]) < 1e-13


@pytest.mark.parametrize("riemann", sorted(RIEMANN_NAMES))
@pytest.mark.parametrize("limiter", sorted(LIMITER_NAMES))
def test_taylor_green_rates_equal_the_reference_loop(riemann, limiter):
    solver, state = make("taylor-green", {"taylor_green.n": 24, "scheme.riemann": riemann,
                                          "scheme.limiter": limiter}, steps=3)
    new = new_rates(solver, state)
    ref = reference_rates(solver, state)
    for key in ("w", "m", "mv"):
        assert rel(new[key], ref[key]) < 1e-12, key


@pytest.mark.parametrize("name,overrides", [
    # inlet buffer (kind 1, zero rates, m_in accounting), plate wall ghosts (no mass flux)
    ("jet-plate", {"discretisation.dx": 0.006, "jet.plate_half_length": 0.06}),
    # mirror walls with the hydrostatic offset, gravity
    ("hydrostatic", {"discretisation.dx": 0.05}),
    ("taylor-green-3d", {"taylor_green.n": 8}),
])
def test_special_rules_equal_the_reference_loop(name, overrides):
    solver, state = make(name, overrides, steps=4)
    pa = state.particles
    new = new_rates(solver, state)
    ref = reference_rates(solver, state)
    for key in ("w", "m", "mv"):
        assert rel(new[key], ref[key]) < 1e-12, key
    kind = pa.kind[:pa.n_real]
    if (kind == 1).any():
        assert np.all(new["m"][kind == 1] == 0.0) and np.all(new["mv"][:, kind == 1] == 0.0)
        assert np.abs(ref["m_in"]).max() > 0.0
        assert rel(new["m_in"], ref["m_in"]) < 1e-12


# ---------------------------------------------------------------------------
# Conservation and determinism
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("overrides", [{}, {"scheme.riemann": "acoustic", "scheme.corrections": []}])
def test_periodic_box_conserves_mass_and_momentum_to_round_off(overrides):
    solver, state = make("taylor-green", {"taylor_green.n": 20, **overrides}, steps=0)
    pa = state.particles
    m0 = pa.real("m").sum()
    q0 = pa.real("mv").sum(axis=1)
    for _ in range(300):
        solver.step(state, solver.stable_dt(state))
    assert abs(pa.real("m").sum() - m0) / m0 < 1e-13
    assert np.abs(pa.real("mv").sum(axis=1) - q0).max() / (m0 * 1.0) < 1e-13


def _run(n_steps, threads, overrides=None):
    old = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        solver, state = make("taylor-green", {"taylor_green.n": 40, **(overrides or {})}, steps=n_steps)
    finally:
        numba.set_num_threads(old)
    return state.particles


@pytest.mark.parametrize("overrides", [None, {"scheme.corrections": ["motion", "gradient"]}])
def test_runs_are_bitwise_reproducible_on_any_thread_count(overrides):
    a = _run(20, 1, overrides)
    b = _run(20, 1, overrides)
    c = _run(20, min(2, numba.config.NUMBA_NUM_THREADS), overrides)
    for name in ("x", "m", "mv", "w"):
        assert np.array_equal(a.real(name), b.real(name)), name
        assert np.array_equal(a.real(name), c.real(name)), name


# ---------------------------------------------------------------------------
# Kernel-gradient correction
# ---------------------------------------------------------------------------
def dot(a, b):
    acc = 0.0
    for u, v in zip(a, b):
        acc += u * v
    return acc


def _interface(s, pa, i, j):
    """Interface state of the pair (i, j) along n = (x_j - x_i)/r: (p*, u*, rho_E, v_E)."""
    dim = pa.dim
    wk = s.work
    x, rho, v, v0, kind = pa.x, pa.rho, pa.v, pa.v0, pa.kind
    e = x[:dim, j] - x[:dim, i]
    nn = e * (1.0 / float(np.sqrt(e @ e)))
    v_l, v_r = np.zeros(dim), np.zeros(dim)
    delta = rho[j] - rho[i]
    rho_l = rho[i] + 0.5 * limited_slope(s.lim_id, dot(wk.grad_rho[:dim, i], e), delta)
    rho_r = rho[j] - 0.5 * limited_slope(s.lim_id, dot(wk.grad_rho[:dim, j], e), delta)
    for a in range(dim):
        d = v[a, j] - v[a, i]
        v_l[a] = v[a, i] + 0.5 * limited_slope(s.lim_id, dot(wk.grad_v[a, :dim, i], e), d)
        v_r[a] = v[a, j] - 0.5 * limited_slope(s.lim_id, dot(wk.grad_v[a, :dim, j], e), d)
    u_l, u_r = dot(v_l, nn), dot(v_r, nn)
    rs = 0 if kind[j] == 3 else s.rs_id
    p_s, u_s = riemann_solve(rs, rho_l, u_l, tait_p(rho_l, s.rho0, s.c0, s.gamma, s.p0), rho_r, u_r,
                             tait_p(rho_r, s.rho0, s.c0, s.gamma, s.p0), s.rho0, s.c0, s.gamma, s.p0, s.eta)
    v0ij = 0.5 * (v0[:dim, i] + v0[:dim, j])
    # the same sums, in the same order, as the loops: the upwind choice is tie-sensitive
    tang = (v_l - u_l * nn) if u_s >= dot(v0ij, nn) else (v_r - u_r * nn)
    return p_s, u_s, tait_rho(p_s, s.rho0, s.c0, s.gamma, s.p0), u_s * nn + tang


def _corrected_python(solver, state):
    """A plain-Python gather with gradW~_ij = gradW_ij - W_ij b_i / S'_i (independent of the loops).

    A pair of real particles has one interface state, that of the orientation (lower index,
    higher index): at an exact tie u* = v0_ij.n of the upwind test, each row of a gather would
    otherwise take its own side's tangential velocity (the still tank has such ties).
    """
    pa = state.particles
    s = solver
    n, dim = pa.n_real, pa.dim
    full = full_list(s.pairs)
    wk = s.work
    x, h, w, rho, v0, kind = pa.x, pa.h, pa.w, pa.rho, pa.v0, pa.kind
    out_m, out_mv, out_w = np.zeros(n), np.zeros((dim, n)), np.zeros(n)
    zero_sum = np.zeros((dim, n))
    for i in range(n):
        if kind[i] != 0:
            continue
        for j in full.idx[full.ptr[i]:full.ptr[i + 1]]:
            e = x[:dim, j] - x[:dim, i]
            r = float(np.sqrt(e @ e))
            hij = 0.5 * (h[i] + h[j])
            if r == 0.0 or r >= KAPPA * hij:
                continue
            nn = e * (1.0 / r)
            grad = -kernel_fac(s.kid, r, hij, dim) * e  # grad_i W_ij
            # no correction without a full support (the free surface keeps the plain gradient)
            full_i = wk.shepard[i] >= FULL_SUPPORT
            beta_b = kernel_w(s.kid, r, hij, dim) / wk.shepard_nb[i] * wk.b[:dim, i] if full_i else 0.0 * grad
            gt = grad - beta_b
            zero_sum[:, i] += w[j] * gt
            if j < i:
                p_s, u_s, rho_e, v_e = _interface(s, pa, j, i)
                u_s = -u_s
            else:
                p_s, u_s, rho_e, v_e = _interface(s, pa, i, j)
            v0ij = 0.5 * (v0[:dim, i] + v0[:dim, j])
            # (v_E - v0_ij).gradW~ with v_E.n = u* exactly (the still-water cases are sensitive to it)
            mflux = 0.0 if kind[j] == 3 else rho_e * ((u_s - dot(v0ij, nn)) * (grad @ nn) - (v_e - v0ij) @ beta_b)
            out_m[i] += w[j] * mflux
            out_mv[:, i] += w[j] * (v_e * mflux + p_s * gt)
            out_w[i] += w[j] * (v0[:dim, j] - v0[:dim, i]) @ gt
    wi = w[:n]
    return -2 * wi * out_m, -2 * wi * out_mv + wi * rho[:n] * s.gravity[:, None], wi * out_w, zero_sum


@pytest.mark.parametrize("name,overrides", [
    ("taylor-green", {"taylor_green.n": 12}),
    ("hydrostatic", {"discretisation.dx": 0.1}),
])
def test_corrected_gradient_flux_equals_a_python_gather(name, overrides):
    solver, state = make(name, {**overrides, "scheme.corrections": ["gradient"]}, steps=3)
    assert solver.grad_corr
    new = new_rates(solver, state)
    dm, dmv, dw, zero_sum = _corrected_python(solver, state)
    pa = state.particles
    fluid = (pa.kind[:pa.n_real] == 0) & (solver.work.shepard[:pa.n_real] >= FULL_SUPPORT)
    if name == "hydrostatic":
        assert (~fluid).any()  # a free surface: particles left uncorrected
    # sum_j w_j gradW~_ij = 0 with a full support: the correction's defining property
    scale = np.abs(solver.work.b[:pa.dim, :pa.n_real]).max()
    assert np.abs(zero_sum[:, fluid]).max() < 1e-12 * max(scale, 1.0 / solver.h0)
    assert rel(new["m"], dm) < 1e-10
    assert rel(new["mv"], dmv) < 1e-10
    assert rel(new["w"], dw) < 1e-10


def test_corrected_gradient_conservation_drift_is_bounded():
    """The correction breaks the pair antisymmetry: mass and momentum drift (docs/method.md, "Corrections").

    Measured on Taylor-Green (periodic, t = 0.6 s, motion + gradient corrections), relative
    mass drift and momentum drift over m0 U:

    ======  =====  ==========  ==============
    n       steps  mass drift  momentum drift
    ======  =====  ==========  ==============
    20      200    +6.8e-3     7.9e-6
    30      300    +5.0e-3     3.5e-7
    ======  =====  ==========  ==============

    (gradient correction alone, n = 20: 2.5e-3 and 1.6e-6, since the correction is limited to
    particles with a full support; before that, 5.3e-3 and 1.1e-5). The bounds are about twice
    the n = 20 values; the plain gradient conserves both to round-off (test above).
    """
    solver, state = make("taylor-green", {"taylor_green.n": 20, "scheme.corrections": ["motion", "gradient"]},
                         steps=200)
    c = solver.conservation(state)
    assert 1e-4 < abs(c["mass_drift"]) < 1.4e-2
    assert c["momentum_drift"] < 1.7e-5


# ---------------------------------------------------------------------------
# The vectorised flux loop against the scalar one
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name,overrides", [
    ("taylor-green", {"taylor_green.n": 24}),
    ("taylor-green", {"taylor_green.n": 24, "scheme.riemann": "acoustic", "discretisation.kernel": "cubic_spline"}),
    ("taylor-green-3d", {"taylor_green.n": 8}),  # rows longer than one batch of 64 pairs
    ("jet-plate", {"discretisation.dx": 0.006, "jet.plate_half_length": 0.06}),  # inlet, wall ghosts
])
@pytest.mark.parametrize("spread", [0.0, 0.04])
def test_batched_flux_loop_equals_the_scalar_loop(name, overrides, spread):
    """Given a state (with ``spread``: densities perturbed by up to 4 %, so that some pairs fail
    the two-step Halley test and take the exact rule), when the batched and the scalar flux
    loops sum the same pairs, then the block buffers agree to round-off."""
    from sphale.fluxes.sph_ale import (interact_sph_ale_batched, interact_sph_ale_pairs, batched_supported,
                                       flux_columns)
    solver, state = make(name, overrides, steps=2)
    pa = state.particles
    n = pa.n_real
    if spread:
        rng = np.random.default_rng(3)
        pa.rho[:n] *= 1.0 + spread * rng.uniform(-1.0, 1.0, n)
        pa.p[:n] = tait_p(pa.rho[:n], solver.rho0, solver.c0, solver.gamma, solver.p0)
    solver.sync_ghosts(pa)
    solver.gradients(pa)
    assert batched_supported(solver.kid, solver.rs_id, solver.lim_id, solver.gamma, solver.grad_corr)
    wk, bl = solver.work, solver.blocks
    bufs = [np.zeros((bl.n_rows, flux_columns(pa.dim))) for _ in range(2)]
    interact_sph_ale_pairs(n, solver.kid, solver.rs_id, solver.lim_id, False, KAPPA, pa.x, pa.h, pa.w, pa.rho,
                            pa.v, pa.v0, pa.kind, wk.grad_rho, wk.grad_v, wk.b, wk.shepard_nb, solver.pairs.ptr,
                            solver.pairs.idx, bl.start, bl.off, solver.rho0, solver.c0, solver.gamma, solver.p0,
                            solver.eta, bufs[0])
    interact_sph_ale_batched(n, solver.kid, solver.low_dissipation, KAPPA, pa.x, pa.h, pa.w, pa.rho, pa.v, pa.v0,
                              pa.kind, wk.grad_rho, wk.grad_v, solver.pairs.ptr, solver.pairs.idx, bl.start, bl.off,
                              solver.rho0, solver.c0, solver.p0, solver.eta, bufs[1])
    scale = np.abs(bufs[0]).max(axis=0)
    scale[scale == 0.0] = 1.0
    assert (np.abs(bufs[1] - bufs[0]).max(axis=0) / scale).max() < 1e-13
