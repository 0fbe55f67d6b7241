r"""Sampling fields at probe points: kernel-Shepard interpolation.

.. math:: \phi(x_k) = \frac{\sum_j \omega_j \phi_j W(x_k - x_j, h_j)}{\sum_j \omega_j W(x_k - x_j, h_j)}

Used for the wall pressure of the jet case: probes on the plate, fluid particles
only (the mirror ghosts would enter numerator and denominator alike). With
``grad`` given, each particle's value is first extrapolated to the probe,
:math:`\phi_j + \nabla\phi_j\cdot(x_k - x_j)` (first-order consistent Shepard).
"""
import numpy as np

from .._numba import pnjit, prange
from ..kernels import KAPPA, kernel_w


@pnjit
def _interact_probes(probes, x, w, phi, h, cand, lo, hi, kid, grad, use_grad, out, wsum):
    """Probe k sums the candidates ``cand[lo[k]:hi[k]]`` (those within reach along one axis)."""
    dim = probes.shape[0]
    for k in prange(probes.shape[1]):
        num = 0.0
        den = 0.0
        for c in range(lo[k], hi[k]):
            j = cand[c]
            r2 = 0.0
            for a in range(dim):
                d = probes[a, k] - x[a, j]
                r2 += d * d
            r = r2**0.5
            wk = kernel_w(kid, r, h[j], dim)
            if wk == 0.0:
                continue
            val = phi[j]
            if use_grad:
                for a in range(dim):
                    val += grad[a, j] * (probes[a, k] - x[a, j])
            num += w[j] * wk * val
            den += w[j] * wk
        wsum[k] = den
        out[k] = num / den if den > 0.0 else np.nan


def shepard_at(probes, x, w, phi, h, cand, kid, grad=None):
    """Shepard-interpolated ``phi`` at ``probes`` (dim, n_probe) from the particles ``cand``.

    Returns (values, weight sums); a probe with no particle in reach gets NaN.
    """
    n_probe = probes.shape[1]
    out = np.empty(n_probe)
    wsum = np.empty(n_probe)
    g = grad if grad is not None else np.zeros((probes.shape[0], 1))
    probes = np.ascontiguousarray(probes, dtype=np.float64)
    cand = np.asarray(cand, dtype=np.int64)
    # candidates sorted along the probes' longest extent: each probe scans only those within
    # one support radius along that axis (the jet at B/30: 32 of 960 candidates per probe)
    ax = int(np.argmax(np.ptp(probes, axis=1))) if n_probe > 1 else 0
    key = x[ax, cand]
    order = np.argsort(key, kind="stable")
    cand = np.ascontiguousarray(cand[order])
    key = key[order]
    reach = KAPPA * float(h[cand].max()) if cand.size else 0.0
    lo = np.searchsorted(key, probes[ax] - reach, side="left").astype(np.int64)
    hi = np.searchsorted(key, probes[ax] + reach, side="right").astype(np.int64)
    _interact_probes(probes, x, w, phi, h, cand, lo, hi, int(kid), g, grad is not None, out, wsum)
    return out, wsum
