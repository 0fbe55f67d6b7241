r"""Numbered slope limiters for the pair-wise MUSCL extrapolation.

For the pair (i, j) with :math:`\Delta = \phi_j - \phi_i` and
:math:`s_i = \nabla\phi_i \cdot (x_j - x_i)`, the reconstructed states are

.. math::
    \phi_L = \phi_i + \tfrac12 \operatorname{lim}(s_i, \Delta), \qquad
    \phi_R = \phi_j - \tfrac12 \operatorname{lim}(s_j, \Delta).

:func:`limited_slope` returns the increment :math:`\operatorname{lim}(s, \Delta)
= \psi(r)\,\Delta`, :math:`r = s/\Delta`, a limited average of the two slope
estimates:

=============  ==================================================  ===========================
limiter        :math:`\operatorname{lim}(s, \Delta)`               :math:`\psi(r)`, r > 0
=============  ==================================================  ===========================
minmod         :math:`\operatorname{minmod}(s, \Delta)`            :math:`\min(r, 1)`
van Leer       :math:`(s\Delta + |s\Delta|)/(s + \Delta)`          :math:`2r/(1 + r)`
van Albada     :math:`s\Delta(s + \Delta)/(s^2 + \Delta^2)`        :math:`r(r + 1)/(r^2 + 1)`
none           0 (first order)                                     0
unlimited      :math:`s` (plain linear extrapolation, not TVD)      r
=============  ==================================================  ===========================

All limited ones give 0 when :math:`s\Delta \le 0` and lie in the TVD region
:math:`0 \le \psi(r) \le \min(2r, 2)`. Every limiter is exactly odd,
``lim(-s, -d) == -lim(s, d)``, so the pair (j, i) reconstructs the same
interface states as (i, j) and the fluxes stay antisymmetric. Van Leer and van
Albada are evaluated through the ratio of the smaller to the larger slope
(no overflow for tiny :math:`\Delta`, and ``lim(d, d) == d`` exactly).

References
----------
van Leer, B. (1974). Towards the ultimate conservative difference scheme II.
*J. Comput. Phys.*, 14, 361-370. https://doi.org/10.1016/0021-9991(74)90019-9

van Albada, G. D., van Leer, B., & Roberts, W. W. (1982). A comparative study of
computational methods in cosmic gas dynamics. *Astron. Astrophys.*, 108, 76-84.

Sweby, P. K. (1984). High resolution schemes using flux limiters for hyperbolic
conservation laws. *SIAM J. Numer. Anal.*, 21, 995-1011. https://doi.org/10.1137/0721062
"""
from enum import IntEnum

from .._numba import njit


class LimiterId(IntEnum):
    """Integer ids of the limiters understood by :func:`limited_slope`."""

    MINMOD = 0
    VANLEER = 1
    VANALBADA = 2
    NONE = 3  # first order: zero increment
    UNLIMITED = 4  # plain linear extrapolation


# config name -> id; tests parametrise over this table, so a new limiter is tested automatically
LIMITER_NAMES = {"minmod": 0, "vanleer": 1, "vanalbada": 2, "none": 3, "unlimited": 4}

# plain ints, frozen into the compiled function (NONE needs none: it is the fall-through 0)
_MINMOD = int(LimiterId.MINMOD)
_VANLEER = int(LimiterId.VANLEER)
_VANALBADA = int(LimiterId.VANALBADA)
_UNLIMITED = int(LimiterId.UNLIMITED)


@njit
def limited_slope(lim_id, s, delta):
    r"""Limited increment :math:`\operatorname{lim}(s, \Delta)` (module docstring).

    Parameters
    ----------
    lim_id : int
        Limiter id (a :class:`LimiterId`); an unknown id gives the first-order
        zero increment (compiled code raises nothing: validate names with
        ``LIMITER_NAMES`` in Python).
    s : float
        Gradient slope :math:`\nabla\phi_i \cdot (x_j - x_i)`.
    delta : float
        Pair difference :math:`\phi_j - \phi_i`.

    Returns
    -------
    float
        The increment; :math:`\phi_L = \phi_i + \operatorname{lim}/2`.
    """
    if lim_id == _UNLIMITED:
        return s
    # opposite signs or a zero slope: local extremum, first order for every limiter below
    # (sign tests, not s * delta > 0, which underflows for tiny slopes)
    if not ((s > 0.0 and delta > 0.0) or (s < 0.0 and delta < 0.0)):
        return 0.0
    if lim_id == _MINMOD:
        if s > 0.0:
            return min(s, delta)
        return max(s, delta)
    if lim_id == _VANLEER:
        # 2 s d / (s + d), via the ratio t = smaller/larger in (0, 1]
        if abs(s) <= abs(delta):
            t = s / delta
            return 2.0 * s / (1.0 + t)  # = delta 2t/(1+t), without rounding s/delta back (subnormals)
        t = delta / s
        return delta * (2.0 / (1.0 + t))
    if lim_id == _VANALBADA:
        # s d (s + d) / (s^2 + d^2), via the same ratio
        if abs(s) <= abs(delta):
            t = s / delta
            return s * ((t + 1.0) / (t * t + 1.0))
        t = delta / s
        return delta * ((1.0 + t) / (1.0 + t * t))
    return 0.0  # NONE and unknown ids
