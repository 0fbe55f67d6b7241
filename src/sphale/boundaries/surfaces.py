r"""Curved 3D walls: spheres, cylinders and triangulated surfaces (STL, OBJ), by local mirror.

The 3D counterpart of :mod:`.curved` for fixed walls: each fluid particle x within the ghost
band of a surface gets one ghost, its mirror across the tangent plane at its nearest surface
point q (unit normal n into the fluid),

.. math:: x_g = (I - 2 n n^T) x + 2 (q\cdot n)\, n ,

refreshed from the particles' positions at every residual evaluation (:func:`refresh_mirrors`),
plus the approach limiter of the transport velocity and the put-back safety net along n.

* **sphere** (centre c, radius R) and **cylinder** (a point p and unit axis a, radius R,
  infinite along a): q the radial projection, the fluid ``inside`` or ``outside``;
* **mesh**: triangles read by meshio from STL or OBJ (any format meshio reads), their vertices
  merged; oriented by their winding (right-hand normals point out of the solid an STL closes,
  the fluid ``outside`` of it, or ``inside`` a tank). The nearest point is searched among the
  triangles of the query's cell of a uniform grid (cells of the ghost band's reach, each
  triangle listed in every cell within reach of its bounding box: no triangle within reach is
  missed). On a face n is the face normal; at an edge or a vertex the side is that of the
  angle-weighted pseudo-normal (Baerentzen and Aanaes 2005) and n = (x - q)/|x - q|, a rounded
  corner (convex edges), as the 2D chains do at their joints.

The ghosts' volumes are scaled by the mirror's Jacobian on spheres and cylinders (as the 2D arcs'
are). A surface may move as a rigid body (:class:`SurfaceMotion`: translation and rotation about
an axis, ramped): its nearest points are found in the body frame, and its ghosts carry the
mirrored velocity relative to the wall, :math:`v_g = A v_s + 2 (u_w\cdot n) n`, as the 2D walls'
do. Not (yet) in 3D: the curvilinear mirror of the ghosts' velocity gradient (the 2D chains'
curvature term), refinement next to a surface, no-slip surfaces.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._numba import njit, pnjit, prange
from .walls import held_off_walls

SPHERE = 0
CYLINDER = 1
MESH = 2
#: how the nearest point was found (row ``code``): on a face (or a sphere, a cylinder), an edge, a vertex
FACE = 0
EXTENDED = 2  # beyond a patch's border, on the plane of its last face (the 2D chains' OPEN_END)
EDGE = 3  # (not 1: the 2D chains' JOINT)
VERTEX = 4

#: rows of :meth:`SurfaceWall.nearest`: q (3), n (3), d, code, beyond, u (3)
ROWS = {"q": slice(0, 3), "n": slice(3, 6), "d": 6, "code": 7, "beyond": 8, "u": slice(9, 12)}
N_ROWS = 12
_FAR = 1e300


# ---------------------------------------------------------------------- motion
@dataclass(frozen=True)
class SurfaceMotion:
    r"""Prescribed rigid motion of a surface: translation at ``velocity`` and rotation at ``omega``
    (rad/s, right-handed) about ``axis`` through ``center`` (which translates with the body), both
    ramped smoothly over ``ramp_time`` (the 2D walls' ramp, :func:`.curved.ramp_integral`):
    :math:`X(t) = c + s(t) + R(	heta(t))(X_0 - c)`, :math:`\dot s = U r(t)`,
    :math:`\dot	heta = \omega r(t)`; the wall velocity at q is
    :math:`u_w = \dot s + \dot	heta\, a	imes(q - c - s)`."""

    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    omega: float = 0.0
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ramp_time: float = 0.0

    @property
    def moving(self):
        return bool(np.any(self.velocity != 0.0) or self.omega != 0.0)

    def pose(self, t):
        """(R row by row (9), c (3), s (3), sdot (3), omega vector (3)) at time t."""
        from .curved import ramp_integral
        from .inlet_outlet import ramp

        big_s = ramp_integral(t, self.ramp_time)
        r = ramp(t, self.ramp_time)
        th = self.omega * big_s
        a = self.axis
        k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        rot = np.eye(3) + math.sin(th) * k + (1.0 - math.cos(th)) * (k @ k)  # Rodrigues
        return np.concatenate([rot.ravel(), self.center, self.velocity * big_s, self.velocity * r,
                               self.omega * r * a])


#: the pose of a fixed surface (the identity; its centre at the origin, so that x - c + c is x)
STILL_POSE = np.concatenate([np.eye(3).ravel(), np.zeros(12)])


@njit
def _closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """The point of triangle abc nearest to p, and where it lies: (qx, qy, qz, kind, which) with kind
    FACE, EDGE (which: 0 ab, 1 bc, 2 ca) or VERTEX (which: 0 a, 1 b, 2 c) (Ericson, Real-Time
    Collision Detection, 5.1.5)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, VERTEX, 0
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, VERTEX, 1
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, EDGE, 0
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, VERTEX, 2
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, EDGE, 2
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz), EDGE, 1
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, FACE, 0


