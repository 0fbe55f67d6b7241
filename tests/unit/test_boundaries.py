"""Ghost particles (periodic images, mirror walls), inlets and outlets."""
import numpy as np
import pytest

from sphale.boundaries import Boundaries, MirrorWall, PeriodicBox
from sphale.boundaries.ghosts import make_ghosts
from sphale.boundaries.walls import box_walls, segment_wall
from sphale.boundaries.inlet_outlet import InletBox, apply_inlets, apply_outlets
from sphale.particles.arrays import FLUID, GHOST_PERIODIC, GHOST_WALL, INLET, ParticleArrays


def _particles(x, h=0.05):
    pa = ParticleArrays.empty(x.shape[0], x.shape[1])
    pa.add(x, 0.0, 0.01, 1000.0, 0.0, h)
    return pa


def _images(pa):
    g = slice(pa.n_real, pa.n_total)
    return pa.x_ref[:, g], pa.src[g], pa.kind[g]


@pytest.mark.parametrize("dim", [2, 3])
def test_periodic_images_cover_the_band_and_corners(dim):
    rng = np.random.default_rng(dim)
    x = rng.random((dim, 400))
    pa = _particles(x)
    r_g = 0.15
    make_ghosts(pa, Boundaries(periodic=PeriodicBox(np.zeros(dim), np.ones(dim), (True,) * dim)), r_g)
    xg, src, kind = _images(pa)
    assert np.all(kind == GHOST_PERIODIC)
    # each image is its source shifted by a lattice vector of the box
    shift = xg - x[:, src]
    assert np.allclose(shift, np.round(shift))
    # expected count: every combination of shifts that lands within r_g of the box
    expected = 0
    for s in np.array(np.meshgrid(*([[-1, 0, 1]] * dim), indexing="ij")).reshape(dim, -1).T:
        if not s.any():
            continue
        y = x + s[:, None]
        expected += int(np.all((y > -r_g) & (y < 1 + r_g), axis=0).sum())
    assert src.size == expected


def test_mirror_wall_reflects_and_respects_segment_extent():
    rng = np.random.default_rng(1)
    x = np.stack([rng.uniform(-1, 1, 500), rng.uniform(0, 0.5, 500)])
    pa = _particles(x)
    walls = segment_wall([-0.5, 0.0], [0.5, 0.0], fluid_side=(0.0, 1.0))
    make_ghosts(pa, Boundaries(walls=walls), 0.2)
    xg, src, kind = _images(pa)
    assert np.all(kind == GHOST_WALL)
    assert np.allclose(xg[0], x[0, src]) and np.allclose(xg[1], -x[1, src])
    sel = (x[1] < 0.2) & (np.abs(x[0]) <= 0.7)
    assert np.array_equal(np.sort(src), np.flatnonzero(sel))
    # the ghost orthogonal matrix is the reflection
    a = pa.ga[:, :, pa.n_real]
    assert np.allclose(a, np.diag([1.0, -1.0]))


def test_box_tank_corner_ghosts():
    x = np.array([[0.05], [0.05]])
    pa = _particles(x)
    make_ghosts(pa, Boundaries(walls=box_walls([0, 0], [1, 1])), 0.2)
    xg, src, _ = _images(pa)
    pts = {tuple(np.round(p, 12)) for p in xg.T}
    assert pts == {(-0.05, 0.05), (0.05, -0.05), (-0.05, -0.05)}


def test_oblique_plane_mirror():
    n = np.array([1.0, 1.0]) / np.sqrt(2)
    wall = MirrorWall(np.zeros(2), n)
    x = np.array([[0.1, 0.3], [0.0, 0.05]])
    pa = _particles(x)
    make_ghosts(pa, Boundaries(walls=[wall]), 0.2)
    xg, src, _ = _images(pa)
    for k, s in enumerate(src):
        d = np.dot(x[:, s], n)
        assert np.allclose(xg[:, k], x[:, s] - 2 * d * n)


