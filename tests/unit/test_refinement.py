"""HAPR building blocks: zones, the configuration, per-level neighbour lists, roles, daughters."""
import numpy as np
from pathlib import Path
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sphale.api as sph
from sphale.config.schema import ConfigError
from sphale.kernels import KAPPA
from sphale.neighbours import build_level_neighbours, build_neighbours, full_list, level_ranges, rows_subset
from sphale.particles.arrays import DORMANT, FLUID, GUARD, HYBRID, NO_PARENT, ROLE_DORMANT, ROLE_GUARD, SPH
from sphale.refinement.zones import Zone, level_distance, nesting_violation
from sphale.solver import Solver
from sphale.simulation import Simulation


#: a generic still-water case (tests/data): the overrides give its blocks and walls
STILL = str(Path(__file__).resolve().parents[1] / "data" / "still_water.toml")


class Z:  # a [[refinement.zones]] entry
    def __init__(self, **kw):
        self.shape = kw.pop("shape")
        self.level = kw.pop("level", 1)
        for k in ("point", "normal", "min", "max", "center", "radius"):
            setattr(self, k, kw.pop(k, None))


# ---------------------------------------------------------------------- zones
@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=1, max_size=40))
def test_box_signed_distance_is_exact(pts):
    """Against the distance to a dense sampling of the boundary (outside: the distance; inside: minus
    the distance to the nearest face)."""
    z = Zone.from_section(Z(shape="box", min=[-1.0, -0.5], max=[1.0, 0.5]))
    x = np.array(pts, float).T
    d = z.signed_distance(x)
    s = np.linspace(0, 1, 2001)
    edge = np.concatenate([np.stack([-1 + 2 * s, -0.5 + 0 * s]), np.stack([-1 + 2 * s, 0.5 + 0 * s]),
                           np.stack([-1 + 0 * s, -0.5 + s]), np.stack([1 + 0 * s, -0.5 + s])], axis=1)
    dist = np.sqrt(((x[:, :, None] - edge[:, None, :]) ** 2).sum(axis=0)).min(axis=1)
    inside = (np.abs(x[0]) < 1) & (np.abs(x[1]) < 0.5)
    np.testing.assert_allclose(d, np.where(inside, -dist, dist), atol=1.5e-3)


def test_half_space_sphere_and_union():
    hs = Zone.from_section(Z(shape="half_space", point=[0.0, 1.0], normal=[0.0, -2.0]))
    np.testing.assert_allclose(hs.signed_distance(np.array([[0.3, 5.0], [0.0, 3.0]])), [-1.0, 2.0])
    sp = Zone.from_section(Z(shape="sphere", center=[1.0, 1.0, 1.0], radius=0.5, level=2))
    np.testing.assert_allclose(sp.signed_distance(np.array([[1.0, 2.0], [1.0, 1.0], [1.0, 1.0]])), [-0.5, 0.5])
    zones = [hs, Zone.from_section(Z(shape="box", min=[2.0, 2.0], max=[3.0, 3.0]))]
    d = level_distance(zones, 1, np.array([[0.0, 2.5], [3.0, 2.5]]))
    np.testing.assert_allclose(d, [2.0, -0.5])
    assert np.isinf(level_distance(zones, 2, np.zeros((2, 1))))[0]


def test_nesting_of_zones():
    outer = Zone.from_section(Z(shape="box", min=[0.0, 0.0], max=[1.0, 1.0]))
    inner = Zone.from_section(Z(shape="box", min=[0.3, 0.3], max=[0.7, 0.7], level=2))
    assert nesting_violation([outer, inner], 2, 0.2) is None
    assert nesting_violation([outer, inner], 2, 0.35) == 1
    h1 = Zone.from_section(Z(shape="half_space", point=[0.0, 1.0], normal=[0.0, -1.0]))
    h2 = Zone.from_section(Z(shape="half_space", point=[0.0, 0.5], normal=[0.0, -1.0], level=2))
    assert nesting_violation([h1, h2], 2, 0.4) is None
    assert nesting_violation([h1, h2], 2, 0.6) == 1


# ---------------------------------------------------------------------- configuration
BOX = {"shape": "box", "min": [-0.06, -0.01], "max": [0.06, 0.045], "level": 1}