@njit
def surface_nearest(px, py, pz, stype, prm, sign, verts, tris, fnrm, epn, vpn, glo, cell, ncell, cstart, cidx):
    """Nearest point of the surface to p: (qx, qy, qz, nx, ny, nz, d, code, beyond), n the unit normal
    of the mirror plane into the fluid, d = (p - q).n (> 0 on the fluid side), beyond: past a
    patch's border, the distance from it (code EXTENDED); d = +huge where no triangle of a mesh is
    within reach."""
    if stype == SPHERE or stype == CYLINDER:
        rx, ry, rz = px - prm[0], py - prm[1], pz - prm[2]
        if stype == CYLINDER:  # the part normal to the axis
            s = rx * prm[3] + ry * prm[4] + rz * prm[5]
            rx -= s * prm[3]
            ry -= s * prm[4]
            rz -= s * prm[5]
        rr = math.sqrt(rx * rx + ry * ry + rz * rz)
        rad = prm[6]
        if rr < 1e-300:  # the centre (axis): any direction
            ex, ey, ez = 1.0, 0.0, 0.0
            if stype == CYLINDER:
                ex, ey, ez = prm[4], -prm[3], 0.0
                if ex * ex + ey * ey < 1e-24:
                    ex, ey, ez = 0.0, prm[5], -prm[4]
                nn = math.sqrt(ex * ex + ey * ey + ez * ez)
                ex, ey, ez = ex / nn, ey / nn, ez / nn
        else:
            ex, ey, ez = rx / rr, ry / rr, rz / rr
        qx, qy, qz = px - rx + rad * ex, py - ry + rad * ey, pz - rz + rad * ez
        # sign +1: the fluid outside (n = e), -1 inside (n = -e)
        return qx, qy, qz, sign * ex, sign * ey, sign * ez, sign * (rr - rad), FACE, 0.0
    # a mesh: the candidates of the query's cell
    c0 = int(math.floor((px - glo[0]) / cell))
    c1 = int(math.floor((py - glo[1]) / cell))
    c2 = int(math.floor((pz - glo[2]) / cell))
    if c0 < 0 or c1 < 0 or c2 < 0 or c0 >= ncell[0] or c1 >= ncell[1] or c2 >= ncell[2]:
        return px, py, pz, 0.0, 0.0, 1.0, _FAR, FACE, 0.0
    c = (c0 * ncell[1] + c1) * ncell[2] + c2
    best = np.inf
    qx = qy = qz = 0.0
    kb = -1
    kind = FACE
    which = 0
    for e in range(cstart[c], cstart[c + 1]):
        k = cidx[e]
        a, b, cc = tris[k, 0], tris[k, 1], tris[k, 2]
        x0, y0, z0, kd, wh = _closest_on_triangle(px, py, pz, verts[a, 0], verts[a, 1], verts[a, 2],
                                                  verts[b, 0], verts[b, 1], verts[b, 2],
                                                  verts[cc, 0], verts[cc, 1], verts[cc, 2])
        dd = (px - x0) ** 2 + (py - y0) ** 2 + (pz - z0) ** 2
        if dd < best:
            best = dd
            qx, qy, qz, kb, kind, which = x0, y0, z0, k, kd, wh
    if kb < 0:
        return px, py, pz, 0.0, 0.0, 1.0, _FAR, FACE, 0.0
    rx, ry, rz = px - qx, py - qy, pz - qz
    nx, ny, nz = sign * fnrm[kb, 0], sign * fnrm[kb, 1], sign * fnrm[kb, 2]
    if kind == FACE:
        return qx, qy, qz, nx, ny, nz, rx * nx + ry * ny + rz * nz, FACE, 0.0
    if kind == EDGE:
        sx, sy, sz = sign * epn[kb, which, 0], sign * epn[kb, which, 1], sign * epn[kb, which, 2]
    else:
        v = tris[kb, which]
        sx, sy, sz = sign * vpn[v, 0], sign * vpn[v, 1], sign * vpn[v, 2]
    if sx == 0.0 and sy == 0.0 and sz == 0.0:
        # the border of the patch (a zero pseudo-normal marks it): its last face's plane goes on,
        # as a 2D chain continues along its end tangent; beyond: how far past the border
        d = rx * nx + ry * ny + rz * nz
        ex, ey, ez = px - d * nx, py - d * ny, pz - d * nz
        beyond = math.sqrt((ex - qx) ** 2 + (ey - qy) ** 2 + (ez - qz) ** 2)
        return ex, ey, ez, nx, ny, nz, d, EXTENDED, beyond
    dist = math.sqrt(best)
    if dist < 1e-12:
        ns = math.sqrt(sx * sx + sy * sy + sz * sz)
        return qx, qy, qz, sx / ns, sy / ns, sz / ns, 0.0, kind, 0.0
    side = 1.0 if rx * sx + ry * sy + rz * sz >= 0.0 else -1.0
    return qx, qy, qz, side * rx / dist, side * ry / dist, side * rz / dist, side * dist, kind, 0.0


