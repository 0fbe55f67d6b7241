"""The solver of a distributed run: each rank the particles of its box, plus the halo.

:class:`DistributedSolver` is :class:`sphale.solver.Solver` with the collective points of a
step made collective, and nothing else changed in the numerics:

* the **start** (``initial_state``, ``prepare``): every rank makes (or reads) the whole initial
  state, so that counters and case state (mass0, KE0, ...) are those of the whole flow; the
  boxes come from a recursive coordinate bisection of it (:mod:`.decomposition`), and each rank
  keeps its own particles;
* the **neighbour builds**: particles move to the rank of the box they are in (migration), the
  boxes are recomputed from the pair counts when the load has drifted past
  ``REBALANCE_IMBALANCE``, ghosts are made by the owners, and the halo follows (:mod:`.halo`);
  every rank rebuilds when any rank must (one decision, the one a single process would take);
* each **residual evaluation**: the halo's state before the gradient pass and its gradients
  before the flux pass (the two hooks of ``Solver.rates``);
* **reductions**: the time step (min), the rebuild test (any), the open boundaries' particle
  changes (any), the counters that sum over particles (``ADDITIVE``, summed each step: every rank
  holds the global values), and the health check (every rank learns a blow-up anywhere).

Inlets spawn their rows on every rank from the same replicated counters, with the same particle
ids a single process would give them; each rank keeps those in its box.
"""
from __future__ import annotations

import time

import numpy as np

from ..config.schema import ConfigError
from ..kernels import KAPPA
from ..particles.arrays import DORMANT, FIELDS, ParticleArrays
from ..solver import Solver, State
from ..time.dual import HISTORY_PREFIX, history_columns, history_of
from .decomposition import rcb
from .halo import Halo, ncomp, pack, unpack
from .peers import Peers

#: counters that sum a quantity over the particles (each rank adds its own): reduced each step
ADDITIVE = ("mass_in", "mass_out", "n_removed", "wall_crossings", "refinements", "derefinements",
            "daughters_off_walls", "guard_wall_crossings", "dormant_wall_crossings")

#: HAPR's interpolation counts, which a step adds after its end (Solver.step)
INTERPOLATION_COUNTS = ("interpolations", "interpolation_misses")

#: rebalance at a neighbour build when the most loaded rank has this much more than the mean
#: (load: neighbour pairs of its particles)
REBALANCE_IMBALANCE = 1.10

#: fields a migrating particle carries (the stored ones and its transport velocity)
_MIGRATE = tuple(name for name, (_, _, stored) in FIELDS.items() if stored) + ("v0",)


