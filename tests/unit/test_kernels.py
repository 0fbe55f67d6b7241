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
