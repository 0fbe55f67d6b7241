r"""Exact Riemann solver for the barotropic Tait fluid, and the full self-similar solution.

The EOS is barotropic, so there is no density jump at the contact: the star
region between the two waves is one uniform state :math:`(\rho(p^*), u^*)`::

          t
          |     u* (contact, invisible)
     left  \    :    /  right
     wave   \   :   /   wave        shock (p* > p_K) or rarefaction (p* <= p_K)
             \ star/
       L      \ : /       R
    -----------\:/----------- x

The star pressure is the root of

.. math::
    F(p) = f_L(p) + f_R(p) + u_R - u_L = 0,

    f_K(p) = \begin{cases}
        \dfrac{2\,(c(\rho(p)) - c_K)}{\gamma - 1} & p \le p_K \ \text{(rarefaction)},\\[1ex]
        \sqrt{\dfrac{(p - p_K)(\rho(p) - \rho_K)}{\rho(p)\,\rho_K}} & p > p_K \ \text{(shock)},
    \end{cases}

and :math:`u^* = \tfrac12(u_L + u_R) + \tfrac12(f_R(p^*) - f_L(p^*))`. The
rarefaction branch is the Riemann invariant :math:`u \pm \int dp/(\rho c) = u \pm
2c/(\gamma - 1)` (Tait: :math:`c \propto \rho^{(\gamma-1)/2}`); the shock branch
is the Rankine-Hugoniot velocity jump. :math:`F` is increasing with
:math:`f_K'(p) = 1/(\rho c)` on the rarefaction branch and

.. math::
    f_K'(p) = \tfrac12\left(\sqrt{a/\delta} + \sqrt{\delta/a}\,/(\rho c)^2\right),
    \quad \delta = p - p_K,\ a = 1/\rho_K - 1/\rho(p)

on the shock branch.

If even the cavitation pressure :math:`p_{vac} = p_0 - \rho_0 c_0^2/\gamma`
(where :math:`\rho \to 0`) gives :math:`F(p_{vac}) \ge 0`, the two rarefactions
open a vacuum: the solver then returns :math:`p^* = p_{vac}` and the
:math:`u^*` of the formula above evaluated there, finite, never NaN.

References
----------
Toro, E. F. (2009). *Riemann Solvers and Numerical Methods for Fluid Dynamics*,
3rd ed., chapter 4 (exact solver, Newton on the star pressure).
https://doi.org/10.1007/b79761

Ivings, M. J., Causon, D. M., & Toro, E. F. (1998). On Riemann solvers for
compressible liquids. *Int. J. Numer. Meth. Fluids*, 28, 395-418.
https://doi.org/10.1002/(SICI)1097-0363(19980915)28:3<395::AID-FLD718>3.0.CO;2-S
"""
import math

import numpy as np

from .._numba import njit
from ..physics.eos import tait_c, tait_p, tait_rho
from .acoustic import acoustic_solve

MAX_ITER = 60  # Newton converges in 2-6 steps; the rest is room for the bisection fallback
REL_TOL = 1e-12  # on the absolute pressure p - p_vac


@njit
def _wave_curve(p, rho_k, p_k, c_k, rho0, c0, gamma, p0):
    r"""Wave function :math:`f_K(p)` and its derivative :math:`f_K'(p)`.

    Parameters
    ----------
    p : float
        Trial star pressure.
    rho_k, p_k, c_k : float
        State K (left or right): density, pressure, sound speed.
    rho0, c0, gamma, p0 : float
        Tait parameters.

    Returns
    -------
    f, df : float
        :math:`f_K(p)` and :math:`f_K'(p) > 0` (module docstring).
    """
    rho = tait_rho(p, rho0, c0, gamma, p0)
    c = tait_c(rho, rho0, c0, gamma)
    if p <= p_k:
        return 2.0 * (c - c_k) / (gamma - 1.0), 1.0 / (rho * c)
    delta = p - p_k
    a = (rho - rho_k) / (rho * rho_k)  # 1/rho_K - 1/rho(p)
    if a > 0.0:
        z = rho * c
        return math.sqrt(delta * a), 0.5 * (math.sqrt(a / delta) + math.sqrt(delta / a) / (z * z))
    # rho(p) == rho_K to round-off (or slightly inconsistent rho_K, p_K): weak-shock limit
    z_k = rho_k * c_k
    return delta / z_k, 1.0 / z_k


