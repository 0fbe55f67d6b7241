r"""Free-streamline theory of a plane jet impinging normally on a flat plate (case J).

A 2D jet of width :math:`B` and speed :math:`U` hits the infinite plate
:math:`y = 0`. With :math:`s = q/U` the speed on the plate relative to
:math:`U` and :math:`x` measured from the stagnation point (Michell 1890,
Milne-Thomson; derived in docs/cases.md),

.. math::
    \frac{|x|}{B} = \frac{2}{\pi}\left(\operatorname{artanh} s + \arctan s\right),
    \qquad C_p = \frac{p - p_0}{\tfrac12 \rho U^2} = 1 - s^2,

and the same law holds on the jet axis with :math:`y` in place of :math:`|x|`
(the hodograph map :math:`z(\zeta) \propto \operatorname{artanh}\zeta +
\arctan\zeta` sends :math:`\zeta = i s` to the axis). The plate force is
:math:`\tfrac12\rho U^2 \int C_p\,dx = \rho U^2 B`: the jet momentum flux.

Inversion: writing :math:`s = \tanh a`, the law reads
:math:`g(a) = a + \arctan(\tanh a) = \pi |x| / (2B)`, with :math:`g` increasing
and :math:`a \le g(a) \le a + \pi/4`, so :math:`a` is bracketed in an interval
of width :math:`\pi/4` and found by bisection; then
:math:`C_p = 1 - \tanh^2 a = \operatorname{sech}^2 a`, accurate in relative
terms even far down the wall jet where :math:`s \to 1`.

Pure NumPy; no numba (evaluated once per run, on a handful of points).

References
----------
Michell, J. H. (1890). On the theory of free stream lines. *Phil. Trans. R. Soc.
Lond. A*, 181, 389-431. https://doi.org/10.1098/rsta.1890.0007

Milne-Thomson, L. M. (1968). *Theoretical Hydrodynamics*, 5th ed., Macmillan,
chapter XI (free streamlines).
"""
import numpy as np

_N_BISECT = 64  # bracket width pi/4 -> below double spacing of a after ~55 halvings


def x_over_b_of_s(s):
    r"""Distance from the stagnation point where the plate speed is :math:`sU`.

    .. math:: |x|/B = \frac{2}{\pi}\left(\operatorname{artanh} s + \arctan s\right)

    Parameters
    ----------
    s : array_like
        Speed ratio :math:`q/U` in :math:`[0, 1]` (``s = 1`` gives ``inf``).

    Returns
    -------
    ndarray or float
        :math:`|x|/B`.
    """
    s = np.asarray(s, dtype=np.float64)
    with np.errstate(divide="ignore"):
        out = (2.0 / np.pi) * (np.arctanh(s) + np.arctan(s))
    return out[()] if out.ndim == 0 else out


def _a_of_distance(d_over_b):
    """a = artanh(s) solving a + arctan(tanh a) = pi d / (2B), d >= 0 (vectorised bisection)."""
    g = 0.5 * np.pi * np.abs(np.asarray(d_over_b, dtype=np.float64))
    lo = np.maximum(g - 0.25 * np.pi, 0.0)
    hi = g.copy()
    for _ in range(_N_BISECT):
        mid = 0.5 * (lo + hi)
        below = mid + np.arctan(np.tanh(mid)) < g
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def _sech2(a):
    """sech^2 a = 4 e^{-2a} / (1 + e^{-2a})^2, a >= 0, without overflow."""
    e = np.exp(-2.0 * a)
    return 4.0 * e / (1.0 + e) ** 2


def speed_ratio_plate(x_over_b):
    r"""Plate speed :math:`s = q/U` at :math:`x/B` (inverse of :func:`x_over_b_of_s`).

    Parameters
    ----------
    x_over_b : array_like
        Abscissa along the plate from the stagnation point, in units of B (either sign).

    Returns
    -------
    ndarray or float
        :math:`s \in [0, 1)`.
    """
    out = np.tanh(_a_of_distance(x_over_b))
    return out[()] if out.ndim == 0 else out


def cp_plate(x_over_b):
    r"""Pressure coefficient on the plate, :math:`C_p = 1 - s^2` with :math:`s(|x|/B)`.

    Parameters
    ----------
    x_over_b : array_like
        Abscissa along the plate from the stagnation point, in units of B (either sign).

    Returns
    -------
    ndarray or float
        :math:`C_p`, 1 at the stagnation point, decaying like
        :math:`4 e^{-\pi|x|/B + \pi/2}` down the wall jets.
    """
    out = _sech2(_a_of_distance(x_over_b))
    return out[()] if out.ndim == 0 else out


def cp_axis(y_over_b):
    r"""Pressure coefficient on the jet axis at height :math:`y/B` above the stagnation point.

    Same law as on the plate: :math:`y/B = (2/\pi)(\operatorname{artanh} s + \arctan s)`,
    :math:`C_p = 1 - s^2` (``y`` >= 0 is physical; the sign is ignored).

    Parameters
    ----------
    y_over_b : array_like
        Height above the plate in units of B.

    Returns
    -------
    ndarray or float
        :math:`C_p` (about 0.0016 at y = 3B, the inlet of case J).
    """
    return cp_plate(y_over_b)