@njit
def world_nearest(px, py, pz, stype, prm, sign, verts, tris, fnrm, epn, vpn, glo, cell, ncell, cstart, cidx, pose):
    """:func:`surface_nearest` of a world point for the body at ``pose`` (SurfaceMotion.pose), with
    the wall velocity at q: (q, n, d, code, beyond, u) in the world frame (q, n, u 3-tuples)."""
    c0, c1, c2 = pose[9], pose[10], pose[11]
    y0, y1, y2 = px - c0 - pose[12], py - c1 - pose[13], pz - c2 - pose[14]
    # the body frame: R^T y + c
    b0 = pose[0] * y0 + pose[3] * y1 + pose[6] * y2 + c0
    b1 = pose[1] * y0 + pose[4] * y1 + pose[7] * y2 + c1
    b2 = pose[2] * y0 + pose[5] * y1 + pose[8] * y2 + c2
    qx, qy, qz, nx, ny, nz, d, code, beyond = surface_nearest(b0, b1, b2, stype, prm, sign, verts, tris, fnrm, epn,
                                                              vpn, glo, cell, ncell, cstart, cidx)
    z0, z1, z2 = qx - c0, qy - c1, qz - c2
    w0 = pose[0] * z0 + pose[1] * z1 + pose[2] * z2
    w1 = pose[3] * z0 + pose[4] * z1 + pose[5] * z2
    w2 = pose[6] * z0 + pose[7] * z1 + pose[8] * z2
    m0 = pose[0] * nx + pose[1] * ny + pose[2] * nz
    m1 = pose[3] * nx + pose[4] * ny + pose[5] * nz
    m2 = pose[6] * nx + pose[7] * ny + pose[8] * nz
    om0, om1, om2 = pose[18], pose[19], pose[20]
    u0 = pose[15] + om1 * w2 - om2 * w1
    u1 = pose[16] + om2 * w0 - om0 * w2
    u2 = pose[17] + om0 * w1 - om1 * w0
    return ((w0 + c0 + pose[12], w1 + c1 + pose[13], w2 + c2 + pose[14]), (m0, m1, m2), d, code, beyond,
            (u0, u1, u2))