@pytest.mark.parametrize("over, key", [
    ({"refinement.zones": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 1.0]}]}, "refinement.zones.0.min"),
    ({"refinement.levels": 5}, "refinement.levels"),
    ({"refinement.zones": [{**BOX, "level": 2}]}, "refinement.zones.0.level"),
    ({"refinement.levels": 2, "refinement.zones": [BOX]}, "refinement.levels"),
    ({"refinement.zones": [{"shape": "sphere", "center": [0.0, 0.0]}]}, "refinement.zones.0.radius"),
    ({"refinement.zones": [{"shape": "sphere", "center": [0.0, 0.0], "radius": 0.01, "normal": [0.0, 1.0]}]},
     "refinement.zones.0.normal"),
    ({"refinement.zones": [{"shape": "half_space", "point": [0.0, 0.0], "normal": [0.0, 0.0]}]},
     "refinement.zones.0.normal"),
    ({"refinement.guard_width": 0.5}, "refinement.guard_width"),
    ({"refinement.interpolation": "sph"}, "refinement.interpolation"),
    # narrower than its guard and hybrid bands at B/10
    ({"refinement.zones": [{"shape": "box", "min": [-0.01, 0.0], "max": [0.01, 0.02]}]}, "refinement.zones.0"),
    # a level-2 zone reaching the boundary of the level-1 zone
    ({"refinement.levels": 2, "refinement.zones": [BOX, {**BOX, "level": 2}]}, "refinement.zones.1"),
    # per-level sub-cycling is an explicit Runge-Kutta scheme
    ({"refinement.zones": [BOX], "refinement.time_stepping": "per_level", "time.integrator": "dts"},
     "refinement.time_stepping"),
])
def test_bad_refinement_is_refused_with_its_key(over, key):
    with pytest.raises(ConfigError) as e:
        sph.load_case("jet-plate", {"discretisation.dx": 0.003, **over})
    assert e.value.key == key, str(e.value)


def test_zone_outside_the_flow_is_refused_before_compute():
    cfg = sph.load_case("jet-plate", {"discretisation.dx": 0.003, "refinement.zones": [
        {"shape": "sphere", "center": [3.0, 3.0], "radius": 0.1}]})
    with pytest.raises(ConfigError) as e:
        Solver(cfg, __import__("sphale.cases.jet_plate", fromlist=["x"])).initial_state()
    assert e.value.key == "refinement.zones.0"


def test_jet_refine_below_adds_the_zone_once_and_show_prints_it(tmp_path):
    cfg = sph.load_case("jet-plate", {"discretisation.dx": 0.003, "jet.refine_below": 0.051})
    z = cfg.refinement.zones
    assert len(z) == 1 and z[0].shape == "half_space" and z[0].level == 1
    np.testing.assert_allclose(z[0].point, [0.0, 0.051])
    np.testing.assert_allclose(z[0].normal, [0.0, -1.0])
    again = sph.load_case("jet-plate", {**cfg.flat(), "refinement.zones": [dict(zz) for zz in
                                                                          cfg.model_dump()["refinement"]["zones"]]})
    assert len(again.refinement.zones) == 1
    text = sph.show("jet-plate", {"discretisation.dx": 0.003, "jet.refine_below": 0.051})
    # the zone is derived: shown commented out, derived again when the file loads
    assert "# [[refinement.zones]]" in text and '# shape = "half_space"' in text
    saved = tmp_path / "shown.toml"
    saved.write_text(text)  # `sphale show` output is a valid case file
    back = sph.load_case(str(saved))
    assert back.refinement.zones == cfg.refinement.zones


# ---------------------------------------------------------------------- neighbours per level
def test_level_lists_hold_same_level_pairs_only_and_all_of_them():
    rng = np.random.default_rng(3)
    n0, n1, ng = 300, 500, 60
    x = np.concatenate([rng.uniform(0, 1, (2, n0)), rng.uniform(0, 1, (2, n1)), rng.uniform(-0.1, 1.1, (2, ng))],
                       axis=1)
    level = np.concatenate([np.zeros(n0), np.ones(n1), rng.integers(0, 2, ng)]).astype(np.int8)
    h = np.where(level == 0, 0.04, 0.02)
    active = np.ones(n0 + n1, bool)
    active[n0 + 450:] = False  # the last 50 of level 1 are dormant
    ranges = level_ranges(level, active, n0 + n1)
    assert ranges == [(0, 0, n0, n0), (1, n0, n0 + 450, n0 + n1)]
    skins = [0.01, 0.005]
    nl = full_list(build_level_neighbours(x, h, level, n0 + n1, n0 + n1 + ng, ranges, KAPPA, skins))
    n = n0 + n1
    for i in range(n):
        row = set(nl.idx[nl.ptr[i]:nl.ptr[i + 1]].tolist())
        if not active[i]:
            assert not row
            continue
        d = np.sqrt(((x - x[:, i:i + 1]) ** 2).sum(axis=0))
        cand = (level == level[i]) & (d < KAPPA * 0.5 * (h + h[i]) + skins[level[i]])
        cand[i] = False
        cand[:n] &= active
        assert row == set(np.flatnonzero(cand).tolist()), i


