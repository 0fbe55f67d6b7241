"""The boundary conditions of a run as the solver applies them: ghosts and their maps, the pose
of moving walls, the walls' safety net and approach limit, and the periodic wrap.

:class:`~sphale.boundaries.Boundaries` is the geometry a case declares; :class:`Conditions`
is its state during a run (what a build made, the time of the walls' pose), with the
operations a step calls on it.
"""
from __future__ import annotations

import numpy as np

from ..config.schema import ConfigError
from .curved import add_ghost_transport_velocity, add_ghost_velocity, curved_ghost_gradients, scale_ghost_volumes
from .ghosts import PeriodicTooShort, make_ghosts, update_ghost_gradients, update_ghost_v0, update_ghosts
from ..physics.eos import tait_rho
from .inlet_outlet import apply_inlets, apply_outlets, enforce_walls
from .walls import limit_wall_approach, wall_arrays


class Conditions:
    """A case's boundaries during a run (module docstring).

    ``lagrangian``: particles move with the flow (the walls' safety net and approach limit
    act only then); ``fluid``: (rho0, c0, gamma, p0) of the ghosts' equation of state.
    """

    def __init__(self, bnd, gravity, lagrangian: bool, fluid):
        self.bnd = bnd
        self.fluid = fluid
        # the hydrostatic offset of the wall ghosts, g.(x_g - x_s), along the non-periodic axes only:
        # along a periodic axis (a body force driving a channel flow) there is no hydrostatic
        # pressure, and the periodic shift of an image's mirror would count as a height
        self.ghost_gravity = gravity.copy()
        if bnd.periodic is not None:
            self.ghost_gravity[np.asarray(bnd.periodic.axes, bool)] = 0.0
        guarded = [wl for wl in bnd.walls if wl.enforce]
        self.wall_guard = bool(guarded) and lagrangian
        self.wall_geo = wall_arrays(guarded)
        # curved 2D wall groups (local mirrors, boundaries/curved.py), possibly moving: their
        # ghosts' maps are recomputed at the start of each step from the body's pose at state.t
        self.curved = list(getattr(bnd, "curved", ()))
        self.curved_guard = bool([cw for cw in self.curved if cw.enforce]) and lagrangian
        self.moving = any(cw.moving for cw in self.curved)
        self.wall_t = 0.0  # the time of the walls' pose (the current step's start, or stage)
        self.wall_t_build = 0.0  # the walls' time at the last neighbour build (the ghost x_ref)
        self.info = {}  # make_ghosts' per-ghost wall index and curved-ghost maps
        self.gv = None  # viscous velocity matrices of the ghosts (no-slip walls)
        self.gu = None  # wall-velocity offsets of the ghosts (moving curved walls)
        self.frame = None  # the curved ghosts' local frames (refresh_curved)
        self.has_outflow = bool(bnd.outlets or bnd.half_spaces or bnd.domain is not None)

    # ------------------------------------------------------------------ builds
    def make_ghosts(self, pa, r_g) -> None:
        """The ghosts of every real particle within ``r_g`` of a boundary, at the walls' pose of
        the build."""
        try:
            self.gv = make_ghosts(pa, self.bnd, r_g, t=self.wall_t_build, info=self.info)
        except PeriodicTooShort as e:
            raise ConfigError(str(e), "periodic") from None
        if self.curved:
            self.gu = np.zeros((pa.dim, pa.n_real + pa.n_ghost))
            self.gu[:, pa.n_real:] = self.info["gu"]
            self.frame = np.zeros((6, pa.n_real + pa.n_ghost))  # refresh_curved fills it
            self.frame[5] = 1.0

    def wrap(self, pa):
        """The real particles back into the periodic box: (moved indices, their shifts), or None
        without a periodic box."""
        per = self.bnd.periodic
        if per is None:
            return None
        n = pa.n_real
        before = pa.x[:, :n].copy()
        per.wrap(pa.x[:, :n])
        shift = pa.x[:, :n] - before
        return np.flatnonzero(np.any(shift != 0.0, axis=0)), shift

    def outside_periodic(self, pa) -> bool:
        """Some real particle lies outside the periodic box (along a periodic axis)."""
        per = self.bnd.periodic
        if per is None:
            return False
        x = pa.x[:, : pa.n_real]
        ax = np.flatnonzero(np.asarray(per.axes, bool))
        return bool(np.any((x[ax] < per.lo[ax, None]) | (x[ax] >= per.hi[ax, None])))

    # ------------------------------------------------------------------ moving walls
    def drift(self) -> float:
        """The largest displacement of a moving wall between its pose at the last build and now."""
        out = 0.0
        for cw in self.curved:
            if cw.moving:
                out = max(out, cw.drift(self.wall_t_build, self.wall_t))
        return out

    def refresh_curved(self, pa) -> None:
        """The curved walls' mirrors (A, b and the wall-velocity offsets of their ghosts) from the
        sources' current positions and the bodies' pose at ``wall_t`` (boundaries/curved.py); the
        ghosts' fields follow at the next :meth:`sync`."""
        for j, g0, g1, a0, b0 in self.info.get("curved", ()):
            if g1 > g0:
                self.curved[j].refresh(g0, g1, pa, a0, b0, self.wall_t, self.gu, self.frame)

    # ------------------------------------------------------------------ ghost fields
    def sync(self, pa) -> None:
        """Ghost fields from their sources (after any change of the real particles' fields)."""
        rho0, c0, gamma, p0 = self.fluid
        update_ghosts(pa.n_real, pa.n_ghost - pa.n_halo, pa.src, pa.ga, pa.gb, pa.kind, pa.x, pa.v, pa.v0, pa.w, pa.rho,
                      pa.p, pa.h, self.ghost_gravity, rho0, c0, gamma, p0)
        if self.moving:  # (this rank's ghosts: a halo's arrive with theirs)
            add_ghost_velocity(pa.n_real, pa.n_real + pa.n_ghost - pa.n_halo, self.gu, pa.v, pa.v0)
        for j, g0, g1, a0, b0 in self._curved_ghosts():
            scale_ghost_volumes(g0, g1, self.frame, pa.w)

    def ghost_gradients(self, pa, grad_rho, grad_v) -> None:
        """The ghosts' gradients from their sources' (mirrored; curvilinear for curved walls)."""
        rho0, c0, gamma, _ = self.fluid
        update_ghost_gradients(pa.n_real, pa.n_ghost - pa.n_halo, pa.src, pa.ga, pa.kind, pa.rho, self.ghost_gravity,
                               rho0, c0, gamma, grad_rho, grad_v)
        for j, g0, g1, a0, b0 in self._curved_ghosts():
            curved_ghost_gradients(g0, g1, pa.src, pa.v, self.frame, grad_v)

    def _curved_ghosts(self):
        if not self.curved:
            return ()
        return [g for g in self.info.get("curved", ()) if g[2] > g[1]]

    # ------------------------------------------------------------------ the walls' side
    def limit(self, pa, rows, dx: float, guard_motion: bool, v0_changed: bool) -> None:
        """Transport velocities that would bring a particle within dx/4 of a wall limited (the
        walls' approach limit), then the ghosts' v0 from their sources' (``v0_changed``: a
        correction changed it too)."""
        if self.wall_guard:
            limit_wall_approach(*rows, pa.kind, pa.x, pa.v0, pa.level, *self.wall_geo, 0.25 * dx, 0.5 * dx,
                                guard_motion)
        if self.curved_guard:
            for cw in self.curved:
                if cw.enforce:
                    cw.limit(pa, self.wall_t, 0.25 * dx, 0.5 * dx, guard_motion)
        if v0_changed or self.wall_guard or self.curved_guard:
            update_ghost_v0(pa.n_real, pa.n_ghost - pa.n_halo, pa.src, pa.ga, pa.v0)
            if self.moving:
                add_ghost_transport_velocity(pa.n_real, pa.n_real + pa.n_ghost - pa.n_halo, self.gu, pa.v0)

    def put_back(self, pa, t: float, counters, events) -> bool:
        """The walls' safety net: particles found behind a wall put back (``events``: the rows of
        wall_crossings.csv, or None). True when some were."""
        changed = False
        walls = self.bnd.walls
        if walls:
            changed |= enforce_walls(pa, walls, counters, events, t) > 0
        for j, cw in enumerate(self.curved):
            changed |= cw.put_back(pa, t, counters, events, len(walls) + j) > 0
        return changed

    # ------------------------------------------------------------------ inflow and outflow
    def spawn_inlets(self, state, dx: float, h0: float) -> bool:
        """The inlets' buffer particles past their section become fluid, new rows are spawned
        (``boundaries/inlet_outlet.py``). True when the particle set changed."""
        rho0, c0, gamma, p0 = self.fluid
        c = state.counters
        moved = state.t - c.get("inlet_t", 0.0)
        c["inlet_t"] = state.t
        rho_in = tait_rho(p0, rho0, c0, gamma, p0)
        return apply_inlets(state.particles, self.bnd.inlets, c, dx, h0, rho_in, p0, moved, state.t)

    def remove_outflow(self, pa, counters) -> bool:
        """Particles past an outlet, a half-space or the domain removed. True when some were."""
        return apply_outlets(pa, self.bnd, counters)

