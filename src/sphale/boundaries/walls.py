"""Mirror walls: planes, segments and box tanks, their arrays for compiled loops, and the limiter
that keeps the ALE transport velocity from pushing particles into a wall.

Every wall is a free-slip mirror for the Riemann (pressure) fluxes; a ``no_slip`` wall differs in
the viscous term only, where its ghosts carry -v (a wall at rest: ``ghosts.make_ghosts``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._numba import njit, pnjit, prange
from ..particles.arrays import DORMANT, FLUID, GUARD


@dataclass(frozen=True)
class MirrorWall:
    """Mirror wall: the plane through ``point`` with unit ``normal`` pointing into the fluid.

    For a finite segment (2D) or rectangle, ``tangent`` and ``length`` bound the
    part of the plane that mirrors: only particles whose projection
    ``(x - point) . tangent`` lies in ``[-r, length + r]`` get a ghost.
    """

    point: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray | None = None
    length: float = np.inf
    #: push back fluid particles found just behind the wall (off for two-sided segments)
    enforce: bool = True
    #: viscous term: ghosts carry -v (no-slip wall at rest) instead of the mirrored velocity
    no_slip: bool = False
    #: the wall group's name ([[walls]] ``name``): its load goes to forces.csv
    name: str | None = None
    #: the point its group's torque is taken about (unset: the origin)
    torque_point: np.ndarray | None = None

    def signed_distance(self, x):
        return np.einsum("k,kn->n", self.normal, x - self.point[:, None])

    def covers(self, x, r):
        if self.tangent is None or not np.isfinite(self.length):
            return np.ones(x.shape[1], dtype=bool)
        t = np.einsum("k,kn->n", self.tangent, x - self.point[:, None])
        return (t >= -r) & (t <= self.length + r)


def segment_wall(start, end, fluid_side=None, no_slip=False, name=None) -> list[MirrorWall]:
    """A 2D wall segment. Fluid on both sides unless ``fluid_side`` (a point) picks one."""
    start = np.asarray(start, float)
    end = np.asarray(end, float)
    t = end - start
    length = float(np.linalg.norm(t))
    if length == 0:
        raise ValueError("wall segment of zero length")
    t = t / length
    n = np.array([-t[1], t[0]])
    if fluid_side is not None:
        if np.dot(np.asarray(fluid_side, float) - start, n) < 0:
            n = -n
        return [MirrorWall(start, n, t, length, no_slip=no_slip, name=name)]
    return [MirrorWall(start, n, t, length, False, no_slip, name), MirrorWall(start, -n, t, length, False, no_slip, name)]


def box_walls(lo, hi, no_slip=False, name=None) -> list[MirrorWall]:
    """The faces of a closed box tank, fluid inside."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    walls = []
    for k in range(lo.size):
        e = np.zeros(lo.size)
        e[k] = 1.0
        walls.append(MirrorWall(lo.copy(), e, no_slip=no_slip, name=name))
        walls.append(MirrorWall(hi.copy(), -e, no_slip=no_slip, name=name))
    return walls


def wall_arrays(walls):
    """Walls as arrays for compiled loops: point, normal, tangent (0 if none), length (inf if none)."""
    dim = walls[0].point.size if walls else 2
    m = len(walls)
    point = np.zeros((m, dim))
    normal = np.zeros((m, dim))
    tangent = np.zeros((m, dim))
    length = np.full(m, np.inf)
    for k, wl in enumerate(walls):
        point[k] = wl.point
        normal[k] = wl.normal
        if wl.tangent is not None:
            tangent[k] = wl.tangent
            length[k] = wl.length
    return point, normal, tangent, length


@njit(inline="always")
def held_off_walls(k, guards):
    """Whether the wall-approach limiters (plane, curved, surface walls) act on a particle of kind
    ``k``: fluid particles, HAPR's dormant mothers and, with ``guards`` (their motion corrected),
    its guards."""
    return k == FLUID or k == DORMANT or (guards and k == GUARD)


@pnjit(size_arg=("lo", "hi"))
def limit_wall_approach(lo, hi, kind, x, v0, level, point, normal, tangent, length, d_min, d_max, guards=False):
    r"""ALE transport velocity near walls: no approach closer than ``d_min``.

    A fluid particle at distance d < d_max of a wall keeps only the fraction
    :math:`s = (d - d_{min})/(d_{max} - d_{min})` (clipped to [0, 1]) of the
    wall-ward normal component of its transport velocity. The fluid still flows towards
    the wall through the mass fluxes of the ALE formulation; the particle slides along the
    wall instead of being pushed through it (the mirror-pair repulsion vanishes as d -> 0,
    the kernel gradient being zero at the origin).

    ``d_min`` and ``d_max`` are those of level 0, halved at each level (HAPR: a particle's
    distances scale with its own spacing). With the coarse distances a fine particle's first
    row, at dx_1/2 = d_min, could not approach the wall at all: the fluid reached it through
    mass fluxes only, the row compressed, and the plate's first fine row read 10 % of q too
    much pressure (the jet refined below 1.7 B: cp0 1.02, e_cp 0.018).

    HAPR's dormant mothers (tracers carried by their level's interpolated transport velocity)
    are held off the walls the same way: one that reached the wall (thousands of
    ``dormant_wall_crossings`` on a refined jet) came back to life there when it left its zone,
    and its new daughters, dx/4 around it, lay behind the wall. ``guards``: HAPR's guards too,
    when their motion is corrected (``refinement.guard_motion``): the correction can push a guard
    towards a wall (with its band normals differentiated over half a spacing, a version not
    kept, the box-zone jet B/10 -> B/20 put 168 guards through the plate in 6.7 B/U; with the
    normals kept, none, limited or not).
    """
    dim = x.shape[0]
    m = point.shape[0]
    for i in prange(lo, hi):  # every real particle, or one level's in a per-level HAPR step
        if not held_off_walls(kind[i], guards):
            continue  # dormant mothers too: they become material again outside their zone
        scale = 1.0 / (1 << level[i])
        lo = d_min * scale
        hi = d_max * scale
        for k in range(m):
            d = 0.0
            t = 0.0
            vn = 0.0
            for a in range(dim):
                d += (x[a, i] - point[k, a]) * normal[k, a]
                t += (x[a, i] - point[k, a]) * tangent[k, a]
                vn += v0[a, i] * normal[k, a]
            if d < 0.0 or d >= hi or vn >= 0.0:
                continue
            if length[k] < np.inf and (t < 0.0 or t > length[k]):
                continue
            s = (d - lo) / (hi - lo)
            if s < 0.0:
                s = 0.0
            for a in range(dim):
                v0[a, i] -= (1.0 - s) * vn * normal[k, a]
