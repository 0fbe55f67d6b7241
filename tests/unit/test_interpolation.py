"""Donor -> target interpolation for HAPR refinement (sphale.refinement.interpolation).

cross_neighbours equals the brute force; Shepard reproduces constants, MLS-1 linear fields
(donors all around, on one side of a plane, coarse/fine levels), MLS-2 quadratic ones; MLS
falls back to Shepard on collinear/coplanar donors, MLS-2 to MLS-1 where its Lebesgue
constant exceeds its bound; no donor gives status 2 and NaN; results are bitwise the same
on 1 and 2 threads.
"""
import numba
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sphale.kernels import KAPPA, kernel_w
from sphale.refinement.interpolation import (
    DEFAULT_COND_MIN,
    DEFAULT_LEBESGUE2_MAX,
    METHOD_NAMES,
    STATUS_MLS,
    STATUS_MLS2,
    STATUS_SHEPARD,
    cross_neighbours,
    interpolate,
)

SHEPARD = METHOD_NAMES["shepard"]
MLS = METHOD_NAMES["mls"]
MLS2 = METHOD_NAMES["mls2"]


# ---------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------


def brute_cross(x, targets, donors, radius):
    rows = []
    for t in targets:
        d2 = np.zeros(donors.size)
        for a in range(x.shape[0]):  # same operations, in the same order, as the compiled loop
            d = x[a, t] - x[a, donors]
            d2 = d2 + d * d
        sel = (d2 < radius * radius) & (donors != t)
        rows.append(np.sort(donors[sel]))
    return rows


def check_cross(x, targets, donors, radius):
    ptr, idx = cross_neighbours(x, targets, donors, radius)
    assert ptr.dtype == np.int64 and idx.dtype == np.int64
    assert ptr.shape == (len(targets) + 1,)
    assert ptr[0] == 0 and idx.shape == (ptr[-1],)
    for k, row in enumerate(brute_cross(x, np.asarray(targets), np.asarray(donors), radius)):
        assert np.array_equal(idx[ptr[k] : ptr[k + 1]], row), k
    return ptr, idx


def lattice(dim, dx, lo, hi, rng, jitter=0.2):
    """Jittered lattice of spacing dx filling [lo, hi]^dim."""
    g = np.arange(lo, hi + 0.5 * dx, dx)
    pts = np.stack(np.meshgrid(*([g] * dim), indexing="ij")).reshape(dim, -1)
    return pts + rng.uniform(-jitter, jitter, pts.shape) * dx


class Setup:
    """Donor particles first, then the targets, in one struct-of-arrays set."""

    def __init__(self, xd, hd, xt, ht=None, seed=0):
        dim = xd.shape[0]
        nd, nt = xd.shape[1], xt.shape[1]
        self.dim = dim
        self.x = np.ascontiguousarray(np.concatenate([xd, xt], axis=1))
        hd = np.broadcast_to(np.asarray(hd, dtype=np.float64), (nd,))
        ht = np.full(nt, hd.min()) if ht is None else np.broadcast_to(ht, (nt,))
        self.h = np.concatenate([hd, ht])
        # donor volumes of their own level: (h / h_over_dx)^dim up to a constant
        self.w = self.h**dim * (1.0 + 0.1 * np.random.default_rng(seed).random(nd + nt))
        self.donors = np.arange(nd, dtype=np.int64)
        self.targets = nd + np.arange(nt, dtype=np.int64)
        self.rho = np.zeros(nd + nt)
        self.v = np.zeros((dim, nd + nt))

    def set_affine(self, rng):
        dim = self.dim
        self.a = rng.uniform(0.5, 2.0)
        self.b = rng.uniform(-1.0, 1.0, dim)
        self.A = rng.uniform(-1.0, 1.0, (dim, dim))
        self.c = rng.uniform(-1.0, 1.0, dim)
        self.rho = self.a + self.b @ self.x
        self.v = self.A @ self.x + self.c[:, None]
        xt = self.x[:, self.targets]
        return self.a + self.b @ xt, self.A @ xt + self.c[:, None]

    def run(self, method, kid=0, radius=None, cond_min=DEFAULT_COND_MIN):
        if radius is None:
            radius = KAPPA * self.h[self.donors].max()
        ptr, idx = cross_neighbours(self.x, self.targets, self.donors, radius)
        nt = self.targets.size
        out_rho = np.full(nt, -1.0)
        out_v = np.full((self.dim, nt), -1.0)
        status = np.full(nt, -1, dtype=np.int8)
        interpolate(method, kid, self.targets, ptr, idx, self.x, self.w, self.rho, self.v, self.h,
                    cond_min, out_rho, out_v, status, DEFAULT_LEBESGUE2_MAX)  # the solver's signature: one compile
        return out_rho, out_v, status