@pnjit
def nearest_rows(x, stype, prm, sign, verts, tris, fnrm, epn, vpn, glo, cell, ncell, cstart, cidx, pose, out):
    """:func:`world_nearest` for every column of x, in the rows of :data:`ROWS`."""
    for i in prange(x.shape[1]):
        q, n, d, code, beyond, u = world_nearest(x[0, i], x[1, i], x[2, i], stype, prm, sign, verts, tris, fnrm, epn,
                                                 vpn, glo, cell, ncell, cstart, cidx, pose)
        for a in range(3):
            out[a, i] = q[a]
            out[3 + a, i] = n[a]
            out[9 + a, i] = u[a]
        out[6, i] = d
        out[7, i] = code
        out[8, i] = beyond


@njit
def mirror_jacobian(stype, prm, sign, d):
    r"""The volume ratio of the local mirror of a point at distance d from a sphere or a cylinder:
    the sources' parallel surface at R - d (fluid inside) maps to R + d, so the ghosts spread over
    :math:`J = \prod_k (1 + \kappa_k d)/(1 - \kappa_k d)` times their sources' volume, the product
    over the principal curvatures (two of 1/R on a sphere, one on a cylinder; negative with the
    fluid outside); 1 on a mesh (planar faces), and where |kappa d| >= 0.9 or d < 0."""
    if stype == MESH or d < 0.0:
        return 1.0
    k = -sign / prm[6]
    if abs(k * d) >= 0.9:
        return 1.0
    j = (1.0 + k * d) / (1.0 - k * d)
    return j * j if stype == SPHERE else j


@pnjit(size_arg="g1")
def refresh_mirrors(g0, g1, src, x, base_a, base_b, stype, prm, sign, verts, tris, fnrm, epn, vpn, glo, cell,
                    ncell, cstart, cidx, pose, ga, gb, gu, frame):
    r"""The mirror of ghosts [g0, g1) from their sources' current positions (A_0, b_0: a periodic
    image's map, identity for a real): :math:`A = (I - 2nn^T) A_0`, :math:`b = (I - 2nn^T) b_0 +
    2 (q\cdot n) n`, the wall-velocity offset :math:`u_g = 2 (u_w\cdot n) n`; ``frame`` row 5 the volume ratio :func:`mirror_jacobian` (row
    4, the 2D curvilinear gradient term, off)."""
    for g in prange(g0, g1):
        s = src[g]
        k = g - g0
        y0 = base_a[0, 0, k] * x[0, s] + base_a[0, 1, k] * x[1, s] + base_a[0, 2, k] * x[2, s] + base_b[0, k]
        y1 = base_a[1, 0, k] * x[0, s] + base_a[1, 1, k] * x[1, s] + base_a[1, 2, k] * x[2, s] + base_b[1, k]
        y2 = base_a[2, 0, k] * x[0, s] + base_a[2, 1, k] * x[1, s] + base_a[2, 2, k] * x[2, s] + base_b[2, k]
        q, nv, d, code, beyond, u = world_nearest(y0, y1, y2, stype, prm, sign, verts, tris, fnrm, epn, vpn,
                                                  glo, cell, ncell, cstart, cidx, pose)
        if d >= _FAR:  # (out of every triangle's reach since the build: keep its last mirror)
            continue
        off = 2.0 * (q[0] * nv[0] + q[1] * nv[1] + q[2] * nv[2])
        un = 2.0 * (u[0] * nv[0] + u[1] * nv[1] + u[2] * nv[2])
        for a in range(3):
            for c in range(3):
                acc = 0.0
                for e in range(3):
                    r = (1.0 if a == e else 0.0) - 2.0 * nv[a] * nv[e]
                    acc += r * base_a[e, c, k]
                ga[a, c, g] = acc
            acc = 0.0
            for e in range(3):
                r = (1.0 if a == e else 0.0) - 2.0 * nv[a] * nv[e]
                acc += r * base_b[e, k]
            gb[a, g] = acc + off * nv[a]
            gu[a, g] = un * nv[a]  # the mirrored velocity relative to the wall: A v + 2 (u_w.n) n
        frame[4, g] = 0.0
        frame[5, g] = mirror_jacobian(stype, prm, sign, d)