def plate_cp_integral(n_gauss=32):
    r"""Integral of :math:`C_p` over the whole plate, in units of B (theory: 2).

    Done in :math:`s`-space, which maps the infinite wall jets onto
    :math:`s \in [0, 1)`:

    .. math::
        \int_{-\infty}^{\infty} C_p \, d\frac{x}{B}
        = 2 \int_0^1 (1 - s^2)\, \frac{2}{\pi}
          \left(\frac{1}{1 - s^2} + \frac{1}{1 + s^2}\right) ds,

    where the factor :math:`1 - s^2` cancels the end-point singularity of
    :math:`dx/ds` analytically, leaving a smooth integrand for Gauss-Legendre.

    Parameters
    ----------
    n_gauss : int
        Number of Gauss-Legendre nodes.

    Returns
    -------
    float
    """
    nodes, weights = np.polynomial.legendre.leggauss(n_gauss)
    s = 0.5 * (nodes + 1.0)  # [-1, 1] -> [0, 1]
    one_m_s2 = 1.0 - s * s
    integrand = (2.0 / np.pi) * (1.0 + one_m_s2 / (1.0 + s * s))  # (1 - s^2) dx/ds
    return float(2.0 * 0.5 * np.sum(weights * integrand))


def plate_force_over_rho_u2_b(n_gauss=32):
    r"""Plate force per unit span over :math:`\rho U^2 B` (theory: 1, the jet momentum flux).

    .. math:: \frac{F}{\rho U^2 B} = \frac{1}{2} \int_{-\infty}^{\infty} C_p \, d\frac{x}{B}

    Parameters
    ----------
    n_gauss : int
        Number of Gauss-Legendre nodes (see :func:`plate_cp_integral`).

    Returns
    -------
    float
    """
    return 0.5 * plate_cp_integral(n_gauss)


# ---------------------------------------------------------------------- the whole flow field
def inside(x, y, b, tol=0.0):
    r"""True where :math:`(x, y)`, :math:`y \ge 0`, lies in the theoretical flow.

    The free streamline (:math:`\zeta = e^{i\theta}`) is
    :math:`\tanh^2 X + \tanh^2 Y = 1` with :math:`X = \pi(|x| - B/2)/B`,
    :math:`Y = \pi(y - B/2)/B`: it leaves the jet edge :math:`|x| = B/2` far
    upstream and ends on the wall-jet surface :math:`y = B/2` far downstream.
    """
    xx = np.pi * (np.abs(np.asarray(x, dtype=np.float64)) - 0.5 * b) / b
    yy = np.pi * (np.asarray(y, dtype=np.float64) - 0.5 * b) / b
    return (xx <= 0.0) | (yy <= 0.0) | (np.tanh(xx) ** 2 + np.tanh(yy) ** 2 < 1.0 + tol)


def flow_field(x, y, b, u, n_newton=40):
    r"""Velocity and pressure coefficient of the free-streamline flow at points of the fluid.

    The complex velocity :math:`\zeta = (v_x - i v_y)/U` of the quarter
    :math:`x \ge 0` fills the quarter disk :math:`|\zeta| < 1`,
    :math:`\arg\zeta \in [0, \pi/2]`, and :math:`z(\zeta)` maps it onto the flow.
    The flow is symmetric about the diagonal, :math:`\zeta(y + ix) = i\,\overline{\zeta(x + iy)}`,
    so only points with :math:`y \le x` are solved, in :math:`\sigma = \operatorname{artanh}\zeta`,
    where the wall jet (:math:`\zeta \to 1`) is well conditioned:

    .. math:: z = \frac{2B}{\pi}\big(\sigma + \arctan\tanh\sigma\big), \qquad
              \frac{dz}{d\sigma} = \frac{2B}{\pi}\Big(1 + \frac{1}{\cosh 2\sigma}\Big),

    by Newton's method started from the plate law; then :math:`C_p = 1 - |\zeta|^2`
    (Bernoulli) and the half :math:`x < 0` by symmetry.

    Parameters
    ----------
    x, y : array_like
        Points with :math:`y \ge 0` inside the flow (:func:`inside`).
    b, u : float
        Jet width and speed.

    Returns
    -------
    (vx, vy, cp) : ndarrays

    Raises
    ------
    ValueError
        For a point outside the flow, or if Newton's method does not converge.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    out = ~inside(x, y, b, tol=1e-9) | (y < 0.0)  # the free streamline itself included
    if out.any():
        k = int(np.flatnonzero(out.ravel())[0])
        raise ValueError(f"jet theory: ({x.flat[k]:.6g}, {y.flat[k]:.6g}) is outside the jet "
                         f"(above the free streamline or below the plate)")
    ax = np.abs(x)
    swap = y > ax
    p = np.where(swap, y, ax)  # the point reflected into the sector y <= x
    q = np.where(swap, ax, y)
    zp = p + 1j * q
    a = _a_of_distance(p / b)
    sigma = a + 1j * np.minimum(0.5 * np.pi * q / (b * (1.0 + 1.0 / np.cosh(2.0 * a))), 0.25 * np.pi - 1e-3)
    c = 2.0 * b / np.pi
    for _ in range(n_newton):
        f = c * (sigma + np.arctan(np.tanh(sigma))) - zp
        step = f / (c * (1.0 + 1.0 / np.cosh(2.0 * sigma)))
        big = np.abs(step) > 0.5
        step = np.where(big, step * 0.5 / np.maximum(np.abs(step), 1e-300), step)
        sigma = sigma - step
    err = np.abs(c * (sigma + np.arctan(np.tanh(sigma))) - zp)
    if err.size and float(err.max()) > 1e-9 * b:
        worst = int(np.argmax(err))
        raise ValueError(f"jet theory: no flow solution at ({x.flat[worst]:.6g}, {y.flat[worst]:.6g}) "
                         f"(residual {float(err.max()):.3g} m): outside the jet?")
    zeta = np.tanh(sigma)
    zeta = np.where(swap, 1j * np.conj(zeta), zeta)
    sign = np.where(x < 0.0, -1.0, 1.0)
    return sign * u * zeta.real, -u * zeta.imag, 1.0 - np.abs(zeta) ** 2
