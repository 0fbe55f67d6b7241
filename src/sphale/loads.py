r"""Loads on named wall groups: the force and torque the fluid exerts on each (forces.csv).

A wall acts on the fluid through its ghost pairs only. The force of group G on the fluid is the
momentum rate that the (fluid i, ghost j of G) pairs give the fluid, the solver's own flux loop
run over those entries of its neighbour list with the gradients and ghosts of the current state
(``jet_plate.plate_load`` is the plate's):

.. math:: F_{G\to f} = \sum_i \sum_{j\in G} \omega_i\omega_j\, p^*_{ij}\, \nabla W_{ij} ,\qquad
          F_{f\to G} = -F_{G\to f}, \qquad
          T_{f\to G} = -\sum_i (x_i - c) \times \dot{(mv)}_{i,G}

(a wall pair carries no mass flux; each pair force acts along the line through x_i and its
mirror, so x_i is as good a lever arm as the wall point). In 2D the torque is its z component,
about the group's ``torque_point`` c (unset: a moving group's rotation centre, else the origin),
per metre of span; in 3D the force has three components and the torque is the vector
(tx, ty, tz). Sampling reads the state only: the gradients go to a private work set and the
ghosts are restored (tests/cases/test_curved_walls.py). Runs at the sampling interval of
probes.csv, never inside a step: without a named group it costs nothing.
"""
from __future__ import annotations

import weakref

import numpy as np

from ._numba import njit
from .boundaries import numbered_walls
from .fluxes.sph_ale import interact_sph_ale_batched, interact_sph_ale_pairs, restrict_correction, \
    update_sph_ale_rates, flux_columns
from .kernels import KAPPA
from .neighbours import NeighbourList, plan_blocks
from .particles.arrays import FLUID, GHOST_WALL
from .solver import FULL_SUPPORT

FORCE_COMPONENTS = ("fx", "fy", "torque")
FORCE_COMPONENTS_3D = ("fx", "fy", "fz", "tx", "ty", "tz")


def force_components(dim: int) -> tuple:
    """The components of one group's load: (fx, fy, torque) in 2D, (fx, fy, fz, tx, ty, tz) in 3D."""
    return FORCE_COMPONENTS if dim == 2 else FORCE_COMPONENTS_3D


def wall_groups(bnd, dim=None):
    """Named groups: (name, wall indices as make_ghosts numbers them, torque point), in the order the
    names first appear (plane and segment walls first, then the curved ones)."""
    out = {}
    walls = numbered_walls(bnd)
    for k, wl in enumerate(walls):
        name = getattr(wl, "name", None)
        if name is None:
            continue
        ent = out.setdefault(name, [[], None])
        ent[0].append(k)
        tp = getattr(wl, "torque_point", None)
        if tp is None and getattr(wl, "motion", None) is not None:
            tp = wl.motion.center
        if ent[1] is None and tp is not None:
            ent[1] = np.asarray(tp, float)
    if dim is None:  # (a 3D surface has faces, a plane wall its point)
        dim = 3 if any(hasattr(wl, "faces") for wl in walls) else \
            walls[0].point.size if walls and hasattr(walls[0], "point") else 2
    return [(name, np.array(idx, np.int64), np.zeros(dim) if tp is None else tp) for name, (idx, tp) in out.items()]


def force_columns(groups, dim: int = 2):
    """The forces.csv columns after ``t``: NAME_fx, NAME_fy, NAME_torque per group (2D);
    NAME_fx, NAME_fy, NAME_fz, NAME_tx, NAME_ty, NAME_tz (3D)."""
    return [f"{name}_{c}" for name, _, _ in groups for c in force_components(dim)]


@njit
def _group_entries(ptr, idx, kind, n_real, member, out_ptr, out_idx):
    """The (fluid i, wall ghost j with member[j - n_real]) entries of a half list."""
    c = 0
    for i in range(n_real):
        out_ptr[i] = c
        if kind[i] != FLUID:
            continue
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            if j >= n_real and kind[j] == GHOST_WALL and member[j - n_real]:
                out_idx[c] = j
                c += 1
    out_ptr[n_real] = c
    return c


#: per solver: a private Work, and per set of groups its neighbour list, sub-lists and blocks (a
#: case may sample a subset of the groups that forces.csv samples)
_SCRATCH = weakref.WeakKeyDictionary()