@pnjit(size_arg="n_real")
def limit_approach(n_real, kind, x, v0, level, stype, prm, sign, verts, tris, fnrm, epn, vpn, glo, cell, ncell,
                   cstart, cidx, pose, d_min, d_max, guards=False):
    r"""``walls.limit_wall_approach`` for a surface: the wall-ward normal part of the transport
    velocity, :math:`v_0\cdot n < 0`, kept only in the fraction (d - d_min)/(d_max - d_min) (clipped
    to [0, 1]) at a distance d < d_max (halved per HAPR level); ``guards``: HAPR's guards too."""
    for i in prange(n_real):
        if not held_off_walls(kind[i], guards):
            continue
        scale = 1.0 / (1 << level[i])
        lo = d_min * scale
        hi = d_max * scale
        q, n, d, code, beyond, u = world_nearest(x[0, i], x[1, i], x[2, i], stype, prm, sign, verts, tris, fnrm, epn,
                                                 vpn, glo, cell, ncell, cstart, cidx, pose)
        if d < 0.0 or d >= hi or beyond > 0.0:
            continue
        vn = (v0[0, i] - u[0]) * n[0] + (v0[1, i] - u[1]) * n[1] + (v0[2, i] - u[2]) * n[2]
        if vn >= 0.0:
            continue
        s = (d - lo) / (hi - lo)
        if s < 0.0:
            s = 0.0
        for a in range(3):
            v0[a, i] -= (1.0 - s) * vn * n[a]


# ---------------------------------------------------------------------- the wall group
@dataclass(frozen=True)
class SurfaceWall:
    """A fixed 3D wall surface mirrored locally (module docstring). ``prm``: centre or axis point
    (3), axis (3), radius; ``sign`` +1 for the fluid outside (of the sphere, the cylinder, the solid
    the mesh's normals point out of), -1 inside. A mesh carries its merged vertices, triangles,
    face normals, edge and vertex pseudo-normals and its grid (``reach``: the cell size)."""

    stype: int
    prm: np.ndarray
    sign: float
    name: str | None = None
    torque_point: np.ndarray | None = None
    enforce: bool = True
    group: int = -1  # the patches of one mesh share it (a patch mirrors the ghosts of the ones before it)
    #: a closed mesh's volume by its triangles' orientation (< 0: they face into the solid); None if open
    enclosed_volume: float | None = None
    verts: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    tris: np.ndarray = field(default_factory=lambda: np.zeros((1, 3), np.int64))
    fnrm: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    epn: np.ndarray = field(default_factory=lambda: np.zeros((1, 3, 3)))
    vpn: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    grid: tuple = field(default_factory=lambda: (np.zeros(3), 1.0, np.ones(3, np.int64), np.zeros(2, np.int64),
                                                 np.zeros(0, np.int64)))

    motion: SurfaceMotion | None = None

    #: rows of :meth:`nearest`
    ROWS = ROWS

    @property
    def moving(self):
        return self.motion is not None and self.motion.moving

    def _geometry(self):
        glo, cell, ncell, cstart, cidx = self.grid
        return (self.stype, self.prm, float(self.sign), self.verts, self.tris, self.fnrm, self.epn, self.vpn, glo,
                float(cell), ncell, cstart, cidx)

    def pose(self, t):
        return STILL_POSE if self.motion is None else self.motion.pose(t)

    def nearest(self, x, t=0.0):
        """Rows q (3), n (3), d, code, beyond, u (3: the wall's velocity at q) of world points x (3, n)
        for the body at time t."""
        out = np.empty((N_ROWS, x.shape[1]))
        if x.shape[1]:
            nearest_rows(np.ascontiguousarray(x), *self._geometry(), self.pose(t), out)
        return out

    def refresh(self, g0, g1, pa, base_a, base_b, t, gu, frame) -> None:
        """The local mirrors of its ghosts [g0, g1) at the sources' current positions (body at t)."""
        refresh_mirrors(g0, g1, pa.src, pa.x, base_a, base_b, *self._geometry(), self.pose(t), pa.ga, pa.gb, gu,
                        frame)

    def limit(self, pa, t, d_min, d_max, guards=False) -> None:
        """The approach limiter of the transport velocity (:func:`limit_approach`)."""
        limit_approach(pa.n_real, pa.kind, pa.x, pa.v0, pa.level, *self._geometry(), self.pose(t), d_min, d_max,
                       guards)

    def extent(self):
        """The largest distance of the surface from the rotation centre (drawn points)."""
        c = self.motion.center if self.motion is not None else np.zeros(3)
        return float(np.linalg.norm(self.faces()[0] - c, axis=1).max())

    def drift(self, t_a, t_b) -> float:
        """A bound of the largest displacement of the surface between times t_a and t_b."""
        a, b = self.pose(t_a), self.pose(t_b)
        ra, rb = a[:9].reshape(3, 3), b[:9].reshape(3, 3)
        cos = max(-1.0, min(1.0, 0.5 * (float(np.trace(ra.T @ rb)) - 1.0)))
        return float(np.linalg.norm(b[12:15] - a[12:15])) + math.acos(cos) * self.extent()

    def faces(self, t=None, n_seg=32):
        """Triangles for drawing: (points (m, 3), triangles (k, 3), their normals into the fluid (k, 3)),
        in the body frame, or at time t in the world; a sphere and a cylinder tessellated (the cylinder
        over [-R, R] along its axis from its point)."""
        pts, tri, nrm = self._body_faces(n_seg)
        if t is None or self.motion is None:
            return pts, tri, nrm
        pose = self.pose(t)
        rot, c, s = pose[:9].reshape(3, 3), pose[9:12], pose[12:15]
        return (pts - c) @ rot.T + c + s, tri, nrm @ rot.T

    def _body_faces(self, n_seg):
        if self.stype == MESH:
            return self.verts, self.tris, self.sign * self.fnrm
        c, ax, rad = self.prm[:3], self.prm[3:6], self.prm[6]
        if self.stype == SPHERE:
            th, ph = np.meshgrid(np.linspace(0.0, math.pi, n_seg // 2 + 1), np.linspace(0.0, 2 * math.pi, n_seg + 1),
                                 indexing="ij")
            radial = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1)
            pos = c + rad * radial
        else:
            e1 = np.cross(ax, [1.0, 0.0, 0.0] if abs(ax[0]) < 0.9 else [0.0, 1.0, 0.0])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(ax, e1)
            s, ph = np.meshgrid(np.linspace(-1.0, 1.0, 3), np.linspace(0.0, 2 * math.pi, n_seg + 1), indexing="ij")
            radial = np.cos(ph)[..., None] * e1 + np.sin(ph)[..., None] * e2
            pos = c + rad * (radial + s[..., None] * ax)
        rows, cols = radial.shape[:2]
        idx = np.arange(rows * cols).reshape(rows, cols)
        quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)
        tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
        nrm = self.sign * radial.reshape(-1, 3)[tri].mean(axis=1)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        return pos.reshape(-1, 3), tri, nrm

    def put_back(self, pa, t, counters, events=None, index=0) -> int:
        from .curved import put_back_rows  # one safety net for the 2D chains and the surfaces

        return put_back_rows(self, pa, t, counters, events, index)