def _quadratic_basis(d):
    """Columns 1, d_a, d_a d_b (a <= b) of the offsets d (dim, n): the MLS-2 basis, unscaled."""
    dim = d.shape[0]
    cols = [np.ones(d.shape[1])] + [d[a] for a in range(dim)]
    cols += [d[a] * d[b] for a in range(dim) for b in range(a, dim)]
    return np.vstack(cols).T


def reference(s, method, kid, lebesgue=False):
    """NumPy reference: Shepard, or MLS-1 / MLS-2 by a weighted least-squares solve (lstsq);
    ``lebesgue``: also the Lebesgue constant sum_j |L_j| of the fit, per target."""
    dim = s.dim
    xd = s.x[:, s.donors]
    hd = s.h[s.donors]
    out, leb = [], []
    for t in s.targets:
        d = xd - s.x[:, t : t + 1]
        r = np.sqrt((d**2).sum(axis=0))
        near = np.flatnonzero(r < KAPPA * hd)
        d, r, j = d[:, near], r[near], s.donors[near]
        a = s.w[j] * np.array([kernel_w(kid, ri, hi, dim) for ri, hi in zip(r, hd[near])])
        phi = np.vstack([s.rho[j], s.v[:, j]])  # (1 + dim, n_near)
        if method == SHEPARD:
            out.append(phi @ a / a.sum())
            leb.append(1.0)
        else:
            P = np.vstack([np.ones(r.size), d]).T if method == MLS else _quadratic_basis(d)
            coef = np.linalg.lstsq(P * np.sqrt(a)[:, None], (phi * np.sqrt(a)).T, rcond=None)[0]
            out.append(coef[0])
            # the weights L_j of phi_t = sum_j L_j phi_j: a_j p_j . M^-1 e_0
            c = np.linalg.solve((P * a[:, None]).T @ P, np.eye(P.shape[1])[0])
            leb.append(np.abs(a * (P @ c)).sum())
    return (np.array(out).T, np.array(leb)) if lebesgue else np.array(out).T  # (1 + dim, nt)


# ---------------------------------------------------------------------------------------
# cross_neighbours
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("radius", [0.03, 0.11, 0.4])
def test_cross_random_overlapping_and_disjoint(dim, radius):
    rng = np.random.default_rng(int(100 * radius) + dim)
    n = 1200 if dim == 2 else 2000
    cap = n + 17  # a capacity beyond the particles in use
    x = np.full((dim, cap), 1e30)
    x[:, :n] = rng.random((dim, n))
    perm = rng.permutation(n)
    # disjoint, unsorted
    check_cross(x, perm[:300], perm[300:], radius)
    # overlapping: the donors include every target (a target never finds itself)
    check_cross(x, perm[:400], perm[200:], radius)
    # targets a subset of the donors, donors in increasing order
    check_cross(x, perm[:100], np.arange(n), radius)


