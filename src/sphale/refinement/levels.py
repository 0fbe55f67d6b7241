"""The level hierarchy: who owns the particle levels, their builds and their sub-cycling.

The solver advances one level of particles (its rows of the neighbour list) and knows nothing
of refinement; it calls the hierarchy at a few named points of a step, as block-structured AMR
codes call their hierarchy around each level's advance:

========================  ==================================================================
hook                      what the hierarchy does there
========================  ==================================================================
``start``                 the initial refinement (zones checked against the flow)
``order`` / ``radius``    the cell order of a build and each particle's ghost band
``neighbours``            the neighbour list (same-level pairs only with refinement)
``after_build``           per-level pair plans, cross-level gathers, guards from the new roles
``adapt``                 (de-)refinement where the open boundaries act, before a rebuild
``before_rates``          guards, hybrids (and per level the donors in time) at this state
``correct_motion``        the guards' share of the motion correction
``after_rates``           the hybrids keep their volume
``end_step``              dormant mothers shifted, every guard and hybrid refreshed
``advance``               a whole step when each level takes its own (``per_level``)
========================  ==================================================================

:class:`SingleLevel` is the hierarchy of a uniform run (one level, no refinement);
:class:`Hierarchy` the HAPR one (:mod:`sphale.refinement.hapr` holds the particle rules).
The solver calls :meth:`SingleLevel.state_changed` wherever the particles' fields change (a
stage combination, a pseudo-iteration, a restored state); the next ``before_rates`` then
refreshes the interpolated particles, once per new state.
"""
from __future__ import annotations

import numpy as np

from ..config.schema import ConfigError
from ..kernels import KAPPA
from ..neighbours import (build_level_neighbours, build_neighbours, cell_order, level_cell_order, level_ranges,
                          max_displacement, plan_blocks, row_cap_hint, rows_subset)
from ..particles.arrays import DORMANT
from .hapr import Hapr, material_mask

__all__ = ["SingleLevel", "Hierarchy", "make_levels", "material_mask"]


def make_levels(cfg, solver):
    """The hierarchy of a run: :class:`Hierarchy` with a ``[refinement]`` section, else one level."""
    if cfg.refinement is None:
        return SingleLevel(solver)
    return Hierarchy(cfg, solver)


class SingleLevel:
    """A uniform run: one level; every hook but the build's is empty."""

    refined = False
    per_level = False
    guard_motion = False  # the guards' motion corrected (there are none)

    def __init__(self, solver):
        self.solver = solver
        self.skin = solver.skin
        self.interp_misses = 0

    def start(self, pa, counters) -> None:
        """Before the first build: nothing to refine."""

    def order(self, pa, roles: bool = True):
        """The permutation of a build: the real particles in cell order."""
        return cell_order(pa.x_ref, pa.h, pa.n_real, KAPPA, self.skin)

    def radius(self, pa):
        """The ghost band of every real particle: the largest support plus the skin."""
        return KAPPA * float(pa.real("h").max(initial=0.0)) + self.skin

    def row_cap(self, old):
        """The next list's row capacity from the last list's (about as long)."""
        return row_cap_hint(old)

    def neighbours(self, pa, row_cap):
        """Half Verlet list over the real particles and ghosts."""
        return build_neighbours(pa.x_ref, pa.h, pa.n_real, pa.n_total, KAPPA, self.skin, half=True,
                                row_cap=row_cap)

    def after_build(self, pa) -> None:
        """After a build: nothing interpolated."""

    def adapt(self, pa, counters) -> bool:
        return False

    def needs_rebuild(self, pa, wall_drift: float) -> bool:
        """A particle moved more than half the skin since the build (plus the walls' drift)."""
        return max_displacement(pa.x, pa.x_ref, pa.n_real) + wall_drift > 0.5 * self.skin

    def dt_scale(self, pa):
        """Per-particle factors of the CFL bound's h_i (per-level steps), None: one step for all."""
        return None

    def state_changed(self) -> None:
        """The particles' fields changed: nothing interpolates from them."""

    def state_settled(self) -> None:
        """The interpolated particles hold the current state's fields (a start, a resume)."""

    def before_rates(self, pa) -> None:
        pass

    def correct_motion(self, pa, dv0, rows) -> None:
        pass

    def after_rates(self, k, s: int) -> None:
        pass

    def end_step(self, pa, dt: float) -> None:
        pass

    def after_step(self, counters) -> None:
        pass

    def set_peers(self, peers, halo_reals=None) -> None:
        pass

    def summary(self, pa, counters, steps: int = 0) -> dict:
        return {}

    def census(self, pa):
        """Material particles per level (the progress bar): None with one level."""
        return None