def sphere_wall(center, radius, fluid="inside", name=None, motion=None) -> SurfaceWall:
    if not radius > 0.0:
        raise ValueError("sphere radius must be > 0")
    prm = np.zeros(7)
    prm[:3] = center
    prm[6] = radius
    return SurfaceWall(SPHERE, prm, 1.0 if fluid == "outside" else -1.0, name, motion=motion)


def cylinder_wall(point, axis, radius, fluid="inside", name=None, motion=None) -> SurfaceWall:
    ax = np.asarray(axis, float)
    if not radius > 0.0 or not np.linalg.norm(ax) > 0.0:
        raise ValueError("cylinder radius must be > 0 and its axis non-zero")
    prm = np.zeros(7)
    prm[:3] = point
    prm[3:6] = ax / np.linalg.norm(ax)
    prm[6] = radius
    return SurfaceWall(CYLINDER, prm, 1.0 if fluid == "outside" else -1.0, name, motion=motion)


def read_triangles(path, scale=1.0, offset=(0.0, 0.0, 0.0)):
    """(vertices (m, 3), triangles (k, 3)) of a surface file read by meshio (quads split in two),
    scaled then shifted; raises ValueError with the reason when it has no triangle."""
    import warnings

    import meshio

    with warnings.catch_warnings():  # meshio's test for a binary STL overflows on a text one: harmless
        warnings.simplefilter("ignore", RuntimeWarning)
        mesh = meshio.read(str(path))
    tri = []
    for blk in mesh.cells:
        if blk.type == "triangle":
            tri.append(blk.data)
        elif blk.type == "quad":
            tri.append(blk.data[:, [0, 1, 2]])
            tri.append(blk.data[:, [0, 2, 3]])
    if not tri:
        raise ValueError(f"{path}: no triangle or quad faces (cell types: {[b.type for b in mesh.cells]})")
    pts = np.asarray(mesh.points, float)[:, :3] * float(scale) + np.asarray(offset, float)
    return pts, np.concatenate(tri).astype(np.int64)