@pytest.mark.parametrize("dim", [2, 3])
def test_cross_empty_sets(dim):
    rng = np.random.default_rng(5)
    x = rng.random((dim, 50))
    none = np.zeros(0, dtype=np.int64)
    some = np.arange(10, 50)
    ptr, idx = cross_neighbours(x, none, some, 0.2)
    assert ptr.tolist() == [0] and idx.size == 0
    ptr, idx = cross_neighbours(x, np.arange(10), none, 0.2)
    assert ptr.tolist() == [0] * 11 and idx.size == 0
    ptr, idx = cross_neighbours(x, none, none, 0.2)
    assert ptr.tolist() == [0] and idx.size == 0
    ptr, idx = cross_neighbours(x, np.arange(10), some, 0.0)
    assert ptr.tolist() == [0] * 11 and idx.size == 0
    # one target, one donor, far apart; a target alone among the donors finds nothing
    check_cross(x, np.array([0]), np.array([1]), 1e-9)
    check_cross(x, np.array([3]), np.array([3]), 10.0)
    with pytest.raises(ValueError):
        cross_neighbours(x, np.arange(10), some, np.inf)


@pytest.mark.parametrize("dim", [2, 3])
def test_cross_sparse_spread_and_coincident_points(dim):
    """A far-away point (grid capped to coarser cells) and donors on top of the target."""
    rng = np.random.default_rng(11)
    x = rng.random((dim, 300))
    x[:, 299] = 1e6
    x[:, 10:20] = x[:, 0:1]  # ten donors at the target's position, distinct indices
    check_cross(x, np.arange(0, 100), np.arange(0, 300), 0.05)
    # a lattice, radius an exact multiple of the spacing: pairs exactly at the radius stay out
    g = np.arange(20) * 0.125
    xl = np.stack(np.meshgrid(*([g] * dim), indexing="ij")).reshape(dim, -1)
    check_cross(xl, np.arange(0, xl.shape[1], 7), np.arange(xl.shape[1]), 0.25)


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 3), st.integers(0, 40), st.integers(0, 60), st.floats(1e-3, 3.0),
       st.integers(0, 10_000), st.booleans())
def test_cross_property(dim, nt, nd, radius, seed, overlap):
    rng = np.random.default_rng(seed)
    n = nt + nd
    x = rng.normal(size=(dim, max(n, 1)))
    perm = rng.permutation(n).astype(np.int64)
    targets = perm[:nt]
    donors = perm if overlap else perm[nt:]
    check_cross(x, targets, donors, radius)


# ---------------------------------------------------------------------------------------
# interpolate
# ---------------------------------------------------------------------------------------


def interior_targets(dim, rng, n, lo, hi):
    return rng.uniform(lo, hi, (dim, n))


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kid", [0, 1])
def test_shepard_reproduces_constants(dim, kid):
    rng = np.random.default_rng(dim + 10 * kid)
    dx = 0.1
    xd = lattice(dim, dx, 0.0, 1.0 if dim == 2 else 0.6, rng)
    s = Setup(xd, 1.5 * dx, interior_targets(dim, rng, 40, 0.0, 0.6))
    s.rho[:] = 997.5
    s.v[:] = np.arange(1.0, dim + 1.0)[:, None] * -0.37
    rho, v, status = s.run(SHEPARD, kid)
    assert np.all(status == 1)
    assert np.max(np.abs(rho - 997.5)) <= 1e-13 * 997.5
    assert np.max(np.abs(v - s.v[:, :1])) <= 1e-13
    # non-constant fields: the formula, each donor with its own h (numpy reference)
    hd = dx * rng.uniform(1.2, 2.0, s.donors.size)
    s.h[s.donors] = hd
    s.set_affine(rng)
    s.rho += np.sin(7 * s.x[0])
    rho, v, status = s.run(SHEPARD, kid)
    ref = reference(s, SHEPARD, kid)
    assert np.allclose(rho, ref[0], rtol=1e-13, atol=1e-13)
    assert np.allclose(v, ref[1:], rtol=1e-13, atol=1e-13)


