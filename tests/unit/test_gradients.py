"""Renormalised gradients are exact on linear fields, even on disordered particles."""
import numpy as np
import pytest

from sphale.neighbours import build_neighbours
from reference import _interact_gradients, interact_gradients_pairs


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kid", [0, 1])
def test_linear_fields_exact(dim, kid):
    rng = np.random.default_rng(dim)
    m = 16 if dim == 2 else 9
    dx = 1.0 / m
    g = np.meshgrid(*([(np.arange(m) + 0.5) * dx] * dim), indexing="ij")
    x = np.stack([a.ravel() for a in g]) + rng.uniform(-0.2, 0.2, (dim, m**dim)) * dx
    n = x.shape[1]
    h = np.full(n, 1.5 * dx)
    w = np.full(n, dx**dim)
    a = rng.normal(size=dim)
    bmat = rng.normal(size=(dim, dim))
    rho = 1000.0 + x.T @ a
    v = bmat @ x
    nl = build_neighbours(x, h, n, n, 2.0, 0.0)
    grad_rho = np.zeros((dim, n))
    grad_v = np.zeros((dim, dim, n))
    b = np.zeros((dim, n))
    sh = np.zeros(n)
    det = np.zeros(n)
    _interact_gradients(n, kid, x, h, w, rho, v, nl.ptr, nl.idx, 1e-6, grad_rho, grad_v, b, sh, det)
    # every particle, boundary ones included, as long as M is invertible
    ok = det > 1e-6
    assert ok.mean() > 0.9
    assert np.allclose(grad_rho[:, ok], a[:, None], atol=1e-9)
    assert np.allclose(grad_v[:, :, ok], bmat[:, :, None], atol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_support_diagnostics_on_a_lattice(dim):
    """Full regular support: Shepard sum 1 and b_i = sum w_j gradW_ij = 0; truncated: b_i points inwards."""
    m = 16 if dim == 2 else 10
    dx = 1.0 / m
    g = np.meshgrid(*([(np.arange(m) + 0.5) * dx] * dim), indexing="ij")
    x = np.stack([a.ravel() for a in g])
    n = x.shape[1]
    h = np.full(n, 2.0 * dx)
    w = np.full(n, dx**dim)
    nl = build_neighbours(x, h, n, n, 2.0, 0.0)
    out = [np.zeros((dim, n)), np.zeros((dim, dim, n)), np.zeros((dim, n)), np.zeros(n), np.zeros(n)]
    _interact_gradients(n, 0, x, h, w, np.ones(n), np.zeros((dim, n)), nl.ptr, nl.idx, 1e-6, *out)
    b, sh = out[2], out[3]
    inner = np.all((x > 4 * dx) & (x < 1 - 4 * dx), axis=0)
    assert np.abs(sh[inner] - 1.0).max() < 0.01
    assert np.abs(b[:, inner]).max() * 2 * dx < 1e-10
    # grad_i W_ij points from i towards j, so at the x = 0 face (neighbours only at x_j > x_i)
    # b_i points into the fluid
    face = x[0] < dx
    assert np.all(b[0, face] > 0)


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("kid", [0, 1])
def test_batched_pair_pass_is_the_pair_pass_bit_for_bit(dim, kid):
    """interact_gradients_batched (the solver's) gives the scalar pair loop's buffers bit for bit:
    disordered particles, unequal h, a Verlet skin (pairs outside the support), ghost partners
    (the last quarter: only i's sums), several blocks."""
    from sphale.kernels import KAPPA
    from sphale.neighbours import plan_blocks
    from sphale.reconstruction.gradients import gradient_columns, interact_gradients_batched

    rng = np.random.default_rng(10 * dim + kid)
    m = {1: 1200, 2: 40, 3: 12}[dim]
    dx = 1.0 / m
    g = np.meshgrid(*([(np.arange(m) + 0.5) * dx] * dim), indexing="ij")
    x = np.ascontiguousarray(np.stack([a.ravel() for a in g]) + rng.uniform(-0.25, 0.25, (dim, m**dim)) * dx)
    n_total = x.shape[1]
    n_real = 3 * n_total // 4
    h = rng.uniform(1.2, 1.6, n_total) * dx
    w = rng.uniform(0.8, 1.2, n_total) * dx**dim
    rho = 1000.0 + rng.normal(size=n_total)
    v = rng.normal(size=(dim, n_total))
    nl = build_neighbours(x, h, n_real, n_total, KAPPA, 0.3 * dx, half=True)
    bl = plan_blocks(nl, max_blocks=8)
    assert bl.start.size - 1 > 1
    bufs = [np.zeros((bl.n_rows, gradient_columns(dim))) for _ in range(2)]
    for f, buf in zip((interact_gradients_pairs, interact_gradients_batched), bufs):
        f(n_real, kid, KAPPA, x, h, w, rho, v, nl.ptr, nl.idx, bl.start, bl.off, buf)
    assert np.abs(bufs[0]).max() > 0
    np.testing.assert_array_equal(bufs[1], bufs[0])
