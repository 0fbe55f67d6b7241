r"""Curved 2D walls (circular arcs, polylines) by local mirror, and their rigid motion.

A wall group is a chain of primitives (segments and circular arcs) with the fluid on one side.
Each fluid particle x within the ghost band of the group gets **one** ghost, its mirror image
across the tangent line of the group at its nearest wall point q (unit normal n into the fluid):

.. math:: x_g = x - 2\,((x - q)\cdot n)\, n = A x + b,\quad A = I - 2 n n^T,\quad b = 2 (q\cdot n) n .

On a concave arc a fan of segment mirrors would give a particle one ghost per segment within
reach (ghost sets that overlap and double the wall's weight); the local mirror gives one. Where
the nearest point is a joint of two primitives that the wall turns away from the fluid at (a
convex corner), n = (x - q)/|x - q| (the corner acts as a rounded one); at an open end of the
chain the wall is extended by its end tangent line over one ghost band (as a segment wall is),
and a particle beyond the end gets the mirror across that line.

Rigid motion (``WallMotion``): the geometry is given in the body frame at t = 0; at time t the
body is rotated by theta(t) about its centre c, which is translated by s(t):
:math:`X(t) = c + s(t) + R(\theta(t)) (X_0 - c)`, with :math:`\dot s = U r(t)`,
:math:`\dot\theta = \omega r(t)` and r the smooth ramp :math:`3\sigma^2 - 2\sigma^3`,
:math:`\sigma = t/t_r` (1 without ramp), integrated exactly. The wall velocity at q is
:math:`u_w = \dot s + \dot\theta\, e_z\times(q - c - s)`; a ghost carries the mirrored velocity
relative to the wall, :math:`v_g = A (v_s - u_w) + u_w = A v_s + 2 (u_w\cdot n) n` (the wall's
partial Riemann problem sees :math:`p^* = p + \rho c (u - u_w)\cdot n`), and so does its transport
velocity. The pose is a function of t alone: a checkpoint (which stores t) keeps the body's state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._numba import njit, pnjit, prange
from ..particles.arrays import DORMANT, FLUID, GUARD
from .walls import held_off_walls
from .inlet_outlet import EVENTS_PER_CALL, crossing_rows, ramp  # ramp: the inlets' smooth start, 3 s^2 - 2 s^3

#: primitive types
SEGMENT = 0
ARC = 1
#: how a nearest point was found: inside a primitive, at a joint of two, at an open end
INTERIOR = 0
JOINT = 1
OPEN_END = 2

_TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------- motion
def ramp_integral(t, t_ramp):
    r""":math:`\int_0^t r(\tau) d\tau` of the smooth ramp r (``inlet_outlet.ramp``): exact."""
    if t_ramp <= 0.0:
        return max(t, 0.0)
    if t >= t_ramp:
        return 0.5 * t_ramp + (t - t_ramp)
    s = max(t, 0.0) / t_ramp
    return t_ramp * (s**3 - 0.5 * s**4)


def table_state(table, t):
    r"""(v_x, v_y, omega) and their integrals from 0 to t of a velocity table (rows t_k, v_x,
    v_y, omega; t_0 = 0), linear between rows and held after the last: the integrals are exact
    (trapezoids of the whole intervals, then the part of the current one)."""
    ts, vals = table[:, 0], table[:, 1:]
    t = max(t, 0.0)
    k = int(np.searchsorted(ts, t, side="right")) - 1  # the row at or before t
    whole = 0.5 * ((vals[1:k + 1] + vals[:k]) * (ts[1:k + 1] - ts[:k])[:, None]).sum(axis=0)
    if k + 1 < ts.size:
        a = (t - ts[k]) / (ts[k + 1] - ts[k])
        now = vals[k] + a * (vals[k + 1] - vals[k])
    else:
        now = vals[k]
    return now, whole + 0.5 * (vals[k] + now) * (t - ts[k])


@dataclass(frozen=True)
class WallMotion:
    """Prescribed rigid motion: translation velocity, angular velocity about ``center``, ramp;
    or a table in time (rows t, v_x, v_y, omega: :func:`table_state`) instead."""

    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    omega: float = 0.0
    center: np.ndarray = field(default_factory=lambda: np.zeros(2))
    ramp_time: float = 0.0
    table: np.ndarray | None = None

    def pose(self, t):
        """(cos theta, sin theta, c_x, c_y, s_x, s_y, sdot_x, sdot_y, thetadot) at time t."""
        if self.table is not None:
            now, integral = table_state(self.table, t)
            th = integral[2]
            return np.array([math.cos(th), math.sin(th), self.center[0], self.center[1], integral[0], integral[1],
                             now[0], now[1], now[2]])
        big_s = ramp_integral(t, self.ramp_time)
        r = ramp(t, self.ramp_time)
        th = self.omega * big_s
        s = self.velocity * big_s
        return np.array([math.cos(th), math.sin(th), self.center[0], self.center[1], s[0], s[1],
                         self.velocity[0] * r, self.velocity[1] * r, self.omega * r])

    @property
    def moving(self):
        if self.table is not None:
            return bool(np.any(self.table[:, 1:] != 0.0))
        return bool(np.any(self.velocity != 0.0) or self.omega != 0.0)

    def max_speed(self, extent):
        if self.table is not None:
            return float((np.hypot(self.table[:, 1], self.table[:, 2]) + np.abs(self.table[:, 3]) * extent).max())
        return float(np.linalg.norm(self.velocity) + abs(self.omega) * extent)


STILL_POSE = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


# ---------------------------------------------------------------------- geometry
@njit
def _prim_closest(k, x0, x1, ptype, prm, sign):
    """Closest point of primitive k to (x0, x1): (q0, q1, n0, n1, t0, t1, where) with n the
    fluid-side unit normal at q, t the unit tangent (direction of travel) and where -1 (start),
    0 (inside), +1 (end)."""
    if ptype[k] == SEGMENT:
        a0, a1, b0, b1 = prm[k, 0], prm[k, 1], prm[k, 2], prm[k, 3]
        d0, d1 = b0 - a0, b1 - a1
        ll = d0 * d0 + d1 * d1
        s = ((x0 - a0) * d0 + (x1 - a1) * d1) / ll
        where = 0
        if s <= 0.0:
            s = 0.0
            where = -1
        elif s >= 1.0:
            s = 1.0
            where = 1
        inv = 1.0 / math.sqrt(ll)
        t0, t1 = d0 * inv, d1 * inv
        return a0 + s * d0, a1 + s * d1, -t1 * sign[k], t0 * sign[k], t0, t1, where
    c0, c1, rad, ang0, span = prm[k, 0], prm[k, 1], prm[k, 2], prm[k, 3], prm[k, 4]
    phi = math.atan2(x1 - c1, x0 - c0)
    if span > 0.0:
        psi = (phi - ang0) % _TWO_PI
    else:
        psi = (ang0 - phi) % _TWO_PI
    where = 0
    if psi > abs(span):
        # outside the arc's angles: the nearer end
        e0 = ang0
        e1 = ang0 + span
        ds = (x0 - c0 - rad * math.cos(e0)) ** 2 + (x1 - c1 - rad * math.sin(e0)) ** 2
        de = (x0 - c0 - rad * math.cos(e1)) ** 2 + (x1 - c1 - rad * math.sin(e1)) ** 2
        if ds <= de:
            phi = e0
            where = -1
        else:
            phi = e1
            where = 1
    cp, sp = math.cos(phi), math.sin(phi)
    dirn = 1.0 if span > 0.0 else -1.0
    t0, t1 = -sp * dirn, cp * dirn
    return c0 + rad * cp, c1 + rad * sp, -t1 * sign[k], t0 * sign[k], t0, t1, where


@njit
def nearest_point(x0, x1, ptype, prm, sign, closed):
    r"""Nearest wall point of the chain to (x0, x1), in the body frame.

    Returns (q0, q1, n0, n1, d, code, beyond, kappa): the point q, the unit normal n of the mirror
    line (into the fluid), the signed distance d = (x - q).n (> 0 on the fluid side), how q was
    found (INTERIOR, JOINT, OPEN_END), at an open end how far beyond the end x lies along the end
    tangent (0 otherwise), and the wall's curvature at q, > 0 where its centre is on the fluid
    side (1/R inside an arc with the fluid on its concave side; 0 on segments, joints and ends).
    """
    m = ptype.size
    best = np.inf
    kb = 0
    q0 = q1 = n0 = n1 = t0 = t1 = 0.0
    wb = 0
    for k in range(m):
        a0, a1, b0, b1, c0, c1, wh = _prim_closest(k, x0, x1, ptype, prm, sign)
        dd = (x0 - a0) ** 2 + (x1 - a1) ** 2
        if dd < best:
            best = dd
            kb = k
            q0, q1, n0, n1, t0, t1, wb = a0, a1, b0, b1, c0, c1, wh
    r0, r1 = x0 - q0, x1 - q1
    if wb == 0:
        kappa = 0.0
        if ptype[kb] == ARC:
            # the centre is on the left of a counter-clockwise arc
            kappa = 1.0 / prm[kb, 2] if (prm[kb, 4] > 0.0) == (sign[kb] > 0.0) else -1.0 / prm[kb, 2]
        return q0, q1, n0, n1, r0 * n0 + r1 * n1, INTERIOR, 0.0, kappa
    # an end of primitive kb: a joint with the neighbour, or an open end of the chain
    other = -1
    if wb < 0 and (kb > 0 or closed):
        other = (kb - 1) % m
    elif wb > 0 and (kb < m - 1 or closed):
        other = (kb + 1) % m
    if other < 0:
        # open end: the end tangent line continues the wall
        out = -1.0 if wb < 0 else 1.0
        return q0, q1, n0, n1, r0 * n0 + r1 * n1, OPEN_END, max(out * (r0 * t0 + r1 * t1), 0.0), 0.0
    _, _, m0, m1, _, _, _ = _prim_closest(other, q0, q1, ptype, prm, sign)
    dist = math.sqrt(best)
    e1 = r0 * n0 + r1 * n1
    e2 = r0 * m0 + r1 * m1
    if dist > 1e-12 and e1 >= 0.0 and e2 >= 0.0:
        return q0, q1, r0 / dist, r1 / dist, dist, JOINT, 0.0, 0.0
    if dist > 1e-12 and e1 < 0.0 and e2 < 0.0:
        return q0, q1, -r0 / dist, -r1 / dist, -dist, JOINT, 0.0, 0.0
    s0, s1 = n0 + m0, n1 + m1
    ns = math.sqrt(s0 * s0 + s1 * s1)
    if ns < 1e-12:
        s0, s1, ns = n0, n1, 1.0
    s0 /= ns
    s1 /= ns
    return q0, q1, s0, s1, r0 * s0 + r1 * s1, JOINT, 0.0, 0.0


@njit
def world_nearest(x0, x1, ptype, prm, sign, closed, pose):
    """:func:`nearest_point` of a world point for the body at ``pose`` (WallMotion.pose), with the
    wall velocity at q: (q0, q1, n0, n1, d, code, beyond, u0, u1, kappa), all in the world frame."""
    cs, sn, c0, c1, s0, s1 = pose[0], pose[1], pose[2], pose[3], pose[4], pose[5]
    y0 = x0 - c0 - s0
    y1 = x1 - c1 - s1
    b0 = cs * y0 + sn * y1 + c0
    b1 = -sn * y0 + cs * y1 + c1
    q0, q1, n0, n1, d, code, beyond, kappa = nearest_point(b0, b1, ptype, prm, sign, closed)
    z0, z1 = q0 - c0, q1 - c1
    w0 = cs * z0 - sn * z1 + c0 + s0
    w1 = sn * z0 + cs * z1 + c1 + s1
    m0 = cs * n0 - sn * n1
    m1 = sn * n0 + cs * n1
    om = pose[8]
    u0 = pose[6] - om * (w1 - c1 - s1)
    u1 = pose[7] + om * (w0 - c0 - s0)
    return w0, w1, m0, m1, d, code, beyond, u0, u1, kappa


@pnjit
def nearest_points(x, ptype, prm, sign, closed, pose, out):
    """:func:`world_nearest` for every column of x: out rows q0, q1, n0, n1, d, code, beyond, u0, u1,
    kappa."""
    for i in prange(x.shape[1]):
        q0, q1, n0, n1, d, code, beyond, u0, u1, kappa = world_nearest(x[0, i], x[1, i], ptype, prm, sign, closed,
                                                                       pose)
        out[0, i] = q0
        out[1, i] = q1
        out[2, i] = n0
        out[3, i] = n1
        out[4, i] = d
        out[5, i] = code
        out[6, i] = beyond
        out[7, i] = u0
        out[8, i] = u1
        out[9, i] = kappa


# size_arg="g1": the end index of a ghost range bounds its length (short loops on one thread)
@pnjit(size_arg="g1")
def refresh_local_mirrors(g0, g1, src, x, base_a, base_b, ptype, prm, sign, closed, pose, ga, gb, gu, frame):
    r"""The mirror of ghosts [g0, g1) from their sources' current positions and the body's pose:
    :math:`A = (I - 2nn^T) A_0`, :math:`b = (I - 2nn^T) b_0 + 2 (q\cdot n) n`,
    :math:`u_g = 2 (u_w\cdot n) n` (A_0, b_0: a periodic image's map, identity for a real), and
    the ghost's wall frame for :func:`curved_ghost_gradients`: frame rows n0, n1, u_w0, u_w1,
    :math:`\kappa_s + \kappa_g`, the curvatures of the wall-parallel lines through the source and
    through the ghost, :math:`\kappa/(1 - \kappa d)` and :math:`\kappa/(1 + \kappa d)`, and the
    Jacobian of the curvilinear mirror, :math:`J = (1 + \kappa d)/(1 - \kappa d)`, for
    :func:`scale_ghost_volumes`."""
    for g in prange(g0, g1):
        s = src[g]
        k = g - g0
        y0 = base_a[0, 0, k] * x[0, s] + base_a[0, 1, k] * x[1, s] + base_b[0, k]
        y1 = base_a[1, 0, k] * x[0, s] + base_a[1, 1, k] * x[1, s] + base_b[1, k]
        q0, q1, n0, n1, d, code, beyond, u0, u1, kappa = world_nearest(y0, y1, ptype, prm, sign, closed, pose)
        frame[0, g] = n0
        frame[1, g] = n1
        frame[2, g] = u0
        frame[3, g] = u1
        ks = 0.0
        jac = 1.0
        if kappa != 0.0 and d >= 0.0 and abs(kappa * d) < 0.9:
            ks = kappa / (1.0 - kappa * d) + kappa / (1.0 + kappa * d)
            jac = (1.0 + kappa * d) / (1.0 - kappa * d)
        frame[4, g] = ks
        frame[5, g] = jac
        r00 = 1.0 - 2.0 * n0 * n0
        r01 = -2.0 * n0 * n1
        r11 = 1.0 - 2.0 * n1 * n1
        for c in range(2):
            ga[0, c, g] = r00 * base_a[0, c, k] + r01 * base_a[1, c, k]
            ga[1, c, g] = r01 * base_a[0, c, k] + r11 * base_a[1, c, k]
        off = 2.0 * (q0 * n0 + q1 * n1)
        gb[0, g] = r00 * base_b[0, k] + r01 * base_b[1, k] + off * n0
        gb[1, g] = r01 * base_b[0, k] + r11 * base_b[1, k] + off * n1
        un = 2.0 * (u0 * n0 + u1 * n1)
        gu[0, g] = un * n0
        gu[1, g] = un * n1


@pnjit(size_arg="g1")
def curved_ghost_gradients(g0, g1, src, v, frame, grad_v):
    r"""The velocity gradient of curved-wall ghosts [g0, g1): the mirror in the wall's curvilinear
    coordinates (s along the wall, d across it: tangential velocity even in d, normal velocity
    odd), not in Cartesian ones.

    With n the fluid normal and t the tangent at the wall point, :math:`dt/ds = \kappa n`,
    :math:`dn/ds = -\kappa t`, a field of constant wall-frame components (u_t, u_n) has the
    gradient :math:`\kappa (u_t n - u_n t)\otimes t` from the frame's turning alone. The Cartesian
    mirror :math:`A\nabla v A^T` reverses that term, which the wall-parallel flow of the curvilinear
    mirror keeps: the ghost gets

    .. math:: \nabla v_g = A \nabla v_s A^T + (\kappa_s + \kappa_g)\,(u_t n + u_n t)\otimes t

    (u relative to the wall's velocity). Without it, the MUSCL slope of a ghost of a jet turning on
    a concave vane points the wrong way, and the wall pairs' acoustic term drags the jet
    (docs/validation.md, jet-vane)."""
    for g in prange(g0, g1):
        ks = frame[4, g]
        if ks == 0.0:
            continue
        s = src[g]
        n0, n1 = frame[0, g], frame[1, g]
        t0, t1 = -n1, n0
        w0 = v[0, s] - frame[2, g]
        w1 = v[1, s] - frame[3, g]
        ut = w0 * t0 + w1 * t1
        un = w0 * n0 + w1 * n1
        c0 = ks * (ut * n0 + un * t0)
        c1 = ks * (ut * n1 + un * t1)
        grad_v[0, 0, g] += c0 * t0
        grad_v[0, 1, g] += c0 * t1
        grad_v[1, 0, g] += c1 * t0
        grad_v[1, 1, g] += c1 * t1


@pnjit(size_arg="g1")
def scale_ghost_volumes(g0, g1, frame, w):
    r"""Curved-wall ghosts [g0, g1): :math:`\omega_g = J \omega_s` (after ``update_ghosts`` copied
    :math:`\omega_s`). The mirror of a row of particles at distance d from an arc lies at the
    other radius, R + d for R - d on the concave side: the ghosts of a concave wall are spread over
    (R + d)/(R - d) times the length of their sources, and with the sources' volumes they would
    fill the ghost side short by 2 d / R (18 % at d = 4 dx, R = 40 dx); J is the area ratio of
    the curvilinear mirror (< 1 behind a convex wall)."""
    for g in prange(g0, g1):
        w[g] *= frame[5, g]


@pnjit(size_arg="g1")
def add_ghost_velocity(g0, g1, gu, v, v0):
    """Moving walls: v_g += u_g and v0_g += u_g for ghosts [g0, g1) (after ``update_ghosts``)."""
    for g in prange(g0, g1):
        for a in range(v.shape[0]):
            v[a, g] += gu[a, g]
            v0[a, g] += gu[a, g]


@pnjit(size_arg="g1")
def add_ghost_transport_velocity(g0, g1, gu, v0):
    """Moving walls: v0_g += u_g for ghosts [g0, g1) (after ``ghosts.update_ghost_v0``)."""
    for g in prange(g0, g1):
        for a in range(v0.shape[0]):
            v0[a, g] += gu[a, g]


@pnjit(size_arg="n_real")
def limit_curved_approach(n_real, kind, x, v0, level, ptype, prm, sign, closed, pose, d_min, d_max, guards=False):
    r"""``walls.limit_wall_approach`` for a curved wall group: the wall-ward normal part of the
    transport velocity relative to the wall, :math:`(v_0 - u_w)\cdot n < 0` with n the normal at
    the nearest wall point, is kept only in the fraction :math:`s = (d - d_{min})/(d_{max} - d_{min})`
    (clipped to [0, 1]) at a distance d < d_max (halved per HAPR level); ``guards``: HAPR's guards too."""
    for i in prange(n_real):
        if not held_off_walls(kind[i], guards):
            continue
        scale = 1.0 / (1 << level[i])
        lo = d_min * scale
        hi = d_max * scale
        q0, q1, n0, n1, d, code, beyond, u0, u1, kappa = world_nearest(x[0, i], x[1, i], ptype, prm, sign, closed,
                                                                       pose)
        if d < 0.0 or d >= hi or beyond > 0.0:
            continue
        vn = (v0[0, i] - u0) * n0 + (v0[1, i] - u1) * n1
        if vn >= 0.0:
            continue
        s = (d - lo) / (hi - lo)
        if s < 0.0:
            s = 0.0
        v0[0, i] -= (1.0 - s) * vn * n0
        v0[1, i] -= (1.0 - s) * vn * n1


# ---------------------------------------------------------------------- the wall group
@dataclass(frozen=True)
class CurvedWall:
    """A chain of segments and arcs (body frame), fluid on the side ``sign`` gives (+1: left of
    the direction of travel), mirrored locally (module docstring)."""

    ptype: np.ndarray  # (m,) SEGMENT | ARC
    prm: np.ndarray  # (m, 5): segment a0, a1, b0, b1, -; arc c0, c1, radius, start angle, signed span (rad)
    sign: np.ndarray  # (m,) +1 / -1
    closed: bool = False
    name: str | None = None
    motion: WallMotion | None = None
    enforce: bool = True
    #: the point its group's torque is taken about (unset: the rotation centre if moving, else the origin)
    torque_point: np.ndarray | None = None

    #: rows of :meth:`nearest` (the surfaces of :mod:`.surfaces` have their own)
    ROWS = {"q": slice(0, 2), "n": slice(2, 4), "d": 4, "code": 5, "beyond": 6, "u": slice(7, 9)}

    def pose(self, t):
        return STILL_POSE if self.motion is None else self.motion.pose(t)

    @property
    def moving(self):
        return self.motion is not None and self.motion.moving

    def nearest(self, x, t=0.0):
        """Rows q0, q1, n0, n1, d, code, beyond, u0, u1, kappa (10, n) of world points x (2, n) at time t."""
        out = np.empty((10, x.shape[1]))
        if x.shape[1]:
            nearest_points(np.ascontiguousarray(x), self.ptype, self.prm, self.sign, self.closed, self.pose(t), out)
        return out

    def refresh(self, g0, g1, pa, base_a, base_b, t, gu, frame) -> None:
        """The local mirrors of its ghosts [g0, g1) at the sources' current positions and the
        body's pose at time t (:func:`refresh_local_mirrors`)."""
        refresh_local_mirrors(g0, g1, pa.src, pa.x, base_a, base_b, self.ptype, self.prm, self.sign, self.closed,
                              self.pose(t), pa.ga, pa.gb, gu, frame)

    def limit(self, pa, t, d_min, d_max, guards=False) -> None:
        """The approach limiter of the transport velocity (:func:`limit_curved_approach`)."""
        limit_curved_approach(pa.n_real, pa.kind, pa.x, pa.v0, pa.level, self.ptype, self.prm, self.sign,
                              self.closed, self.pose(t), d_min, d_max, guards)

    def points(self, n_arc=64):
        """Body-frame vertices of the chain (arcs sampled), for drawing and extents."""
        pts = []
        for k in range(self.ptype.size):
            p = self.prm[k]
            if self.ptype[k] == SEGMENT:
                pts += [p[:2], p[2:4]]
            else:
                a = p[3] + p[4] * np.linspace(0.0, 1.0, n_arc + 1)
                pts += list(np.stack([p[0] + p[2] * np.cos(a), p[1] + p[2] * np.sin(a)], axis=1))
        return np.array(pts).T

    def drawing(self, t=0.0, n_arc=64):
        """The chain at time t for drawing: per primitive, its world points (2, k) and the unit
        normals into the fluid of its k - 1 pieces (2, k - 1); arcs sampled by ``n_arc`` pieces."""
        cth, sth, cx, cy, sx, sy = self.pose(t)[:6]
        rot = np.array([[cth, -sth], [sth, cth]])
        centre = np.array([cx, cy])
        out = []
        for k in range(self.ptype.size):
            p = self.prm[k]
            if self.ptype[k] == SEGMENT:
                pts = np.array([[p[0], p[2]], [p[1], p[3]]])
            else:
                a = p[3] + p[4] * np.linspace(0.0, 1.0, n_arc + 1)
                pts = np.stack([p[0] + p[2] * np.cos(a), p[1] + p[2] * np.sin(a)])
            tan = np.diff(pts, axis=1)
            tan = tan / np.maximum(np.sqrt((tan**2).sum(axis=0)), 1e-300)
            nrm = self.sign[k] * np.stack([-tan[1], tan[0]])  # sign +1: the fluid left of the travel
            world = centre[:, None] + np.array([sx, sy])[:, None] + rot @ (pts - centre[:, None])
            out.append((world, rot @ nrm))
        return out

    def drift(self, t_a, t_b) -> float:
        """A bound of the largest displacement of the chain between times t_a and t_b."""
        a, b = self.pose(t_a), self.pose(t_b)
        dth = abs(math.atan2(b[1] * a[0] - b[0] * a[1], b[0] * a[0] + b[1] * a[1]))
        return float(np.hypot(b[4] - a[4], b[5] - a[5])) + dth * self.extent()

    def extent(self):
        """Largest distance of the chain from the rotation centre (the motion's, else the origin)."""
        c = self.motion.center if self.motion is not None else np.zeros(2)
        return float(np.sqrt(((self.points() - c[:, None]) ** 2).sum(axis=0)).max())

    def put_back(self, pa, t, counters, events=None, index=0) -> int:
        return put_back_rows(self, pa, t, counters, events, index)


def put_back_rows(wall, pa, t, counters, events=None, index=0) -> int:
    r"""Safety net (``inlet_outlet.enforce_walls`` for a curved group or a surface): a fluid
    particle found just behind the wall (d < 0, within h/2, not beyond an open end) is mirrored back
    across the tangent line (plane) at its nearest point, its normal velocity relative to the wall
    reversed if it points into the wall. Counted as ``enforce_walls`` counts; ``events`` (a
    list, optional) gets the rows of :func:`~.inlet_outlet.crossing_rows`, ``index`` their wall
    number."""
    n = pa.n_real
    if not wall.enforce or n == 0:
        return 0
    movable = (pa.kind[:n] == FLUID) | (pa.kind[:n] == GUARD) | (pa.kind[:n] == DORMANT)
    rows = wall.ROWS
    r = wall.nearest(pa.x[:, :n], t)
    d = r[rows["d"]]
    behind = (d < 0.0) & (d > -0.5 * float(pa.h[:n].max())) & (r[rows["code"]] != OPEN_END) & movable
    if not behind.any():
        return 0
    idx = np.flatnonzero(behind)
    if events is not None:
        k = pa.kind[idx][:EVENTS_PER_CALL]
        slot = np.where(k == FLUID, 0, np.where(k == GUARD, 1, 2))
        events.append(crossing_rows(t, index, slot, -d[idx][:EVENTS_PER_CALL], pa.x[:, idx[:EVENTS_PER_CALL]]))
    nrm = r[rows["n"]][:, idx]
    pa.x[:, idx] -= 2.0 * d[idx] * nrm
    vn = ((pa.v[:, idx] - r[rows["u"]][:, idx]) * nrm).sum(axis=0)
    pa.v[:, idx] -= 2.0 * np.minimum(vn, 0.0) * nrm
    pa.mv[:, idx] = pa.m[idx] * pa.v[:, idx]
    total = int((pa.kind[idx] == FLUID).sum())
    guards = int((pa.kind[idx] == GUARD).sum())
    dormant = int((pa.kind[idx] == DORMANT).sum())
    for key, count in (("wall_crossings", total), ("guard_wall_crossings", guards),
                       ("dormant_wall_crossings", dormant)):
        if count:
            counters[key] = counters.get(key, 0.0) + count
    return total + guards + dormant


def arc_wall(center, radius, start_angle, end_angle, fluid="inside", name=None, motion=None) -> CurvedWall:
    """A circular arc from ``start_angle`` to ``end_angle`` (degrees, counter-clockwise when
    end > start), the fluid ``inside`` (concave side) or ``outside`` (convex side)."""
    if not radius > 0.0:
        raise ValueError("arc radius must be > 0")
    span = math.radians(end_angle - start_angle)
    if span == 0.0 or abs(span) > _TWO_PI + 1e-12:
        raise ValueError("arc span must be non-zero and at most 360 degrees")
    # left of the travel direction is the centre side for a counter-clockwise arc
    left_is_inside = span > 0.0
    sgn = 1.0 if (fluid == "inside") == left_is_inside else -1.0
    prm = np.array([[center[0], center[1], radius, math.radians(start_angle), span]], float)
    closed = abs(abs(span) - _TWO_PI) < 1e-12
    return CurvedWall(np.array([ARC], np.int64), prm, np.array([sgn]), closed, name, motion)


def polyline_wall(points, fluid="left", name=None, motion=None) -> CurvedWall:
    """Segments through ``points`` in order, the fluid on their ``left`` or ``right`` (seen along
    the direction of travel); closed when the last point repeats the first."""
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
        raise ValueError("a polyline needs at least two 2D points")
    seg = np.concatenate([pts[:-1], pts[1:]], axis=1)
    if (np.linalg.norm(seg[:, 2:] - seg[:, :2], axis=1) == 0.0).any():
        raise ValueError("a polyline has two equal consecutive points")
    m = seg.shape[0]
    prm = np.zeros((m, 5))
    prm[:, :4] = seg
    closed = bool(m > 2 and np.allclose(pts[0], pts[-1]))
    sgn = np.full(m, 1.0 if fluid == "left" else -1.0)
    return CurvedWall(np.zeros(m, np.int64), prm, sgn, closed, name, motion)