def wall_loads(state, solver, groups) -> np.ndarray:
    """(n_groups, 3) array: fx, fy, torque of the fluid on each group (2D); (n_groups, 6): fx, fy,
    fz, tx, ty, tz (3D); module docstring."""
    pa = state.particles
    n, ng = pa.n_real, pa.n_ghost
    out = np.zeros((len(groups), len(force_components(solver.dim))))
    nl = solver.pairs
    per_solver = _SCRATCH.setdefault(solver, {"work": None})
    key = tuple((name, tuple(np.asarray(idx_g).tolist())) for name, idx_g, _ in groups)
    sc = per_solver.get(key)
    if sc is None or sc["nl"] is not nl:
        wall_of = solver.bc.info.get("wall", np.full(ng, -1, np.int64))
        subs = []
        for _, idx_g, _ in groups:
            member = np.isin(wall_of, idx_g)
            ptr = np.empty(n + 1, dtype=nl.ptr.dtype)
            idx = np.empty(int(nl.ptr[n]), dtype=nl.idx.dtype)
            m = _group_entries(nl.ptr, nl.idx, pa.kind, n, member, ptr, idx)
            sub = NeighbourList(ptr, idx[:m].copy(), n, nl.n_total, nl.skin, True)
            subs.append((sub, plan_blocks(sub)))
        sc = per_solver[key] = {"nl": nl, "subs": subs}
    distributed = getattr(solver, "comm", None) is not None  # every rank takes part in the exchanges
    if not any(sub.n_pairs for sub, _ in sc["subs"]) and not distributed:
        return out
    if per_solver["work"] is None or per_solver["work"].shepard.size < pa.capacity:
        per_solver["work"] = type(solver.work).allocate(solver.dim, pa.capacity, 1)
    wk = per_solver["work"]
    if getattr(solver, "curved", None):
        # the curved mirrors at this state's positions and the bodies' pose at state.t (a step keeps
        # those of its start; the next step recomputes them from the same state, whatever they hold)
        solver.bc.wall_t = float(state.t)
        solver.bc.refresh_curved(pa)
    g = slice(n, n + ng)
    ghost_fields = (pa.x, pa.v, pa.v0, pa.w, pa.rho, pa.p, pa.h)
    saved = [a[..., g].copy() for a in ghost_fields]
    own = solver.work
    solver.work = wk
    try:
        solver.sync_ghosts(pa)
        solver.exchange_halo(pa, "state")  # a distributed run: the halo at this state
        solver.gradients(pa)
        if solver.grad_corr:
            restrict_correction(n, wk.shepard, wk.shepard_nb, FULL_SUPPORT)
        solver.exchange_halo(pa, "gradients")
        for k, (sub, bl) in enumerate(sc["subs"]):
            if sub.n_pairs == 0:
                continue
            buf = wk.buffer(bl.n_rows, flux_columns(solver.dim))
            if solver.batched:
                interact_sph_ale_batched(n, solver.kid, solver.low_dissipation, KAPPA, pa.x, pa.h, pa.w, pa.rho,
                                          pa.v, pa.v0, pa.kind, wk.grad_rho, wk.grad_v, sub.ptr, sub.idx, bl.start,
                                          bl.off, solver.rho0, solver.c0, solver.p0, solver.eta, buf)
            else:
                interact_sph_ale_pairs(n, solver.kid, solver.rs_id, solver.lim_id, solver.grad_corr, KAPPA, pa.x,
                                        pa.h, pa.w, pa.rho, pa.v, pa.v0, pa.kind, wk.grad_rho, wk.grad_v, wk.b,
                                        wk.shepard_nb, sub.ptr, sub.idx, bl.start, bl.off, solver.rho0, solver.c0,
                                        solver.gamma, solver.p0, solver.eta, buf)
            kk = wk.k
            kk["mv"][0][:, :n] = 0.0
            update_sph_ale_rates(n, pa.kind, pa.w, pa.rho, pa.v0, np.zeros(solver.dim), bl.start, bl.off,
                                  bl.first, buf, kk["w"][0, 0], kk["m"][0, 0], kk["mv"][0], wk.m_in[0], kk["x"][0])
            dmv = kk["mv"][0][:, :n]
            c = groups[k][2]
            if solver.dim == 2:
                out[k, 0] = -float(dmv[0].sum())
                out[k, 1] = -float(dmv[1].sum())
                out[k, 2] = -float(((pa.x[0, :n] - c[0]) * dmv[1] - (pa.x[1, :n] - c[1]) * dmv[0]).sum())
            else:
                out[k, :3] = -dmv.sum(axis=1)
                out[k, 3:] = -np.cross(pa.x[:, :n] - c[:, None], dmv, axis=0).sum(axis=1)
    finally:
        solver.work = own
        for a, old in zip(ghost_fields, saved):
            a[..., g] = old
    return solver.allreduce(out) if distributed else out