#: the dihedral angle above which an edge the fluid sees as an inside corner splits a mesh into patches
FEATURE_ANGLE = 20.0

_GROUPS = [0]


def mesh_walls(verts, tris, reach, fluid="outside", name=None, feature_angle=FEATURE_ANGLE, motion=None) -> list:
    """The patches of a triangulated surface as SurfaceWalls (vertices merged to 1e-9 of its size,
    degenerate triangles dropped). Where the fluid sees an inside corner sharper than
    ``feature_angle`` degrees (the bottom and a side of a tank), one mirror per particle would leave
    the supports there truncated: the surface is cut into patches along those edges, each patch
    mirrored on its own, its border continued by its last face's plane, and each patch mirrors the
    ghosts of the patches before it too (the corner's image, as box walls make it). Convex edges and
    gentle bends stay inside a patch (rounded by the pseudo-normals)."""
    verts = np.asarray(verts, float)
    size = float(np.ptp(verts, axis=0).max()) or 1.0
    key = np.round(verts / (1e-9 * size)).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    verts = verts[first]
    tris = inv.reshape(-1)[np.asarray(tris, np.int64)]
    cr = np.cross(verts[tris[:, 1]] - verts[tris[:, 0]], verts[tris[:, 2]] - verts[tris[:, 0]])
    area2 = np.linalg.norm(cr, axis=1)
    ok = area2 > 1e-14 * size * size
    tris, cr, area2 = tris[ok], cr[ok], area2[ok]
    if tris.shape[0] == 0:
        raise ValueError("the surface has no triangle of non-zero area")
    fnrm = cr / area2[:, None]
    sign = 1.0 if fluid == "outside" else -1.0
    k_tri = tris.shape[0]
    edges = np.stack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]], axis=1)  # (k, 3, 2)
    _, eid = np.unique(np.sort(edges, axis=2).reshape(-1, 2), axis=0, return_inverse=True)
    eid = eid.reshape(-1)
    # faces across each edge: pairs (f1, f2) of the manifold edges
    order = np.argsort(eid, kind="stable")
    counts = np.bincount(eid)
    starts = np.concatenate([[0], np.cumsum(counts)])
    face_of = np.repeat(np.arange(k_tri), 3)
    two = np.flatnonzero(counts == 2)
    e1, e2 = order[starts[two]], order[starts[two] + 1]  # the two (face, edge) entries of each edge
    f1, f2 = face_of[e1], face_of[e2]
    cosang = (fnrm[f1] * fnrm[f2]).sum(axis=1)
    mid = verts[edges.reshape(-1, 2)[e1]].mean(axis=1)
    rise = ((verts[tris[f2]].mean(axis=1) - mid) * (sign * fnrm[f1])).sum(axis=1)
    # faces joined across the edges that are not inside corners sharper than the feature angle
    link = (cosang >= math.cos(math.radians(feature_angle))) | (rise <= 0.0)
    link_a, link_b = f1[link], f2[link]
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    closed = bool(np.all(counts == 2))
    volume = float(np.einsum("ij,ij->i", verts[tris[:, 0]], np.cross(verts[tris[:, 1]], verts[tris[:, 2]])).sum()
                   / 6.0) if closed else None
    adj = coo_matrix((np.ones(len(link_a)), (link_a, link_b)), shape=(k_tri, k_tri))
    n_patch, label = connected_components(adj, directed=False)
    group = _GROUPS[0]
    _GROUPS[0] += 1
    out = []
    for pch in range(n_patch):
        sel = np.flatnonzero(label == pch)
        out.append(dataclasses.replace(_patch(verts, tris[sel], fnrm[sel], reach, sign, name, group, motion),
                                       enclosed_volume=volume))
    return out