@njit
def exact_solve(rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma, p0):
    r"""Star pressure and normal velocity of the exact Tait Riemann problem.

    Safeguarded Newton on :math:`F(p) = f_L + f_R + u_R - u_L` (module
    docstring): the iterate is kept inside a bracket :math:`(a, b)` with
    :math:`F(a) < 0 < F(b)`, starting from :math:`a = p_{vac}`,
    :math:`b = \infty` (no upper bound yet); a Newton step that leaves the bracket is replaced by a
    bisection. Stops when the step is below ``REL_TOL`` times
    :math:`p - p_{vac}`, or after ``MAX_ITER`` steps. The initial guess is the
    two-rarefaction solution (exact when :math:`p^* \le \min(p_L, p_R)`)

    .. math::
        c_{tr} = \tfrac12 (c_L + c_R) - \tfrac{\gamma - 1}{4}(u_R - u_L),

    otherwise the acoustic :math:`p^*`. Every operation treats L and R
    symmetrically, so swapping them and negating the velocities returns the
    same :math:`p^*` and :math:`-u^*` bitwise.

    Parameters
    ----------
    rho_l, u_l, p_l : float
        Left state: density (> 0), velocity along ``n`` (from L to R), pressure.
    rho_r, u_r, p_r : float
        Right state.
    rho0, c0, gamma, p0 : float
        Tait parameters.

    Returns
    -------
    p_star, u_star : float
        Star pressure (``p_vac`` if a vacuum opens) and star velocity.
    """
    c_l = tait_c(rho_l, rho0, c0, gamma)
    c_r = tait_c(rho_r, rho0, c0, gamma)
    du = u_r - u_l
    # uniform pressure and velocity: the data is the star state, skip the round-off of the EOS
    if p_l == p_r and du == 0.0:
        return p_l, 0.5 * (u_l + u_r)

    # Cavitation: if the deepest rarefactions cannot absorb u_R - u_L, a vacuum opens
    p_vac = p0 - rho0 * c0 * c0 / gamma
    f_l, df_l = _wave_curve(p_vac, rho_l, p_l, c_l, rho0, c0, gamma, p0)
    f_r, df_r = _wave_curve(p_vac, rho_r, p_r, c_r, rho0, c0, gamma, p0)
    if (f_l + f_r) + du >= 0.0:
        return p_vac, 0.5 * (u_l + u_r) + 0.5 * (f_r - f_l)

    # Initial guess: two rarefactions if consistent, else acoustic
    p_guess = acoustic_solve(rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma)[0]
    c_tr = 0.5 * (c_l + c_r) - 0.25 * (gamma - 1.0) * du
    if c_tr > 0.0:
        p_tr = tait_p(rho0 * (c_tr / c0) ** (2.0 / (gamma - 1.0)), rho0, c0, gamma, p0)
        if p_tr <= min(p_l, p_r):
            p_guess = p_tr
    if not p_guess > p_vac:  # also catches NaN from absurd data
        p_guess = 0.5 * (p_vac + max(max(p_l, p_r), p0))

    # Safeguarded Newton
    # bracket flag instead of b = inf: fastmath builds may assume no infinities
    a = p_vac
    b = p_vac
    have_b = False
    p = p_guess
    for _ in range(MAX_ITER):
        f_l, df_l = _wave_curve(p, rho_l, p_l, c_l, rho0, c0, gamma, p0)
        f_r, df_r = _wave_curve(p, rho_r, p_r, c_r, rho0, c0, gamma, p0)
        res = (f_l + f_r) + du
        if res == 0.0:
            break
        if res < 0.0:
            a = p
        else:
            b = p
            have_b = True
        p_new = p - res / (df_l + df_r)
        if not (p_new > a and (p_new < b or not have_b)):
            if have_b:
                p_new = 0.5 * (a + b)
            else:  # no upper bracket yet and a useless Newton step: expand
                p_new = p + 2.0 * (p - p_vac)
        done = abs(p_new - p) <= REL_TOL * (p_new - p_vac)
        p = p_new
        if done:
            break

    f_l, df_l = _wave_curve(p, rho_l, p_l, c_l, rho0, c0, gamma, p0)
    f_r, df_r = _wave_curve(p, rho_r, p_r, c_r, rho0, c0, gamma, p0)
    return p, 0.5 * (u_l + u_r) + 0.5 * (f_r - f_l)


