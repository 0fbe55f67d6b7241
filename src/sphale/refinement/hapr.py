r"""HAPR: hybrid adaptive particle refinement (the slides' section 2; docs/method.md).

Every level l (spacing dx/2^l, smoothing length h/2^l) is a complete single-resolution
SPH-ALE computation: the neighbour lists hold same-level pairs only (``neighbours``), so no
flux ever joins the material particles of two levels. What joins them are the non-material
particles this module manages:

* **guards** (kind ``GUARD``): daughters outside the refined zone Z_l and mothers just inside
  it, whose fields are interpolated from the other level; they complete the supports of their
  level's particles and get no rates of their own; they move with the interpolated velocity,
  corrected with the motion correction along their band (:meth:`Hapr.correct_guard_motion`);
* **hybrids** (kind ``FLUID``, role ``HYBRID``): daughters in a band just outside Z_l,
  integrated by their level's SPH like material particles (volume kept), then blended with the
  fields interpolated from the coarse material particles,
  :math:`\phi = \chi\,\phi_{SPH} + (1 - \chi)\,\phi_{interp}`, :math:`\chi` falling from 1 at
  the interface to 0 at the band's outer edge (a continuous transition of the daughters' fields);
  they are never donors, so no interpolation loop closes inside a stage;
* **dormant** mothers (kind ``DORMANT``) deep inside Z_l: carried by the interpolated fine
  velocity, in no pair loop; they are there again when the flow leaves the zone.

Roles are a function of position (``zones``: bands around the interface), assigned at each
neighbour rebuild. The process at a rebuild (where the outlets act, so a resumed run stays
bit for bit):

1. **de-refining** a daughter: its mother (by gid) is gone or outside the creation zone C_l,
   and the daughter itself is outside Z_l (a guard, never a material particle): remove it;
2. **refining** a mother of level l-1 that entered C_l and has no daughter: (new in HAPR)
   remove the pre-existing guard daughters inside its cell (those that left the zone with the
   fine flow; never those of the other mothers arriving with it), then create 2^d daughters on
   the fixed Cartesian pattern :math:`x_m + (\Delta x_{l-1}/4)(\pm 1, \pm 1[, \pm 1])` with
   :math:`m_d = m_m / 2^d` (the family's mass is the mother's), :math:`h_d = h_m / 2`, their
   fields interpolated from level l-1 (not copied from the mother), so that
   :math:`\omega_d = m_d / \rho_d \approx \omega_m / 2^d`, ``parent`` = the mother's gid;
3. roles, then (after the sort and the lists) the cross-level gathers of the guards,
   hybrids and dormant mothers (``interpolation.cross_neighbours``);

and at every residual evaluation (:meth:`Hapr.refresh`) the interpolation of their fields
(first-order moving least squares by default, ``interpolation.interpolate``), so guards
follow the other level inside every Runge-Kutta stage and every pseudo-iteration.

Refinement is not conservative: the material mass (role SPH) changes where particles change
role. The solver reports its balance (``mass_balance``, ``mass_drift``) and warns past 1 %.

In a distributed run the solver sets ``peers`` (:mod:`sphale.parallel.peers`) and
``halo_reals``: adapt then asks the other ranks what one process finds in its own arrays (a
daughter's mother, a mother's daughters, the new mothers next to a stale daughter, the donors of
new daughters), every decision is any rank's, and the gathers take the halo's material
particles as donors. Daughters' ids follow their mothers' ids (the k-th new mother in id order
gets the 2^d ids after those of the k-1 before her), so they are the same on any number of ranks.
"""
from __future__ import annotations

import math

import numpy as np

from .._numba import pnjit, prange
from ..kernels import KAPPA
from ..particles.arrays import DORMANT, FLUID, GUARD, HYBRID, INLET, NO_PARENT, ROLE_DORMANT, ROLE_GUARD, SPH
from ..physics.eos import tait_p
from ..kernels import kernel_fac, kernel_w
from ..kernels.pair import pair_offset
from .interpolation import DEFAULT_COND_MIN, DEFAULT_LEBESGUE2_MAX, METHOD_NAMES, cross_neighbours, interpolate
from .zones import Zone, level_distance


