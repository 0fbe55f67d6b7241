"""Solver: the chosen numerics, one physical step at a time.

``Solver(cfg, case)`` maps the resolved configuration to integer ids and compiled
loops; ``step(state, dt)`` advances a :class:`State` in place and returns a
:class:`StepStatus` instead of raising. The neighbour list and the ghosts are a
deterministic function of the stored particle arrays (``x_ref`` and the order),
so a run resumed from a checkpoint continues bit for bit.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .boundaries import Boundaries
from .boundaries.conditions import Conditions
from .config.schema import ConfigError
from . import report
from .fluxes.sph_ale import (interact_sph_ale_batched, interact_sph_ale_pairs, restrict_correction,
                             update_sph_ale_rates, batched_supported, flux_columns)
from .fluxes.viscous import (VISCOUS_DT_FACTOR, add_viscous_rates, interact_viscous_pairs, viscous_columns,
                             viscous_dt)
from .kernels import KAPPA, KERNEL_NAMES
from .neighbours import plan_blocks
from .particles.arrays import ParticleArrays
from .particles.work import Work
from .physics.motion import FULL_SUPPORT, add_motion_correction, update_motion_correction
from .physics.variables import MOTION_NAMES, update_primitives
from .reconstruction.gradients import interact_gradients_batched, update_gradients, gradient_columns
from .reconstruction.limiters import LIMITER_NAMES
from .refinement.levels import make_levels
from .report import DTS_UNCONVERGED_SHARE, REFINED_MASS_TOL  # noqa: F401 (re-exported)
from .riemann.ids import RIEMANN_NAMES
from .time.dual import HISTORY_PREFIX, DualTime, shift_history
from .time.explicit import SCHEMES, combine

__all__ = ["Solver", "State", "StepStatus", "Work", "FULL_SUPPORT"]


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


class Solver:
    """The numerics of one case (see module docstring).

    The particles' levels (refinement) belong to ``self.levels`` (:mod:`sphale.refinement.levels`),
    which the step calls at its named hooks; dual time's state to ``self.dual``
    (:mod:`sphale.time.dual`); what a run reports to :mod:`sphale.report`.
    """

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
        self.full_support = FULL_SUPPORT
        self.freeze_motion = False  # set by dual time between its first and last iterate
        self.dual = DualTime(cfg) if cfg.time.integrator == "dts" else None
        self.tableau = SCHEMES["euler" if self.dual else cfg.time.integrator]
        self.cfl = float(cfg.time.cfl)
        self.bnd: Boundaries = case.boundaries(cfg)
        # ghosts, the walls' pose and safety net during the run (boundaries/conditions.py)
        self.bc = Conditions(self.bnd, self.gravity, self.motion_id == 0, (self.rho0, self.c0, self.gamma, self.p0))
        self.curved = self.bc.curved  # curved 2D wall groups and 3D surfaces
        self.moving_walls = self.bc.moving
        # the safety net's put-backs since the measurements last took them (wall_crossings.csv;
        # None: not recorded, a run without an output folder)
        self.crossing_events: list[np.ndarray] | None = None
        self.step_clock = None  # (t, dt) of the step in progress: the moving walls' stage times
        if self.moving_walls and self.dual is not None:
            raise ConfigError("bad value for time.integrator = 'dts' with a moving wall: moving walls run with the "
                              "explicit integrators only (rk3, rk4, euler)", "time.integrator")
        self.dx = float(cfg.discretisation.dx)
        self.h0 = float(cfg.discretisation.h_over_dx) * self.dx
        self.skin = float(cfg.neighbours.skin) * KAPPA * self.h0
        self.det_min = 0.25 if self.dim == 2 else 0.125
        self.levels = make_levels(cfg, self)  # one level, or refinement's hierarchy
        self.rows = None  # the rows a step advances [lo, hi): None, every real particle
        self.nl = None
        self.work = None

    # ------------------------------------------------------------------ set-up
    def initial_state(self) -> State:
        pa = self.case.make_particles(self.cfg)
        state = State(particles=pa, counters={"mass_out": 0.0, "mass_in": 0.0, "n_removed": 0.0,
                                              "wall_crossings": 0.0, "rebuilds": 0.0})
        self.update_primitives(pa)
        self.levels.start(pa, state.counters)
        self.rebuild(state)
        init = getattr(self.case, "init_case_state", None)
        if init is not None:
            state.case_state.update(init(state, self))
        mat = self.material(pa)
        state.counters["mass0"] = float(pa.real("m")[mat].sum())
        state.counters["momentum0"] = [float(v) for v in pa.real("mv")[:, mat].sum(axis=1)]
        state.counters["speed0"] = float(np.sqrt((pa.real("v")[:, mat] ** 2).sum(axis=0)).max(initial=0.0))
        self.levels.state_settled()  # the daughters start from interpolated fields (as after a step)
        return state

    def prepare(self, state: State) -> None:
        """After loading a checkpoint: ghosts and neighbour list from the stored ``x_ref``."""
        self.update_primitives(state.particles)
        self.bc.wall_t = float(state.t)
        self.bc.wall_t_build = float(state.counters.get("wall_t_build", 0.0))
        self._build(state.particles)
        self.levels.state_settled()  # a step ends with its guards and hybrids refreshed

    def rebuild(self, state: State) -> None:
        """New reference positions, outlets applied, cell-sorted order, ghosts, neighbour list."""
        pa = state.particles
        n = pa.n_real
        self.wrap_periodic(state)
        pa.x_ref[:, :n] = pa.x[:, :n]
        self.bc.wall_t_build = self.bc.wall_t = float(state.t)
        if self.curved:
            state.counters["wall_t_build"] = self.bc.wall_t_build
        self._sort(pa)
        self._build(pa)
        state.counters["rebuilds"] = state.counters.get("rebuilds", 0.0) + 1

    def wrap_periodic(self, state: State) -> None:
        """The particles back into the periodic box, and dual time's BDF2 history of positions
        (Psi^{n-1}, by particle id) shifted with them, so that x^n - x^{n-1} stays the motion
        over a step, not a box length."""
        wrapped = self.bc.wrap(state.particles)
        if wrapped is not None and HISTORY_PREFIX + "x" in state.case_state and wrapped[0].size:
            shift_history(state.case_state, state.particles.gid, *wrapped)

    def _sort(self, pa: ParticleArrays, roles: bool = True) -> None:
        """The real particles in the levels' cell order (``roles``: refinement's roles anew first)."""
        pa.permute(self.levels.order(pa, roles))

    def _build(self, pa: ParticleArrays) -> None:
        row_cap = self.levels.row_cap(self.nl)  # the next list's rows: about as long
        self.nl = self.pairs = None  # the old list goes first (peak memory: ~140 B per particle in 2D)
        self.bc.make_ghosts(pa, self.levels.radius(pa))
        self.sync_ghosts(pa)
        self.exchange_halo(pa, "build")  # a distributed run: the other ranks' entries as ghosts
        # half Verlet list: each real-real pair once (j > i), every real-ghost pair; the
        # pair-symmetric loops skip the skin pairs with a distance test
        self.nl = self.levels.neighbours(pa, row_cap)
        self.pairs = self.nl
        self.blocks = self.blocks_all = plan_blocks(self.nl)
        if self.work is None:
            self.work = Work.allocate(self.dim, pa.capacity, self.tableau.stages)
        elif self.work.shepard.size < pa.capacity:
            self.work.grow(pa.capacity)  # in place: dual time holds it across a refresh
        self.work.buffer(self.blocks.n_rows, max(gradient_columns(self.dim), flux_columns(self.dim)))
        self.levels.after_build(pa)

    def open_boundaries(self, state: State, rebuild_due: bool = True) -> bool:
        """Inlets, wall safety net, outlets and (de-)refinement between steps. True when the
        particle set changed.

        Outlets (and refinement) act only when the neighbour list is rebuilt anyway
        (``rebuild_due``, or an inlet or wall change): a removal would otherwise force a rebuild
        by itself (on the developed jet, three steps out of four). A particle past an outlet is
        then removed within about half a skin of it, its mass in the fluid until then (the mass
        balance stays exact).
        """
        pa = state.particles
        c = state.counters
        changed = self.spawn_inlets(state) if self.bnd.inlets else False
        changed = self.any_rank(changed | self.bc.put_back(pa, state.t, c, self.crossing_events))
        if self.bc.has_outflow and (changed or rebuild_due):
            changed |= self.any_rank(self.bc.remove_outflow(pa, c))
        if changed or rebuild_due:
            changed |= self.levels.adapt(pa, c)  # (de-)refinement where the outlets act: before a rebuild
        return changed

    def spawn_inlets(self, state: State) -> bool:
        """The inlets' buffer particles past their section become fluid, new rows are spawned
        (``boundaries/inlet_outlet.py``). True when the particle set changed."""
        return self.bc.spawn_inlets(state, self.dx, self.h0)

    def any_rank(self, flag: bool) -> bool:
        """A decision every rank of a distributed run takes alike (any rank's flag): on one
        process, the flag itself."""
        return flag

    def select_pairs(self, pa: ParticleArrays) -> None:
        """The pairs that can interact during a step: the (half) Verlet list itself (a per-step
        close-pair sub-list cost more to build than the pair loops' distance test on the skin)."""
        self.pairs = self.nl

    def needs_rebuild(self, pa: ParticleArrays) -> bool:
        """A particle moved more than half its level's skin since the last build (with moving
        walls: its displacement plus twice the walls' since the build, which its mirrors add)."""
        return self.levels.needs_rebuild(pa, 2.0 * self.bc.drift() if self.moving_walls else 0.0)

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
        with refinement ``donors`` before the guards are interpolated (the fields they read: the
        particles', or ``arrays``). One process: nothing to exchange."""

    # ------------------------------------------------------------------ residual
    def update_primitives(self, pa):
        """rho, v, p (and the transport velocity v0) of the real particles from w, m, mv."""
        update_primitives(pa.n_real, pa.kind, pa.w, pa.m, pa.mv, pa.rho, pa.v, pa.v0, pa.p, self.motion_id,
                           self.rho0, self.c0, self.gamma, self.p0)

    def sync_ghosts(self, pa):
        """Ghost fields from their sources (after any change of the real particles' fields)."""
        self.bc.sync(pa)

    def gradients(self, pa):
        """Renormalised gradients, b and the Shepard sums (pair-symmetric, then per particle)."""
        wk = self.work
        bl = self.blocks
        buf = wk.buffer(bl.n_rows, gradient_columns(self.dim))
        interact_gradients_batched(pa.n_real, self.kid, KAPPA, pa.x, pa.h, pa.w, pa.rho, pa.v, self.pairs.ptr,
                                    self.pairs.idx, bl.start, bl.off, buf)
        update_gradients(pa.n_real, self.kid, pa.h, pa.w, self.det_min, bl.start, bl.off, bl.first, buf,
                          wk.grad_rho, wk.grad_v, wk.b, wk.shepard, wk.shepard_nb, wk.det_m)
        self.bc.ghost_gradients(pa, wk.grad_rho, wk.grad_v)

    def rates(self, pa, s: int) -> None:
        """Stage ``s`` rates dPsi/dt = -H(Psi) into ``work.k[...][s]``.

        The primitives must be up to date (the stage combination computes them).
        1. ghosts from their sources; 2. renormalised gradients (MUSCL pass 1);
        3. Riemann fluxes (MUSCL pass 2).
        """
        wk = self.work
        lv = self.levels
        lv.before_rates(pa)
        if self.moving_walls and self.step_clock is not None:
            # the moving bodies at the stage time, their mirrors from the stage positions
            t0, dt = self.step_clock
            self.bc.wall_t = t0 + float(self.tableau.c[s]) * dt
            self.bc.refresh_curved(pa)
        self.sync_ghosts(pa)
        self.exchange_halo(pa, "state")
        self.gradients(pa)
        if self.motion_corr:
            if self.freeze_motion:
                # dual time, motion correction frozen over the step: the value of the first iterate
                add_motion_correction(pa.n_real, pa.v0, wk.dv0)
            else:
                update_motion_correction(*self.rows_of(pa), pa.kind, pa.v0, wk.b, wk.shepard, pa.h, self.alpha * self.c0,
                                          FULL_SUPPORT, self.dv0_max, wk.dv0, lv.guard_motion)
                lv.correct_motion(pa, wk.dv0, self.rows)
        self.bc.limit(pa, self.rows_of(pa), self.dx, lv.guard_motion, self.motion_corr)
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
        lv.after_rates(k, s)

    def viscous_rates(self, pa, dmv) -> None:
        """The laminar viscous term (``fluid.viscosity`` > 0) added to the momentum rates ``dmv``
        (fluxes/viscous.py): one more pair-symmetric pass over the same pairs and blocks."""
        bl = self.blocks
        buf = self.work.buffer(bl.n_rows, viscous_columns(self.dim))
        gv = self.bc.gv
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
        scale = self.levels.dt_scale(pa)
        if scale is not None:
            n = pa.n_real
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
        """(lo, hi): the rows the per-particle passes update: every real particle, or the rows
        of the level a step advances (:meth:`use_rows`; the other levels are frozen)."""
        return self.rows if self.rows is not None else (0, pa.n_real)

    def use_rows(self, rows, plan=None) -> None:
        """The next stages advance rows [lo, hi) over ``plan`` = (pairs, blocks) of theirs; None:
        every real particle over the whole list."""
        self.rows = rows
        self.pairs, self.blocks = plan if plan is not None else (self.nl, self.blocks_all)

    def save_stage_start(self, pa) -> None:
        """Psi0 of a Runge-Kutta step: the integrated fields of the rows it advances."""
        lo, hi = self.rows_of(pa)
        for name, arr in self.conserved_fields(pa).items():
            self.work.y0[name][:, lo:hi] = arr[:, lo:hi]

    def _combine(self, pa, coefs, n_k, dt):
        """Stage or final state Psi0 + dt sum_l coefs[l] K_l, with its primitives."""
        wk = self.work
        y0, k = wk.y0, wk.k
        self.levels.state_changed()
        combine(*self.rows_of(pa), y0["x"], y0["w"], y0["m"], y0["mv"], k["x"], k["w"], k["m"], k["mv"], coefs, n_k, dt,
                 pa.x, pa.w[None, :], pa.m[None, :], pa.mv, pa.kind, pa.rho, pa.v, pa.v0, pa.p, self.motion_id,
                 self.rho0, self.c0, self.gamma, self.p0)

    def refresh_if_moved(self, pa: ParticleArrays) -> None:
        """Inside an implicit step: new ghosts and neighbour list (same order) once a particle
        has moved more than half the skin since the last build."""
        if self.needs_rebuild(pa):
            n = pa.n_real
            pa.x_ref[:, :n] = pa.x[:, :n]
            self.bc.wall_t_build = self.bc.wall_t
            self._build(pa)
            if self.curved:
                self.bc.refresh_curved(pa)

    def step(self, state: State, dt: float) -> StepStatus:
        """One physical step: dual time when ``time.integrator = "dts"``, else explicit
        Runge-Kutta (all levels at once, or each level its own: ``levels.advance``)."""
        self.step_clock = (float(state.t), float(dt))
        if self.dual is not None:
            status = self.step_dual(state, dt)
        elif self.levels.per_level:
            self.levels.advance(state, dt)
            status = StepStatus(ok=True, dt=dt)
        else:
            status = self.step_explicit(state, dt)
        self.levels.after_step(state.counters)
        return status

    def step_dual(self, state: State, dt: float) -> StepStatus:
        """One implicit step by dual time (see :mod:`sphale.time.dual`)."""
        self.begin_step(state)  # new order or particle set: BDF2 matches Psi^{n-1} by particle id
        n_inner, failure = self.dual.physical_step(self, state, dt)
        if failure is not None:
            return StepStatus(ok=False, dt=dt, n_inner=n_inner, message=failure)
        self.end_step(state, dt)
        return StepStatus(ok=True, dt=dt, n_inner=n_inner)

    def step_explicit(self, state: State, dt: float) -> StepStatus:
        """One explicit Runge-Kutta step: open boundaries and a rebuild when due, the stages,
        the levels' end-of-step work and the case's sampling."""
        pa = state.particles
        self.begin_step(state)
        self.save_stage_start(pa)
        self.update_primitives(pa)
        self.select_pairs(pa)
        self.runge_kutta(state, dt)
        self.end_step(state, dt)
        return StepStatus(ok=True, dt=dt)

    def runge_kutta(self, state: State, dt: float, before_stage=None) -> None:
        """The explicit Runge-Kutta stages of the rows :meth:`rows_of` from Psi0
        (:meth:`save_stage_start`): stage state from the tableau, its rates, then the weights b.
        ``before_stage(s, c_s)``: called before each stage's rates (refinement's per-level step)."""
        pa = state.particles
        wk = self.work
        tab = self.tableau
        lo, hi = self.rows_of(pa)
        for s in range(tab.stages):
            if s > 0:
                self._combine(pa, tab.a[s], s, dt)
            if before_stage is not None:
                before_stage(s, float(tab.c[s]))
            self.rates(pa, s)
        self._combine(pa, tab.b, tab.stages, dt)
        if self.bnd.inlets:
            state.counters["mass_in"] += dt * float(tab.b @ wk.m_in[:, lo:hi].sum(axis=1))

    def begin_step(self, state: State) -> None:
        """Inlets, wall safety net, outlets and (de-)refinement, then a rebuild when one is due
        or the particle set changed."""
        self.bc.wall_t = float(state.t)
        due = self.needs_rebuild(state.particles)
        if self.dual is not None and not due:
            # dual time's builds inside a step keep the particles where they are: one that left a
            # periodic box is wrapped back at the next step's start (else it drifts out of the
            # images' band, and pairs across the box go missing: Taylor-Green at K_CFL 5 lost 7 %
            # of its mass in 20 steps)
            due = self.any_rank(self.bc.outside_periodic(state.particles))
        if self.open_boundaries(state, due) or due:
            self.rebuild(state)
        if self.curved:
            self.bc.refresh_curved(state.particles)

    def end_step(self, state: State, dt: float) -> None:
        """The levels' once-a-step work, the clock, and the case's sampling."""
        pa = state.particles
        if self.curved:
            state.counters["wall_t_build"] = self.bc.wall_t_build  # dual time may rebuild inside a step
        self.levels.end_step(pa, dt)
        state.t += dt
        state.step += 1
        on_step = getattr(self.case, "on_step", None)
        if on_step is not None:
            on_step(state, self)

    # ------------------------------------------------------------------ checks and reports
    def diagnose(self, state: State) -> str | None:
        return report.diagnose(state, self.rho0)

    @staticmethod
    def material(pa) -> np.ndarray:
        return report.material(pa)

    def conservation(self, state: State) -> dict:
        return report.conservation(state)

    def summary(self, state: State) -> dict:
        return report.summary(self, state)

    run_warnings = staticmethod(report.run_warnings)

    def level_counts(self, state: State):
        """Material particles per level (the progress bar), None without refinement."""
        return self.levels.census(state.particles)

    def write_case_outputs(self, state: State, out_dir) -> None:
        fn = getattr(self.case, "write_outputs", None)
        if fn is not None:
            fn(state, self, out_dir)

    def live_metric(self, state: State):
        fn = getattr(self.case, "live_metric", None)
        return fn(state, self) if fn is not None else None