def test_rows_subset_keeps_one_levels_rows_entry_for_entry():
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 1, (2, 300))
    level = np.repeat(np.array([0, 1], np.int8), [120, 180])
    h = np.where(level == 0, 0.04, 0.02)
    ranges = level_ranges(level, np.ones(300, bool), 300)
    nl = build_level_neighbours(x, h, level, 300, 300, ranges, KAPPA, [0.01, 0.005])
    for l, a, d, _ in ranges:
        sub = rows_subset(nl, a, d)
        rows = np.diff(sub.ptr)
        assert rows[:a].sum() == 0 and rows[d:].sum() == 0
        assert np.array_equal(rows[a:d], np.diff(nl.ptr)[a:d])
        assert np.array_equal(sub.idx, nl.idx[nl.ptr[a]:nl.ptr[d]]) and sub.n_pairs == nl.ptr[d] - nl.ptr[a]


def test_a_levels_block_plan_covers_its_rows_and_gives_the_full_plans_sums():
    """Per-level steps plan their blocks over the level's rows only (plan_blocks(rows=...)): the
    per-particle passes then visit those rows, and each row's gradient sums are the full plan's."""
    from sphale.neighbours.cell_list import plan_blocks
    from sphale.reconstruction.gradients import gradient_columns, interact_gradients_batched, update_gradients

    rng = np.random.default_rng(3)
    n = 3000
    level = np.repeat(np.array([0, 1], np.int8), [1000, 2000])
    x = rng.uniform(0, 1, (2, n))
    for l in (0, 1):  # cell-sorted within each level, as a build leaves them
        s = np.flatnonzero(level == l)
        x[:, s] = x[:, s[np.lexsort((x[0, s], np.floor(x[1, s] / 0.05)))]]
    h = np.where(level == 0, 0.03, 0.015)
    w, rho, v = np.full(n, 1e-3), rng.uniform(990, 1010, n), rng.normal(size=(2, n))
    ranges = level_ranges(level, np.ones(n, bool), n)
    nl = build_level_neighbours(x, h, level, n, n, ranges, KAPPA, [0.0, 0.0], half=True)

    def grads(sub, bl):
        buf = np.zeros((bl.n_rows, gradient_columns(2)))
        interact_gradients_batched(n, 1, KAPPA, x, h, w, rho, v, sub.ptr, sub.idx, bl.start, bl.off, buf)
        out = [np.full((2, n), np.nan), np.full((2, 2, n), np.nan), np.full((2, n), np.nan), np.full(n, np.nan),
               np.full(n, np.nan), np.full(n, np.nan)]
        update_gradients(n, 1, h, w, 0.0, bl.start, bl.off, bl.first, buf, *out)
        return out

    for l, a, d, b in ranges:
        sub = rows_subset(nl, a, d)
        bl = plan_blocks(sub, rows=(a, b))
        assert bl.start[0] == a and bl.start[-1] == b and np.all(np.diff(bl.start) >= 0)
        assert bl.n_rows < n  # no buffer rows for the other level
        mine, full = grads(sub, bl), grads(sub, plan_blocks(sub))
        for p, q in zip(mine, full):
            assert np.all(np.isnan(p[..., :a])) and np.all(np.isnan(p[..., b:]))  # other rows untouched
            np.testing.assert_allclose(p[..., a:b], q[..., a:b], rtol=1e-12, atol=1e-12)