@pnjit
def _apply_interpolated(targets, chi, rho_i, v_i, status, w, m, mv, rho, v, v0, p, lagrangian,
                        rho0, c0, gamma, p0, blend, misses):
    """Write the interpolated fields into the targets: guards and dormant mothers take them,
    hybrids blend them with their own state (weight chi on their own). A hybrid keeps its volume
    (its mass follows the blended density), a guard or dormant mother its mass (its volume
    follows the interpolated density); mv, p and v0 follow.

    A target with no donor in reach (status 2) keeps its fields; misses[k] = 1 marks it.
    ``blend=False`` leaves the hybrids as they are (blending twice the same state is not a
    no-op: chi^2 instead of chi).
    """
    dim = v.shape[0]
    for k in prange(targets.shape[0]):
        i = targets[k]
        if not blend and chi[k] > 0.0:
            misses[k] = 0
            continue
        if status[k] == 2:
            misses[k] = 1
            continue
        misses[k] = 0
        c = chi[k]
        if c > 0.0:  # a hybrid: its volume is its own SPH's, its mass follows the blend
            m[i] = w[i] * (c * rho[i] + (1.0 - c) * rho_i[k])
        elif rho_i[k] > 0.0:
            # a guard or a dormant mother keeps its mass and its volume follows the interpolated
            # density, as a Lagrangian particle's does. With the volume kept instead (it gets no
            # rates) and m = w rho, a daughter took on mass wherever the pressure rose along its
            # way into the zone and brought it into the material count (RB jet B/10 -> B/20: mass
            # balance -1.5e-3 against -4.7e-4 so; why hybrids keep their volume: docs/method.md)
            w[i] = m[i] / rho_i[k]
        for a in range(dim):
            mv[a, i] = m[i] * (c * v[a, i] + (1.0 - c) * v_i[a, k])
        # the primitives from the conserved variables as primitives_of computes them, so that
        # recomputing them (a resumed run does) changes no bit
        rho[i] = m[i] / w[i]
        inv_m = 1.0 / m[i]
        for a in range(dim):
            v[a, i] = mv[a, i] * inv_m
            v0[a, i] = v[a, i] if lagrangian else 0.0
        p[i] = tait_p(rho[i], rho0, c0, gamma, p0)


@pnjit
def _tiling_shift(kid, targets, ptr, idx, x, w, h, coef, full_support, cap, out):
    """out[:, k] = coef h b_k, b_k = sum_j w_j grad W_kj over the gathered j (the tiling of the
    target's level), where the Shepard sum sum_j w_j W_kj (self included) reaches
    ``full_support`` (not at a free surface or a wall), else 0; at most ``cap`` long."""
    dim = x.shape[0]
    for k in prange(targets.shape[0]):
        i = targets[k]
        sh = w[i] * kernel_w(kid, 0.0, h, dim)
        b = np.zeros(dim)
        for e in range(ptr[k], ptr[k + 1]):
            j = idx[e]
            _, _, _, r2 = pair_offset(x, i, j, dim)
            r = math.sqrt(r2)
            if r >= KAPPA * h:
                continue
            sh += w[j] * kernel_w(kid, r, h, dim)
            f = w[j] * kernel_fac(kid, r, h, dim)
            for a in range(dim):
                b[a] += f * (x[a, i] - x[a, j])
        n2 = 0.0
        for a in range(dim):
            out[a, k] = coef * h * b[a] if sh >= full_support else 0.0
            n2 += out[a, k] ** 2
        if n2 > cap * cap:
            for a in range(dim):
                out[a, k] *= cap / math.sqrt(n2)


@pnjit(size_arg="n")
def _tangential_only(n, targets, normal, v0, dv0):
    """Remove the component along ``normal[:, k]`` of the motion correction dv0 of each of the n
    targets (v0 with it)."""
    dim = v0.shape[0]
    for k in prange(n):
        i = targets[k]
        dn = 0.0
        for a in range(dim):
            dn += dv0[a, i] * normal[a, k]
        for a in range(dim):
            dv0[a, i] -= dn * normal[a, k]
            v0[a, i] -= dn * normal[a, k]


class Group:
    """Targets of one level interpolated from one donor level, with their gather list."""

    def __init__(self, targets, chi, ptr, idx, h_kernel, dormant=False, level=0, donor_level=0):
        self.targets = targets
        self.level = level  # of the targets
        self.donor_level = donor_level
        self.h_kernel = h_kernel
        self.dormant = dormant  # refreshed once a step (they move with it), not at every stage
        self.chi = chi
        self.ptr = ptr
        self.idx = idx
        n = targets.size
        self.rho = np.empty(n)
        self.v = None
        self.status = np.zeros(n, dtype=np.int8)
        self.misses = np.zeros(n, dtype=np.int8)


