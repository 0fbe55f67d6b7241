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


def _windows(points, x, h, cand):
    """The candidates sorted along the points' longest extent, and each point's window
    [lo, hi) of those within one support radius along that axis (the jet at B/30: 32 of 960
    candidates per probe)."""
    cand = np.asarray(cand, dtype=np.int64)
    ax = int(np.argmax(np.ptp(points, axis=1))) if points.shape[1] > 1 else 0
    key = x[ax, cand]
    order = np.argsort(key, kind="stable")
    cand = np.ascontiguousarray(cand[order])
    key = key[order]
    reach = KAPPA * float(h[cand].max()) if cand.size else 0.0
    lo = np.searchsorted(key, points[ax] - reach, side="left").astype(np.int64)
    hi = np.searchsorted(key, points[ax] + reach, side="right").astype(np.int64)
    return cand, lo, hi


def shepard_at(probes, x, w, phi, h, cand, kid, grad=None):
    """Shepard-interpolated ``phi`` at ``probes`` (dim, n_probe) from the particles ``cand``.

    Returns (values, weight sums); a probe with no particle in reach gets NaN.
    """
    n_probe = probes.shape[1]
    out = np.empty(n_probe)
    wsum = np.empty(n_probe)
    g = grad if grad is not None else np.zeros((probes.shape[0], 1))
    probes = np.ascontiguousarray(probes, dtype=np.float64)
    cand, lo, hi = _windows(probes, x, h, cand)
    _interact_probes(probes, x, w, phi, h, cand, lo, hi, int(kid), g, grad is not None, out, wsum)
    return out, wsum


@pnjit
def _interact_points(points, x, w, h, p, v, cand, lo, hi, kid, out_p, out_v, wsum):
    """Point k: Shepard p and v and the weight sum over the candidates ``cand[lo[k]:hi[k]]``."""
    dim = points.shape[0]
    for k in prange(points.shape[1]):
        den = 0.0
        num_p = 0.0
        num_v = np.zeros(dim)
        for c in range(lo[k], hi[k]):
            j = cand[c]
            r2 = 0.0
            for a in range(dim):
                d = points[a, k] - x[a, j]
                r2 += d * d
            wk = kernel_w(kid, r2**0.5, h[j], dim)
            if wk == 0.0:
                continue
            wt = w[j] * wk
            den += wt
            num_p += wt * p[j]
            for a in range(dim):
                num_v[a] += wt * v[a, j]
        wsum[k] = den
        if den > 0.0:
            out_p[k] = num_p / den
            for a in range(dim):
                out_v[a, k] = num_v[a] / den
        else:
            out_p[k] = np.nan
            for a in range(dim):
                out_v[a, k] = np.nan


def sample_points(points, x, w, h, p, v, cand, kid):
    r"""Shepard pressure and velocity at ``points`` (dim, n_point) from the particles ``cand``,
    and the Shepard sum :math:`S(x_k) = \sum_j \omega_j W(x_k - x_j, h_j)` (the kernel-weighted
    fluid fraction: 1 inside the fluid, 1/2 on a flat free surface, 0 beyond one support radius).

    Returns (p (n_point,), v (dim, n_point), S (n_point,)); p and v are NaN where S = 0.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    n_point = points.shape[1]
    out_p = np.empty(n_point)
    out_v = np.empty((points.shape[0], n_point))
    wsum = np.empty(n_point)
    cand, lo, hi = _windows(points, x, h, cand)
    _interact_points(points, x, w, h, p, v, cand, lo, hi, int(kid), out_p, out_v, wsum)
    return out_p, out_v, wsum


def shepard_over_ranks(values, wsum, allreduce):
    r"""Shepard values from the sums of all ranks of a distributed run: each rank's values
    :math:`\phi = \sum_j \omega_j \phi_j W_j / S` (arrays ``(..., n_point)``, NaN where its Shepard
    sum S = ``wsum`` is 0) give :math:`\phi S`; ``allreduce`` sums those and S over the ranks.
    Returns (the values, NaN where the summed S is 0; the summed S)."""
    n = wsum.size
    wet = wsum > 0.0
    tot = allreduce(np.concatenate([np.where(wet, v * wsum, 0.0).ravel() for v in values] + [wsum]))
    s = tot[-n:]
    out = []
    off = 0
    with np.errstate(invalid="ignore", divide="ignore"):
        for v in values:
            out.append(np.where(s > 0.0, tot[off: off + v.size].reshape(v.shape) / s, np.nan))
            off += v.size
    return out, s
