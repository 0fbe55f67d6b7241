"""The cell-list neighbour search equals the O(N^2) brute force, in 2D and 3D."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sphale.neighbours import build_neighbours, cell_order
from reference import brute_force_neighbours


def _check(x, h, n_query, skin, **kw):
    n_total = x.shape[1]
    nl = build_neighbours(x, h, n_query, n_total, 2.0, skin, **kw)
    bf = brute_force_neighbours(x, h, n_query, n_total, 2.0, skin)
    assert nl.ptr.shape == (n_query + 1,)
    for i in range(n_query):
        assert np.array_equal(nl.idx[nl.ptr[i] : nl.ptr[i + 1]], bf[i]), i
    return nl


@pytest.mark.parametrize("path", ["single pass", "row slots overflow", "two passes"])
@pytest.mark.parametrize("half", [False, True])
def test_search_paths_give_the_brute_force_list(path, half, monkeypatch):
    """The one-scan search (rows into slots), its fallback when a row overflows its slots, and the
    two-scan search (count, fill) give the same sorted rows, full or half."""
    import sphale.neighbours.cell_list as cl

    rng = np.random.default_rng(5)
    n = 1200
    x = np.concatenate([rng.random((2, n - 300)), 0.4 + 0.05 * rng.random((2, 300))], axis=1)  # a cluster
    h = np.full(n, 0.02)
    n_query = n - 100
    kw = {"half": half}
    if path == "row slots overflow":
        kw["row_cap"] = 3
    if path == "two passes":
        monkeypatch.setattr(cl, "SINGLE_PASS_BYTES", 0)
    nl = build_neighbours(x, h, n_query, n, 2.0, 0.005, **kw)
    bf = brute_force_neighbours(x, h, n_query, n, 2.0, 0.005)
    lengths = np.diff(nl.ptr)
    assert path != "row slots overflow" or lengths.max() > 3  # the fallback did run
    for i in range(n_query):
        want = bf[i][(bf[i] > i) | (bf[i] >= n_query)] if half else bf[i]
        assert np.array_equal(nl.idx[nl.ptr[i] : nl.ptr[i + 1]], want), i
    assert cl.row_cap_hint(nl) >= lengths.max()


@pytest.mark.parametrize("dim", [2, 3])
def test_random_uniform_h(dim):
    rng = np.random.default_rng(dim)
    n = 1500 if dim == 2 else 2500
    x = rng.random((dim, n))
    h = np.full(n, 0.03 if dim == 2 else 0.06)
    _check(x, h, n - 200, 0.01)


@pytest.mark.parametrize("dim", [2, 3])
def test_variable_h_and_clusters(dim):
    rng = np.random.default_rng(10 + dim)
    n = 800
    x = np.concatenate([rng.random((dim, n // 2)) * 0.1, 0.5 + rng.random((dim, n // 2))], axis=1)
    h = rng.uniform(0.01, 0.05, n)
    _check(x, h, n, 0.0)


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 3), st.integers(1, 60), st.floats(0.01, 0.5), st.integers(0, 10_000))
def test_property_small_sets(dim, n, h, seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(dim, n))
    _check(x, np.full(n, h), n, 0.1 * h)


def test_cell_order_is_a_stable_permutation():
    rng = np.random.default_rng(3)
    x = rng.random((2, 500))
    h = np.full(500, 0.02)
    order = cell_order(x, h, 500, 2.0, 0.0)
    assert np.array_equal(np.sort(order), np.arange(500))
    # sorting an already sorted set is the identity (needed for a bit-for-bit restart)
    xs = x[:, order]
    assert np.array_equal(cell_order(xs, h, 500, 2.0, 0.0), np.arange(500))


@pytest.mark.parametrize("n", [0, 1, 7, 3000])
def test_max_displacement_equals_numpy(n):
    from sphale.neighbours.cell_list import max_displacement

    rng = np.random.default_rng(n)
    x = rng.normal(size=(3, n + 5))
    x_ref = x + 1e-3 * rng.normal(size=x.shape)
    x_ref[:, n:] += 10.0  # rows past n are ignored
    want = float(np.sqrt(((x[:, :n] - x_ref[:, :n]) ** 2).sum(axis=0).max(initial=0.0)))
    assert max_displacement(x, x_ref, n) == want
