r"""Renormalised SPH gradients (first pass of MUSCL).

.. math::
    (\nabla\phi)_i = L_i \sum_j \omega_j (\phi_j - \phi_i) \nabla_i W_{ij},\qquad
    L_i = \Big[\sum_j \omega_j \nabla_i W_{ij} \otimes (x_j - x_i)\Big]^{-1}

exact for linear fields; L_i falls back to the identity where the matrix is
ill-conditioned (truncated support at a free surface: ``det M < det_min``).
The same pass gathers the two support diagnostics of the method:
:math:`b_i = \sum_j \omega_j \nabla_i W_{ij}` (zero for a full homogeneous
support) and the Shepard sum :math:`S_i = \sum_j \omega_j W_{ij} + \omega_i W(0)`.
"""
import math

from .._numba import pnjit, prange
from ..kernels import kernel_fac, kernel_w


@pnjit
def _interact_gradients(n_real, kid, x, h, w, rho, v, ptr, idx, det_min,
                        grad_rho, grad_v, b, shepard, det_m):
    dim = x.shape[0]
    for i in prange(n_real):
        xi0 = x[0, i]
        xi1 = x[1, i] if dim > 1 else 0.0
        xi2 = x[2, i] if dim > 2 else 0.0
        vi0 = v[0, i]
        vi1 = v[1, i] if dim > 1 else 0.0
        vi2 = v[2, i] if dim > 2 else 0.0
        rhoi = rho[i]
        hi = h[i]
        m00 = m01 = m02 = m10 = m11 = m12 = m20 = m21 = m22 = 0.0
        gr0 = gr1 = gr2 = 0.0
        g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
        b0 = b1 = b2 = 0.0
        sh = w[i] * kernel_w(kid, 0.0, hi, dim)
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            d0 = xi0 - x[0, j]
            d1 = xi1 - x[1, j] if dim > 1 else 0.0
            d2 = xi2 - x[2, j] if dim > 2 else 0.0
            r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            hij = 0.5 * (hi + h[j])
            fac = kernel_fac(kid, r, hij, dim)
            if fac == 0.0:
                continue
            wj = w[j]
            sh += wj * kernel_w(kid, r, hij, dim)
            # grad_i W_ij = fac (x_i - x_j); weighted by w_j
            a0 = wj * fac * d0
            a1 = wj * fac * d1
            a2 = wj * fac * d2
            b0 += a0
            b1 += a1
            b2 += a2
            # M_ab = sum w_j gradW_a (x_j - x_i)_b ; (x_j - x_i) = -d
            m00 -= a0 * d0
            m01 -= a0 * d1
            m02 -= a0 * d2
            m10 -= a1 * d0
            m11 -= a1 * d1
            m12 -= a1 * d2
            m20 -= a2 * d0
            m21 -= a2 * d1
            m22 -= a2 * d2
            dr = rho[j] - rhoi
            gr0 += dr * a0
            gr1 += dr * a1
            gr2 += dr * a2
            dv0 = v[0, j] - vi0
            dv1 = (v[1, j] - vi1) if dim > 1 else 0.0
            dv2 = (v[2, j] - vi2) if dim > 2 else 0.0
            g00 += dv0 * a0
            g01 += dv0 * a1
            g02 += dv0 * a2
            g10 += dv1 * a0
            g11 += dv1 * a1
            g12 += dv1 * a2
            g20 += dv2 * a0
            g21 += dv2 * a1
            g22 += dv2 * a2
        # complete the unused dimensions so that the 3x3 algebra below is generic
        if dim < 3:
            m22 = 1.0
        if dim < 2:
            m11 = 1.0
        det = (m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20)
               + m02 * (m10 * m21 - m11 * m20))
        det_m[i] = det
        if det > det_min:
            inv = 1.0 / det
            l00 = (m11 * m22 - m12 * m21) * inv
            l01 = (m02 * m21 - m01 * m22) * inv
            l02 = (m01 * m12 - m02 * m11) * inv
            l10 = (m12 * m20 - m10 * m22) * inv
            l11 = (m00 * m22 - m02 * m20) * inv
            l12 = (m02 * m10 - m00 * m12) * inv
            l20 = (m10 * m21 - m11 * m20) * inv
            l21 = (m01 * m20 - m00 * m21) * inv
            l22 = (m00 * m11 - m01 * m10) * inv
        else:
            l00 = l11 = l22 = 1.0
            l01 = l02 = l10 = l12 = l20 = l21 = 0.0
        # grad = L raw (raw_b index is the derivative direction)
        c0 = l00 * gr0 + l01 * gr1 + l02 * gr2
        c1 = l10 * gr0 + l11 * gr1 + l12 * gr2
        c2 = l20 * gr0 + l21 * gr1 + l22 * gr2
        grad_rho[0, i] = c0
        b[0, i] = b0
        shepard[i] = sh
        grad_v[0, 0, i] = l00 * g00 + l01 * g01 + l02 * g02
        if dim > 1:
            grad_rho[1, i] = c1
            b[1, i] = b1
            grad_v[0, 1, i] = l10 * g00 + l11 * g01 + l12 * g02
            grad_v[1, 0, i] = l00 * g10 + l01 * g11 + l02 * g12
            grad_v[1, 1, i] = l10 * g10 + l11 * g11 + l12 * g12
        if dim > 2:
            grad_rho[2, i] = c2
            b[2, i] = b2
            grad_v[0, 2, i] = l20 * g00 + l21 * g01 + l22 * g02
            grad_v[1, 2, i] = l20 * g10 + l21 * g11 + l22 * g12
            grad_v[2, 0, i] = l00 * g20 + l01 * g21 + l02 * g22
            grad_v[2, 1, i] = l10 * g20 + l11 * g21 + l12 * g22
            grad_v[2, 2, i] = l20 * g20 + l21 * g21 + l22 * g22