def _check_linear(s, rng, kid, expect_status=0):
    rho_ex, v_ex = s.set_affine(rng)
    rho, v, status = s.run(MLS, kid)
    assert np.all(status == expect_status), np.bincount(status)
    assert np.max(np.abs(rho - rho_ex)) < 1e-10
    assert np.max(np.abs(v - v_ex)) < 1e-10
    return rho, v


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kid", [0, 1])
@pytest.mark.parametrize("hdx", [1.2, 2.0])
def test_mls_linear_donors_all_around(dim, kid, hdx):
    rng = np.random.default_rng(dim + 10 * kid + int(10 * hdx))
    dx = 0.05
    hi = 1.0 if dim == 2 else 0.5
    xd = lattice(dim, dx, 0.0, hi, rng)
    s = Setup(xd, hdx * dx, interior_targets(dim, rng, 50, KAPPA * hdx * dx, hi - KAPPA * hdx * dx))
    rho, v = _check_linear(s, rng, kid)
    # a non-linear field: the same as the weighted least-squares reference
    s.rho = s.rho + np.cos(5 * s.x[0]) * s.x[-1]
    rho, v, status = s.run(MLS, kid)
    assert np.allclose(rho, reference(s, MLS, kid)[0], rtol=1e-9, atol=1e-11)
    # Shepard is not exact for the linear field (the test has teeth)
    s.set_affine(rng)
    rho_s, _, _ = s.run(SHEPARD, kid)
    assert np.max(np.abs(rho_s - (s.a + s.b @ s.x[:, s.targets]))) > 1e-6


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kid", [0, 1])
@pytest.mark.parametrize("hdx", [1.5, 2.0])
def test_mls_linear_one_sided_donors(dim, kid, hdx):
    """Donors only on one side of a plane through the targets (a guard at an interface)."""
    rng = np.random.default_rng(100 + dim + 10 * kid + int(10 * hdx))
    dx = 0.05
    hi = 1.0 if dim == 2 else 0.5
    xd = lattice(dim, dx, 0.0, hi, rng)
    normal = rng.normal(size=dim)
    normal /= np.linalg.norm(normal)
    centre = np.full(dim, 0.5 * hi)
    xd = xd[:, normal @ (xd - centre[:, None]) >= 0.0]
    # targets on the plane, away from the lattice edges
    xt = centre[:, None] + rng.uniform(-0.15 * hi, 0.15 * hi, (dim, 40))
    xt -= normal[:, None] * (normal @ (xt - centre[:, None]))
    s = Setup(xd, hdx * dx, xt)
    rho, v = _check_linear(s, rng, kid)
    rho_s, _, _ = s.run(SHEPARD, kid)  # Shepard is off by about the gradient times h
    assert np.max(np.abs(rho_s - rho)) > 1e-3


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kid", [0, 1])
def test_mls_linear_across_levels(dim, kid):
    """Coarse donors (dx) at fine points, fine donors (dx/2) at coarse points, and both."""
    rng = np.random.default_rng(200 + dim + 10 * kid)
    hdx = 2.0
    dx = 0.08
    hi = 1.2 if dim == 2 else 0.96
    margin = KAPPA * hdx * dx
    coarse = lattice(dim, dx, 0.0, hi, rng)
    fine = lattice(dim, dx / 2, 0.0, hi, rng)
    # coarse donors at fine targets (h of the targets: the fine one)
    xt = fine[:, np.all((fine > margin) & (fine < hi - margin), axis=0)][:, :60]
    _check_linear(Setup(coarse, hdx * dx, xt, ht=hdx * dx / 2), rng, kid)
    # fine donors at coarse targets
    xt = coarse[:, np.all((coarse > margin) & (coarse < hi - margin), axis=0)][:, :60]
    _check_linear(Setup(fine, hdx * dx / 2, xt, ht=hdx * dx), rng, kid)
    # a refinement interface: fine donors for x0 < hi/2, coarse ones beyond, targets near it
    xd = np.concatenate([fine[:, fine[0] < 0.5 * hi], coarse[:, coarse[0] >= 0.5 * hi]], axis=1)
    hd = np.concatenate([np.full(np.sum(fine[0] < 0.5 * hi), hdx * dx / 2),
                         np.full(np.sum(coarse[0] >= 0.5 * hi), hdx * dx)])
    xt = np.full((dim, 40), 0.5 * hi) + rng.uniform(-0.2 * hi, 0.2 * hi, (dim, 40))
    xt[0] = 0.5 * hi + rng.uniform(-dx, dx, 40)
    s = Setup(xd, hd, xt)
    _check_linear(s, rng, kid)
    rho, v, status = s.run(MLS, kid)
    assert np.allclose(rho, reference(s, MLS, kid)[0], rtol=1e-10, atol=1e-10)