class Hapr:
    """The refinement of one run (module docstring).

    Parameters: the resolved ``[refinement]`` section, the space dimension, the level-0
    spacing, smoothing length and skin, the kernel id, whether particles are Lagrangian, and
    the fluid constants (rho0, c0, gamma, p0).
    """

    def __init__(self, ref, dim, dx, h0, skin, kid, lagrangian, fluid):
        self.dim = dim
        self.zones = [Zone.from_section(z) for z in ref.zones]
        self.top = max((z.level for z in self.zones), default=0)  # finest level with a zone
        n_lv = self.top + 1
        self.dx = [dx / 2**l for l in range(n_lv)]
        self.h = [h0 / 2**l for l in range(n_lv)]
        self.skin = [skin / 2**l for l in range(n_lv)]
        self.reach = [KAPPA * self.h[l] + self.skin[l] for l in range(n_lv)]  # R_l
        self.gw = float(ref.guard_width)
        self.hw = float(ref.hybrid_width)
        self.shift_dormant = bool(ref.shift_dormant)
        self.method = int(METHOD_NAMES[ref.interpolation])
        self.cond_min = DEFAULT_COND_MIN
        self.lebesgue2_max = DEFAULT_LEBESGUE2_MAX
        self.kid = kid
        self.lagrangian = lagrangian
        self.rho0, self.c0, self.gamma, self.p0 = fluid
        self.groups: list[Group] = []
        self.tiling = []  # per level: (dormant mothers, their gather of the level's particles)
        self._h_const = None
        self.interpolations = 0  # target evaluations (the misses' denominator)
        self.hybrids = np.zeros(0, np.int64)
        self.guard_motion = False  # the guards' motion corrected (set by the solver: needs the motion correction)
        self.interface_tangential = ref.interface_motion == "tangential"
        # then the guards (and, interface_motion "tangential", the material and hybrid particles within a
        # support of an interface) and their bands' normals (prepare)
        self.guards = np.zeros(0, np.int64)
        self.guard_normal = np.zeros((dim, 0))
        self.skin_max = skin
        self.walls = []  # the walls whose side the fluid keeps (set by the solver): daughters stay off them
        # a distributed run (set by its solver): the other ranks' answers to adapt's questions
        # (sphale.parallel.peers.Peers), and the halo entries that are real particles on their
        # rank (donors and tiling neighbours like this rank's own); None / empty on one process
        self.peers = None
        self.halo_reals = np.zeros(0, np.int64)

    # ------------------------------------------------------------------ geometry
    def distance(self, level, x):
        """d_l(x), the signed distance to the refined zone of level ``level``."""
        return level_distance(self.zones, level, x)

    def creation_width(self, level):
        """C_l = {d_l < this}: the hybrid and guard bands of the fine level, plus half a coarse
        spacing (zones module doc)."""
        return (self.hw + self.gw) * self.reach[level] + 0.5 * self.dx[level - 1]

    def zone_outside(self, lo, hi):
        """The index of the first zone that misses the box [lo, hi] (the flow's extent), or None."""
        dim = self.dim
        corners = np.stack(np.meshgrid(*[[lo[k], hi[k]] for k in range(dim)], indexing="ij")).reshape(dim, -1)
        for i, z in enumerate(self.zones):
            if z.shape == "half_space":
                if z.signed_distance(corners).min() >= 0.0:
                    return i
            else:
                near = np.clip(z.a if z.shape == "sphere" else 0.5 * (z.a + z.b), lo, hi)
                if z.signed_distance(near[:, None])[0] > 0.0 and (
                        z.shape == "sphere" or np.any(z.b < lo) or np.any(z.a > hi)):
                    return i
        return None

    # ------------------------------------------------------------------ roles
    def assign_roles(self, pa) -> None:
        """Role and kind of every fluid, guard and dormant particle from its position (x_ref)."""
        n = pa.n_real
        x = pa.x_ref[:, :n]
        lv = pa.level[:n]
        movable = pa.kind[:n] != INLET
        role = np.zeros(n, dtype=np.int8)  # SPH
        for l in range(self.top + 1):
            sel = np.flatnonzero(movable & (lv == l))
            if sel.size == 0:
                continue
            r = np.zeros(sel.size, dtype=np.int8)
            xs = x[:, sel]
            if l >= 1:  # daughters outside Z_l: hybrids next to it, guards beyond
                d = self.distance(l, xs)
                r[d > 0.0] = ROLE_GUARD
                if self.hw > 0.0:
                    r[(d > 0.0) & (d <= self.hw * self.reach[l])] = HYBRID
            if l < self.top:
                d_up = self.distance(l + 1, xs)
                inside = (d_up < 0.0) & (r == SPH)
                r[inside & (d_up > -self.gw * self.reach[l])] = ROLE_GUARD
                r[inside & (d_up <= -self.gw * self.reach[l])] = ROLE_DORMANT
            role[sel] = r
        pa.role[:n] = role
        kind = pa.kind[:n]
        kind[movable] = FLUID
        kind[movable & (role == ROLE_GUARD)] = GUARD
        kind[movable & (role == ROLE_DORMANT)] = DORMANT

    # ------------------------------------------------------------------ (de-)refinement
    def adapt(self, pa, counters, initial=False) -> bool:
        """De-refine, then refine, every level (module docstring). True when particles changed.

        ``initial``: the first refinement at t = 0, where a mother's daughters may land inside
        the zone and start as material particles (their fields interpolated from its level).
        """
        changed = False
        for l in range(1, self.top + 1):
            changed |= self._derefine(pa, l, counters)
            changed |= self._refine(pa, l, counters, initial)
        return changed

    def _any(self, flag: bool) -> bool:
        """A decision of adapt: this rank's flag on one process, any rank's in a distributed run."""
        return bool(flag) if self.peers is None else self.peers.any(flag)

    def _derefine(self, pa, l, counters) -> bool:
        n = pa.n_real
        dau = np.flatnonzero(pa.level[:n] == l)
        if dau.size == 0 and self.peers is None:
            return False
        found, d_m = self._mother_distance(pa, dau, l)
        # a daughter whose mother is gone counts as outside
        outside_c = ~found | (d_m >= self.creation_width(l))
        # only daughters outside Z_l go (guards, hybrids): inside it a daughter is material
        gone_d = outside_c & (self.distance(l, pa.x[:, dau]) > 0.0)
        if gone_d.any():
            keep = np.ones(n, dtype=bool)
            keep[dau[gone_d]] = False
            counters["derefinements"] = counters.get("derefinements", 0.0) + float(gone_d.sum())
            pa.keep(keep)
        return self._any(gone_d.any())

    def _mother_distance(self, pa, dau, l):
        """(found, d): for each daughter ``dau`` of level l, whether its mother (by gid) is still
        there, and her signed distance d_l to the zone (meaningless where not found). In a
        distributed run the mothers on other ranks answer too (collective)."""
        found, m_idx = _mothers_of(pa, dau, l)
        d_m = np.zeros(dau.size)
        if found.any():
            d_m[found] = self.distance(l, pa.x[:, m_idx[found]])
        if self.peers is not None:
            ask = np.flatnonzero(~found)
            moth = np.flatnonzero(pa.level[: pa.n_real] == l - 1)
            f, val = self.peers.resolve(pa.parent[dau[ask]], pa.gid[moth],
                                        lambda k: self.distance(l, pa.x[:, moth[k]])[None, :], 1)
            found[ask] = f
            d_m[ask] = val[0]
        return found, d_m

    def _refine(self, pa, l, counters, initial) -> bool:
        n = pa.n_real
        lv = pa.level[:n]
        moth = np.flatnonzero((lv == l - 1) & (pa.kind[:n] != INLET))
        if moth.size == 0 and self.peers is None:
            return False
        d = self.distance(l, pa.x[:, moth])
        # during the run only mothers arriving from outside: inside Z_l the fine level is there
        # already (a mother there without daughter would duplicate it)
        arriving = (d < self.creation_width(l)) & (initial | (d >= 0.0))
        has = np.isin(pa.gid[moth], pa.parent[:n][lv == l])
        if self.peers is not None:  # the daughters of a mother may live on another rank
            ask = np.flatnonzero(arriving & ~has)
            has[ask] = self.peers.resolve(pa.gid[moth[ask]], np.unique(pa.parent[:n][lv == l]))[0]
        new = moth[arriving & ~has]
        if not self._any(new.size > 0):
            return False
        dim = self.dim
        dxm = self.dx[l - 1]
        # (1) pre-existing guard daughters inside the cells of the new mothers: those that are
        # not of the refinement front itself (see _stale_daughters)
        dau = self._stale_daughters(pa, l)
        x_m, cand = pa.x, new.astype(np.int64)
        if self.peers is not None and self._any(dau.size > 0):  # the other ranks' new mothers near them
            far = self.peers.near(pa.x[:, dau], pa.x[:, new], {"x": pa.x[:, new]}, 0.5 * dxm * math.sqrt(dim))["x"]
            x_m = np.concatenate([pa.x[:, :n], far], axis=1)
            cand = np.concatenate([cand, n + np.arange(far.shape[1])])
        if dau.size and cand.size:
            ptr, idx = cross_neighbours(x_m, dau, cand, 0.5 * dxm * math.sqrt(dim))
            rows = np.repeat(np.arange(dau.size), np.diff(ptr))
            in_cell = np.abs(x_m[:, idx] - x_m[:, dau[rows]]).max(axis=0) < 0.5 * dxm
            near = np.bincount(rows[in_cell], minlength=dau.size) > 0
            if near.any():
                keep = np.ones(n, dtype=bool)
                keep[dau[near]] = False
                gid_new = pa.gid[new].copy()
                pa.keep(keep)
                n = pa.n_real
                new = np.flatnonzero(np.isin(pa.gid[:n], gid_new))
        # (2) 2^d daughters on the fixed Cartesian pattern
        pattern = np.stack(np.meshgrid(*([np.array([-1.0, 1.0])] * dim), indexing="ij")).reshape(dim, -1)
        nd = pattern.shape[1]
        xd = (pa.x[:, new][:, :, None] + 0.25 * dxm * pattern[:, None, :]).reshape(dim, -1)
        self._off_walls(xd, l, counters)
        hd = np.repeat(pa.h[new] * 0.5, nd)
        parent = np.repeat(pa.gid[new], nd)
        rho_d, v_d = self._interpolate_at(pa, xd, l - 1)
        # the family's mass is the mother's: each daughter 1/2^d of it (guards keep their mass,
        # _apply_interpolated), its volume that of its interpolated density: w_m / 2^d to within
        # the interpolation's difference from the mother's density (1e-4 to 1e-3 on the jet).
        # With w = w_m / 2^d and m = w rho_interp instead: RB jet B/10 mass balance -7.3e-4,
        # against -4.7e-4
        wd = np.repeat(pa.m[new] / nd, nd) / rho_d
        # ids by the mothers' ids (not their storage order): the same on any number of ranks
        rank, total = (self.peers.rank_among(pa.gid[new]) if self.peers is not None
                       else (np.argsort(np.argsort(pa.gid[new], kind="stable"), kind="stable"), new.size))
        gid = (pa.next_gid + nd * rank[:, None] + np.arange(nd)[None, :]).ravel()
        if new.size:
            pa.add(xd, v_d, wd, rho_d, tait_p(rho_d, self.rho0, self.c0, self.gamma, self.p0), hd,
                   kind=GUARD, level=l, role=ROLE_GUARD, parent=parent, gid=gid)
            counters["refinements"] = counters.get("refinements", 0.0) + float(new.size)
        pa.next_gid += nd * total
        return True

    def _off_walls(self, xd, l, counters) -> None:
        """Daughters closer to a wall than the fine level's wall distance d_min = dx_l/4 (a
        mother within dx_{l-1}/4 of the wall puts two of them behind it) are moved along the
        wall normal to d_min: the box zone B/15 -> B/30 had 12 new daughters behind the plate
        in 15 B/U, put back by the wall safety net and counted as fluid wall crossings."""
        d_min = 0.25 * self.dx[l]
        moved = 0
        for wall in self.walls:
            d = wall.signed_distance(xd)
            near = (d < d_min) & (d > -self.dx[l - 1]) & wall.covers(xd, 0.0)
            if near.any():
                xd[:, near] += (d_min - d[near]) * wall.normal[:, None]
                moved += int(near.sum())
        if moved:
            counters["daughters_off_walls"] = counters.get("daughters_off_walls", 0.0) + moved

    def _stale_daughters(self, pa, l):
        """Guard daughters of level l that a new mother may remove from its cell: those whose
        mother is gone, inside Z_l or outside the creation zone C_l (daughters that left the zone
        with the fine flow), never those of a mother in the creation band [0, C_l) itself.

        Where the flow converges on the interface, mothers arrive closer than their nominal
        spacing and their cells overlap: removing the daughters of the front's other mothers
        there took half of them (each mother kept two) and lost 31 % of the jet's mass with the
        interface at 0.7 B (B/15 -> B/30), where keeping them loses none (docs/validation.md).
        """
        n = pa.n_real
        lv = pa.level[:n]
        dau = np.flatnonzero((lv == l) & (pa.role[:n] == ROLE_GUARD)).astype(np.int64)
        if self.peers is None and dau.size == 0:
            return dau
        found, d_m = self._mother_distance(pa, dau, l)
        front = found & (d_m >= 0.0) & (d_m < self.creation_width(l))
        return dau[~front]

    def _interpolate_at(self, pa, xq, donor_level):
        """Fields of level ``donor_level`` (non-dormant, non-inlet particles) at the points xq."""
        n = pa.n_real
        donors = np.flatnonzero((pa.level[:n] == donor_level) & (pa.kind[:n] != DORMANT)
                                & (pa.kind[:n] != INLET)).astype(np.int64)
        nq = xq.shape[1]
        reach = KAPPA * self.h[donor_level]
        # a distributed run: the other ranks' donors within reach of these points, after this rank's
        far = {"x": np.zeros((self.dim, 0)), "w": np.zeros(0), "rho": np.zeros(0), "v": np.zeros((self.dim, 0)),
               "h": np.zeros(0)}
        if self.peers is not None:
            far = self.peers.near(xq, pa.x[:, donors], {k: getattr(pa, k)[..., donors] for k in far}, reach)
        nf = far["w"].size
        donors = np.concatenate([donors, n + np.arange(nf, dtype=np.int64)]) if nf else donors
        n += nf
        # the query points as extra columns after the particles (cross_neighbours takes indices)
        x_all = np.concatenate([pa.x[:, : pa.n_real], far["x"], xq], axis=1)
        tq = np.arange(n, n + nq, dtype=np.int64)
        ptr, idx = cross_neighbours(x_all, tq, donors, reach)
        rho = np.empty(nq)
        v = np.empty((self.dim, nq))
        status = np.zeros(nq, dtype=np.int8)
        m = pa.n_real
        w = np.concatenate([pa.w[:m], far["w"], np.zeros(nq)])
        rr = np.concatenate([pa.rho[:m], far["rho"], np.zeros(nq)])
        vv = np.concatenate([pa.v[:, :m], far["v"], np.zeros((self.dim, nq))], axis=1)
        hh = np.concatenate([pa.h[:m], far["h"], np.zeros(nq)])
        interpolate(self.method, self.kid, tq, ptr, idx, x_all, w, rr, vv, hh, self.cond_min, rho, v, status,
                    self.lebesgue2_max)
        miss = status == 2
        if miss.any():  # no donor in reach: the reference state at rest
            rho[miss] = self.rho0
            v[:, miss] = 0.0
        return rho, v

    # ------------------------------------------------------------------ gathers and refresh
    def prepare(self, pa) -> None:
        """After a build: the cross-level gather lists of every target group (fixed order)."""
        n = pa.n_real
        lv = pa.level[:n]
        kind = pa.kind[:n]
        role = pa.role[:n]
        self.groups = []
        self.tiling = []
        for l in range(self.top):
            dor = np.flatnonzero((lv == l) & (kind == DORMANT)).astype(np.int64)
            if dor.size:
                own = self._and_halo(pa, np.flatnonzero((lv == l) & (kind != INLET)),
                                     lambda i: (pa.level[i] == l) & (pa.kind[i] != INLET))
                ptr, idx = cross_neighbours(pa.x, dor, own, KAPPA * self.h[l] + self.skin_max)
                self.tiling.append((l, dor, ptr, idx))
        # hybrids keep the volume they had as guards (m / rho_interp, about w_m / 2^d): their density is
        # blended with the other level's, so their own volume rate would drift without restoring force
        self.hybrids = np.flatnonzero((kind == FLUID) & (role == HYBRID)).astype(np.int64)
        guards, normals = [], []  # with the guards' motion corrected: the guards and their bands' normals
        for l in range(self.top + 1):
            on_l = lv == l
            hybrid = on_l & (kind == FLUID) & (role == HYBRID)
            guard = on_l & (kind == GUARD)
            outside = np.zeros(n, dtype=bool)
            if guard.any():
                sel = np.flatnonzero(guard)
                if l >= 1:
                    outside[sel] = self.distance(l, pa.x_ref[:, sel]) > 0.0
                if self.guard_motion:
                    # the interface each guard completes: Z_l for a daughter outside it, Z_{l+1} for a
                    # mother inside it
                    for lb, on in ((l, outside[sel]), (l + 1, ~outside[sel])):
                        if on.any():
                            guards.append(sel[on])
                            normals.append(self._band_normals(lb, pa.x_ref[:, sel[on]], self.dx[l]))
            # daughters outside Z_l and hybrids: from level l-1; mothers inside Z_{l+1}: from l+1
            dormant = on_l & (kind == DORMANT)
            for ld, tsel, dor in ((l - 1, hybrid | (guard & outside), False), (l + 1, guard & ~outside, False),
                                  (l + 1, dormant, True)):
                targets = np.flatnonzero(tsel).astype(np.int64)
                if targets.size == 0 or not 0 <= ld <= self.top:
                    continue
                chi = np.zeros(targets.size)
                hyb = role[targets] == HYBRID
                if hyb.any():  # own SPH share: 1 at the interface, 0 at the band's outer edge
                    d = self.distance(l, pa.x_ref[:, targets[hyb]])
                    chi[hyb] = np.clip(1.0 - d / (self.hw * self.reach[l]), 0.0, 1.0)
                # donors: the other level's material particles only (never its hybrids or guards: a
                # guard fed by interpolated particles closes an interpolation loop, which amplified
                # noise until it blew up where the flow leaves a zone)
                # dormant mothers deep in a nested zone: from whichever finer level is material there
                on_ld = (lv > l) if dor else (lv == ld)
                donors = self._and_halo(pa, np.flatnonzero(on_ld & (kind == FLUID) & (role == SPH)),
                                        lambda i, dor=dor, ld=ld: ((pa.level[i] > l) if dor else (pa.level[i] == ld))
                                        & (pa.kind[i] == FLUID) & (pa.role[i] == SPH))
                # the coarser of the two levels' kernels: a coarse guard gathers the fine donors of
                # a coarse support (4x more than a fine one: a smoother, less noisy interpolation);
                # dormant mothers, which only need to follow the flow, the donors' own (4x cheaper)
                hc = self.h[ld] if dor else self.h[min(l, ld)]
                ptr, idx = cross_neighbours(pa.x, targets, donors, KAPPA * hc + self.skin_max)
                g = Group(targets, chi, ptr, idx, hc, dor, l, ld)
                g.v = np.empty((self.dim, targets.size))
                self.groups.append(g)
        if self.guard_motion and self.interface_tangential:
            # the material and hybrid particles within a support of an interface: their correction
            # along the band only too (a correction across it moves them through the fluid towards the
            # other level's band, and the one-sided mass fluxes with it change the material mass)
            fluid = kind == FLUID
            for l in range(self.top + 1):
                on_l = np.flatnonzero((lv == l) & fluid)
                bands = []
                if l >= 1:  # fine side: inside Z_l within its reach, and the hybrids outside it
                    d = self.distance(l, pa.x_ref[:, on_l])
                    bands.append((l, on_l[(d > -self.reach[l]) & (d <= self.hw * self.reach[l])]))
                if l < self.top:  # coarse side: outside Z_{l+1} within its reach
                    d = self.distance(l + 1, pa.x_ref[:, on_l])
                    bands.append((l + 1, on_l[(d >= 0.0) & (d < self.reach[l])]))
                for lb, sel in bands:
                    if sel.size:
                        guards.append(sel)
                        normals.append(self._band_normals(lb, pa.x_ref[:, sel], self.dx[l]))
        self.guards = np.concatenate(guards).astype(np.int64) if guards else np.zeros(0, np.int64)
        self.guard_normal = np.concatenate(normals, axis=1) if normals else np.zeros((self.dim, 0))

    def _band_normals(self, level, x, dx):
        """Unit normals at x of the band of the interface of Z_``level`` (the gradient of d_level, by
        central differences over 1e-3 dx: exact along a face and at a sphere to ~1e-6, a mix of the
        two faces' normals within 1e-3 dx of a box's inner diagonals; zero where it vanishes), for
        :meth:`correct_guard_motion`."""
        eps = 1e-3 * dx
        grad = np.empty_like(x)
        for a in range(self.dim):
            e = np.zeros((self.dim, 1))
            e[a] = eps
            grad[a] = (self.distance(level, x + e) - self.distance(level, x - e)) / (2.0 * eps)
        norm = np.sqrt((grad * grad).sum(axis=0))
        return np.where(norm > 1e-6, grad / np.maximum(norm, 1e-300), 0.0)

    def correct_guard_motion(self, pa, dv0, rows=None) -> None:
        """The correction of the guards' Lagrangian motion: the motion correction dv0 = alpha c0 h b
        (over their own level, added by the solver like the fluid's) keeps its components along
        the band only. A guard band is one support radius wide and its far edge is a free
        boundary of its level, where b points back into the band: with the normal component the
        bands spread outwards (Taylor-Green with a static zone, n = 50: material mass drift -13 %
        over t = 1, against -1.8 % with the guards uncorrected); the free-surface rule of the
        motion correction, applied to the band. With ``refinement.interface_motion = "tangential"``
        the material and hybrid particles within a support of an interface too: across it the
        correction moves them through the fluid towards the other level's band, whose particles
        answer their mass fluxes one-sidedly (the RB jet's fine material gained 1.6e-3 of the inflow
        so, B/15 -> B/30). ``rows`` = (lo, hi): the guards among those rows
        only (a per-level step: the others' dv0 is another step's)."""
        guards, normal = self.guards, self.guard_normal
        if rows is not None and guards.size:
            sel = np.flatnonzero((guards >= rows[0]) & (guards < rows[1]))
            guards, normal = guards[sel], np.ascontiguousarray(normal[:, sel])
        if guards.size:
            _tangential_only(guards.size, guards, normal, pa.v0, dv0)

    def _and_halo(self, pa, local, where):
        """Indices ``local`` (of this rank's particles) and, in a distributed run, those of the
        halo's real particles where ``where(indices)`` holds (int64)."""
        local = local.astype(np.int64)
        hr = self.halo_reals
        return np.concatenate([local, hr[where(hr)]]) if hr.size else local

    def refresh(self, pa, blend=True, dormant=True, level=None, donors=None) -> int:
        """Interpolate the targets' fields at the current positions; returns the misses (targets
        with no donor in reach, which keep their fields) and counts the interpolations.

        ``blend=False`` (after a neighbour build, whose state the hybrids already follow):
        guards and dormant mothers only, not counted. ``dormant=False`` (a Runge-Kutta stage, a
        pseudo-iteration): not the dormant mothers, which take part in no loop and need the
        fine velocity once a step only (measured: 45 % of the step in interpolation otherwise).
        ``level`` (per-level time stepping): the targets of that level only, the others being
        frozen; ``donors`` = (donor level, x, w, rho, v): that level's donors read from these
        arrays (the coarser level's fields interpolated in time) instead of the particles'.
        """
        misses = 0
        if self._h_const is None or self._h_const[0].size < pa.capacity:
            self._h_const = [np.full(pa.capacity, hl) for hl in self.h]
        for g in self.groups:
            if (g.dormant and not dormant) or (level is not None and g.level != level):
                continue
            if blend:
                self.interpolations += g.targets.size
            h_k = self._h_const[self.h.index(g.h_kernel)]  # every donor weighted with the group's kernel
            x, w, rho, v = pa.x, pa.w, pa.rho, pa.v
            if donors is not None and donors[0] == g.donor_level:
                _, x, w, rho, v = donors
            interpolate(self.method, self.kid, g.targets, g.ptr, g.idx, x, w, rho, v, h_k,
                        self.cond_min, g.rho, g.v, g.status, self.lebesgue2_max)
            _apply_interpolated(g.targets, g.chi, g.rho, g.v, g.status, pa.w, pa.m, pa.mv, pa.rho,
                                pa.v, pa.v0, pa.p, self.lagrangian, self.rho0, self.c0, self.gamma, self.p0,
                                blend, g.misses)
            misses += int(g.misses.sum())
        return misses

    def regularise_dormant(self, pa, coef, full_support) -> None:
        """Shift the dormant mothers down the gradient of their level's particle concentration
        by coef h b (``coef`` = alpha c0 dt: the motion correction's displacement over a step), a
        particle shifting of tracers that no flux sees, once a step.

        Carried through a zone by the interpolated fine velocity, the dormant mothers drift
        out of their tiling (a vortex, the stagnation region): they came out of a Taylor-Green
        zone 5 % under-dense, and out of a box zone with more mass than the daughters they
        replace. The shift keeps them a tiling of the fluid, as the motion correction keeps the
        material particles one; none where the support is truncated (free surface, wall).
        """
        for l, dor, ptr, idx in self.tiling:
            out = np.empty((self.dim, dor.size))
            _tiling_shift(self.kid, dor, ptr, idx, pa.x, pa.w, self.h[l], coef, full_support, 0.05 * self.dx[l], out)
            pa.x[:, dor] += out

    # ------------------------------------------------------------------ reports
    def census(self, pa) -> dict:
        """Particle counts by level and role (summary.json and the progress bar)."""
        n = pa.n_real
        lv = pa.level[:n]
        kind = pa.kind[:n]
        material = material_mask(pa, inlet=True)
        return {
            "n_particles_by_level": [int((material & (lv == l)).sum()) for l in range(self.top + 1)],
            "n_guards": int((kind == GUARD).sum()),
            "n_hybrids": int(((kind == FLUID) & (pa.role[:n] == HYBRID)).sum()),
            "n_dormant": int((kind == DORMANT).sum()),
        }


def _mothers_of(pa, dau, l):
    """(found, index): for each daughter ``dau`` of level l, whether its mother (by gid, among
    level l-1) is still there, and her index (meaningless where not found)."""
    n = pa.n_real
    moth = np.flatnonzero(pa.level[:n] == l - 1)
    if moth.size == 0:
        return np.zeros(dau.size, dtype=bool), np.zeros(dau.size, dtype=np.int64)
    mgid = pa.gid[moth]
    order = np.argsort(mgid)
    pos = np.searchsorted(mgid[order], pa.parent[dau]).clip(0, moth.size - 1)
    return mgid[order][pos] == pa.parent[dau], moth[order][pos]


def material_mask(pa, inlet=False) -> np.ndarray:
    """Material fluid particles (role SPH, kind FLUID) among the real ones, and with ``inlet``
    the inlet buffer's (material too, not yet fluid)."""
    n = pa.n_real
    mat = (pa.kind[:n] == FLUID) & (pa.role[:n] == SPH)
    return mat | (pa.kind[:n] == INLET) if inlet else mat


__all__ = ["Hapr", "material_mask", "NO_PARENT"]