def test_inlet_spawns_rows_and_converts_particles():
    dx = 0.1
    inlet = InletBox(np.array([0.0, 1.0]), np.array([0.5, 1.5]), np.array([0.0, -2.0]))
    pa = ParticleArrays.empty(2, 64)
    xb = inlet.rows(dx)
    pa.add(xb, np.repeat(inlet.velocity[:, None], xb.shape[1], axis=1), dx**2, 1000.0, 0.0, 2 * dx, kind=INLET)
    n0 = pa.n_real
    assert n0 == 25
    counters = {}
    dt = 0.01
    for step in range(40):  # 0.4 s: rows move by 0.8 = 8 dx
        apply_inlets(pa, [inlet], counters, dx, 2 * dx, 1000.0, 0.0, dt if step else 0.0)
        n = pa.n_real
        pa.x[:, :n] += dt * pa.v[:, :n]
    apply_inlets(pa, [inlet], counters, dx, 2 * dx, 1000.0, 0.0, dt)
    n = pa.n_real
    n_in = int((pa.kind[:n] == INLET).sum())
    n_fluid = int((pa.kind[:n] == FLUID).sum())
    # the buffer keeps its 5 rows of 5 (give or take the row being converted); the rest became fluid
    assert 20 <= n_in <= 30
    assert n_fluid == n - n_in and n_fluid >= 35
    assert counters["mass_in"] == pytest.approx(n_fluid * dx**2 * 1000.0)
    # new rows sit on the lattice: y spacing dx
    y = np.sort(np.unique(np.round(pa.x[1, :n], 9)))
    assert np.allclose(np.diff(y), dx)


def test_outlet_removes_and_counts():
    x = np.array([[0.1, 0.5, 0.9], [0.5, 0.5, 0.5]])
    pa = _particles(x)
    bnd = Boundaries(outlets=[(np.array([0.8, 0.0]), np.array([1.0, 1.0]))],
                     half_spaces=[(np.array([0.2, 0.0]), np.array([-1.0, 0.0]))])
    counters = {}
    assert apply_outlets(pa, bnd, counters)
    assert pa.n_real == 1 and pa.x[0, 0] == 0.5
    assert counters["mass_out"] == pytest.approx(2 * 0.01 * 1000.0)


def test_outlets_wait_for_the_next_rebuild():
    """Given a jet whose sheet has reached the outlets, when the neighbour list needs no
    rebuild, then open_boundaries removes nobody and reports no change; when a rebuild is
    due, it removes the particles past the outlets and counts their mass."""
    import sphale.api as sph
    from sphale.cases import get_case_module
    from sphale.solver import Solver

    cfg = sph.load_case("jet-plate", {"discretisation.dx": 0.006, "jet.plate_half_length": 0.06})
    solver = Solver(cfg, get_case_module("jet-plate"))
    state = solver.initial_state()
    pa = state.particles
    # move one fluid particle past the outlet side of the plate
    i = int(np.flatnonzero(pa.kind[:pa.n_real] == FLUID)[0])
    point, normal = solver.bnd.half_spaces[0]
    pa.x[:, i] = point + 0.5 * solver.dx * normal
    n0, m0 = pa.n_real, state.counters.get("mass_out", 0.0)
    assert not solver.open_boundaries(state, rebuild_due=False)
    assert pa.n_real == n0
    assert solver.open_boundaries(state, rebuild_due=True)
    assert pa.n_real == n0 - 1
    assert state.counters["mass_out"] > m0


def test_probe_sampling_equals_brute_force_shepard():
    """Given random particles and probes on a line, when shepard_at interpolates (scanning only
    the candidates within reach along the probes' axis), then it equals the full Shepard sum."""
    from sphale.boundaries.sampling import shepard_at
    from sphale.kernels import kernel_w

    rng = np.random.default_rng(5)
    n = 400
    x = np.stack([rng.uniform(-1.0, 1.0, n), rng.uniform(0.0, 0.2, n)])
    h = rng.uniform(0.04, 0.06, n)
    w = rng.uniform(0.5, 1.5, n) * 1e-3
    phi = rng.normal(size=n)
    probes = np.stack([np.linspace(-1.2, 1.2, 61), np.zeros(61)])
    cand = np.flatnonzero(x[1] < 0.15)
    got, wsum = shepard_at(probes, x, w, phi, h, cand, 0)
    for k in range(probes.shape[1]):
        r = np.hypot(*(probes[:, k : k + 1] - x[:, cand]))
        wk = np.array([kernel_w(0, ri, hi, 2) for ri, hi in zip(r, h[cand])])
        den = (w[cand] * wk).sum()
        if den == 0.0:
            assert np.isnan(got[k])
            continue
        assert wsum[k] == pytest.approx(den, rel=1e-12)
        assert got[k] == pytest.approx((w[cand] * wk * phi[cand]).sum() / den, rel=1e-12, abs=1e-14)
    assert np.isnan(got).any() and np.isfinite(got).any()  # probes past the ends see nobody