class DistributedSolver(Solver):
    """Solver over the particles of one rank's box (module docstring)."""

    def __init__(self, cfg, case, comm):
        super().__init__(cfg, case)
        self.comm = comm
        self.halo = Halo(comm)
        self.dec = None
        self.n_global = 0
        self.rebalances = 0
        self.migration_builds = 0
        self._vec_block = slice(0, 0)
        self.n_ghosts_global = 0  # every rank's wall and periodic ghosts (gathered)


    # ------------------------------------------------------------------ reductions
    def stable_dt(self, state: State) -> float:
        return self.comm.min(super().stable_dt(state))

    def needs_rebuild(self, pa: ParticleArrays) -> bool:
        return self.comm.any(super().needs_rebuild(pa))

    def begin_step(self, state: State) -> None:
        pa = state.particles
        if self.dual is not None and self.dec is not None and not self.needs_rebuild(pa):
            # dual time rebuilds inside its steps, without migration: at a step's start, particles
            # out of their rank's box move there now, in a build that keeps the reference
            # positions (the rebuild test, and with it the outlets' and HAPR's times, stay those
            # of one process)
            n = pa.n_real
            if self.comm.any(bool((self.dec.owner(pa.x[:, :n]) != self.comm.rank).any())):
                self._migration_build(state)
        super().begin_step(state)

    def _migration_build(self, state: State) -> None:
        """Migration and the build from the same reference positions ``x_ref`` (no outlet, no
        (de-)refinement, not a rebuild of the count: only where the particles are stored)."""
        pa = state.particles
        t0 = time.perf_counter()
        self._maybe_rebalance(pa)
        self._migrate(pa, state)
        self.halo.seconds["migration"] = self.halo.seconds.get("migration", 0.0) + time.perf_counter() - t0
        self._sort(pa, roles=False)  # (the roles of the last rebuild: an in-step build keeps them too)
        self._build(pa)
        self.migration_builds += 1

    def allreduce(self, value, op: str = "sum"):
        """A reduction of a value (a number or an array) over the ranks (``Solver.allreduce``)."""
        a = np.asarray(value, float)
        out = (self.comm.max_array(a) if op == "max" else -self.comm.max_array(-a) if op == "min"
               else self.comm.sum_array(a)).reshape(a.shape)
        return float(out) if out.ndim == 0 else out

    def whole_vector(self, local: np.ndarray) -> np.ndarray:
        """Newton-Krylov's vectors whole on every rank (``Solver.whole_vector``): GMRES, its dot
        products and norms then run alike on every rank, on the same numbers, and each rank's
        residual evaluations fill its own block. Memory and the gathers grow with the whole
        flow's unknowns, not a rank's: a simple distributed Newton-Krylov, not a scalable one."""
        whole, counts = self.comm.allgather_array(local)
        a = int(counts[: self.comm.rank].sum())
        self._vec_block = slice(a, a + local.size)
        return whole

    def local_part(self, whole: np.ndarray) -> np.ndarray:
        return whole[self._vec_block]

    def step(self, state: State, dt: float):
        c = state.counters
        self._counted = _counts(c, ADDITIVE)
        late = _counts(c, INTERPOLATION_COUNTS) if self.levels.refined else None
        status = super().step(state, dt)
        if late is not None:
            self._sum_counters(c, INTERPOLATION_COUNTS, late)
        if self.comm.any(not status.ok) and status.ok:
            status.ok = False
            status.message = "the step failed on another rank"
        return status

    def end_step(self, state: State, dt: float) -> None:
        """The additive counters summed over the ranks first: the case's sampling reads them."""
        self._sum_counters(state.counters, ADDITIVE, self._counted)
        super().end_step(state, dt)

    def _sum_counters(self, c: dict, names, counted) -> None:
        """Each of ``names`` = its value at ``counted`` (:func:`_counts`) plus every rank's increment since."""
        before, present = counted
        delta = np.array([c.get(k, 0.0) for k in names]) - before
        present = np.maximum(present, [float(k in c) for k in names])
        tot = self.comm.sum_array(np.concatenate([delta, present]))
        m = len(names)
        for k, name in enumerate(names):
            if tot[m + k] > 0.0:
                c[name] = float(before[k] + tot[k])

    # ------------------------------------------------------------------ start
    def initial_state(self) -> State:
        state = super().initial_state()  # the whole flow, on every rank (self.dec is None: serial)
        misses = self.levels.interp_misses  # (of the whole flow's first build: counted once, by rank 0)
        self._partition(state)
        self.rebuild(state)
        state.counters["rebuilds"] -= 1.0  # the serial build of the whole set above is not a step's
        self.levels.interp_misses = misses if self.comm.rank == 0 else 0
        return state

    def prepare(self, state: State) -> None:
        """A checkpoint (the whole flow, on every rank): this rank's particles, then its build."""
        self._partition(state, by_ref=True)
        super().prepare(state)

    def _partition(self, state: State, by_ref: bool = False) -> None:
        pa = state.particles
        n = pa.n_real
        pos = (pa.x_ref if by_ref else pa.x)[:, :n]
        self.dec = rcb(np.ascontiguousarray(pos), self.comm.size)
        owner = self.dec.owner(pos)
        mine = owner == self.comm.rank
        counts = np.bincount(owner, minlength=self.comm.size)
        if (counts == 0).any():
            empty = np.flatnonzero(counts == 0).tolist()
            raise ConfigError(f"mpiexec -n {self.comm.size}: rank(s) {empty} would get no particle ({n} particles in "
                              "all); run on fewer ranks", "mpiexec")
        pa.keep(mine)
        pa.n_ghost = pa.n_halo = 0
        self.nl = None  # the whole set's list: no pair counts of this rank's particles
        self.n_global = n
        if self.levels.refined:  # from now on adapt asks the other ranks too
            self.levels.set_peers(Peers(self.comm))

    # ------------------------------------------------------------------ builds
    def any_rank(self, flag: bool) -> bool:
        return self.comm.any(flag)

    def spawn_inlets(self, state: State) -> bool:
        """Every rank spawns the same rows (replicated inlet counters, the ids one process
        gives them); each keeps those in its box."""
        pa = state.particles
        first_new = pa.next_gid
        changed = super().spawn_inlets(state)
        new = pa.gid[: pa.n_real] >= first_new
        if new.any():
            pa.keep(~new | (self.dec.owner(pa.x[:, : pa.n_real]) == self.comm.rank))
        return changed

    def rebuild(self, state: State) -> None:
        """Migration, (re)balance, the cell order, ghosts, halo, neighbour list."""
        if self.dec is None:  # the serial build of the whole initial set
            return super().rebuild(state)
        pa = state.particles
        n = pa.n_real
        self.wrap_periodic(state)
        t0 = time.perf_counter()
        self._maybe_rebalance(pa)
        self._migrate(pa, state)
        self.halo.seconds["migration"] = self.halo.seconds.get("migration", 0.0) + time.perf_counter() - t0
        n = pa.n_real
        pa.x_ref[:, :n] = pa.x[:, :n]
        self.bc.wall_t_build = self.bc.wall_t = float(state.t)
        self._sort(pa)
        self._build(pa)
        state.counters["rebuilds"] = state.counters.get("rebuilds", 0.0) + 1
        self.n_global = int(self.comm.sum_array(np.array([float(n)]))[0])

    def _maybe_rebalance(self, pa) -> None:
        """New boxes from the pair counts of the last list when the load has drifted."""
        n = pa.n_real
        nl = self.nl
        # the pairs of each particle's row in the last list (the particles since then, which
        # outlets and inlets removed and added, are off by a few: a load estimate only)
        rows = 0 if nl is None else min(n, nl.ptr.size - 1)
        pairs = np.ones(n)
        pairs[:rows] += np.diff(nl.ptr[: rows + 1]) if rows else 0.0
        loads = self.comm.sum_array(np.eye(self.comm.size)[self.comm.rank] * pairs.sum())
        if loads.max() <= REBALANCE_IMBALANCE * loads.mean():
            return
        self.dec = rcb(np.ascontiguousarray(pa.x[:, :n]), self.comm.size, weight=pairs, comm=self.comm)
        self.rebalances += 1

    def _history_columns(self, state, pa):
        """Dual time's BDF2 history (Psi^{n-1}, stored by particle id in the case state) as
        per-particle fields of the current particles, to travel with them; None without one."""
        return history_columns(state.case_state, pa.gid[: pa.n_real])

    def _migrate(self, pa, state=None) -> None:
        """Send the particles outside this rank's box to their owners (with their BDF2 history)."""
        comm = self.comm
        n = pa.n_real
        hist = self._history_columns(state, pa) if state is not None else None
        owner = self.dec.owner(pa.x[:, :n])
        leave = owner != comm.rank
        counts = np.bincount(owner[leave], minlength=comm.size).astype(np.int64)
        got = comm.alltoall_counts(counts)
        if not (counts.any() or got.any()):
            return
        # the history travels as extra columns of the records (gids exact in float64)
        extra = {} if hist is None else {k: np.atleast_2d(v).astype(float) for k, v in hist.items()}
        arrays = {f: getattr(pa, f) for f in _MIGRATE}
        sends = {int(q): pack({**arrays, **extra}, np.flatnonzero(owner == q)) for q in np.flatnonzero(counts)}
        per = sum(ncomp(arr) for arr in arrays.values()) + sum(v.shape[0] for v in extra.values())
        recv = {int(r): int(c) for r, c in enumerate(got) if c}
        msgs = comm.exchange(sends, {r: c * per for r, c in recv.items()}, tag=21)
        pa.keep(~leave)
        n_kept = pa.n_real
        pa.ensure_capacity(n_kept + int(got.sum()))
        arrays = {f: getattr(pa, f) for f in _MIGRATE}  # (ensure_capacity may have replaced them)
        extra = {k: np.concatenate([v[:, ~leave], np.zeros((v.shape[0], int(got.sum())))], axis=1)
                 for k, v in extra.items()}
        a = n_kept
        for r, c in recv.items():
            unpack({**arrays, **extra}, msgs[r], a, c)
            a += c
        pa.n_real = a
        pa.n_ghost = pa.n_halo = 0
        for k, v in extra.items():  # the history now indexed like this rank's particles
            state.case_state[k] = v[0].astype(np.int64) if k == HISTORY_PREFIX + "gid" else np.ascontiguousarray(v)

    def exchange_halo(self, pa, what: str, arrays=None) -> None:
        if self.dec is None:
            return
        if what == "build":
            r_halo = KAPPA * self.comm.max(float(pa.real("h").max(initial=0.0))) + self.skin
            n_local = pa.n_ghost
            self.halo.build(pa, r_halo)
            # the wall of each halo ghost (the wall loads of named groups read it), from its owner
            wall = np.full(pa.capacity, -1.0)
            info = self.bc.info
            if "wall" in info:
                wall[pa.n_real: pa.n_real + n_local] = info["wall"]
                self.halo.refresh({"wall": wall}, "build", tag=13)
                info["wall"] = wall[pa.n_real: pa.n_real + pa.n_ghost].astype(np.int64)
            if self.bc.gv is not None:
                self._halo_viscous_maps(pa, n_local)
            self.levels.set_peers(None, halo_reals=self.halo.reals)
        elif what == "donors":  # refinement: the fields interpolation and the dormant tiling read
            if arrays is None:
                arrays = {f: getattr(pa, f) for f in ("x", "w", "rho", "v")}
            self.halo.refresh(arrays, "donors", tag=33)
        elif what == "state":
            self.halo.refresh({f: getattr(pa, f) for f in ("x", "v", "v0", "w", "rho", "p")}, "state", tag=31)
        else:
            wk = self.work
            arrays = {"grad_rho": wk.grad_rho, "grad_v": wk.grad_v, "v0": pa.v0}
            if self.grad_corr:
                arrays.update(b=wk.b, shepard_nb=wk.shepard_nb)
            self.halo.refresh(arrays, "gradients", tag=32)

    def _halo_viscous_maps(self, pa, n_local) -> None:
        """No-slip walls: the viscous pass reads a ghost's velocity as B_g v_src (``bc.gv``,
        ``src``). A halo entry has its source on another rank but its own velocity v_g = A_g v_src
        (A orthogonal): its map is B_g A_g^T applied to itself (the identity for a real), sent by
        its owner at each build."""
        dim, n = pa.dim, pa.n_real
        maps = np.zeros((dim, dim, pa.capacity))
        maps[:, :, :n] = np.eye(dim)[:, :, None]
        g = slice(n, n + n_local)
        maps[:, :, g] = np.einsum("abn,cbn->acn", self.bc.gv, pa.ga[:, :, g])
        self.halo.refresh({"gv": maps}, "build", tag=14)
        hal = slice(n + n_local, n + pa.n_ghost)
        self.bc.gv = np.ascontiguousarray(np.concatenate([self.bc.gv, maps[:, :, hal]], axis=2))
        pa.src[hal] = np.arange(hal.start, hal.stop)

    # ------------------------------------------------------------------ outputs
    def summary(self, state: State) -> dict:
        """The one-process summary (of the gathered flow) plus ``rebalances``: how often the
        boxes were recomputed from the pair counts, and under dual time ``migration_builds``:
        the builds that only moved particles to their rank (not in ``rebuilds``)."""
        out = super().summary(state)
        out["n_ghosts"] = int(self.n_ghosts_global)  # the gathered flow has none: every rank's own
        out["rebalances"] = int(self.rebalances)
        if self.dual is not None:
            out["migration_builds"] = int(self.migration_builds)
        return out

    def gathered(self, state: State) -> State | None:
        """The whole flow on rank 0 (particles in the order of their ids, by level first), None elsewhere: what
        the outputs (snapshots, checkpoint, summary) read. Collective."""
        pa = state.particles
        hist = history_of(state.case_state)
        # the wall and periodic ghosts of every rank (not the halo: other ranks' particles)
        self.n_ghosts_global = int(self.comm.sum_array(np.array([float(pa.n_ghost - pa.n_halo)]))[0])
        parts = self.comm.gather((pa.to_dict(), hist))
        if self.comm.rank != 0:
            return None
        hists = [h for _, h in parts]
        parts = [d for d, _ in parts]
        case_state = dict(state.case_state)
        for k in hists[0]:  # dual time's history, per particle id: all ranks' entries
            case_state[k] = np.concatenate([h[k] for h in hists], axis=-1)
        n = sum(int(d["_meta"][1]) for d in parts)
        out = {}
        for name in parts[0]:
            if name == "_meta":
                continue
            out[name] = np.concatenate([d[name] for d in parts], axis=-1)
        # by id; with HAPR by level first, its dormant mothers last (the order a build requires:
        # a resume on any number of ranks starts from it)
        order = np.lexsort((out["gid"], out["kind"] == DORMANT, out["level"]))
        out = {k: v[..., order] for k, v in out.items()}
        out["_meta"] = np.array([pa.dim, n, pa.next_gid], dtype=np.int64)
        full = ParticleArrays.from_dict(out)
        return State(particles=full, t=state.t, step=state.step, case_state=case_state,
                     counters=state.counters)


def _counts(c: dict, names):
    """(values, present flags) of the counters ``names``: a snapshot for :meth:`DistributedSolver._sum_counters`."""
    return np.array([c.get(k, 0.0) for k in names]), np.array([float(k in c) for k in names])