@settings(max_examples=15, deadline=None)
@given(st.integers(2, 3), st.sampled_from([0, 1]), st.floats(1.5, 3.0), st.floats(0.0, 0.3),
       st.booleans(), st.integers(0, 10_000))
def test_mls_linear_property(dim, kid, hdx, jitter, one_sided, seed):
    rng = np.random.default_rng(seed)
    dx = 10.0 ** rng.uniform(-3, 1)  # any length unit
    n_side = 16 if dim == 2 else 10
    xd = lattice(dim, dx, 0.0, (n_side - 1) * dx, rng, jitter)
    centre = np.full(dim, 0.5 * (n_side - 1) * dx)
    xt = centre[:, None] + rng.uniform(-dx, dx, (dim, 10))
    if one_sided:
        xd = xd[:, xd[0] >= centre[0]]
        xt[0] = centre[0]
    s = Setup(xd, hdx * dx, xt)
    rho_ex, v_ex = s.set_affine(rng)
    # coefficients of order 1 per unit length: the field varies by b dx over a spacing
    rho, v, status = s.run(MLS, kid)
    assert np.all(status == 0)
    scale = 1.0 + np.abs(s.b).sum() * (n_side * dx)
    assert np.max(np.abs(rho - rho_ex)) < 1e-10 * scale
    assert np.max(np.abs(v - v_ex)) < 1e-10 * (1.0 + np.abs(s.A).sum() * n_side * dx)


def test_fallback_collinear_2d():
    rng = np.random.default_rng(7)
    dx = 0.1
    n = 30
    # donors on the line y = 0.5 (targets on it: an exactly zero pivot) and on a tilted line
    # (the determinant is round-off)
    t_line = np.arange(n) * dx
    lines = [np.stack([t_line, np.full(n, 0.5)]),
             np.stack([t_line * 0.8, 0.3 + t_line * 0.6])]
    for xd in lines:
        xt = xd[:, 8:20].copy() + 0.3 * dx * np.array([[0.6], [-0.8]]) * rng.uniform(-1, 1, 12)
        xt[:, :4] = xd[:, 10:14] + 0.5 * (xd[:, 11:15] - xd[:, 10:14])  # on the line
        s = Setup(xd, 2.0 * dx, xt)
        s.set_affine(rng)
        rho_m, v_m, st_m = s.run(MLS)
        rho_s, v_s, st_s = s.run(SHEPARD)
        assert np.all(st_m == 1) and np.all(st_s == 1)
        assert np.array_equal(rho_m, rho_s) and np.array_equal(v_m, v_s)


