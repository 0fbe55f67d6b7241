r"""Inlets (buffers of lattice particles at an imposed velocity) and outlets (removal).

Inlet: a box buffer, at least one support radius thick, filled with rows of
particles of kind INLET that move at the imposed velocity with imposed fields.
A buffer particle that crosses the downstream face (the inlet section) becomes
fluid; each time the upstream row has moved by dx a new row is spawned behind it.
The position of the upstream row is kept in the state counters, so the inlet is
a deterministic function of the checkpoint.

In 3D an inlet may have a circular cross-section (``radius``: a round jet): the rows are
the points of a cell-centred square lattice within the disc (no point on the axis), its
lateral spacing stretched from dx to :math:`s = R\sqrt{\pi/N}` (N the lattice points of
spacing dx within the disc) so that the row's particles tile exactly the disc's area,
:math:`N s^2 = \pi R^2`: the inflow of mass is then :math:`\rho_0 \pi R^2 U` and of momentum
:math:`\rho_0 \pi R^2 U^2` exactly, where the plain clipped lattice is off by the lattice count
(Gauss's circle problem: +3.5 % at D = 8 dx on the cell-centred lattice). A point on the axis
would stay on it (the lattice is symmetric about the axis, and so is the flow): on a plate the
points arriving there stacked up at the stagnation point (27 within 0.3 dx of the axis and 4 dx
of the plate at D/16 with the node-centred lattice used before), so the lattice has none.

Outlet: fluid particles inside an outlet box, or outside the domain box, are
removed; their mass is added to ``counters["mass_out"]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._numba import njit
from ..particles.arrays import DORMANT, FLUID, GUARD, INLET, SPH
from .walls import wall_arrays


def ramp(t, t_ramp):
    """Smooth start factor 3 s^2 - 2 s^3, s = t / t_ramp in [0, 1] (1 when t_ramp is 0)."""
    if t_ramp <= 0.0 or t >= t_ramp:
        return 1.0
    s = max(t, 0.0) / t_ramp
    return s * s * (3.0 - 2.0 * s)


@dataclass(frozen=True)
class InletBox:
    lo: np.ndarray
    hi: np.ndarray
    velocity: np.ndarray  # the imposed velocity (reached after the ramp)
    ramp_time: float = 0.0  # soft start: velocity x ramp(t / ramp_time)
    #: 3D: a circular cross-section of this radius about the box's axis (None: the box's rectangle)
    radius: float | None = None

    @property
    def axis(self) -> int:
        return int(np.argmax(np.abs(self.velocity)))

    @property
    def sign(self) -> float:
        return float(np.sign(self.velocity[self.axis]))

    @property
    def section(self) -> float:
        """Coordinate (along the axis) of the downstream face."""
        return float(self.hi[self.axis] if self.sign > 0 else self.lo[self.axis])

    def upstream_start(self, dx) -> float:
        """Axis coordinate of the most upstream row of the initial buffer."""
        return float(self.lo[self.axis] + 0.5 * dx if self.sign > 0 else self.hi[self.axis] - 0.5 * dx)

    @property
    def centre(self) -> np.ndarray:
        """The centre of the box (its axis passes through it)."""
        return 0.5 * (self.lo + self.hi)

    def lateral_spacing(self, dx) -> float:
        r"""Spacing of a row's lattice across the axis: dx for a box; for a disc of radius R,
        :math:`s = R\sqrt{\pi/N}` with N the cell-centred lattice points of spacing dx within
        it (module docstring), so that :math:`N s^2 = \pi R^2`."""
        if self.radius is None:
            return float(dx)
        return float(self.radius) * math.sqrt(math.pi / _disc_points(float(self.radius) / dx)[0].size)

    def particle_volume(self, dx) -> float:
        """Volume of a buffer particle: dx^dim for a box, s^2 dx for a disc (one row of N
        particles every dx holds pi R^2 dx)."""
        s = self.lateral_spacing(dx)
        return float(dx) * s ** (self.lo.size - 1)

    def cross_section(self, dx) -> np.ndarray:
        """Lattice points of one row (dim, n) with the axis coordinate set to 0.

        Box: the cell centres of its lateral faces at spacing dx. Disc (``radius``, 3D): the
        points c + s (a, b) of the cell-centred lattice, a and b in Z + 1/2 with
        a^2 + b^2 <= (R/dx)^2, c on the axis and s the :meth:`lateral_spacing`.
        """
        dim = self.lo.size
        if self.radius is not None:
            lat = [k for k in range(dim) if k != self.axis]
            a, b = _disc_points(float(self.radius) / dx)
            s = self.lateral_spacing(dx)
            c = self.centre
            out = np.zeros((dim, a.size))
            out[lat[0]] = c[lat[0]] + s * a
            out[lat[1]] = c[lat[1]] + s * b
            return out
        axes = []
        for k in range(dim):
            if k == self.axis:
                axes.append(np.zeros(1))
            else:
                m = max(int(round((self.hi[k] - self.lo[k]) / dx)), 1)
                axes.append(self.lo[k] + dx * (np.arange(m) + 0.5))
        g = np.meshgrid(*axes, indexing="ij")
        return np.stack([a.ravel() for a in g])

    def rows(self, dx) -> np.ndarray:
        """Initial buffer: every row from the upstream one to the inlet section."""
        n_rows = max(int(round((self.hi[self.axis] - self.lo[self.axis]) / dx)), 1)
        row = self.cross_section(dx)
        start = self.upstream_start(dx)
        out = []
        for r in range(n_rows):
            x = row.copy()
            x[self.axis] = start + self.sign * r * dx
            out.append(x)
        return np.concatenate(out, axis=1)


def apply_inlets(pa, inlets, counters, dx, h, rho, p, dt_moved, t=np.inf) -> bool:
    """Convert the buffer particles past the inlet section to fluid, spawn new rows.

    ``dt_moved`` is the time since the last call: the rows moved by the speed set at
    the last call times ``dt_moved``. The buffer velocity is then set for time ``t``.
    Returns True when the particle set changed.
    """
    changed = False
    n = pa.n_real
    for k, inlet in enumerate(inlets):
        ax, sg = inlet.axis, inlet.sign
        key = f"inlet{k}_upstream"
        skey = f"inlet{k}_speed"
        speed = counters.get(skey, abs(inlet.velocity[ax]) * ramp(0.0, inlet.ramp_time))
        counters[key] = counters.get(key, inlet.upstream_start(dx)) + sg * speed * dt_moved
        # buffer particles past the inlet section become fluid
        is_in = pa.kind[:n] == INLET
        # which inlet a buffer particle belongs to: inside its lateral extent
        past = is_in & _inside_lateral(pa, inlet, n) & (sg * (pa.x[ax, :n] - inlet.section) > 0.0)
        if past.any():
            pa.kind[:n][past] = FLUID
            counters["mass_in"] = counters.get("mass_in", 0.0) + float(pa.m[:n][past].sum())
            changed = True
        # spawn rows behind the upstream one while there is room in the buffer
        row = inlet.cross_section(dx)
        start = inlet.upstream_start(dx)
        while sg * (counters[key] - start) >= dx * (1.0 - 1e-9):
            counters[key] -= sg * dx
            x = row.copy()
            x[ax] = counters[key]
            nr = x.shape[1]
            vel = np.repeat(inlet.velocity[:, None], nr, axis=1)
            pa.add(x, vel, inlet.particle_volume(dx), rho, p, h, kind=INLET)
            changed = True
        n = pa.n_real
        # the buffer velocity for the coming step (soft start)
        factor = ramp(t, inlet.ramp_time)
        counters[skey] = abs(inlet.velocity[ax]) * factor
        if inlet.ramp_time > 0.0:
            mine = (pa.kind[:n] == INLET) & _inside_lateral(pa, inlet, n)
            pa.v[:, :n][:, mine] = factor * inlet.velocity[:, None]
            pa.v0[:, :n][:, mine] = pa.v[:, :n][:, mine]
            pa.mv[:, :n][:, mine] = pa.m[:n][mine] * pa.v[:, :n][:, mine]
    return changed


def _disc_points(rr):
    """The points (a, b), a and b in Z + 1/2, with a^2 + b^2 <= rr^2 (two arrays, a-major)."""
    m = int(math.floor(rr)) + 1
    i = np.arange(-m, m, dtype=float) + 0.5
    ga, gb = np.meshgrid(i, i, indexing="ij")
    keep = ga**2 + gb**2 <= rr * rr * (1.0 + 1e-12)
    return ga[keep], gb[keep]


def _inside_lateral(pa, inlet, n):
    """Particles within the inlet's cross-section: a box's lateral extent; for a disc, within
    1.25 R of the axis (its outermost points lie within R s/dx, and s/dx lies in [0.91, 1.13] for R >= 2 dx;
    buffer particles move along the axis only)."""
    sel = np.ones(n, dtype=bool)
    if inlet.radius is not None:
        c = inlet.centre
        r2 = np.zeros(n)
        for d in range(pa.dim):
            if d != inlet.axis:
                r2 += (pa.x[d, :n] - c[d]) ** 2
        return r2 <= (1.25 * float(inlet.radius)) ** 2
    for d in range(pa.dim):
        if d != inlet.axis:
            sel &= (pa.x[d, :n] >= inlet.lo[d]) & (pa.x[d, :n] <= inlet.hi[d])
    return sel


def apply_outlets(pa, bnd, counters) -> bool:
    """Remove fluid particles inside outlets or outside the domain box. Returns True if any."""
    n = pa.n_real
    x = pa.x[:, :n]
    gone = np.zeros(n, dtype=bool)
    for lo, hi in bnd.outlets:
        gone |= np.all((x >= lo[:, None]) & (x <= hi[:, None]), axis=0)
    for point, normal in bnd.half_spaces:
        gone |= np.einsum("k,kn->n", normal, x - point[:, None]) > 0.0
    if bnd.domain is not None:
        lo, hi = bnd.domain
        gone |= ~np.all((x >= lo[:, None]) & (x <= hi[:, None]), axis=0)
    gone &= pa.kind[:n] != INLET  # fluid, and the guards and dormant mothers of HAPR
    if not gone.any():
        return False
    # the mass balance counts material particles only (HAPR: guards and hybrids carry none)
    out = gone & (pa.kind[:n] == FLUID) & (pa.role[:n] == SPH)
    counters["mass_out"] = counters.get("mass_out", 0.0) + float(pa.m[:n][out].sum())
    counters["n_removed"] = counters.get("n_removed", 0.0) + float(out.sum())
    pa.keep(~gone)
    return True


def enforce_walls(pa, walls, counters, events=None, t=0.0) -> int:
    """Safety net: a fluid particle found behind a wall is mirrored back (normal velocity reversed).

    Counted in ``counters["wall_crossings"]`` (fluid particles: a healthy run keeps it at 0);
    HAPR guards and dormant mothers, which follow the other level's interpolated velocity,
    are put back the same way and counted in ``counters["guard_wall_crossings"]`` and
    ``counters["dormant_wall_crossings"]`` (tracers in no pair loop, interpolated again before
    they are used: harmless, which a guard, part of its level's supports, is not).

    Only the part of the plane a wall covers, and only just behind it (half the largest h:
    not the far side of a thin plate). One compiled pass (:func:`_mirror_back`; the NumPy
    form it replaces cost 130 us a step on the 4-wall dam break of 2,211 particles).

    ``events`` (a list, optional): each put-back is appended as a row of
    :func:`crossing_rows` (time, wall index in ``walls``, kind, depth behind the wall,
    position before it was put back), at most ``EVENTS_PER_CALL`` rows a call.
    """
    n = pa.n_real
    point, normal, tangent, length = _enforced_arrays(walls)
    if point.shape[0] == 0 or n == 0:
        return 0
    counts = np.zeros(4, dtype=np.int64)
    ev = np.empty((EVENTS_PER_CALL, 3 + pa.x.shape[0]))  # wall, kind, depth, x
    _mirror_back(n, pa.kind, pa.x, pa.v, pa.m, pa.mv, 0.5 * float(pa.h[:n].max()), point, normal, tangent, length,
                 counts, ev)
    total, guards, dormant, stored = (int(c) for c in counts)
    for key, count in (("wall_crossings", total), ("guard_wall_crossings", guards),
                       ("dormant_wall_crossings", dormant)):
        if count:
            counters[key] = counters.get(key, 0.0) + count
    if events is not None and stored:
        rows = ev[:stored].copy()
        enforced = [k for k, wl in enumerate(walls) if wl.enforce]
        rows[:, 0] = np.asarray(enforced, np.float64)[rows[:, 0].astype(np.int64)]  # index in ``walls``
        events.append(np.concatenate([np.full((stored, 1), float(t)), rows], axis=1))
    return total + guards + dormant


#: put-backs one safety-net call records at most (a healthy run has none; a leaking one
#: needs a sample of where, not every row)
EVENTS_PER_CALL = 256

def crossing_rows(t, wall, kind, depth, x):
    """Event rows ``t, wall, kind, depth, x, y[, z]`` (one per put-back particle): ``wall`` the
    group's index, ``kind`` 0 fluid / 1 guard / 2 dormant, ``depth`` how
    far behind the wall the particle was (> 0), x its position then."""
    m = kind.size
    return np.concatenate([np.full((m, 1), float(t)), np.full((m, 1), float(wall)), kind[:, None].astype(np.float64),
                           np.asarray(depth, np.float64)[:, None], np.asarray(x, np.float64).T], axis=1)


_ARRAYS: dict = {}  # id of the wall objects -> (the walls, their arrays); a run's walls never change


def _enforced_arrays(walls):
    """``wall_arrays`` of the enforced walls, built once per set of wall objects (60 us a call)."""
    key = tuple(map(id, walls))
    hit = _ARRAYS.get(key)
    if hit is not None and all(a is b for a, b in zip(hit[0], walls)):
        return hit[1]
    arrays = wall_arrays([wl for wl in walls if wl.enforce])
    if len(_ARRAYS) >= 16:
        _ARRAYS.pop(next(iter(_ARRAYS)))
    _ARRAYS[key] = (tuple(walls), arrays)  # holding the walls keeps their ids from being reused
    return arrays


@njit
def _mirror_back(n, kind, x, v, m, mv, depth, point, normal, tangent, length, counts, ev):
    r"""Fluid, guard and dormant particles at a signed distance -depth < d < 0 of a wall, inside
    its extent: :math:`x \leftarrow x - 2 d n`, :math:`v \leftarrow v - 2 \min(v\cdot n, 0) n`,
    mv = m v; walls in order, each on the particle as the previous one left it. ``counts``:
    mirrors of fluid, guard, dormant particles, then the rows stored in ``ev`` (wall k, kind
    slot, depth -d, x before the mirror; as many as it holds). Serial: a few particles, most
    steps none."""
    dim = x.shape[0]
    for i in range(n):
        k_i = kind[i]
        slot = 0 if k_i == FLUID else 1 if k_i == GUARD else 2 if k_i == DORMANT else -1
        if slot < 0:
            continue
        for k in range(point.shape[0]):
            d = 0.0
            for a in range(dim):
                d += normal[k, a] * (x[a, i] - point[k, a])
            if not (d < 0.0 and d > -depth):
                continue
            if length[k] < np.inf:
                t = 0.0
                for a in range(dim):
                    t += tangent[k, a] * (x[a, i] - point[k, a])
                if t < 0.0 or t > length[k]:
                    continue
            e = counts[3]
            if e < ev.shape[0]:
                ev[e, 0] = k
                ev[e, 1] = slot
                ev[e, 2] = -d
                for a in range(dim):
                    ev[e, 3 + a] = x[a, i]
                counts[3] = e + 1
            vn = 0.0
            for a in range(dim):
                x[a, i] -= 2.0 * d * normal[k, a]
            for a in range(dim):
                vn += normal[k, a] * v[a, i]
            vn = min(vn, 0.0)
            for a in range(dim):
                v[a, i] -= 2.0 * vn * normal[k, a]
                mv[a, i] = m[i] * v[a, i]
            counts[slot] += 1
