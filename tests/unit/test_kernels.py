"""Kernel moments: integral 1, zero first moment, gradient moments, on fine quadrature."""
import numpy as np
import pytest

from sphale.kernels import KERNEL_NAMES, kernel_fac, kernel_w


def _grid(dim, h, n=121):
    t = np.linspace(-2.2 * h, 2.2 * h, n)
    d = t[1] - t[0]
    g = np.meshgrid(*([t] * dim), indexing="ij")
    return np.stack([a.ravel() for a in g]), d**dim


@pytest.mark.parametrize("name", list(KERNEL_NAMES))
@pytest.mark.parametrize("dim", [2, 3])
def test_moments(name, dim):
    kid = int(KERNEL_NAMES[name])
    h = 0.7
    n = 161 if dim == 2 else 61
    x, dv = _grid(dim, h, n)
    r = np.sqrt((x**2).sum(axis=0))
    wv = np.array([kernel_w(kid, ri, h, dim) for ri in r])
    fac = np.array([kernel_fac(kid, ri, h, dim) for ri in r])
    tol = 2e-4 if dim == 2 else 3e-3
    # zeroth moment: integral of W is 1
    assert abs(wv.sum() * dv - 1.0) < tol
    # first moment vanishes (symmetry)
    assert np.abs((x * wv).sum(axis=1) * dv).max() < 1e-10
    # gradient moments: int grad W = 0, int grad W (x) (-x) = I  (grad_x W(x) x^T integrates to -I)
    grad = fac * x
    assert np.abs(grad.sum(axis=1) * dv).max() < 1e-8
    m = -np.einsum("an,bn->ab", grad, x) * dv
    assert np.allclose(m, np.eye(dim), atol=5 * tol)


@pytest.mark.parametrize("name", list(KERNEL_NAMES))
@pytest.mark.parametrize("dim", [2, 3])
def test_gradient_matches_finite_difference(name, dim):
    kid = int(KERNEL_NAMES[name])
    h = 1.3
    for r in np.linspace(0.05, 2.55, 23):
        eps = 1e-6
        fd = (kernel_w(kid, r + eps, h, dim) - kernel_w(kid, r - eps, h, dim)) / (2 * eps)
        assert kernel_fac(kid, r, h, dim) * r == pytest.approx(fd, abs=1e-6 / h**dim)
    assert kernel_w(kid, 2.0 * h, h, dim) == 0.0
    assert kernel_w(kid, 2.5 * h, h, dim) == 0.0


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_pair_geometry_is_the_written_out_arithmetic_bit_for_bit(dim):
    """kernels.pair.pair_geometry: r_ij = x_i - x_j, r^2 = d0^2 + d1^2 + d2^2, h_ij = (h_i + h_j)/2 and
    the squared reach (kappa h_ij + s)^2, the same floats as those written out (NumPy, in that order),
    also as the loops wrote them before (r^2 summed from 0 axis by axis; the search's reach
    kappa 0.5 (h_i + h_j) + s)."""
    from sphale._numba import njit
    from sphale.kernels.pair import pair_geometry

    @njit
    def geometry(x, h, i, j, kappa, skin, out):
        for k in range(i.size):
            d0, d1, d2, r2, hij, reach2 = pair_geometry(x, h, i[k], j[k], kappa, skin, x.shape[0])
            out[0, k], out[1, k], out[2, k], out[3, k], out[4, k], out[5, k] = d0, d1, d2, r2, hij, reach2

    rng = np.random.default_rng(dim)
    n = 4000
    x = rng.uniform(-1.0, 1.0, (dim, n)) * 10.0 ** rng.uniform(-3, 0, n)
    h = rng.uniform(0.5, 1.5, n) * 10.0 ** rng.uniform(-3, -1, n)
    i, j = rng.integers(0, n, (2, 20000))
    for kappa, skin in ((2.0, 0.0), (2.0, 0.013), (2.3, 0.0), (2.3, 0.013)):
        out = np.empty((6, i.size))
        geometry(x, h, i, j, kappa, skin, out)
        d = np.zeros((3, i.size))
        d[:dim] = x[:, i] - x[:, j]
        r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        r2_loop = np.zeros(i.size)
        for a in range(dim):
            r2_loop += d[a] * d[a]
        hij = 0.5 * (h[i] + h[j])
        rc = kappa * hij + skin
        rc_search = kappa * 0.5 * (h[i] + h[j]) + skin
        expect = np.vstack([d, r2, hij, rc * rc])
        assert np.array_equal(out.view(np.int64), expect.view(np.int64))
        assert np.array_equal(r2_loop.view(np.int64), r2.view(np.int64))
        assert np.array_equal(rc_search.view(np.int64), rc.view(np.int64))
        assert 0 < np.count_nonzero(out[3] < out[5]) < i.size