def test_fallback_coplanar_3d():
    rng = np.random.default_rng(8)
    dx = 0.1
    g = np.arange(12) * dx
    u, w = np.meshgrid(g, g, indexing="ij")
    for e1, e2, z0 in [(np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), 0.2),
                       (np.array([0.6, 0.8, 0]), np.array([0, 0.6, 0.8]), 0.0)]:
        xd = e1[:, None] * u.ravel() + e2[:, None] * w.ravel() + z0 * np.cross(e1, e2)[:, None]
        xt = xd[:, [40, 50, 62, 77]] + np.cross(e1, e2)[:, None] * np.array([0.0, 0.1, -0.2, 0.05])
        s = Setup(xd, 1.5 * dx, xt)
        s.set_affine(rng)
        rho_m, v_m, st_m = s.run(MLS)
        rho_s, v_s, st_s = s.run(SHEPARD)
        assert np.all(st_m == 1)
        assert np.array_equal(rho_m, rho_s) and np.array_equal(v_m, v_s)


def test_fallback_threshold_is_cond_min():
    """The same near-degenerate layout: MLS with a tiny cond_min, Shepard with the default."""
    rng = np.random.default_rng(9)
    dx = 0.1
    t_line = np.arange(30) * dx
    xd = np.stack([t_line, 0.5 + 0.01 * dx * rng.standard_normal(30)])  # a thin band
    s = Setup(xd, 2.0 * dx, np.array([[1.5], [0.5]]))
    rho_ex, v_ex = s.set_affine(rng)
    assert s.run(MLS)[2][0] == 1
    rho, v, status = s.run(MLS, cond_min=1e-14)
    assert status[0] == 0 and abs(rho[0] - rho_ex[0]) < 1e-8


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("method", [SHEPARD, MLS])
def test_no_donor_in_reach(dim, method):
    rng = np.random.default_rng(10)
    dx = 0.1
    h = 1.5 * dx
    xd = lattice(dim, dx, 0.0, 0.5, rng)
    xt = np.zeros((dim, 4))
    xt[:, 0] = 0.25  # inside: a value
    xt[:, 1] = 5.0  # far away: an empty row
    xt[:, 2] = -(KAPPA * h + 0.05 * dx) - 0.2 * dx  # rows filled by the larger radius, a_j = 0
    xt[:, 3] = 0.5 + 0.2 * dx + KAPPA * h + 0.05 * dx
    s = Setup(xd, h, xt)
    s.set_affine(rng)
    rho, v, status = s.run(method, radius=2 * KAPPA * h)
    ptr, _ = cross_neighbours(s.x, s.targets, s.donors, 2 * KAPPA * h)
    assert np.diff(ptr)[1] == 0 and np.all(np.diff(ptr)[2:] > 0)
    assert status[0] == (0 if method == MLS else 1)
    assert np.all(status[1:] == 2)
    assert np.all(np.isnan(rho[1:])) and np.all(np.isnan(v[:, 1:]))
    assert np.isfinite(rho[0]) and np.all(np.isfinite(v[:, 0]))


@pytest.mark.parametrize("dim", [2, 3])
def test_bitwise_same_on_1_and_2_threads(dim):
    rng = np.random.default_rng(12)
    dx = 0.05
    hi = 1.0 if dim == 2 else 0.5
    xd = lattice(dim, dx, 0.0, hi, rng)
    xd = xd[:, xd[0] + 0.3 * xd[1] >= 0.4 * hi]  # one-sided for some targets
    s = Setup(xd, 2.0 * dx, rng.uniform(0.0, hi, (dim, 500)))
    s.set_affine(rng)
    s.rho += np.sin(9 * s.x[0])
    n_threads = numba.get_num_threads()
    results = []
    try:
        for nth in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(nth)
            ptr, idx = cross_neighbours(s.x, s.targets, s.donors, KAPPA * 2.0 * dx)
            results.append([ptr, idx] + [a for m in (SHEPARD, MLS, MLS2) for a in s.run(m)])
    finally:
        numba.set_num_threads(n_threads)
    for a, b in zip(results[0], results[-1]):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    # and the same twice in a row
    again = s.run(MLS)
    for a, b in zip(results[-1][5:8], again):
        assert a.tobytes() == b.tobytes()