def test_one_level_list_is_the_plain_list():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, (2, 400))
    h = np.full(400, 0.03)
    level = np.zeros(400, np.int8)
    a = build_neighbours(x, h, 350, 400, KAPPA, 0.01, half=True)
    b = build_level_neighbours(x, h, level, 350, 400, level_ranges(level, np.ones(350, bool), 350), KAPPA, [0.01])
    assert np.array_equal(a.ptr, b.ptr) and np.array_equal(a.idx, b.idx)


# ---------------------------------------------------------------------- roles and daughters
def _refined_state(zone, extra=None):
    """A still square of water (no gravity) with one zone, after the initial refinement."""
    over = {"fluid.c0": 20.0, "discretisation.dx": 0.05, "time.t_end": 0.1,
            "fluid_blocks": [{"min": [0.0, 0.0], "max": [2.0, 2.0]}],
            "refinement.zones": [zone], **(extra or {})}
    cfg = sph.load_case(STILL, over)
    sim = Simulation(cfg)
    solver = sim.solver_cls(cfg, sim.case_module)
    return cfg, solver, solver.initial_state()


def _disordered_rates(zone, extra, seed):
    """:func:`_refined_state` with every particle moved by up to a tenth of its spacing (a
    disordered tiling), rebuilt, and its first stage's rates (the motion correction in work.dv0)."""
    cfg, solver, state = _refined_state(zone, extra)
    pa = state.particles
    n = pa.n_real
    rng = np.random.default_rng(seed)
    pa.x[:, :n] += 0.1 * 0.05 * (0.5 ** pa.level[:n]) * rng.uniform(-1.0, 1.0, (2, n))
    solver.rebuild(state)
    solver.levels.state_changed()
    solver.rates(pa, 0)
    return cfg, solver, state


def test_daughters_on_the_fixed_pattern_with_their_links():
    cfg, solver, state = _refined_state({"shape": "box", "min": [0.6, 0.6], "max": [1.4, 1.4]})
    pa = state.particles
    n = pa.n_real
    mothers = np.flatnonzero(pa.level[:n] == 0)
    dau = np.flatnonzero(pa.level[:n] == 1)
    gid_at = {int(g): i for i, g in enumerate(pa.gid[:n])}
    refined = {int(p) for p in pa.parent[dau]}
    assert len(dau) == 4 * len(refined) and np.all(pa.parent[mothers] == NO_PARENT)
    dx = 0.05
    for m_gid in list(refined)[:50]:
        m = gid_at[m_gid]
        mine = dau[pa.parent[dau] == m_gid]
        off = np.round((pa.x[:, mine] - pa.x[:, m:m + 1]) / (dx / 4), 12)
        assert sorted(map(tuple, off.T.tolist())) == [(-1, -1), (-1, 1), (1, -1), (1, 1)]
        # the family's mass is the mother's; the volumes those of the interpolated densities
        assert pa.m[mine].sum() == pytest.approx(pa.m[m], rel=1e-14)
        np.testing.assert_allclose(pa.w[mine], pa.m[mine] / pa.rho[mine], rtol=1e-14)
        np.testing.assert_allclose(pa.w[mine], pa.w[m] / 4, rtol=1e-3)
        np.testing.assert_allclose(pa.h[mine], pa.h[m] / 2, rtol=1e-14)
    # the mothers refined are those within the creation band of the zone
    hp = solver.levels.hapr
    d = hp.distance(1, pa.x[:, mothers])
    assert {int(g) for g in pa.gid[mothers][d < hp.creation_width(1)]} == refined


def test_roles_follow_the_bands():
    cfg, solver, state = _refined_state({"shape": "box", "min": [0.6, 0.6], "max": [1.4, 1.4]})
    pa = state.particles
    n = pa.n_real
    hp = solver.levels.hapr
    x = pa.x_ref[:, :n]
    lv, role, kind = pa.level[:n], pa.role[:n], pa.kind[:n]
    d = hp.distance(1, x)
    fine, coarse = lv == 1, lv == 0
    assert np.all(role[fine & (d > hp.hw * hp.reach[1])] == ROLE_GUARD)
    assert np.all(role[fine & (d > 0) & (d <= hp.hw * hp.reach[1])] == HYBRID)
    assert np.all(role[fine & (d <= 0)] == SPH)
    assert np.all(role[coarse & (d >= 0)] == SPH)
    assert np.all(role[coarse & (d < 0) & (d > -hp.gw * hp.reach[0])] == ROLE_GUARD)
    assert np.all(role[coarse & (d <= -hp.gw * hp.reach[0])] == ROLE_DORMANT)
    assert np.all(kind[role == ROLE_GUARD] == GUARD) and np.all(kind[role == ROLE_DORMANT] == DORMANT)
    assert np.all(kind[(role == SPH) | (role == HYBRID)] == FLUID)
    # the interpolated fields of the still water: uniform to round-off
    solver.rates(pa, 0)
    np.testing.assert_allclose(pa.rho[:n], cfg.fluid.rho0, rtol=1e-12)
    assert np.abs(pa.v[:, :n]).max() < 1e-12
    # the material particles tile the water once: the fine the zone, the coarse the rest
    assert pa.w[:n][fine & (role == SPH)].sum() == pytest.approx(0.8 * 0.8, rel=1e-12)
    assert pa.w[:n][coarse & (role == SPH)].sum() == pytest.approx(4.0 - 0.64, rel=1e-12)
    assert pa.w[:n][solver.material(pa)].sum() == pytest.approx(4.0, rel=1e-12)


