"""Solver: the chosen numerics, one physical step at a time.

``Solver(cfg, case)`` maps the resolved configuration to integer ids and compiled
loops; ``step(state, dt)`` advances a :class:`State` in place and returns a
:class:`StepStatus` instead of raising. The neighbour list and the ghosts are a
deterministic function of the stored particle arrays (``x_ref`` and the order),
so a run resumed from a checkpoint continues bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .boundaries import Boundaries
from .boundaries.ghosts import PeriodicTooShort, make_ghosts, update_ghost_gradients, update_ghost_v0, update_ghosts
from .boundaries.walls import limit_wall_approach, wall_arrays
from .boundaries.curved import (add_ghost_transport_velocity, add_ghost_velocity, curved_ghost_gradients,
                                scale_ghost_volumes)
from .boundaries.inlet_outlet import apply_inlets, apply_outlets, enforce_walls
from .config.schema import ConfigError
from .fluxes.sph_ale import (interact_sph_ale_batched, interact_sph_ale_pairs, restrict_correction,
                             update_sph_ale_rates, batched_supported, flux_columns)
from .fluxes.viscous import (VISCOUS_DT_FACTOR, add_viscous_rates, interact_viscous_pairs, viscous_columns,
                             viscous_dt)
from .kernels import KAPPA, KERNEL_NAMES
from .neighbours import (build_level_neighbours, build_neighbours, cell_order, level_cell_order, level_ranges,
                         max_displacement, plan_blocks, row_cap_hint, rows_subset)
from .particles.arrays import DORMANT, FLUID, ParticleArrays
from .physics.eos import tait_rho
from .physics.motion import add_motion_correction, update_motion_correction
from .physics.variables import MOTION_NAMES, update_primitives
from .reconstruction.gradients import interact_gradients_batched, update_gradients, gradient_columns
from .reconstruction.limiters import LIMITER_NAMES
from .refinement.hapr import Hapr, material_mask
from .riemann.ids import RIEMANN_NAMES
from .time.dual import FINAL_TOL, DualTime, allocate_dual, history_index
from .time.explicit import SCHEMES, combine


#: a refined run whose material mass balance or drift exceeds this reports a warning
REFINED_MASS_TOL = 1e-2

#: a dual-time run with more than this share of its steps unconverged reports a warning
DTS_UNCONVERGED_SHARE = 0.01

#: a dual-time step that ends far from converged is redone as two half steps, at most this deep
DTS_MAX_HALVINGS = 2

#: Shepard sum above which a particle has a full kernel support (not at a free surface)
FULL_SUPPORT = 0.98


@dataclass
class State:
    """Everything a checkpoint must hold to continue a run."""

    particles: ParticleArrays
    t: float = 0.0
    step: int = 0
    case_state: dict = field(default_factory=dict)  # named arrays owned by the case
    counters: dict = field(default_factory=dict)  # mass_in, mass_out, wall_crossings, ...


@dataclass
class StepStatus:
    ok: bool
    dt: float
    n_inner: int = 0
    message: str = ""


@dataclass
class Work:
    """Per-particle scratch arrays (grown with the particle capacity, never inside a step)."""

    grad_rho: np.ndarray
    grad_v: np.ndarray
    b: np.ndarray
    shepard: np.ndarray
    det_m: np.ndarray
    y0: dict
    k: dict
    m_in: np.ndarray  # per stage: fluid mass rate received from inlet buffer particles
    shepard_nb: np.ndarray = None  # Shepard sum without the self term (kernel-gradient correction)
    pair_buf: np.ndarray = None  # block buffers of the pair-symmetric loops (flat, grown when needed)
    dv0: np.ndarray = None  # motion correction of the transport velocity (kept for dual time)

    @classmethod
    def allocate(cls, dim, cap, stages):
        f = np.zeros
        return cls(
            grad_rho=f((dim, cap)), grad_v=f((dim, dim, cap)), b=f((dim, cap)), shepard=f(cap), det_m=f(cap),
            y0={"x": f((dim, cap)), "w": f((1, cap)), "m": f((1, cap)), "mv": f((dim, cap))},
            k={"x": f((stages, dim, cap)), "w": f((stages, 1, cap)), "m": f((stages, 1, cap)),
               "mv": f((stages, dim, cap))},
            m_in=f((stages, cap)), shepard_nb=f(cap), pair_buf=np.zeros(0), dv0=f((dim, cap)),
        )

    def grow(self, cap):
        """Enlarge every per-particle array to ``cap`` particles in place, contents kept.

        The same object, and the same dicts, with longer arrays: a holder of this Work (dual
        time, inside a step whose neighbour refresh added ghosts) sees the new arrays.
        """
        def bigger(a):
            out = np.zeros(a.shape[:-1] + (cap,), dtype=a.dtype)
            out[..., : a.shape[-1]] = a
            return out

        for name, val in vars(self).items():
            if name == "pair_buf" or val is None:
                continue
            if isinstance(val, dict):
                for key in val:
                    val[key] = bigger(val[key])
            elif isinstance(val, np.ndarray) and val.shape[-1] < cap:
                setattr(self, name, bigger(val))

    def buffer(self, rows, cols):
        """A (rows, cols) view of the pair buffer, grown (x1.25) only when too small."""
        need = rows * cols
        if self.pair_buf.size < need:
            self.pair_buf = None
            self.pair_buf = np.empty(int(need * 1.25) + 64)
        return self.pair_buf[:need].reshape(rows, cols)


class Solver:
    """The numerics of one case (see module docstring)."""

    def __init__(self, cfg, case):
        self.cfg = cfg
        self.case = case
        self.dim = int(cfg.case.dim)
        fl = cfg.fluid
        self.rho0, self.c0, self.gamma, self.p0 = float(fl.rho0), float(fl.c0), float(fl.gamma), float(fl.p0)
        g = np.zeros(self.dim)
        if fl.gravity is not None:
            g[:] = np.asarray(fl.gravity, float)
        self.gravity = g
        # kinematic viscosity: nu = 0 (the default) runs no viscous pass at all (fluxes/viscous.py)
        self.nu = float(getattr(fl, "viscosity", 0.0) or 0.0)
        self.ghost_gv = None  # viscous velocity matrices of the ghosts (no-slip walls), from make_ghosts
        sc = cfg.scheme
        self.kid = int(KERNEL_NAMES[cfg.discretisation.kernel])
        self.rs_id = int(RIEMANN_NAMES[sc.riemann])
        self.lim_id = int(LIMITER_NAMES[sc.limiter])
        self.motion_id = int(MOTION_NAMES[sc.motion])
        self.eta = float(sc.eta)
        self.low_dissipation = self.rs_id == int(RIEMANN_NAMES["low_dissipation"])
        self.motion_corr = "motion" in sc.corrections
        self.grad_corr = "gradient" in sc.corrections  # kernel-gradient correction of the flux
        # the vectorised flux loop where it covers the numerics (same sums; 1.4x on the jet)
        self.batched = batched_supported(self.kid, self.rs_id, self.lim_id, self.gamma, self.grad_corr)
        self.alpha = float(sc.alpha)
        self.dv0_max = 0.1 * self.c0 if self.motion_corr else 0.0  # cap of the correction velocity
        self.freeze_motion = False  # set by dual time between its first and last iterate
        self.dual = DualTime(cfg) if cfg.time.integrator == "dts" else None
        self.tableau = SCHEMES["euler" if self.dual else cfg.time.integrator]
        self.cfl = float(cfg.time.cfl)
        self.bnd: Boundaries = case.boundaries(cfg)
        # the hydrostatic offset of the wall ghosts, g.(x_g - x_s), along the non-periodic axes only:
        # along a periodic axis (a body force driving a channel flow) there is no hydrostatic
        # pressure, and the periodic shift of an image's mirror would count as a height
        self.ghost_gravity = self.gravity.copy()
        if self.bnd.periodic is not None:
            self.ghost_gravity[np.asarray(self.bnd.periodic.axes, bool)] = 0.0
        guarded = [wl for wl in self.bnd.walls if wl.enforce]
        self.wall_guard = bool(guarded) and self.motion_id == 0
        self.wall_geo = wall_arrays(guarded)
        # curved 2D wall groups (local mirrors, boundaries/curved.py), possibly moving: their
        # ghosts' maps are recomputed at the start of each step from the body's pose at state.t
        self.curved = list(getattr(self.bnd, "curved", ()))
        self.curved_guard = bool([cw for cw in self.curved if cw.enforce]) and self.motion_id == 0
        self.moving_walls = any(cw.moving for cw in self.curved)
        # the safety net's put-backs since the measurements last took them (wall_crossings.csv;
        # None: not recorded, a run without an output folder)
        self.crossing_events: list[np.ndarray] | None = None
        self.wall_t = 0.0  # the time of the walls' pose (the current step's start)
        self.wall_t_build = 0.0  # the walls' time at the last neighbour build (the ghost x_ref)
        self.ghost_info = {}  # make_ghosts' per-ghost wall index and curved-ghost maps
        self.ghost_gu = None  # wall-velocity offsets of the ghosts (moving curved walls)
        self.step_clock = None  # (t, dt) of the step in progress: the moving walls' stage times
        if self.moving_walls and self.dual is not None:
            raise ConfigError("bad value for time.integrator = 'dts' with a moving wall: moving walls run with the "
                              "explicit integrators only (rk3, rk4, euler)", "time.integrator")
        if self.dual is not None and self.dual.newton and cfg.refinement is not None:
            raise ConfigError("bad value for dual_time.solver = 'newton_krylov' with [refinement]: HAPR's hybrids "
                              "are blended after each residual evaluation, which a Newton step cannot linearise; "
                              "use dual_time.solver = 'pseudo_time'", "dual_time.solver")
        if self.curved and cfg.refinement is not None:
            raise ConfigError("bad value for refinement: curved walls (shape 'arc' or 'polyline') do not "
                              "support refinement yet; remove [refinement] or use segment walls", "refinement")
        self.dx = float(cfg.discretisation.dx)
        self.h0 = float(cfg.discretisation.h_over_dx) * self.dx
        self.skin = float(cfg.neighbours.skin) * KAPPA * self.h0
        self.det_min = 0.25 if self.dim == 2 else 0.125
        # HAPR: levels of their own spacing, smoothing length and skin (refinement/hapr.py)
        self.hapr = None
        if cfg.refinement is not None:
            self.hapr = Hapr(cfg.refinement, self.dim, self.dx, self.h0, self.skin, self.kid, self.motion_id == 0,
                             (self.rho0, self.c0, self.gamma, self.p0))
            self.hapr.walls = guarded
            # the correction of the guards' Lagrangian motion (the slides' HAPR-SPH-ALE-DTS)
            self.hapr.guard_motion = self.motion_corr and bool(cfg.refinement.guard_motion)
        # per-level time stepping: each level its own CFL step, the finer ones sub-cycled
        self.per_level = (self.hapr is not None and self.hapr.top > 0
                          and cfg.refinement.time_stepping == "per_level")
        self.level_plans = {}  # level -> (its rows of the list, their block plan)
        self.level_ctx = None  # inside a per-level step: (level, donors of the level below)
        self._fresh = set()  # inside a per-level step: the levels whose targets need no stage-0 refresh
        self.level_rows = None  # inside a per-level step: its level's rows [lo, hi)
        self._donor_buf = None  # per-level steps: the coarser level's fields interpolated in time
        self.interp_misses = 0
        self.guards_stale = True  # the interpolated fields no longer match the state
        self.nl = None
        self.work = None
        self.ranges = None

    @property
    def guard_motion(self) -> bool:
        """HAPR's guards move with the motion correction too (Hapr.correct_guard_motion)."""
        return self.hapr is not None and self.hapr.guard_motion

    # ------------------------------------------------------------------ set-up
    def initial_state(self) -> State:
        pa = self.case.make_particles(self.cfg)
        state = State(particles=pa, counters={"mass_out": 0.0, "mass_in": 0.0, "n_removed": 0.0,
                                              "wall_crossings": 0.0, "rebuilds": 0.0})
        self.update_primitives(pa)
        if self.hapr is not None:
            self._check_zones(pa)
            state.counters.update({"refinements": 0.0, "derefinements": 0.0})
            self.hapr.adapt(pa, state.counters, initial=True)
        self.rebuild(state)
        init = getattr(self.case, "init_case_state", None)
        if init is not None:
            state.case_state.update(init(state, self))
        mat = self.material(pa)
        state.counters["mass0"] = float(pa.real("m")[mat].sum())
        state.counters["momentum0"] = [float(v) for v in pa.real("mv")[:, mat].sum(axis=1)]
        state.counters["speed0"] = float(np.sqrt((pa.real("v")[:, mat] ** 2).sum(axis=0)).max(initial=0.0))
        self.guards_stale = False  # the daughters start from interpolated fields (as after a step)
        return state

    def _check_zones(self, pa) -> None:
        """Refuse a refinement zone that misses the flow: the initial particles and the walls."""
        pts = [pa.x[:, : pa.n_real]]
        for wl in self.bnd.walls:
            pts.append(wl.point[:, None])
            if wl.tangent is not None and np.isfinite(wl.length):
                pts.append((wl.point + wl.length * wl.tangent)[:, None])
        allp = np.concatenate(pts, axis=1)
        i = self.hapr.zone_outside(allp.min(axis=1), allp.max(axis=1))
        if i is not None:
            raise ConfigError(f"bad value for refinement.zones.{i}: the zone lies outside the flow (the "
                              f"initial particles and the walls span {allp.min(axis=1).tolist()} to "
                              f"{allp.max(axis=1).tolist()} m)", f"refinement.zones.{i}")

    def prepare(self, state: State) -> None:
        """After loading a checkpoint: ghosts and neighbour list from the stored ``x_ref``."""
        self.update_primitives(state.particles)
        self.wall_t = float(state.t)
        self.wall_t_build = float(state.counters.get("wall_t_build", 0.0))
        self._build(state.particles)
        self.guards_stale = False  # a step ends with its guards and hybrids refreshed

    def rebuild(self, state: State) -> None:
        """New reference positions, outlets applied, cell-sorted order, ghosts, neighbour list."""
        pa = state.particles
        n = pa.n_real
        self.wrap_periodic(state)
        pa.x_ref[:, :n] = pa.x[:, :n]
        self.wall_t_build = self.wall_t = float(state.t)
        if self.curved:
            state.counters["wall_t_build"] = self.wall_t_build
        self._sort(pa)
        self._build(pa)
        state.counters["rebuilds"] = state.counters.get("rebuilds", 0.0) + 1

    def wrap_periodic(self, state: State) -> None:
        """The particles back into the periodic box, and dual time's BDF2 history of positions
        (Psi^{n-1}, by particle id) shifted with them, so that x^n - x^{n-1} stays the motion
        over a step, not a box length."""
        if self.bnd.periodic is None:
            return
        pa = state.particles
        n = pa.n_real
        cs = state.case_state
        before = pa.x[:, :n].copy() if "_dts_prev_x" in cs else None
        self.bnd.periodic.wrap(pa.x[:, :n])
        if before is not None:
            shift = pa.x[:, :n] - before
            moved = np.flatnonzero(np.any(shift != 0.0, axis=0))
            if moved.size:
                src, found = history_index(cs["_dts_prev_gid"], pa.gid[moved])
                cs["_dts_prev_x"][:, src[found]] += shift[:, moved[found]]

    def outside_periodic(self, pa: ParticleArrays) -> bool:
        """Some real particle lies outside the periodic box (along a periodic axis)."""
        per = self.bnd.periodic
        if per is None:
            return False
        x = pa.x[:, : pa.n_real]
        ax = np.flatnonzero(np.asarray(per.axes, bool))
        return bool(np.any((x[ax] < per.lo[ax, None]) | (x[ax] >= per.hi[ax, None])))

    def _sort(self, pa: ParticleArrays, roles: bool = True) -> None:
        """The real particles in cell order (with HAPR: their roles first, unless ``roles`` is
        False, then by level, the active ones first, then cell of the level's grid)."""
        n = pa.n_real
        if self.hapr is None:
            pa.permute(cell_order(pa.x_ref, pa.h, n, KAPPA, self.skin))
        else:
            if roles:
                self.hapr.assign_roles(pa)
            pa.permute(level_cell_order(pa.x_ref, pa.h, n, pa.level, pa.kind[:n] != DORMANT, KAPPA, self.hapr.skin))

    def _build(self, pa: ParticleArrays) -> None:
        row_cap = row_cap_hint(self.nl) if self.hapr is None else None  # the next list's rows: about as long
        self.nl = self.pairs = None  # the old list goes first (peak memory: ~140 B per particle in 2D)
        if self.hapr is None:
            r_g = KAPPA * float(pa.real("h").max(initial=0.0)) + self.skin
        else:
            # each level its band: support radius plus skin of the level
            n = pa.n_real
            self.ranges = level_ranges(pa.level, pa.kind[:n] != DORMANT, n)
            r_lv = np.zeros(max(l for l, *_ in self.ranges) + 1 if self.ranges else 1)
            for l, a, d, b in self.ranges:
                r_lv[l] = KAPPA * float(pa.h[a:b].max()) + self.hapr.skin[l]
            r_g = r_lv[pa.level[:n]]
        try:
            gv = make_ghosts(pa, self.bnd, r_g, t=self.wall_t_build, info=self.ghost_info)
        except PeriodicTooShort as e:
            raise ConfigError(str(e), "periodic") from None
        self.ghost_gv = gv
        if self.curved:
            self.ghost_gu = np.zeros((self.dim, pa.n_real + pa.n_ghost))
            self.ghost_gu[:, pa.n_real:] = self.ghost_info["gu"]
            self.ghost_frame = np.zeros((6, pa.n_real + pa.n_ghost))  # refresh_curved fills it
            self.ghost_frame[5] = 1.0
        self.sync_ghosts(pa)
        self.exchange_halo(pa, "build")  # a distributed run: the other ranks' entries as ghosts
        # half Verlet list: each real-real pair once (j > i), every real-ghost pair; the
        # pair-symmetric loops skip the skin pairs with a distance test
        if self.hapr is None:
            self.nl = build_neighbours(pa.x_ref, pa.h, pa.n_real, pa.n_total, KAPPA, self.skin, half=True,
                                       row_cap=row_cap)
        else:  # same-level pairs only: each level a complete single-resolution computation
            self.nl = build_level_neighbours(pa.x_ref, pa.h, pa.level, pa.n_real, pa.n_total, self.ranges, KAPPA,
                                             self.hapr.skin, half=True, kind=pa.kind,
                                             skip_kind=DORMANT)
        self.pairs = self.nl
        self.blocks = self.blocks_all = plan_blocks(self.nl)
        if self.per_level:
            # every level present in the flow (on some rank of a distributed run: each rank steps
            # each level, its halo exchanges being collective), with this rank's rows of it
            here = np.zeros(self.hapr.top + 1)
            for l, a, d, b in self.ranges:
                here[l] = 1.0
            present = np.flatnonzero(self.allreduce(here, "max") > 0.0)
            self.level_plans = {}
            for l in present.tolist():
                a, d, b = next(((a, d, b) for lv, a, d, b in self.ranges if lv == l), (0, 0, 0))
                sub = rows_subset(self.nl, a, d)
                # blocks over the level's rows, its dormant mothers included (their position
                # rates): the per-particle passes of its step visit its rows only
                self.level_plans[l] = (sub, plan_blocks(sub, rows=(a, b)))
        if self.work is None:
            self.work = Work.allocate(self.dim, pa.capacity, self.tableau.stages)
        elif self.work.shepard.size < pa.capacity:
            self.work.grow(pa.capacity)  # in place: dual time holds it across a refresh
        self.work.buffer(self.blocks.n_rows, max(gradient_columns(self.dim), flux_columns(self.dim)))
        if self.hapr is not None:
            self.hapr.prepare(pa)
            # new guards and new roles: their fields now; the hybrids already follow this state
            self.interp_misses += self.hapr.refresh(pa, blend=False)

    def open_boundaries(self, state: State, rebuild_due: bool = True) -> bool:
        """Inlets, wall safety net and outlets, between steps. True when the particle set changed.

        Outlets remove particles only when the neighbour list is rebuilt anyway (``rebuild_due``,
        or an inlet or wall change): a removal would otherwise force a rebuild by itself, which
        on the developed jet happened on three steps out of four (a rebuild costs a third of a
        step). A particle past an outlet is removed at the latest when some particle has moved
        half the skin, so it travels at most about half a skin beyond the outlet; until then it
        is integrated as before and its mass stays in the fluid, so the mass balance is exact.
        """
        pa = state.particles
        c = state.counters
        changed = False
        if self.bnd.inlets:
            changed |= self.spawn_inlets(state)
        ev = self.crossing_events
        if self.bnd.walls:
            changed |= enforce_walls(pa, self.bnd.walls, c, ev, state.t) > 0
        for j, cw in enumerate(self.curved):
            changed |= cw.put_back(pa, state.t, c, ev, len(self.bnd.walls) + j) > 0
        changed = self.any_rank(changed)
        if (self.bnd.outlets or self.bnd.half_spaces or self.bnd.domain is not None) and (changed or rebuild_due):
            changed |= self.any_rank(apply_outlets(pa, self.bnd, c))
        if self.hapr is not None and (changed or rebuild_due):
            changed |= self.hapr.adapt(pa, c)  # (de-)refinement where the outlets act: before a rebuild
        return changed

    def spawn_inlets(self, state: State) -> bool:
        """The inlets' buffer particles past their section become fluid, new rows are spawned
        (``boundaries/inlet_outlet.py``). True when the particle set changed."""
        c = state.counters
        moved = state.t - c.get("inlet_t", 0.0)
        c["inlet_t"] = state.t
        rho_in = tait_rho(self.p0, self.rho0, self.c0, self.gamma, self.p0)
        return apply_inlets(state.particles, self.bnd.inlets, c, self.dx, self.h0, rho_in, self.p0, moved, state.t)

    def any_rank(self, flag: bool) -> bool:
        """A decision every rank of a distributed run takes alike (any rank's flag): on one
        process, the flag itself."""
        return flag

    def refresh_guards(self, pa, end_of_step=False, exchanged=False) -> None:
        """HAPR: guards, hybrids and dormant mothers from the other level, once per new state.

        Called wherever the state changes (after a build, every stage combination, every
        pseudo-iteration, the end of a step), so that the state a step starts from, which the
        Runge-Kutta stages and BDF2 build on, already holds the blended hybrids.
        """
        if self.hapr is not None and self.guards_stale:
            if not exchanged:
                self.exchange_halo(pa, "donors")  # a distributed run: the halo's donors at this state
            if self.level_ctx is None:
                self.interp_misses += self.hapr.refresh(pa, dormant=end_of_step)
            else:  # per-level step: its level's targets, the level below interpolated in time
                level, coarse = self.level_ctx
                donors = self._donors_in_time(pa, coarse) if coarse is not None else None
                self.interp_misses += self.hapr.refresh(pa, dormant=False, level=level, donors=donors)
            self.guards_stale = False

    def regularise_dormant(self, pa, dt) -> None:
        """HAPR: the dormant mothers kept a tiling of the fluid (Hapr.regularise_dormant)."""
        if self.hapr is not None and self.hapr.shift_dormant and self.hapr.tiling:
            self.hapr.regularise_dormant(pa, self.alpha * self.c0 * dt, FULL_SUPPORT)

    def select_pairs(self, pa: ParticleArrays) -> None:
        """The pairs that can interact during a step of length dt: the (half) Verlet list itself.

        A per-step close-pair sub-list (tried, removed) cost more to
        build than the distance test that the pair loops apply to the skin pairs (RK3).
        The ghosts follow their sources in :meth:`rates`, the first thing it does.
        """
        self.pairs = self.nl

    def needs_rebuild(self, pa: ParticleArrays) -> bool:
        """A particle moved more than half its level's skin since the last build (with moving
        walls: its displacement plus twice the walls' since the build, which its mirrors add)."""
        if self.hapr is None:
            drift = 2.0 * self._wall_drift() if self.moving_walls else 0.0
            return max_displacement(pa.x, pa.x_ref, pa.n_real) + drift > 0.5 * self.skin
        return any(max_displacement(pa.x[:, a:b], pa.x_ref[:, a:b], b - a) > 0.5 * self.hapr.skin[l]
                   for l, a, d, b in self.ranges)

    def _wall_drift(self) -> float:
        """The largest displacement of a moving wall between its pose at the last build and now."""
        out = 0.0
        for cw in self.curved:
            if cw.moving:
                out = max(out, cw.drift(self.wall_t_build, self.wall_t))
        return out

    def refresh_curved(self, pa: ParticleArrays) -> None:
        """The curved walls' mirrors (A, b and the wall-velocity offsets of their ghosts) from the
        sources' current positions and the bodies' pose at ``wall_t`` (boundaries/curved.py); the
        ghosts' fields follow at the next :meth:`sync_ghosts` (the first thing :meth:`rates` does)."""
        for j, g0, g1, a0, b0 in self.ghost_info.get("curved", ()):
            if g1 > g0:
                cw = self.curved[j]
                cw.refresh(g0, g1, pa, a0, b0, self.wall_t, self.ghost_gu, self.ghost_frame)

    def allreduce(self, value, op: str = "sum"):
        """A case's reduction of a number or array over the ranks of a distributed run (``op``:
        sum, max, min): on one process, the value itself."""
        return value

    def whole_vector(self, local: np.ndarray) -> np.ndarray:
        """A vector over the particles of a distributed run, whole on every rank (the ranks'
        blocks in rank order: Newton-Krylov's unknowns): on one process, ``local`` itself."""
        return local

    def local_part(self, whole: np.ndarray) -> np.ndarray:
        """This rank's block of a :meth:`whole_vector` result: on one process, the vector itself."""
        return whole

    def exchange_halo(self, pa, what: str, arrays=None) -> None:
        """A distributed run's halo messages (:mod:`sphale.parallel`): ``build`` after the
        ghosts are made, ``state`` before the gradient pass, ``gradients`` before the flux pass;
        with HAPR ``donors`` before the guards are interpolated (the fields they read: the
        particles', or ``arrays``). One process: nothing to exchange."""

    # ------------------------------------------------------------------ residual
    def update_primitives(self, pa):
        """rho, v, p (and the transport velocity v0) of the real particles from w, m, mv."""
        update_primitives(pa.n_real, pa.kind, pa.w, pa.m, pa.mv, pa.rho, pa.v, pa.v0, pa.p, self.motion_id,
                           self.rho0, self.c0, self.gamma, self.p0)

    def sync_ghosts(self, pa):
        """Ghost fields from their sources (after any change of the real particles' fields)."""
        update_ghosts(pa.n_real, pa.n_ghost - pa.n_halo, pa.src, pa.ga, pa.gb, pa.kind, pa.x, pa.v, pa.v0, pa.w, pa.rho,
                       pa.p, pa.h, self.ghost_gravity, self.rho0, self.c0, self.gamma, self.p0)
        if self.moving_walls:  # (this rank's ghosts: a halo's arrive with theirs)
            add_ghost_velocity(pa.n_real, pa.n_real + pa.n_ghost - pa.n_halo, self.ghost_gu, pa.v, pa.v0)
        if self.curved:
            for j, g0, g1, a0, b0 in self.ghost_info.get("curved", ()):
                if g1 > g0:
                    scale_ghost_volumes(g0, g1, self.ghost_frame, pa.w)

    def gradients(self, pa):
        """Renormalised gradients, b and the Shepard sums (pair-symmetric, then per particle)."""
        wk = self.work
        bl = self.blocks
        buf = wk.buffer(bl.n_rows, gradient_columns(self.dim))
        interact_gradients_batched(pa.n_real, self.kid, KAPPA, pa.x, pa.h, pa.w, pa.rho, pa.v, self.pairs.ptr,
                                    self.pairs.idx, bl.start, bl.off, buf)
        update_gradients(pa.n_real, self.kid, pa.h, pa.w, self.det_min, bl.start, bl.off, bl.first, buf,
                          wk.grad_rho, wk.grad_v, wk.b, wk.shepard, wk.shepard_nb, wk.det_m)
        update_ghost_gradients(pa.n_real, pa.n_ghost - pa.n_halo, pa.src, pa.ga, pa.kind, pa.rho, self.ghost_gravity,
                                self.rho0, self.c0, self.gamma, wk.grad_rho, wk.grad_v)
        if self.curved:  # curved-wall ghosts: the curvilinear mirror of the velocity gradient
            for j, g0, g1, a0, b0 in self.ghost_info.get("curved", ()):
                if g1 > g0:
                    curved_ghost_gradients(g0, g1, pa.src, pa.v, self.ghost_frame, wk.grad_v)

    def rates(self, pa, s: int) -> None:
        """Stage ``s`` rates dPsi/dt = -H(Psi) into ``work.k[...][s]``.

        The primitives must be up to date (the stage combination computes them).
        1. ghosts from their sources; 2. renormalised gradients (MUSCL pass 1);
        3. Riemann fluxes (MUSCL pass 2).
        """
        wk = self.work
        self.refresh_guards(pa)
        if self.moving_walls and self.step_clock is not None:
            # the moving bodies at the stage time, their mirrors from the stage positions
            t0, dt = self.step_clock
            self.wall_t = t0 + float(self.tableau.c[s]) * dt
            self.refresh_curved(pa)
        self.sync_ghosts(pa)
        self.exchange_halo(pa, "state")
        self.gradients(pa)
        if self.motion_corr:
            if self.freeze_motion:
                # dual time, motion correction frozen over the step: the value of the first iterate
                add_motion_correction(pa.n_real, pa.v0, wk.dv0)
            else:
                update_motion_correction(*self.rows_of(pa), pa.kind, pa.v0, wk.b, wk.shepard, pa.h, self.alpha * self.c0,
                                          FULL_SUPPORT, self.dv0_max, wk.dv0, self.guard_motion)
                if self.guard_motion:
                    self.hapr.correct_guard_motion(pa, wk.dv0, self.level_rows)
        if self.wall_guard:
            limit_wall_approach(*self.rows_of(pa), pa.kind, pa.x, pa.v0, pa.level, *self.wall_geo, 0.25 * self.dx,
                                0.5 * self.dx, self.guard_motion)
        if self.curved_guard:
            for cw in self.curved:
                if cw.enforce:
                    cw.limit(pa, self.wall_t, 0.25 * self.dx, 0.5 * self.dx, self.guard_motion)
        if self.motion_corr or self.wall_guard or self.curved_guard:  # the ghosts' v0 from their sources' new v0
            update_ghost_v0(pa.n_real, pa.n_ghost - pa.n_halo, pa.src, pa.ga, pa.v0)
            if self.moving_walls:
                add_ghost_transport_velocity(pa.n_real, pa.n_real + pa.n_ghost - pa.n_halo, self.ghost_gu, pa.v0)
        if self.grad_corr:
            restrict_correction(pa.n_real, wk.shepard, wk.shepard_nb, FULL_SUPPORT)
        self.exchange_halo(pa, "gradients")
        k = wk.k
        bl = self.blocks
        buf = wk.buffer(bl.n_rows, flux_columns(self.dim))
        if self.batched:
            interact_sph_ale_batched(pa.n_real, self.kid, self.low_dissipation, KAPPA, pa.x, pa.h, pa.w, pa.rho,
                                      pa.v, pa.v0, pa.kind, wk.grad_rho, wk.grad_v, self.pairs.ptr, self.pairs.idx,
                                      bl.start, bl.off, self.rho0, self.c0, self.p0, self.eta, buf)
        else:
            interact_sph_ale_pairs(pa.n_real, self.kid, self.rs_id, self.lim_id, self.grad_corr, KAPPA, pa.x, pa.h,
                                    pa.w, pa.rho, pa.v, pa.v0, pa.kind, wk.grad_rho, wk.grad_v, wk.b, wk.shepard_nb,
                                    self.pairs.ptr, self.pairs.idx, bl.start, bl.off, self.rho0, self.c0, self.gamma,
                                    self.p0, self.eta, buf)
        update_sph_ale_rates(pa.n_real, pa.kind, pa.w, pa.rho, pa.v0, self.gravity, bl.start, bl.off, bl.first,
                              buf, k["w"][s, 0], k["m"][s, 0], k["mv"][s], wk.m_in[s], k["x"][s])
        if self.nu > 0.0:
            self.viscous_rates(pa, k["mv"][s])
        if self.hapr is not None and self.hapr.hybrids.size:
            k["w"][s, 0, self.hapr.hybrids] = 0.0  # hybrids keep their volume (refinement/hapr.py)

    def viscous_rates(self, pa, dmv) -> None:
        """The laminar viscous term (``fluid.viscosity`` > 0) added to the momentum rates ``dmv``
        (fluxes/viscous.py): one more pair-symmetric pass over the same pairs and blocks."""
        bl = self.blocks
        buf = self.work.buffer(bl.n_rows, viscous_columns(self.dim))
        gv = self.ghost_gv
        no_slip = gv is not None
        if gv is None:
            gv = np.zeros((self.dim, self.dim, 0))
        interact_viscous_pairs(pa.n_real, self.kid, KAPPA, pa.x, pa.h, pa.w, pa.rho, pa.v, pa.kind, pa.src, gv,
                                no_slip, self.pairs.ptr, self.pairs.idx, bl.start, bl.off, buf)
        add_viscous_rates(pa.n_real, pa.kind, pa.w, self.nu, bl.start, bl.off, bl.first, buf, dmv)

    # ------------------------------------------------------------------ stepping
    def stable_dt(self, state: State) -> float:
        """dt = K_CFL min_i h_i / c0 (acoustic CFL of the method); with per-level time stepping
        the coarse level's step, min_i 2^level_i h_i (the finer levels sub-cycle it). With a
        viscosity, also dt <= 0.125 min_i h_i^2 / nu (the viscous limit, fluxes/viscous.py); per
        level, level l's step dt / 2^l within its own limit: dt <= 0.125 min_i 2^level_i h_i^2 / nu."""
        pa = state.particles
        if self.per_level:
            n = pa.n_real
            scale = np.exp2(pa.level[:n])
            dt = self.cfl * float((pa.h[:n] * scale).min()) / self.c0
            if self.nu > 0.0:
                dt = min(dt, VISCOUS_DT_FACTOR * float((pa.h[:n] ** 2 * scale).min()) / self.nu)
            return dt
        h_min = float(pa.real("h").min(initial=np.inf))
        dt = self.cfl * h_min / self.c0
        if self.nu > 0.0:
            dt = min(dt, viscous_dt(h_min, self.nu))
        return dt

    def conserved_fields(self, pa):
        """The integrated fields (x, w, m, mv) as (components, capacity) views."""
        return {"x": pa.x, "w": pa.w[None, :], "m": pa.m[None, :], "mv": pa.mv}

    def rows_of(self, pa):
        """(lo, hi): the rows the per-particle passes update: every real particle, or the
        level's rows inside a per-level step (the other levels are frozen)."""
        return self.level_rows if self.level_rows is not None else (0, pa.n_real)

    def _combine(self, pa, coefs, n_k, dt):
        """Stage or final state Psi0 + dt sum_l coefs[l] K_l, with its primitives."""
        wk = self.work
        y0, k = wk.y0, wk.k
        self.guards_stale = True
        combine(*self.rows_of(pa), y0["x"], y0["w"], y0["m"], y0["mv"], k["x"], k["w"], k["m"], k["mv"], coefs, n_k, dt,
                 pa.x, pa.w[None, :], pa.m[None, :], pa.mv, pa.kind, pa.rho, pa.v, pa.v0, pa.p, self.motion_id,
                 self.rho0, self.c0, self.gamma, self.p0)

    def refresh_if_moved(self, pa: ParticleArrays) -> None:
        """Inside an implicit step: new ghosts and neighbour list (same order) once a particle
        has moved more than half the skin since the last build."""
        if self.needs_rebuild(pa):
            n = pa.n_real
            pa.x_ref[:, :n] = pa.x[:, :n]
            self.wall_t_build = self.wall_t
            self._build(pa)
            if self.curved:
                self.refresh_curved(pa)

    def step(self, state: State, dt: float) -> StepStatus:
        """One physical step: explicit Runge-Kutta, or dual time when ``time.integrator = "dts"``."""
        self.step_clock = (float(state.t), float(dt))
        if self.dual is not None:
            status = self.step_dual(state, dt)
        elif self.per_level:
            status = self.step_per_level(state, dt)
        else:
            status = self.step_explicit(state, dt)
        if self.hapr is not None:  # the interpolation counts live in the state (resume)
            c = state.counters
            c["interpolations"] = c.get("interpolations", 0.0) + self.hapr.interpolations
            c["interpolation_misses"] = c.get("interpolation_misses", 0.0) + self.interp_misses
            self.hapr.interpolations = 0
            self.interp_misses = 0
        return status

    def step_dual(self, state: State, dt: float) -> StepStatus:
        """One implicit step by dual time (see :mod:`sphale.time.dual`)."""
        pa = state.particles
        self._begin_step(state)  # new order or particle set: BDF2 matches Psi^{n-1} by particle id
        if getattr(self.work, "res", None) is None or self.work.res.size < pa.capacity:
            allocate_dual(self.work, self.dim, pa.capacity)
        self.update_primitives(pa)
        self.pairs = self.nl  # positions move by up to dt |v|: the whole Verlet list
        n_inner, ok, diverged = self._dual_advance(state, dt, 0)
        c = state.counters
        c["pseudo_iterations"] = c.get("pseudo_iterations", 0.0) + n_inner
        if diverged:
            return StepStatus(ok=False, dt=dt, n_inner=n_inner,
                              message=f"the dual-time pseudo-iterations diverged (residual not finite), also in "
                                      f"sub-steps of dt/{2**DTS_MAX_HALVINGS}: lower time.cfl or dual_time.k_pseudo")
        c["dts_not_converged"] = c.get("dts_not_converged", 0.0) + (0.0 if ok else 1.0)
        self._end_step(state, dt)
        return StepStatus(ok=True, dt=dt, n_inner=n_inner)

    def _dual_advance(self, state: State, dt: float, depth: int):
        """The implicit step over dt; one whose iterations end far from converged (residual
        above FINAL_TOL of its first value: its last update is a pseudo-step, not the implicit
        step's solution) is redone from its start as two steps of dt/2, down to
        dt / 2^DTS_MAX_HALVINGS (``dts_substeps`` counts them); so is one whose residual
        became NaN or infinite (diverged), and, with Newton-Krylov in the loop
        (``DualTime.halve_unconverged``), any step that did not reach the tolerance. Returns (iterations, converged, diverged): diverged
        when even the smallest sub-step did."""
        c = state.counters
        saved = self._dual_save(state) if depth < DTS_MAX_HALVINGS else None
        n_inner, res, ok = self.dual.step(self, state, dt)
        if saved is None and not math.isfinite(res):
            return n_inner, False, True
        if ok or saved is None or (res <= FINAL_TOL and not self.dual.halve_unconverged):
            if self.bnd.inlets:
                c["mass_in"] += self.dual.mass_increment(state, dt * float(self.work.m_in[0, : state.particles.n_real].sum()))
            c["dts_bdf2_steps"] = c.get("dts_bdf2_steps", 0.0) + (1.0 if self.dual._used_bdf2 else 0.0)
            return n_inner, ok, False
        self._dual_restore(state, saved)
        c["dts_substeps"] = c.get("dts_substeps", 0.0) + 2.0
        n1, ok1, bad1 = self._dual_advance(state, 0.5 * dt, depth + 1)
        if bad1:
            return n_inner + n1, False, True
        n2, ok2, bad2 = self._dual_advance(state, 0.5 * dt, depth + 1)
        return n_inner + n1 + n2, ok1 and ok2, bad2

    def _dual_save(self, state: State) -> dict:
        """The state a dual-time step starts from (particles, BDF2 history), to redo it."""
        pa = state.particles
        n = pa.n_real
        out = {name: getattr(pa, name)[..., :n].copy() for name in ("x", "w", "m", "mv", "v", "rho", "p", "v0")}
        out["case_state"] = {k: np.array(v, copy=True) for k, v in state.case_state.items() if k.startswith("_dts_prev_")}
        out["counters"] = {k: state.counters[k] for k in ("dts_prev_dt", "dts_prev_valid") if k in state.counters}
        return out

    def _dual_restore(self, state: State, saved: dict) -> None:
        pa = state.particles
        n = pa.n_real
        for name in ("x", "w", "m", "mv", "v", "rho", "p", "v0"):
            getattr(pa, name)[..., :n] = saved[name]
        for k in [k for k in state.case_state if k.startswith("_dts_prev_")]:
            del state.case_state[k]
        state.case_state.update(saved["case_state"])
        for k in ("dts_prev_dt", "dts_prev_valid"):
            state.counters.pop(k, None)
        state.counters.update(saved["counters"])
        self.guards_stale = True

    def step_explicit(self, state: State, dt: float) -> StepStatus:
        """One explicit Runge-Kutta step.

        1. rebuild the neighbour list if a particle moved more than half the skin;
        2. for each stage: stage state from the tableau, then its rates;
        3. combine the rates with the weights b; 4. primitives; 5. case sampling.
        """
        pa = state.particles
        self._begin_step(state)
        n = pa.n_real
        wk = self.work
        tab = self.tableau
        fields = self.conserved_fields(pa)
        for name, arr in fields.items():
            wk.y0[name][:, :n] = arr[:, :n]
        self.update_primitives(pa)
        self.select_pairs(pa)
        for s in range(tab.stages):
            if s > 0:
                self._combine(pa, tab.a[s], s, dt)
            self.rates(pa, s)
        self._combine(pa, tab.b, tab.stages, dt)
        if self.bnd.inlets:
            state.counters["mass_in"] += dt * float(tab.b @ wk.m_in[:, :n].sum(axis=1))
        self._end_step(state, dt)
        return StepStatus(ok=True, dt=dt)

    def _begin_step(self, state: State) -> None:
        """Inlets, wall safety net, outlets and (de-)refinement, then a rebuild when one is due
        or the particle set changed."""
        self.wall_t = float(state.t)
        due = self.needs_rebuild(state.particles)
        if self.dual is not None and not due:
            # dual time's builds inside a step keep the particles where they are: one that left a
            # periodic box is wrapped back at the next step's start (else it drifts out of the
            # images' band, and pairs across the box go missing: Taylor-Green at K_CFL 5 lost 7 %
            # of its mass in 20 steps)
            due = self.any_rank(self.outside_periodic(state.particles))
        if self.open_boundaries(state, due) or due:
            self.rebuild(state)
        if self.curved:
            self.refresh_curved(state.particles)

    def _end_step(self, state: State, dt: float) -> None:
        """HAPR's once-a-step work (the dormant mothers shifted, then every guard, hybrid and
        dormant mother refreshed: the step ends with fields at their positions), the clock,
        and the case's sampling."""
        pa = state.particles
        self.guards_stale = True
        if self.curved:
            state.counters["wall_t_build"] = self.wall_t_build  # dual time may rebuild inside a step
        if self.hapr is not None:
            self.exchange_halo(pa, "donors")  # the halo's dormant mothers and donors at the new state
        self.regularise_dormant(pa, dt)
        self.refresh_guards(pa, end_of_step=True, exchanged=True)
        state.t += dt
        state.step += 1
        on_step = getattr(self.case, "on_step", None)
        if on_step is not None:
            on_step(state, self)

    # ------------------------------------------------------------------ checks and reports
    def diagnose(self, state: State) -> str | None:
        pa = state.particles
        n = pa.n_real
        fluid = pa.kind[:n] == FLUID
        bad = ~np.isfinite(pa.x[:, :n]).all(axis=0) | ~np.isfinite(pa.m[:n]) | ~np.isfinite(pa.mv[:, :n]).all(axis=0)
        bad |= fluid & ((pa.w[:n] <= 0) | (pa.m[:n] <= 0))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            return (f"blow-up at step {state.step}, t = {state.t:.6g} s: {int(bad.sum())} particle(s) with "
                    f"NaN or non-positive volume/mass, first gid {int(pa.gid[i])} at x = {pa.x[:, i].tolist()}")
        ratio = pa.rho[:n][fluid] / self.rho0
        if ratio.size and (ratio.min() < 0.5 or ratio.max() > 1.5):
            k = int(np.argmax(np.abs(ratio - 1.0)))
            i = int(np.flatnonzero(fluid)[k])
            return (f"blow-up at step {state.step}, t = {state.t:.6g} s: density ratio {ratio[k]:.3g} "
                    f"(weak compressibility lost) at gid {int(pa.gid[i])}, x = {pa.x[:, i].tolist()}")
        return None

    @staticmethod
    def material(pa) -> np.ndarray:
        """Mask of the material particles: all real ones but HAPR's guards, hybrids and dormant."""
        return material_mask(pa, inlet=True)

    def conservation(self, state: State) -> dict:
        """Mass and momentum of the material particles against their initial values."""
        pa = state.particles
        mat = self.material(pa)
        m = float(pa.real("m")[mat].sum())
        mv = pa.real("mv")[:, mat].sum(axis=1)
        m0 = state.counters.get("mass0", m) or 1.0
        # momentum drift relative to M U with U the initial peak speed (not the current one,
        # which goes to zero as a flow dies out)
        u_ref = state.counters.get("speed0") or float(np.abs(pa.real("v")[:, mat]).max(initial=0.0))
        u_ref = max(u_ref, 1e-300)
        mom0 = np.asarray(state.counters.get("momentum0", mv))
        return {"mass": m, "mass_drift": (m - m0) / m0,
                "momentum_drift": float(np.abs(mv - mom0).max() / (m0 * u_ref))}

    def summary(self, state: State) -> dict:
        pa = state.particles
        out = {"n_particles": int(self.material(pa).sum()), "n_ghosts": int(pa.n_ghost),
               "steps": int(state.step), "t": float(state.t)}
        cons = self.conservation(state)
        c = state.counters
        if self.hapr is not None:
            out.update(self.hapr.census(pa))
            out["refinements"] = int(c.get("refinements", 0.0))
            out["derefinements"] = int(c.get("derefinements", 0.0))
            out["interpolation_misses"] = int(c.get("interpolation_misses", 0.0))
            out["interpolations"] = int(c.get("interpolations", 0.0))
            out["guard_wall_crossings"] = int(c.get("guard_wall_crossings", 0.0))
            out["dormant_wall_crossings"] = int(c.get("dormant_wall_crossings", 0.0))
            out["daughters_off_walls"] = int(c.get("daughters_off_walls", 0.0))
        if self.dual is not None and state.step:
            out["pseudo_iterations_per_step"] = c.get("pseudo_iterations", 0.0) / state.step
            out["dts_steps_not_converged"] = int(c.get("dts_not_converged", 0.0))
            out["dts_substeps"] = int(c.get("dts_substeps", 0.0))
            out["dts_solver"] = ("newton_krylov" if self.dual.newton else
                                 "pseudo_time+newton_krylov" if self.dual.fallback else "pseudo_time")
            if self.dual.fallback:
                out["dts_newton_fallbacks"] = int(c.get("dts_newton_fallbacks", 0.0))
            if self.dual.bdf2:
                out["dts_bdf2_steps"] = int(c.get("dts_bdf2_steps", 0.0))
        out["rebuilds"] = int(c.get("rebuilds", 0.0))
        open_system = bool(self.bnd.inlets or self.bnd.outlets or self.bnd.half_spaces or self.bnd.domain)
        if not open_system:
            out["mass_drift"] = cons["mass_drift"]
            if not self.bnd.walls and not self.curved and not self.gravity.any():
                out["momentum_drift"] = cons["momentum_drift"]
        elif self.hapr is not None:
            out["material_mass"] = cons["mass"]
        fn = getattr(self.case, "summary", None)
        if fn is not None:
            out.update(fn(state, self))
        out["wall_crossings"] = int(c.get("wall_crossings", 0.0))
        # a case's own warnings (its summary's "warnings") first, then the run's
        out["warnings"] = list(out.get("warnings", [])) + self.run_warnings(out)
        return out

    @staticmethod
    def run_warnings(out) -> list:
        """What a run must not report as a plain success (README, "Warnings"): the status then
        says ``completed_with_warnings`` and the terminal lists these at the end."""
        warn = []
        for key in ("mass_balance", "mass_drift"):
            v = out.get(key)
            if v is not None and abs(v) > REFINED_MASS_TOL:
                warn.append(f"{key} = {v:.3g}: refinement lost or made more than {REFINED_MASS_TOL:g} of the "
                            "material mass (refinement is not conservative; see docs/validation.md)"
                            if "n_particles_by_level" in out else
                            f"{key} = {v:.3g}: the fluid's mass changed by more than {REFINED_MASS_TOL:g} of it, "
                            "which the scheme conserves to round-off (particles lost, or, with dual time at a "
                            "large time.cfl in a periodic box, particles crossing the box within one step)")
        if out.get("interpolation_misses", 0) > 1e-3 * max(out.get("interpolations", 0), 1):
            warn.append(f"{out['interpolation_misses']} guard updates found no donor (kept their fields)")
        if out.get("wall_crossings", 0) or out.get("guard_wall_crossings", 0):
            warn.append(f"{out.get('wall_crossings', 0)} fluid particles and {out.get('guard_wall_crossings', 0)} "
                        "guards were put back from behind a wall (where and when: wall_crossings.csv)")
        bad = out.get("dts_steps_not_converged", 0)
        if bad > DTS_UNCONVERGED_SHARE * max(out.get("steps", 0), 1):
            warn.append(f"{bad} of {out.get('steps', 0)} dual-time steps ended without reaching "
                        f"dual_time.tol (more than {DTS_UNCONVERGED_SHARE:.0%}): their states are not the "
                        "implicit step's solution (lower time.cfl, or raise dual_time.max_iter)")
        return warn

    def level_counts(self, state: State):
        """Material particles per level (the progress bar), None without refinement."""
        if self.hapr is None:
            return None
        return self.hapr.census(state.particles)["n_particles_by_level"]

    def write_case_outputs(self, state: State, out_dir) -> None:
        fn = getattr(self.case, "write_outputs", None)
        if fn is not None:
            fn(state, self, out_dir)

    def live_metric(self, state: State):
        fn = getattr(self.case, "live_metric", None)
        return fn(state, self) if fn is not None else None

    # ------------------------------------------------------------------ per-level stepping
    def step_per_level(self, state: State, dt: float) -> StepStatus:
        """One coarse step with each finer level sub-cycled twice per coarser step (HAPR,
        ``refinement.time_stepping = "per_level"``).

        Level l advances by dt / 2^l at its own CFL: the coarser level first over its step
        (the guards it takes from the finer level held at the start), then the finer level in
        two half steps whose guards and hybrids interpolate the coarser level linearly in time
        between its two states (Berger and Oliger's order). Each level's step is the explicit
        Runge-Kutta step of its rows of the neighbour list, the other levels frozen; the step
        ends, as a global one does, with every guard, hybrid and dormant mother refreshed.
        """
        pa = state.particles
        self._begin_step(state)
        self.update_primitives(pa)
        self.select_pairs(pa)
        # the levels whose guards and hybrids hold the fields their next stage 0 would interpolate:
        # all of them at the start (the last step ended refreshing them, a build refreshes the
        # guards): their stage 0 skips the refresh, as a global step's does (a second blend of a
        # hybrid with the same interpolated fields would pull it further towards them)
        self._fresh = set(range(self.hapr.top + 1)) if not self.guards_stale else set()
        try:
            self._advance_level(state, 0, dt, None)
        finally:
            self.level_ctx = self.level_rows = None
            self.pairs, self.blocks = self.nl, self.blocks_all
        self._end_step(state, dt)
        return StepStatus(ok=True, dt=dt)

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
        pa = state.particles
        lo, hi = self._level_span(l)
        kept = None
        if l < self.hapr.top and l in self.level_plans:  # (a distributed run: maybe no row of it here)
            kept = (pa.x[:, lo:hi].copy(), pa.w[lo:hi].copy(), pa.rho[lo:hi].copy(), pa.v[:, lo:hi].copy())
        if l in self.level_plans:
            self._step_level(state, l, dt, lo, hi, coarse)
        if l < self.hapr.top:
            if self.needs_rebuild(pa):  # same order: the kept rows stay valid
                self.refresh_if_moved(pa)
                self._fresh.clear()  # its refresh read level l now, not at the finer level's start
            for half in range(2):
                below = (l, lo, hi, kept, 0.5 * half, 0.5) if kept is not None else None
                self._advance_level(state, l + 1, 0.5 * dt, below)

    def _step_level(self, state, l, dt, lo, hi, coarse):
        """The explicit Runge-Kutta step of level l's particles [lo, hi), all others frozen."""
        pa = state.particles
        wk = self.work
        tab = self.tableau
        self.pairs, self.blocks = self.level_plans[l]
        # the passes over particles (rates, stage combinations, corrections) visit rows
        # [lo, hi) only: the other levels keep their state exactly
        self.level_rows = (lo, hi)
        for name, arr in self.conserved_fields(pa).items():
            wk.y0[name][:, lo:hi] = arr[:, lo:hi]
        self.sync_ghosts(pa)
        for s in range(tab.stages):
            if s > 0:
                self._combine(pa, tab.a[s], s, dt)
            self.guards_stale = s > 0 or l not in self._fresh
            self.level_ctx = (l, None if coarse is None else coarse + (float(tab.c[s]),))
            self.rates(pa, s)
        self._combine(pa, tab.b, tab.stages, dt)
        # level l moved: its hybrids and the coarser level's guards (fed by l) want a refresh; the
        # finer level's first sub-step reads l at the start of this step, which it already holds
        self._fresh.difference_update((l - 1, l))
        if self.bnd.inlets:
            state.counters["mass_in"] += dt * float(tab.b @ wk.m_in[:, lo:hi].sum(axis=1))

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
        self.exchange_halo(pa, "donors", arrays={"x": x, "w": w, "rho": rho, "v": v})
        return (l_c, x, w, rho, v)
