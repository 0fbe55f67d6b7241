"""O(N^2) reference neighbour search (tests only)."""
import numpy as np


def brute_force_neighbours(x, h, n_query, n_total, kappa, skin):
    """List of sorted neighbour arrays with the same criterion as the cell list."""
    xs = x[:, :n_total]
    out = []
    for i in range(n_query):
        r2 = ((xs - xs[:, i : i + 1]) ** 2).sum(axis=0)
        rc = kappa * 0.5 * (h[i] + h[:n_total]) + skin
        nb = np.flatnonzero(r2 < rc * rc)
        out.append(nb[nb != i])
    return out