class Hierarchy(SingleLevel):
    """HAPR's levels (module docstring): each level of spacing dx / 2^l, smoothing length and
    skin of its own, coupled by guards, hybrids and dormant mothers (``refinement/hapr.py``)."""

    refined = True

    def __init__(self, cfg, solver):
        super().__init__(solver)
        s = solver
        if s.curved:
            raise ConfigError("bad value for refinement: curved walls (shape 'arc' or 'polyline') do not "
                              "support refinement yet; remove [refinement] or use segment walls", "refinement")
        self.hapr = Hapr(cfg.refinement, s.dim, s.dx, s.h0, s.skin, s.kid, s.motion_id == 0,
                         (s.rho0, s.c0, s.gamma, s.p0))
        self.hapr.walls = [wl for wl in s.bnd.walls if wl.enforce]
        # the correction of the guards' Lagrangian motion (the slides' HAPR-SPH-ALE-DTS)
        self.hapr.guard_motion = s.motion_corr and bool(cfg.refinement.guard_motion)
        self.guard_motion = self.hapr.guard_motion
        self.skin = self.hapr.skin
        # per-level time stepping: each level its own CFL step, the finer ones sub-cycled
        self.per_level = self.hapr.top > 0 and cfg.refinement.time_stepping == "per_level"
        self.ranges = None  # (level, first, first dormant, end) rows of each level
        self.level_plans = {}  # level -> (its rows of the list, their block plan)
        self.ctx = None  # inside a per-level step: (level, donors of the level below)
        self._fresh = set()  # inside a per-level step: the levels whose targets need no stage-0 refresh
        self._donor_buf = None  # per-level steps: the coarser level's fields interpolated in time
        self.stale = True  # the interpolated fields no longer match the state

    # ------------------------------------------------------------------ start and builds
    def start(self, pa, counters) -> None:
        self._check_zones(pa)
        counters.update({"refinements": 0.0, "derefinements": 0.0})
        self.hapr.adapt(pa, counters, initial=True)

    def _check_zones(self, pa) -> None:
        """Refuse a refinement zone that misses the flow: the initial particles and the walls."""
        pts = [pa.x[:, : pa.n_real]]
        for wl in self.solver.bnd.walls:
            pts.append(wl.point[:, None])
            if wl.tangent is not None and np.isfinite(wl.length):
                pts.append((wl.point + wl.length * wl.tangent)[:, None])
        allp = np.concatenate(pts, axis=1)
        i = self.hapr.zone_outside(allp.min(axis=1), allp.max(axis=1))
        if i is not None:
            raise ConfigError(f"bad value for refinement.zones.{i}: the zone lies outside the flow (the "
                              f"initial particles and the walls span {allp.min(axis=1).tolist()} to "
                              f"{allp.max(axis=1).tolist()} m)", f"refinement.zones.{i}")

    def order(self, pa, roles: bool = True):
        """Roles from the positions first (unless ``roles`` is False), then by level, the active
        ones first, then cell of the level's grid."""
        n = pa.n_real
        if roles:
            self.hapr.assign_roles(pa)
        return level_cell_order(pa.x_ref, pa.h, n, pa.level, pa.kind[:n] != DORMANT, KAPPA, self.skin)

    def radius(self, pa):
        """Each level its band: support radius plus skin of the level."""
        n = pa.n_real
        self.ranges = level_ranges(pa.level, pa.kind[:n] != DORMANT, n)
        r_lv = np.zeros(max(l for l, *_ in self.ranges) + 1 if self.ranges else 1)
        for l, a, d, b in self.ranges:
            r_lv[l] = KAPPA * float(pa.h[a:b].max()) + self.skin[l]
        return r_lv[pa.level[:n]]

    def row_cap(self, old):
        return None

    def neighbours(self, pa, row_cap):
        """Same-level pairs only: each level a complete single-resolution computation."""
        return build_level_neighbours(pa.x_ref, pa.h, pa.level, pa.n_real, pa.n_total, self.ranges, KAPPA,
                                      self.skin, half=True, kind=pa.kind, skip_kind=DORMANT)

    def after_build(self, pa) -> None:
        s = self.solver
        if self.per_level:
            # every level present in the flow (on some rank of a distributed run: each rank steps
            # each level, its halo exchanges being collective), with this rank's rows of it
            here = np.zeros(self.hapr.top + 1)
            for l, a, d, b in self.ranges:
                here[l] = 1.0
            present = np.flatnonzero(s.allreduce(here, "max") > 0.0)
            self.level_plans = {}
            for l in present.tolist():
                a, d, b = next(((a, d, b) for lv, a, d, b in self.ranges if lv == l), (0, 0, 0))
                sub = rows_subset(s.nl, a, d)
                # blocks over the level's rows, its dormant mothers included (their position
                # rates): the per-particle passes of its step visit its rows only
                self.level_plans[l] = (sub, plan_blocks(sub, rows=(a, b)))
        self.hapr.prepare(pa)
        # new guards and new roles: their fields now; the hybrids already follow this state
        self.interp_misses += self.hapr.refresh(pa, blend=False)

    def adapt(self, pa, counters) -> bool:
        return self.hapr.adapt(pa, counters)

    def needs_rebuild(self, pa, wall_drift: float) -> bool:
        """A particle moved more than half its level's skin since the last build."""
        return any(max_displacement(pa.x[:, a:b], pa.x_ref[:, a:b], b - a) > 0.5 * self.skin[l]
                   for l, a, d, b in self.ranges)

    def dt_scale(self, pa):
        """Per level: 2^level_i, the coarse level's step from min_i 2^level_i h_i."""
        if not self.per_level:
            return None
        n = pa.n_real
        return np.exp2(pa.level[:n])

    def set_peers(self, peers, halo_reals=None) -> None:
        """A distributed run: the other ranks answer adapt's questions; the halo's real entries."""
        if peers is not None:
            self.hapr.peers = peers
        if halo_reals is not None:
            self.hapr.halo_reals = halo_reals

    # ------------------------------------------------------------------ stages
    def state_changed(self) -> None:
        self.stale = True

    def state_settled(self) -> None:
        self.stale = False

    def before_rates(self, pa, end_of_step: bool = False, exchanged: bool = False) -> None:
        """Guards, hybrids and dormant mothers from the other level, once per new state.

        Called wherever the state changes (after a build, every stage combination, every
        pseudo-iteration, the end of a step), so that the state a step starts from, which the
        Runge-Kutta stages and BDF2 build on, already holds the blended hybrids.
        """
        if not self.stale:
            return
        s = self.solver
        if not exchanged:
            s.exchange_halo(pa, "donors")  # a distributed run: the halo's donors at this state
        if self.ctx is None:
            self.interp_misses += self.hapr.refresh(pa, dormant=end_of_step)
        else:  # per-level step: its level's targets, the level below interpolated in time
            level, coarse = self.ctx
            donors = self._donors_in_time(pa, coarse) if coarse is not None else None
            self.interp_misses += self.hapr.refresh(pa, dormant=False, level=level, donors=donors)
        self.stale = False

    def correct_motion(self, pa, dv0, rows) -> None:
        if self.guard_motion:
            self.hapr.correct_guard_motion(pa, dv0, rows)

    def after_rates(self, k, s: int) -> None:
        if self.hapr.hybrids.size:
            k["w"][s, 0, self.hapr.hybrids] = 0.0  # hybrids keep their volume (refinement/hapr.py)

    def end_step(self, pa, dt: float) -> None:
        """The dormant mothers shifted, then every guard, hybrid and dormant mother refreshed:
        the step ends with fields at their positions."""
        s = self.solver
        self.stale = True
        s.exchange_halo(pa, "donors")  # the halo's dormant mothers and donors at the new state
        if self.hapr.shift_dormant and self.hapr.tiling:
            self.hapr.regularise_dormant(pa, s.alpha * s.c0 * dt, s.full_support)
        self.before_rates(pa, end_of_step=True, exchanged=True)

    def after_step(self, counters) -> None:
        """The interpolation counts live in the state (resume)."""
        c = counters
        c["interpolations"] = c.get("interpolations", 0.0) + self.hapr.interpolations
        c["interpolation_misses"] = c.get("interpolation_misses", 0.0) + self.interp_misses
        self.hapr.interpolations = 0
        self.interp_misses = 0

    # ------------------------------------------------------------------ per-level steps
    def advance(self, state, dt: float) -> None:
        """One coarse step with each finer level sub-cycled twice per coarser step
        (``refinement.time_stepping = "per_level"``).

        Level l advances by dt / 2^l at its own CFL: the coarser level first over its step
        (the guards it takes from the finer level held at the start), then the finer level in
        two half steps whose guards and hybrids interpolate the coarser level linearly in time
        between its two states (Berger and Oliger's order). Each level's step is the solver's
        explicit Runge-Kutta step of its rows of the neighbour list, the other levels frozen; the
        step ends, as a global one does, with every guard, hybrid and dormant mother refreshed.
        """
        s = self.solver
        pa = state.particles
        s.begin_step(state)
        s.update_primitives(pa)
        s.select_pairs(pa)
        # the levels whose guards and hybrids hold the fields their next stage 0 would interpolate:
        # all of them at the start (the last step ended refreshing them, a build refreshes the
        # guards): their stage 0 skips the refresh, as a global step's does (a second blend of a
        # hybrid with the same interpolated fields would pull it further towards them)
        self._fresh = set(range(self.hapr.top + 1)) if not self.stale else set()
        try:
            self._advance_level(state, 0, dt, None)
        finally:
            self.ctx = None
            s.use_rows(None)
        s.end_step(state, dt)

    def _level_span(self, l):
        for lv, a, d, b in self.ranges:
            if lv == l:
                return a, b
        return 0, 0

    def _advance_level(self, state, l, dt, coarse):
        """Level l by dt, then (recursively) the finer levels by two steps of dt / 2 each.

        ``coarse``: (level below, its rows, its fields at the start of its step, the fraction of
        that step where this one starts, this step's fraction of it), for the time interpolation.
        """
        s = self.solver
        pa = state.particles
        lo, hi = self._level_span(l)
        kept = None
        if l < self.hapr.top and l in self.level_plans:  # (a distributed run: maybe no row of it here)
            kept = (pa.x[:, lo:hi].copy(), pa.w[lo:hi].copy(), pa.rho[lo:hi].copy(), pa.v[:, lo:hi].copy())
        if l in self.level_plans:
            self._step_level(state, l, dt, lo, hi, coarse)
        if l < self.hapr.top:
            if s.needs_rebuild(pa):  # same order: the kept rows stay valid
                s.refresh_if_moved(pa)
                self._fresh.clear()  # its refresh read level l now, not at the finer level's start
            for half in range(2):
                below = (l, lo, hi, kept, 0.5 * half, 0.5) if kept is not None else None
                self._advance_level(state, l + 1, 0.5 * dt, below)

    def _step_level(self, state, l, dt, lo, hi, coarse):
        """The solver's Runge-Kutta step of level l's particles [lo, hi), all others frozen."""
        s = self.solver
        pa = state.particles
        s.use_rows((lo, hi), self.level_plans[l])
        s.save_stage_start(pa)
        s.sync_ghosts(pa)

        def stage(k, c_k):
            self.stale = k > 0 or l not in self._fresh
            self.ctx = (l, None if coarse is None else coarse + (c_k,))

        s.runge_kutta(state, dt, before_stage=stage)
        # level l moved: its hybrids and the coarser level's guards (fed by l) want a refresh; the
        # finer level's first sub-step reads l at the start of this step, which it already holds
        self._fresh.difference_update((l - 1, l))

    def _donors_in_time(self, pa, coarse):
        """(donor level, x, w, rho, v): the particles' arrays with the coarser level's rows at
        the stage time, linear between its state at the start of its step (kept) and now."""
        l_c, lo, hi, kept, start, frac, c_s = coarse
        theta = start + frac * c_s
        buf = self._donor_buf
        if buf is None or buf[1].size < pa.capacity:  # kept across calls: no capacity-sized copies per stage
            buf = self._donor_buf = tuple(np.zeros_like(a) for a in (pa.x, pa.w, pa.rho, pa.v))
        x, w, rho, v = buf
        # what the interpolation reads: the donors (level l_c's rows, and a distributed run's halo,
        # which the exchange below fills) and the positions of the targets (the finer level's rows);
        # the other entries are never read
        fl, fh = self._level_span(l_c + 1)
        x[:, fl:fh] = pa.x[:, fl:fh]
        for now, src, old in zip(buf, (pa.x, pa.w, pa.rho, pa.v), kept):
            np.multiply(old, 1.0 - theta, out=now[..., lo:hi])
            now[..., lo:hi] += theta * src[..., lo:hi]
        # a distributed run: the halo's copies of them as their owners interpolated them
        self.solver.exchange_halo(pa, "donors", arrays={"x": x, "w": w, "rho": rho, "v": v})
        return (l_c, x, w, rho, v)

    # ------------------------------------------------------------------ reports
    def census(self, pa):
        return self.hapr.census(pa)["n_particles_by_level"]

    def summary(self, pa, counters, steps: int = 0) -> dict:
        """Counts by level and role, the material mass of each level, each level's steps
        (per-level steps: 2^l a coarse step), the refinement and interpolation counts."""
        c = counters
        out = dict(self.hapr.census(pa))
        n = pa.n_real
        mat = material_mask(pa, inlet=True)
        out["mass_by_level"] = [float(pa.m[:n][mat & (pa.level[:n] == l)].sum()) for l in range(self.hapr.top + 1)]
        out["steps_by_level"] = [int(steps) * (2 ** l if self.per_level else 1) for l in range(self.hapr.top + 1)]
        for key in ("refinements", "derefinements", "interpolation_misses", "interpolations",
                    "guard_wall_crossings", "dormant_wall_crossings", "daughters_off_walls"):
            out[key] = int(c.get(key, 0.0))
        return out