def test_method_names():
    assert METHOD_NAMES == {"shepard": 0, "mls": 1, "mls2": 2}
    assert 0.0 < DEFAULT_COND_MIN < 1.0 < DEFAULT_LEBESGUE2_MAX


def _set_quadratic(s, rng):
    """A random quadratic field in rho and every velocity component; its values at the targets."""
    dim = s.dim
    coef = rng.uniform(-1.0, 1.0, (1 + dim, 1 + dim + dim * (dim + 1) // 2))
    fields = coef @ _quadratic_basis(s.x).T
    s.rho, s.v = fields[0], fields[1:]
    return fields[:, s.targets]


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("hdx", [1.5, 2.0])
def test_mls2_quadratic_donors_all_around(dim, hdx):
    """MLS-2 is exact for a quadratic field where MLS-1 is not, and equals the weighted
    least-squares reference on a non-polynomial field."""
    rng = np.random.default_rng(300 + dim + int(10 * hdx))
    dx = 0.05
    hi = 1.0 if dim == 2 else 0.5
    xd = lattice(dim, dx, 0.0, hi, rng)
    s = Setup(xd, hdx * dx, interior_targets(dim, rng, 40, KAPPA * hdx * dx, hi - KAPPA * hdx * dx))
    exact = _set_quadratic(s, rng)
    rho, v, status = s.run(MLS2)
    assert np.all(status == STATUS_MLS2)  # donors all around: Lebesgue constant ~1.3-1.6
    assert np.max(np.abs(rho - exact[0])) < 1e-11 and np.max(np.abs(v - exact[1:])) < 1e-11
    rho1, _, status1 = s.run(MLS)
    assert np.all(status1 == STATUS_MLS) and np.max(np.abs(rho1 - exact[0])) > 1e-5  # the test has teeth
    s.rho = np.cos(5 * s.x[0]) * s.x[-1]
    rho, v, status = s.run(MLS2)
    assert np.allclose(rho, reference(s, MLS2, 0)[0], rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize("dim", [2, 3])
def test_mls2_falls_back_above_its_lebesgue_bound(dim):
    """Targets on and beyond the edge of a one-sided donor set: MLS-2 where its Lebesgue constant
    (computed here in NumPy) is within the bound, MLS-1 elsewhere (Shepard further out, where
    MLS-1's own test fails)."""
    rng = np.random.default_rng(400 + dim)
    dx = 0.05
    hi = 1.0 if dim == 2 else 0.5
    xd = lattice(dim, dx, 0.0, hi, rng)
    xd = xd[:, xd[0] >= 0.5 * hi]
    xt = np.full((dim, 60), 0.5 * hi) + rng.uniform(-0.15 * hi, 0.15 * hi, (dim, 60))
    xt[0] = 0.5 * hi + np.linspace(-1.5 * dx, 1.5 * dx, 60)  # from outside the donors to inside
    s = Setup(xd, 1.5 * dx, xt)
    _set_quadratic(s, rng)
    rho, v, status = s.run(MLS2)
    ref2, leb = reference(s, MLS2, 0, lebesgue=True)
    ref1 = reference(s, MLS, 0)
    quad = status == STATUS_MLS2
    lin = status == STATUS_MLS
    assert quad.any() and lin.any()  # both occur in this layout
    assert np.all(quad | lin | (status == STATUS_SHEPARD))
    margin = 1e-9 * DEFAULT_LEBESGUE2_MAX  # the bound's test, away from round-off ties
    assert np.all(leb[quad] <= DEFAULT_LEBESGUE2_MAX + margin)
    assert np.all(leb[~quad] > DEFAULT_LEBESGUE2_MAX - margin)
    assert np.allclose(rho[quad], ref2[0][quad], rtol=1e-9, atol=1e-11)
    assert np.allclose(rho[lin], ref1[0][lin], rtol=1e-9, atol=1e-11)