def test_wall_safety_net_equals_the_numpy_loop_over_walls():
    """enforce_walls (one compiled pass) = the NumPy loop it replaced, bit for bit: particles
    behind a box tank's faces, a corner, a segment (inside and outside its extent), of every kind."""
    from sphale.boundaries.inlet_outlet import enforce_walls
    from sphale.boundaries.walls import box_walls, segment_wall
    from sphale.particles.arrays import DORMANT, GUARD, INLET, ParticleArrays
    from reference import enforce_walls_numpy

    rng = np.random.default_rng(7)
    n = 4000
    walls = box_walls([0.0, 0.0], [1.0, 1.0]) + segment_wall([0.3, 0.5], [0.7, 0.6], fluid_side=[0.5, 0.9])
    pa = ParticleArrays.empty(2, n)
    x = rng.uniform(-0.03, 1.03, size=(2, n))
    pa.add(x, rng.normal(size=(2, n)), 1e-4, 1000.0, 0.0, 0.02)
    pa.kind[:n] = rng.choice([FLUID, INLET, GUARD, DORMANT], size=n, p=[0.7, 0.1, 0.1, 0.1])
    pa.m[:n] = rng.uniform(0.05, 0.15, n)
    ref = ParticleArrays.empty(2, n)
    ref.add(pa.x[:, :n].copy(), pa.v[:, :n].copy(), 1e-4, 1000.0, 0.0, 0.02)
    ref.kind[:n] = pa.kind[:n]
    ref.m[:n] = pa.m[:n]
    counters = {}
    moved = enforce_walls(pa, walls, counters)
    expected = enforce_walls_numpy(ref, walls)
    assert moved == sum(expected) and moved > 50  # the test does put particles behind walls
    assert counters.get("wall_crossings", 0) == expected[0] and counters.get("dormant_wall_crossings", 0) == expected[2]
    assert counters.get("guard_wall_crossings", 0) == expected[1]
    for name in ("x", "v", "mv"):
        assert np.array_equal(pa.real(name), ref.real(name)), name


def test_the_safety_net_records_where_it_put_particles_back():
    """The events of enforce_walls and of a curved wall's put-back: one row per particle put back
    (time, wall number in the list given, kind, depth behind the wall, position before), the
    numbers skipping a wall that is not enforced."""
    from sphale.boundaries.curved import arc_wall
    from sphale.boundaries.inlet_outlet import enforce_walls
    from sphale.boundaries.walls import box_walls
    from sphale.particles.arrays import GUARD, ParticleArrays

    import dataclasses

    walls = box_walls([0.0, 0.0], [1.0, 1.0])  # x = 0, x = 1, y = 0, y = 1
    walls[0] = dataclasses.replace(walls[0], enforce=False)
    x = np.array([[-0.004, 0.5, 1.003, 0.7], [0.5, -0.002, 0.5, 0.5]])  # behind x = 0, y = 0, x = 1; inside
    pa = ParticleArrays.empty(2, 4)
    pa.add(x.copy(), np.zeros((2, 4)), 1e-4, 1000.0, 0.0, 0.02)
    pa.kind[2] = GUARD
    counters, events = {}, []
    assert enforce_walls(pa, walls, counters, events, t=0.25) == 2  # x = 0 is not enforced
    rows = np.concatenate(events)
    assert rows.shape == (2, 6)
    by_wall = {int(r[1]): r for r in rows}
    assert sorted(by_wall) == [1, 2]  # x = 1 (a guard), y = 0 (fluid): numbers in ``walls``
    assert np.allclose(by_wall[2], [0.25, 2, 0, 0.002, 0.5, -0.002])
    assert np.allclose(by_wall[1], [0.25, 1, 1, 0.003, 1.003, 0.5])
    assert counters == {"wall_crossings": 1, "guard_wall_crossings": 1}
    # a concave arc (fluid inside a circle of radius 0.5 about the origin): a particle just outside
    arc = arc_wall([0.0, 0.0], 0.5, -90.0, 90.0, fluid="inside")
    pb = ParticleArrays.empty(2, 2)
    pb.add(np.array([[0.503, 0.2], [0.0, 0.1]]), np.array([[1.0, 0.0], [0.0, 0.0]]), 1e-4, 1000.0, 0.0, 0.02)
    events = []
    assert arc.put_back(pb, 0.5, {}, events, index=7) == 1
    (row,) = np.concatenate(events)
    assert np.allclose(row, [0.5, 7, 0, 0.003, 0.503, 0.0])
    assert np.allclose(pb.x[:, 0], [0.497, 0.0]) and pb.v[0, 0] < 0.0  # mirrored, the normal speed reversed