def _patch(verts, tris, fnrm, reach, sign, name, group, motion=None) -> SurfaceWall:
    """One patch: its edges' and vertices' pseudo-normals (zero on its border: the plane goes on
    there) and its search grid (cells of size ``reach``)."""
    edges = np.stack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]], axis=1)
    _, einv = np.unique(np.sort(edges, axis=2).reshape(-1, 2), axis=0, return_inverse=True)
    einv = einv.reshape(-1)
    esum = np.zeros((einv.max() + 1, 3))
    np.add.at(esum, einv, np.repeat(fnrm, 3, axis=0))
    border = np.bincount(einv) == 1
    esum[border] = 0.0
    epn = esum[einv].reshape(-1, 3, 3)
    vpn = np.zeros_like(verts)
    for c in range(3):
        a, b, d = tris[:, c], tris[:, (c + 1) % 3], tris[:, (c + 2) % 3]
        u = verts[b] - verts[a]
        w = verts[d] - verts[a]
        cosang = (u * w).sum(axis=1) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1), 1e-300)
        np.add.at(vpn, a, np.arccos(np.clip(cosang, -1.0, 1.0))[:, None] * fnrm)
    on_border = np.unique(np.sort(edges, axis=2).reshape(-1, 2)[border[einv]])
    vpn[on_border] = 0.0
    # the grid: each triangle in every cell within reach of its bounding box
    reach = float(reach)
    pts = verts[tris]
    lo = pts.reshape(-1, 3).min(axis=0) - reach
    ncell = np.maximum(np.ceil((pts.reshape(-1, 3).max(axis=0) + reach - lo) / reach).astype(np.int64), 1)
    tlo = np.floor((pts.min(axis=1) - reach - lo) / reach).astype(np.int64).clip(0, ncell - 1)
    thi = np.floor((pts.max(axis=1) + reach - lo) / reach).astype(np.int64).clip(0, ncell - 1)
    span = thi - tlo + 1  # cells per axis of each triangle's box
    cnt = span.prod(axis=1)
    owners = np.repeat(np.arange(tris.shape[0], dtype=np.int64), cnt)
    local = np.arange(int(cnt.sum()), dtype=np.int64) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    sp = span[owners]
    i0 = local // (sp[:, 1] * sp[:, 2])
    i1 = (local // sp[:, 2]) % sp[:, 1]
    i2 = local % sp[:, 2]
    lo_o = tlo[owners]
    cells = ((lo_o[:, 0] + i0) * ncell[1] + lo_o[:, 1] + i1) * ncell[2] + lo_o[:, 2] + i2
    order = np.argsort(cells, kind="stable")
    cstart = np.zeros(int(np.prod(ncell)) + 1, np.int64)
    np.cumsum(np.bincount(cells, minlength=int(np.prod(ncell))), out=cstart[1:])
    grid = (lo, reach, ncell, cstart, owners[order])
    return SurfaceWall(MESH, np.zeros(7), sign, name, group=group, verts=verts, tris=np.ascontiguousarray(tris),
                       fnrm=np.ascontiguousarray(fnrm), epn=np.ascontiguousarray(epn), vpn=vpn, grid=grid,
                       motion=motion)


def surface_file_walls(path, reach, fluid="outside", name=None, scale=1.0, offset=(0.0, 0.0, 0.0),
                       motion=None) -> list:
    """:func:`mesh_walls` of a surface file (:func:`read_triangles`); a case builds its walls more
    than once (notes, particles, boundaries): the patches of the same file (unchanged since), scale,
    offset, side and reach are built once (the same group)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{path}: no such file")
    key = (str(p.resolve()), p.stat().st_mtime_ns, float(scale), tuple(float(v) for v in offset), fluid, float(reach))
    walls = _BUILT.get(key)
    if walls is None:
        verts, tris = read_triangles(path, scale, offset)
        walls = _BUILT[key] = mesh_walls(verts, tris, reach, fluid)
        while len(_BUILT) > 8:
            _BUILT.pop(next(iter(_BUILT)))
    return [dataclasses.replace(w, name=name, motion=motion) for w in walls]


_BUILT: dict = {}  # the last few meshes built (surface_file_walls)