def test_a_new_mother_removes_stale_daughters_only():
    """Refining a mother removes the guard daughters in its cell that left the zone with the fine
    flow (their mother inside the zone), never those of the other mothers arriving with it (where
    mothers converge on the interface, their cells overlap: removing those lost mass)."""
    cfg, solver, state = _refined_state({"shape": "box", "min": [0.6, 0.6], "max": [1.4, 1.4]})
    pa = state.particles
    hp = solver.levels.hapr
    n = pa.n_real
    lv, role = pa.level[:n], pa.role[:n]
    stale = set(hp._stale_daughters(pa, 1).tolist())
    gid_at = {int(g): i for i, g in enumerate(pa.gid[:n])}
    guards = np.flatnonzero((lv == 1) & (role == ROLE_GUARD))
    assert guards.size > 0
    for i in guards:
        d_m = hp.distance(1, pa.x[:, [gid_at[int(pa.parent[i])]]])[0]
        assert (i in stale) == (not (0.0 <= d_m < hp.creation_width(1)))
    # a daughter whose mother went deep inside the zone becomes stale
    i = int(guards[0])
    m = gid_at[int(pa.parent[i])]
    pa.x[:, m] = [1.0, 1.0]
    assert i in set(hp._stale_daughters(pa, 1).tolist())


def test_plain_apr_has_no_hybrids():
    _, solver, state = _refined_state({"shape": "box", "min": [0.6, 0.6], "max": [1.4, 1.4]},
                                      {"refinement.hybrid_width": 0.0})
    assert solver.levels.hapr.census(state.particles)["n_hybrids"] == 0


@pytest.mark.parametrize("guard_motion", [True, False])
def test_guards_carry_the_motion_correction_of_their_own_level(guard_motion):
    """The correction of the guards' Lagrangian motion (the slides' HAPR-SPH-ALE-DTS): with the
    motion correction on, a guard moves with v0 = v_interp + alpha c0 h b_t, b = sum_j w_j grad W_ij
    over its own level's particles (brute force here) where its support is full, b_t its part
    along the band (the normal of the box zone's distance taken out: the free-surface rule at the
    band's far edge); off (``refinement.guard_motion = false``), with the interpolated velocity alone."""
    from sphale.kernels import kernel_fac, kernel_w
    from sphale.solver import FULL_SUPPORT

    cfg, solver, state = _disordered_rates({"shape": "box", "min": [0.6, 0.6], "max": [1.4, 1.4]},
                                           {"scheme.corrections": ["motion"], "refinement.guard_motion": guard_motion}, 7)
    pa = state.particles
    n = pa.n_real
    kind, lv = pa.kind[:n], pa.level[:n]
    checked = 0
    for g in np.flatnonzero(kind == GUARD):
        same = np.flatnonzero((lv == lv[g]) & (kind != DORMANT))
        d = pa.x[:, g:g + 1] - pa.x[:, same]
        r = np.sqrt((d * d).sum(axis=0))
        near = (r < KAPPA * pa.h[g]) & (same != g)
        sh = pa.w[g] * kernel_w(solver.kid, 0.0, pa.h[g], 2) + sum(
            pa.w[j] * kernel_w(solver.kid, rr, pa.h[g], 2) for j, rr in zip(same[near], r[near]))
        b = sum(pa.w[j] * kernel_fac(solver.kid, rr, pa.h[g], 2) * d[:, k]
                for k, (j, rr) in zip(np.flatnonzero(near), zip(same[near], r[near])))
        # the box's normal where the guard is, on its faces only: there the solver's central
        # difference is exact (corners and inner diagonals left out, with a margin)
        x = pa.x_ref[:, g]
        eps = 0.5 * 0.05 * 0.5 ** lv[g]
        out = (x < 0.6) | (x > 1.4)
        if out.any():
            k = int(np.flatnonzero(out)[0])
            if out.all() or min(abs(x[k] - 0.6), abs(x[k] - 1.4)) < 1.5 * eps or not (
                    0.6 + 1.5 * eps < x[1 - k] < 1.4 - 1.5 * eps):
                continue
        else:
            faces = np.concatenate([x - 0.6, 1.4 - x])
            k = int(np.argmin(faces))
            if np.sort(faces)[1] - faces[k] < 3.0 * eps:
                continue
        nrm = np.zeros(2)
        nrm[k % 2] = 1.0
        if not isinstance(b, np.ndarray):
            b = np.zeros(2)
        b = b - (b @ nrm) * nrm
        expect = solver.alpha * solver.c0 * pa.h[g] * b if (guard_motion and sh >= FULL_SUPPORT) else 0.0
        np.testing.assert_allclose(pa.v0[:, g] - pa.v[:, g], expect, rtol=1e-9, atol=1e-12)
        checked += bool(sh >= FULL_SUPPORT and np.abs(b).max() * pa.h[g] > 1e-3)
    assert checked > 20  # guards of both levels with full supports and a visible correction