def sample_exact_solution(xi, rho_l, u_l, rho_r, u_r, rho0, c0, gamma, p0):
    r"""Self-similar solution of the Tait Riemann problem, sampled at ``xi = (x - x0)/t``.

    Pressures follow the EOS, :math:`p_K = p(\rho_K)`. The star state is
    :math:`p^*, u^*` from :func:`exact_solve` and :math:`\rho^* = \rho(p^*)`,
    :math:`c^* = c(\rho^*)`. Left wave (the right wave is its mirror image):

    - shock (:math:`p^* > p_L`), speed from mass conservation
      :math:`S_L = (\rho^* u^* - \rho_L u_L)/(\rho^* - \rho_L)`;
    - rarefaction fan from :math:`u_L - c_L` to :math:`u^* - c^*`, on which
      :math:`u - c = \xi` and :math:`u + 2c/(\gamma - 1) = u_L + 2c_L/(\gamma - 1)`:

      .. math::
          c = \frac{\gamma - 1}{\gamma + 1}\left(u_L + \frac{2 c_L}{\gamma - 1} - \xi\right),
          \qquad u = \xi + c,\qquad \rho = \rho_0 (c/c_0)^{2/(\gamma - 1)}.

    If a vacuum opens (:math:`u_R - u_L \ge 2(c_L + c_R)/(\gamma - 1)`), the fans
    end where :math:`c = 0` and the region between them is returned as
    :math:`\rho = 0`, :math:`p = p_{vac}`, :math:`u = \xi`.

    Parameters
    ----------
    xi : array_like
        Similarity coordinate :math:`(x - x_0)/t`.
    rho_l, u_l, rho_r, u_r : float
        Left and right densities and velocities.
    rho0, c0, gamma, p0 : float
        Tait parameters.

    Returns
    -------
    rho, u, p : ndarray
        Density, velocity and pressure at ``xi`` (same shape).
    """
    xi = np.asarray(xi, dtype=np.float64)
    gm1 = gamma - 1.0
    k = gm1 / (gamma + 1.0)
    p_l = tait_p(rho_l, rho0, c0, gamma, p0)
    p_r = tait_p(rho_r, rho0, c0, gamma, p0)
    c_l = tait_c(rho_l, rho0, c0, gamma)
    c_r = tait_c(rho_r, rho0, c0, gamma)
    j_l = u_l + 2.0 * c_l / gm1  # invariant carried through the left fan
    j_r = u_r - 2.0 * c_r / gm1
    vacuum = j_l <= j_r
    p_s, u_s = exact_solve(rho_l, u_l, p_l, rho_r, u_r, p_r, rho0, c0, gamma, p0)
    rho_s = tait_rho(p_s, rho0, c0, gamma, p0)
    c_s = tait_c(rho_s, rho0, c0, gamma)

    # star region by default; vacuum if the fans separate
    if vacuum:
        rho = np.zeros_like(xi)
        u = xi.copy()
        p = np.full_like(xi, p0 - rho0 * c0 * c0 / gamma)
    else:
        rho = np.full_like(xi, rho_s)
        u = np.full_like(xi, u_s)
        p = np.full_like(xi, p_s)

    # Left wave
    if not vacuum and p_s > p_l:
        s_l = (rho_s * u_s - rho_l * u_l) / (rho_s - rho_l) if rho_s != rho_l else u_l - c_l
        m = xi < s_l
    else:
        tail = j_l if vacuum else u_s - c_s
        fan = (xi >= u_l - c_l) & (xi < tail)
        c_f = np.maximum(k * (j_l - xi[fan]), 0.0)
        rho[fan] = rho0 * (c_f / c0) ** (2.0 / gm1)
        u[fan] = xi[fan] + c_f
        p[fan] = tait_p(rho[fan], rho0, c0, gamma, p0)
        m = xi < u_l - c_l
    rho[m], u[m], p[m] = rho_l, u_l, p_l

    # Right wave (mirror image)
    if not vacuum and p_s > p_r:
        s_r = (rho_r * u_r - rho_s * u_s) / (rho_r - rho_s) if rho_s != rho_r else u_r + c_r
        m = xi > s_r
    else:
        tail = j_r if vacuum else u_s + c_s
        fan = (xi <= u_r + c_r) & (xi > tail)
        c_f = np.maximum(k * (xi[fan] - j_r), 0.0)
        rho[fan] = rho0 * (c_f / c0) ** (2.0 / gm1)
        u[fan] = xi[fan] - c_f
        p[fan] = tait_p(rho[fan], rho0, c0, gamma, p0)
        m = xi > u_r + c_r
    rho[m], u[m], p[m] = rho_r, u_r, p_r
    return rho, u, p