def test_no_daughter_is_created_behind_a_wall():
    """A mother within dx/4 of the plate would put two of its daughters behind it (the box
    zone's 12 fluid wall crossings); they are moved along the normal to the fine level's wall
    distance dx_1/4, the other daughters stay on the Cartesian pattern."""
    cfg = sph.load_case("jet-plate", {"discretisation.dx": 0.003, "refinement.zones": [
        {"shape": "box", "min": [-0.06, -0.01], "max": [0.06, 0.045]}]})
    from sphale.cases import get_case_module
    solver = Solver(cfg, get_case_module(cfg.case.template))
    hapr = solver.levels.hapr
    assert hapr.walls  # the plate, given by the solver
    dx0 = 0.003
    mother = np.array([0.01, 0.1 * dx0])  # 0.1 dx above the plate (y = 0)
    pattern = np.array([[-1, -1, 1, 1], [-1, 1, -1, 1]], float)
    xd = mother[:, None] + 0.25 * dx0 * pattern
    counters = {}
    hapr._off_walls(xd, 1, counters)
    d_min = 0.25 * dx0 / 2
    assert np.allclose(xd[1, [0, 2]], d_min) and np.allclose(xd[1, [1, 3]], mother[1] + 0.25 * dx0)
    assert np.allclose(xd[0], mother[0] + 0.25 * dx0 * pattern[0]) and counters["daughters_off_walls"] == 2
    far = mother[:, None] + np.array([[0.0], [0.05]]) + 0.25 * dx0 * pattern
    before = far.copy()
    hapr._off_walls(far, 1, counters)
    assert np.array_equal(far, before) and counters["daughters_off_walls"] == 2


def test_guards_keep_their_mass_and_hybrids_their_volume():
    """The interpolated fields written into the targets: a guard (or dormant mother, chi = 0)
    keeps its mass and takes the volume of the interpolated density, as a Lagrangian particle
    does; a hybrid (chi > 0) keeps its own SPH volume and its mass follows the blended density.
    (A guard that kept its volume took on mass wherever the pressure rose along its way into the
    zone: RB jet B/10 -> B/20, mass balance -1.5e-3 against -4.7e-4, docs/validation.md.)"""
    from sphale.refinement.hapr import _apply_interpolated

    targets = np.array([0, 1, 2])
    chi = np.array([0.0, 0.5, 0.0])
    rho_i = np.array([1003.0, 1002.0, 998.0])
    v_i = np.array([[1.0, 2.0, 3.0], [0.5, -0.5, 0.0]])
    status = np.array([0, 0, 2], dtype=np.int8)  # the third: no donor in reach
    w = np.array([1e-4, 2e-4, 3e-4])
    rho = np.array([1000.0, 1000.0, 1000.0])
    m = w * rho
    v = np.zeros((2, 3))
    mv = m * v
    v0, p, misses = np.zeros((2, 3)), np.zeros(3), np.zeros(3, dtype=np.int8)
    w_before, m_before = w.copy(), m.copy()
    _apply_interpolated(targets, chi, rho_i, v_i, status, w, m, mv, rho, v, v0, p, True, 1000.0, 100.0, 7.0, 0.0,
                        True, misses)
    assert m[0] == m_before[0] and w[0] == pytest.approx(m_before[0] / 1003.0, rel=1e-15)
    assert rho[0] == pytest.approx(1003.0, rel=1e-15) and np.allclose(v[:, 0], [1.0, 0.5])
    assert w[1] == w_before[1] and m[1] == pytest.approx(w_before[1] * 1001.0, rel=1e-15)
    assert np.allclose(v[:, 1], [1.0, -0.25]) and np.allclose(v0[:, 1], v[:, 1])
    assert misses.tolist() == [0, 0, 1] and w[2] == w_before[2] and m[2] == m_before[2]


@pytest.mark.parametrize("motion", ["tangential", "free"])
def test_interface_particles_take_the_motion_correction_along_the_band(motion):
    """``refinement.interface_motion = "tangential"`` (jet-plate's default): the material and
    hybrid particles within a support of an interface keep only the part of their motion
    correction along it (here a half-space zone y <= 0.5: no y component); "free" leaves it
    whole; particles farther from the interface keep theirs whole either way."""
    cfg, solver, state = _disordered_rates({"shape": "half_space", "point": [0.0, 1.0], "normal": [0.0, -1.0]},
                                           {"scheme.corrections": ["motion"], "refinement.interface_motion": motion}, 3)
    assert cfg.refinement.interface_motion == motion
    pa = state.particles
    n = pa.n_real
    dv0 = solver.work.dv0[:, :n]
    y, lv, fluid = pa.x_ref[1, :n], pa.level[:n], pa.kind[:n] == FLUID
    reach = solver.levels.hapr.reach
    # the band: fine particles from a fine reach inside to the hybrid band's edge, coarse ones a
    # coarse reach outside (with margins, away from the free surface and the walls of the square)
    inner = (y > 0.3) & (y < 1.7) & (pa.x_ref[0, :n] > 0.3) & (pa.x_ref[0, :n] < 1.7)
    band = fluid & inner & (((lv == 1) & (y > 1.0 - reach[1] + 1e-9) & (y < 1.0 + reach[1] - 1e-9))
                            | ((lv == 0) & (y > 1.0 + 1e-9) & (y < 1.0 + reach[0] - 1e-9)))
    far = fluid & inner & (((lv == 1) & (y < 1.0 - 1.5 * reach[1])) | ((lv == 0) & (y > 1.0 + 1.5 * reach[0])))
    assert band.sum() > 20 and far.sum() > 20
    assert np.abs(dv0[1, far]).max() > 1e-3 * np.abs(dv0[:, far]).max() > 0.0  # a visible correction
    if motion == "tangential":
        np.testing.assert_allclose(dv0[1, band], 0.0, atol=1e-12 * np.abs(dv0).max())
        assert np.abs(dv0[0, band]).max() > 0.0
    else:
        assert np.abs(dv0[1, band]).max() > 1e-3 * np.abs(dv0[:, band]).max()


def test_templates_resolve_their_validated_refinement_choices():
    """Unset, ``refinement.interpolation`` and ``refinement.interface_motion`` take what each
    template was validated with (docs/validation.md): jet-plate MLS-1 and the band-only correction at
    its interfaces, taylor-green MLS-2 and the whole correction; a value set is kept."""
    box = [{"shape": "box", "min": [0.25, 0.25], "max": [0.75, 0.75]}]
    jet = sph.load_case("jet-plate", {"jet.refine_below": 0.021}).refinement
    tg = sph.load_case("taylor-green", {"refinement.zones": box}).refinement
    assert (jet.interpolation, jet.interface_motion) == ("mls", "tangential")
    assert (tg.interpolation, tg.interface_motion) == ("mls2", "free")
    set_ = sph.load_case("jet-plate", {"jet.refine_below": 0.021, "refinement.interface_motion": "free",
                                       "refinement.interpolation": "shepard"}).refinement
    assert (set_.interpolation, set_.interface_motion) == ("shepard", "free")
