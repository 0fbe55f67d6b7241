r"""Dual-time stepping (DTS): implicit physical step solved by pseudo-time marching.

Backward Euler in physical time (docs/method.md, "Dual-time stepping"),

.. math:: F_n(\Psi) = \Psi - \Psi^n - \Delta t\, R(\Psi) = 0, \qquad R = -\mathcal{H},

is solved by explicit iterations in pseudo-time with a local pseudo-step per particle
and the point-implicit treatment of the physical term (Jameson 1991):

.. math:: \Psi^{(m+1)} = \Psi^{(m)} + \Delta\tau_i \Big[R(\Psi^{(m)}) - \frac{\Psi^{(m)} - \Psi^n}{\Delta t}\Big],
          \qquad \Delta\tau_i = \frac{\Delta\tau_{0,i}}{1 + \Delta\tau_{0,i}/\Delta t},
          \qquad \Delta\tau_{0,i} = K^* \frac{h_i}{c_0 + |v_i|},

capped at 0.5 h_i/(c0 + |v_i|), the stability limit of the explicit pseudo-time update.

BDF2 (``dual_time.physical = "bdf2"``, constant dt) replaces the physical term by
:math:`(3\Psi - 4\Psi^n + \Psi^{n-1})/(2\Delta t)`; the first step uses BDF1.
The iterations stop when the residual norm has dropped by ``tol`` relative to its
first value, or is below ``atol``, after at least ``min_iter`` and at most
``max_iter`` iterations, or when they stall below ``FINAL_TOL`` of the first value
(``stall``); ``fixed_iterations`` reproduces the thesis' fixed M*. A step whose
residual fell below ``FINAL_TOL`` ends with the conservative update
:math:`\Psi = \Psi^n + \Delta t R(\Psi^{(M)})` (BDF2: its analogue), one that did not
with a last pseudo-step. Psi^{n-1} of BDF2 is matched by particle id across rebuilds,
inlets and outlets. Positions and volumes are iterated with the state; the inlet buffer
is explicit (its particles move at their imposed velocity, frozen during the iterations);
the motion correction is frozen over the step by default (``dual_time.motion``).

References: Jameson (1991), AIAA paper 91-1596, doi:10.2514/6.1991-1596.
"""
from __future__ import annotations

import math

import numpy as np

from .._numba import njit, pnjit, prange
from ..config.schema import ConfigError
from ..particles.arrays import FLUID, HYBRID
from ..physics.variables import primitives_of

#: largest stable pseudo-step, in units of h / (c0 + |v|), of the explicit pseudo-time update
DTAU_MAX = 0.5
#: default dual_time.tol of the pseudo-time iterations (and of Newton finishing their steps), and
#: of Newton-Krylov alone
PSEUDO_TOL = 1e-2
NK_TOL = 5e-2
#: default dual_time.max_iter of the pseudo-time iterations
PSEUDO_MAX_ITER = 50
#: dual_time.solver = "auto": Newton-Krylov alone above this K_CFL (docs/validation.md)
AUTO_NEWTON_CFL = 2.0
#: Newton-Krylov gives up (the step is halved) after two Newton steps that kept more than this
#: share of the residual, while still above FINAL_TOL of the first one
NK_STAGNATION = 0.5
#: Newton-Krylov's default budget of residual evaluations per step, per unit of K_CFL
NK_EVALS_PER_CFL = 20.0
#: the stall test compares the residual with its value this many iterations earlier
STALL_WINDOW = 5
#: an unconverged step still ends with the conservative update when its residual fell this far
FINAL_TOL = 0.1
#: a step that ends far from converged is redone as two half steps, at most this deep
DTS_MAX_HALVINGS = 2
#: the fields a step's redo restores
_SAVED = ("x", "w", "m", "mv", "v", "rho", "p", "v0")


@njit(inline="always")
def _bdf_target(c, i, y_n, y_nm1, bdf2):
    # physical term: (Psi - target) * coef / dt  with BDF1: target = Psi^n, coef = 1;
    # BDF2: (3 Psi - 4 Psi^n + Psi^{n-1}) / 2 = 1.5 (Psi - (4 Psi^n - Psi^{n-1})/3)
    if bdf2:
        return (4.0 * y_n[c, i] - y_nm1[c, i]) / 3.0
    return y_n[c, i]


@njit(inline="always")
def _residual(c, i, y, y_n, y_nm1, k, inv_dt_eff, bdf2):
    """F = R - (Psi - target) coef/dt of component c of particle i (the implicit step's residual)."""
    return k[0, c, i] - (y[c, i] - _bdf_target(c, i, y_n, y_nm1, bdf2)) * inv_dt_eff


@njit(inline="always")
def _update_field(i, mode, y, y_n, y_nm1, k, dtau, inv_dt_eff, bdf2, scale, acc):
    """mode 0: residual only; 1: pseudo-time update; 2: final (conservative) physical update.

    Returns the accumulated squared scaled residual F/dt = R - (Psi - target) coef/dt.
    """
    for c in range(y.shape[0]):
        f = _residual(c, i, y, y_n, y_nm1, k, inv_dt_eff, bdf2)
        if mode == 1:
            y[c, i] += dtau * f
        elif mode == 2:
            y[c, i] = _bdf_target(c, i, y_n, y_nm1, bdf2) + k[0, c, i] / inv_dt_eff
        acc += (f * scale) ** 2
    return acc


@pnjit(size_arg="n")
def _pseudo_step(n, mode, kind, h, c0, k_pseudo, dt, bdf2, x, w, m, mv, x_n, w_n, m_n, mv_n, x_nm1, w_nm1, m_nm1,
                 mv_nm1, k_x, k_w, k_m, k_mv, rho, v, v0, p, motion_id, rho0, gamma, p0, res):
    """Residual (mode 0), pseudo-time iteration (1) or final update (2) of every real particle.

    res[i] = the squared scaled residual of particle i before the update.
    """
    dim = x.shape[0]
    coef = 1.5 if bdf2 else 1.0
    inv_dt_eff = coef / dt
    for i in prange(n):
        if kind[i] != FLUID:
            # explicit inlet buffer: imposed motion over the whole physical step
            if mode != 0:
                for a in range(dim):
                    x[a, i] = x_n[a, i] + dt * v0[a, i]
            res[i] = 0.0
            continue
        speed = 0.0
        for a in range(dim):
            speed += v[a, i] * v[a, i]
        dtau0 = k_pseudo * h[i] / (c0 + math.sqrt(speed))
        dtau = dtau0 / (1.0 + dtau0 * inv_dt_eff)
        # stability of the explicit pseudo-time update itself (measured: 0.83 h/c diverges)
        cap = DTAU_MAX * h[i] / (c0 + math.sqrt(speed))
        if dtau > cap:
            dtau = cap
        acc = 0.0
        mi = m[0, i]
        _update_field(i, mode, x, x_n, x_nm1, k_x, dtau, inv_dt_eff, bdf2, 0.0, 0.0)
        acc = _update_field(i, mode, w, w_n, w_nm1, k_w, dtau, inv_dt_eff, bdf2, 0.0, acc)
        acc = _update_field(i, mode, m, m_n, m_nm1, k_m, dtau, inv_dt_eff, bdf2, h[i] / (c0 * mi), acc)
        acc = _update_field(i, mode, mv, mv_n, mv_nm1, k_mv, dtau, inv_dt_eff, bdf2, h[i] / (c0 * c0 * mi), acc)
        res[i] = acc
        if mode != 0:
            primitives_of(i, kind, w[0], m[0], mv, rho, v, v0, p, motion_id, rho0, c0, gamma, p0)


@pnjit(size_arg="n")
def _nk_set_state(n, kind, z, h, c0, x_n, w_n, m_n, mv_n, x, w, m, mv):
    """Newton-Krylov: Psi = Psi^n + S z of the fluid, S = (h, w^n, m^n, c0 m^n) (z: (2 dim + 2, n))."""
    dim = x.shape[0]
    for i in prange(n):
        if kind[i] != FLUID:
            continue
        for a in range(dim):
            x[a, i] = x_n[a, i] + h[i] * z[a, i]
            mv[a, i] = mv_n[a, i] + c0 * m_n[0, i] * z[dim + 2 + a, i]
        w[0, i] = w_n[0, i] * (1.0 + z[dim, i])
        m[0, i] = m_n[0, i] * (1.0 + z[dim + 1, i])


@pnjit(size_arg="n")
def _nk_residual(n, kind, h, c0, dt, bdf2, x, w, m, mv, x_n, w_n, m_n, mv_n, x_nm1, w_nm1, m_nm1, mv_nm1,
                 k_x, k_w, k_m, k_mv, g):
    """Newton-Krylov: G = -F S' of the fluid, F = R - (Psi - target) coef/dt, S' = (1/c0, h/(c0 w^n),
    h/(c0 m^n), h/(c0^2 m^n)); 0 for the other particles."""
    dim = x.shape[0]
    inv = (1.5 if bdf2 else 1.0) / dt
    for i in prange(n):
        if kind[i] != FLUID:
            for c in range(2 * dim + 2):
                g[c, i] = 0.0
            continue
        for a in range(dim):
            g[a, i] = -_residual(a, i, x, x_n, x_nm1, k_x, inv, bdf2) / c0
            g[dim + 2 + a, i] = -_residual(a, i, mv, mv_n, mv_nm1, k_mv, inv, bdf2) * h[i] / (c0 * c0 * m_n[0, i])
        g[dim, i] = -_residual(0, i, w, w_n, w_nm1, k_w, inv, bdf2) * h[i] / (c0 * w_n[0, i])
        g[dim + 1, i] = -_residual(0, i, m, m_n, m_nm1, k_m, inv, bdf2) * h[i] / (c0 * m_n[0, i])


_BLAS = []


def _blas_controller():
    """threadpoolctl's controller of the loaded BLAS, made once (inspecting the libraries costs)."""
    if not _BLAS:
        from threadpoolctl import ThreadpoolController

        _BLAS.append(ThreadpoolController())
    return _BLAS[0]


def history_index(prev_gid, gid):
    """(src, found): for each id of ``gid``, its column in the BDF2 history's ids ``prev_gid``
    and whether it is there (a particle born since the last step is not)."""
    order = np.argsort(prev_gid, kind="stable")
    pos = np.searchsorted(prev_gid[order], gid).clip(0, max(prev_gid.size - 1, 0))
    src = order[pos]
    found = prev_gid[src] == gid if prev_gid.size else np.zeros(gid.size, bool)
    return src, found


class DualTime:
    """The pseudo-time loop of one physical step, driven by a :class:`~sphale.solver.Solver`."""

    def __init__(self, cfg):
        d = cfg.dual_time
        self.max_iter = int(d.max_iter) if d.max_iter is not None else PSEUDO_MAX_ITER
        self.min_iter = int(d.min_iter)
        self.atol = float(d.atol)
        self.k_pseudo = float(d.k_pseudo)
        self.fixed = d.fixed_iterations
        self.bdf2 = d.physical == "bdf2"
        self.predictor = bool(d.predictor)
        self.stall = float(d.stall)
        self.freeze_motion = d.motion == "frozen"
        # dual_time.solver "auto": pseudo-time iterations up to AUTO_NEWTON_CFL, a step they do
        # not converge finished by Newton-Krylov; Newton-Krylov alone above
        cfl = float(cfg.time.cfl) if getattr(cfg, "time", None) is not None and cfg.time.cfl else 1.0
        # (not with HAPR: its hybrids are blended after each evaluation, which Newton cannot linearise)
        auto = d.solver == "auto" and getattr(cfg, "refinement", None) is None and self.fixed is None
        self.newton = d.solver == "newton_krylov" or (auto and cfl > AUTO_NEWTON_CFL)
        self.fallback = auto and not self.newton
        if self.newton and getattr(cfg, "refinement", None) is not None:
            raise ConfigError("bad value for dual_time.solver = 'newton_krylov' with [refinement]: HAPR's hybrids "
                              "are blended after each residual evaluation, which a Newton step cannot linearise; "
                              "use dual_time.solver = 'pseudo_time'", "dual_time.solver")
        # Newton alone (K_CFL > 2) solves each step to 5 % of its first residual: 0.01 took 1.34 x
        # the residual evaluations (B/30 jet, K_CFL 5: docs/validation.md, "Large K_CFL")
        self.tol = float(d.tol) if d.tol is not None else (NK_TOL if self.newton else PSEUDO_TOL)
        # Newton's budget of residual evaluations: its GMRES iterations grow with dt c0/h
        self.max_iter_nk = int(d.max_iter) if d.max_iter is not None else max(PSEUDO_MAX_ITER,
                                                                               int(NK_EVALS_PER_CFL * cfl))
        # with Newton in the loop (auto, newton_krylov), a step still unconverged is redone in
        # halves like one far from converged; the pseudo-time iterations alone accept a step
        # that stalled below FINAL_TOL (HAPR-DTS was validated so)
        self.halve_unconverged = self.newton or self.fallback
        self.krylov = int(d.krylov)
        self.eta = float(d.eta)
        self._used_bdf2 = False
        self._hist_dm = 0.0

    def converged(self, m_iter, r, r0, history=()) -> bool:
        """Stop: fixed count, or tolerance / floor / maximum count / stall (see the module doc)."""
        if self.fixed is not None:
            return m_iter >= self.fixed
        if m_iter < max(self.min_iter, 1):
            return False
        if r <= self.tol * r0 or r <= self.atol or m_iter >= self.max_iter:
            return True
        # stalled close to the tolerance: limiter switches and the free surface can leave a
        # residual floor that more iterations only circle around; they would cost without
        # improving the step (which still ends with the conservative update: r <= FINAL_TOL r0)
        return (self.stall > 0.0 and len(history) > 2 * STALL_WINDOW and r <= FINAL_TOL * r0
                and r > self.stall * history[-1 - STALL_WINDOW])

    def step(self, solver, state, dt):
        """Advance ``state`` by dt; returns (iterations, final relative residual, converged)."""
        pa = state.particles
        n = pa.n_real
        wk = solver.work
        fields = solver.conserved_fields(pa)
        cs = state.case_state
        # BDF2 needs Psi^{n-1} at the same dt, matched by particle id: the order changes at
        # every rebuild and the inlet and outlets change the set; a particle born since the
        # last step has none (seed_born below)
        have_prev = (self.bdf2 and state.counters.get("dts_prev_valid", 0.0) == 1.0
                     and state.counters.get("dts_prev_dt", 0.0) == dt and "_dts_prev_gid" in cs)
        for name, arr in fields.items():
            wk.y0[name][:, :n] = arr[:, :n]
        fl = pa.kind[:n] == FLUID
        # HAPR's hybrids are blended with the other level's interpolation after each update; when
        # the blended iterate itself was pseudo-stepped, its residual at the fixed point,
        # (1 - chi)(Psi - Psi_interp)/(chi dtau), held all of the residual left (box jet B/10:
        # every step unconverged). The norm is the material particles' residual, as validated.
        hybrids = np.flatnonzero(fl & (pa.role[:n] == HYBRID))
        n_fluid_here = int(fl.sum()) - hybrids.size
        # the material particles, whose mass the balance counts (mass_increment)
        mat = fl.copy()
        mat[hybrids] = False
        y_nm1 = wk.y_prev
        if have_prev:
            src, found = history_index(cs["_dts_prev_gid"], pa.gid[:n])
            for name in fields:
                y_nm1[name][:, :n] = np.where(found, cs["_dts_prev_" + name][:, src], wk.y0[name][:, :n])
            # (4 m^n - m^{n-1})/3 = m^n + (m^n - m^{n-1})/3: the history part of the mass update
            self._hist_dm = float((wk.y0["m"][0, :n][mat] - y_nm1["m"][0, :n][mat]).sum())
            born = np.flatnonzero(fl & ~found)
        else:
            y_nm1 = wk.y0
            self._hist_dm = 0.0
            born = np.zeros(0, np.int64)

        def seed_born():
            # a fluid particle with no Psi^{n-1} (born since the last step: an inlet row become
            # fluid, a HAPR guard become hybrid or material) takes x^{n-1} = x^n - dt v0(Psi^n),
            # once the first evaluation gave v0: with x^{n-1} = x^n, BDF2's (4 x^n - x^n)/3 +
            # (2/3) dt v0 moved it two thirds of a step, which lost 8 % of the head where
            # daughters become hybrids (HAPR-DTS with the motion correction, B/10 -> B/20). Its
            # w, m, mv keep Psi^{n-1} = Psi^n: sum_i (m_i^n - m_i^{n-1}) then still telescopes, so
            # mass and momentum stay conserved to round-off (seeded from R as well, the same jet
            # gained nothing: e_cp 0.0052 against 0.0049)
            if born.size:
                y_nm1["x"][:, born] = wk.y0["x"][:, born] - dt * wk.k["x"][0][:, born]
        r0 = None
        r = 0.0
        m_iter = 0

        # a hybrid's own SPH state, iterated like a material particle's and blended after each
        # update (refinement/hapr.py): psi = chi psi_own + (1 - chi) psi_interp with psi_own =
        # psi^n + dt R(psi) at convergence, as a Runge-Kutta stage blends psi^n + dt sum(a k). The
        # blended iterate updated in place instead converges to (1 - chi)(psi - psi_interp) =
        # chi dtau F: its own share scaled by dtau/dt (not the head loss of the hybrid band, which
        # was seed_born's: docs/validation.md)
        own = (pa.m[hybrids].copy(), pa.mv[:, hybrids].copy()) if hybrids.size else None

        def sweep(mode):
            k = wk.k
            if mode != 0:
                solver.levels.state_changed()  # (refinement: the interpolated particles follow)
            if own is not None:
                if mode == 0:
                    blended = (pa.m[hybrids].copy(), pa.mv[:, hybrids].copy())
                pa.m[hybrids], pa.mv[:, hybrids] = own
            _pseudo_step(n, mode, pa.kind, pa.h, solver.c0, self.k_pseudo, dt, have_prev, pa.x, pa.w[None, :],
                         pa.m[None, :], pa.mv, wk.y0["x"], wk.y0["w"], wk.y0["m"], wk.y0["mv"], y_nm1["x"],
                         y_nm1["w"], y_nm1["m"], y_nm1["mv"], k["x"], k["w"], k["m"], k["mv"], pa.rho, pa.v,
                         pa.v0, pa.p, solver.motion_id, solver.rho0, solver.gamma, solver.p0, wk.res)
            if own is not None:
                if mode == 0:  # the iterate unchanged: blended as it was
                    pa.m[hybrids], pa.mv[:, hybrids] = blended
                else:  # the own state updated; the next evaluation's refresh blends it
                    own[0][:], own[1][:] = pa.m[hybrids], pa.mv[:, hybrids]
            wk.res[hybrids] = 0.0  # out of the norm (exact, where a difference of sums would cancel)
            # (a distributed run: the sum and the count of all ranks; one process: as they are)
            tot = solver.allreduce(np.array([float(wk.res[:n].sum()), float(n_fluid_here)]))
            return math.sqrt(float(tot[0]) / max(float(tot[1]), 1.0))

        if self.newton:
            m_iter, r, r0 = self._newton_krylov(solver, pa, n, dt, have_prev, y_nm1, sweep, seed=seed_born)
            if math.isfinite(r):
                # as the pseudo-time loop ends: the conservative update where it converged
                sweep(2 if r <= max(FINAL_TOL * r0, self.atol) else 1)
            return self._finish(solver, state, fields, m_iter, r, r0, have_prev, dt)
        # the explicit Euler predictor is stable up to about the acoustic CFL only
        h_min = solver.allreduce(float(pa.real("h").min(initial=np.inf)), "min")
        predictor = self.predictor and self.fixed is None and dt * solver.c0 <= h_min * 1.000001
        history = []
        solver.freeze_motion = False
        while True:
            solver.refresh_if_moved(pa)
            solver.rates(pa, 0)
            # motion correction frozen after the first iterate: a smooth, fixed transport-velocity
            # correction over the step, which the pseudo-iterations converge with
            solver.freeze_motion = self.freeze_motion
            if r0 is None:
                seed_born()
            r = sweep(0)  # residual of the current iterate
            m_iter += 1
            history.append(r)
            if not math.isfinite(r):
                break  # diverged: the caller redoes the step smaller, or reports the failure
            if r0 is None:
                # first iterate Psi^n: its residual is the step's rate, the reference of the
                # relative tolerance; an explicit predictor Psi^n + dt R(Psi^n) starts the
                # iterations closer to the implicit solution at no extra residual evaluation
                r0 = max(r, 1e-300)
                if predictor:
                    sweep(2)
                    continue
            if self.converged(m_iter, r, r0, history):
                if self.fallback and r > self.tol * r0 and r > self.atol:
                    # not converged (stalled or out of iterations): Newton-Krylov from this
                    # iterate, with its own budget, instead of a smaller physical step
                    n_nk, r, _ = self._newton_krylov(solver, pa, n, dt, have_prev, y_nm1, sweep, r0)
                    m_iter += n_nk
                    c = state.counters
                    c["dts_newton_fallbacks"] = c.get("dts_newton_fallbacks", 0.0) + 1.0
                    if math.isfinite(r):
                        sweep(2 if r <= max(FINAL_TOL * r0, self.atol) else 1)
                    break
                if self.fixed is not None or r <= max(FINAL_TOL * r0, self.atol):
                    # last update in physical time, Psi = target + dt R / coef: the pair-antisymmetric
                    # rates then conserve mass and momentum to round-off whatever the pseudo-steps
                    sweep(2)
                else:
                    # not converged: that update would apply the whole residual F at once,
                    # dt/dtau times a pseudo-step (10x at K_CFL 5), and amplify the error left
                    # in the iterate; one more pseudo-step instead (conservation to the residual)
                    sweep(1)
                break
            sweep(1)
        return self._finish(solver, state, fields, m_iter, r, r0, have_prev, dt)

    def _finish(self, solver, state, fields, m_iter, r, r0, have_prev, dt):
        """After the iterations: the BDF2 history for the next step; (iterations, r/r0, ok)."""
        pa = state.particles
        n = pa.n_real
        wk = solver.work
        cs = state.case_state
        solver.freeze_motion = False
        if self.bdf2:
            # stored in the state so that a resumed run continues bit for bit
            for name in fields:
                cs["_dts_prev_" + name] = wk.y0[name][:, :n].copy()
            # only fluid particles carry a history: a HAPR guard or dormant mother of this step
            # that is fluid at the next (a mother back outside its zone, a daughter become
            # hybrid) had interpolated fields here, and (4 Psi^n - Psi^{n-1})/3 from them
            # expanded such a mother to half its density (box jet B/10, blow-up at step 535)
            prev_gid = pa.gid[:n].copy()
            prev_gid[pa.kind[:n] != FLUID] = -1
            cs["_dts_prev_gid"] = prev_gid
            state.counters["dts_prev_dt"] = dt
            state.counters["dts_prev_valid"] = 1.0
        self._used_bdf2 = have_prev
        ok = math.isfinite(r) and (self.fixed is not None or r <= self.tol * r0 or r <= self.atol)
        return m_iter, r / r0, ok

    def _newton_krylov(self, solver, pa, n, dt, bdf2, y_nm1, sweep, r0=None, seed=None):
        """Newton-Krylov (:meth:`_newton_krylov_solve`) with BLAS on one thread: GMRES's dot
        products of a few 1e4 entries, run by OpenBLAS's threads next to Numba's, took 80 % of
        the step (B/15 jet, K_CFL 5: 7.0 -> 1.4 s over 6 steps with one BLAS thread)."""
        with _blas_controller().limit(limits=1, user_api="blas"):
            return self._newton_krylov_solve(solver, pa, n, dt, bdf2, y_nm1, sweep, r0, seed)

    def _newton_krylov_solve(self, solver, pa, n, dt, bdf2, y_nm1, sweep, r0=None, seed=None):
        r"""The implicit step by inexact Newton, the linear solves by GMRES (SciPy), matrix free.

        Unknowns: the fluid's z = (Psi - Psi^n)/S, S = (h, w^n, m^n, c0 m^n) for (x, w, m, mv);
        equations G(z) = -F(Psi) S', S' = (1/c0, h/(c0 w^n), h/(c0 m^n), h/(c0^2 m^n)), so that
        dG/dz = (coef h/(c0 dt)) [I - (dt/coef) dR/dPsi] for every field alike. A Jacobian-vector
        product is one residual evaluation: (G(z + eps u) - G(z))/eps. Each Newton update is
        tested with the pseudo-time loop's norm and halved (one evaluation each) while it raises
        it. From Psi^n, or (r0 given: the pseudo-time iterations did not converge) from the
        current iterate. ``seed()``, called once R(Psi^n) is known, completes BDF2's history
        (DualTime.step). Returns (residual evaluations, r, r0).
        """
        from scipy.sparse.linalg import LinearOperator, gmres

        wk = solver.work
        dim = pa.x.shape[0]
        c0 = solver.c0
        y0, k = wk.y0, wk.k
        # pa's arrays are fetched at each use: a neighbour refresh inside the step can grow them
        nv = 2 * dim + 2
        fl = pa.kind[:n] == FLUID
        inl = np.flatnonzero(~fl)
        pa.x[:, inl] = y0["x"][:, inl] + dt * pa.v0[:, inl]  # the explicit inlet buffer
        g_buf = np.zeros((nv, n))
        count = [0]

        # a distributed run holds the whole vectors of z and G on every rank (``whole_vector``:
        # the ranks' blocks one after the other), so that every rank runs the same GMRES
        def g_of(z):
            _nk_set_state(n, pa.kind, solver.local_part(z).reshape(nv, n), pa.h, c0, y0["x"], y0["w"], y0["m"], y0["mv"], pa.x,
                          pa.w[None, :], pa.m[None, :], pa.mv)
            solver.update_primitives(pa)
            solver.levels.state_changed()
            solver.refresh_if_moved(pa)
            solver.rates(pa, 0)
            solver.freeze_motion = self.freeze_motion
            count[0] += 1
            return g_now()

        def g_now():
            """G of the current state from the rates already evaluated there."""
            _nk_residual(n, pa.kind, pa.h, c0, dt, bdf2, pa.x, pa.w[None, :], pa.m[None, :], pa.mv, y0["x"], y0["w"],
                         y0["m"], y0["mv"], y_nm1["x"], y_nm1["w"], y_nm1["m"], y_nm1["mv"], k["x"], k["w"], k["m"],
                         k["mv"], g_buf)
            return solver.whole_vector(g_buf.ravel().copy())

        def scaled(dx, dw, dm, dmv):
            """z of the state differences (dx, dw, dm, dmv) of the fluid."""
            z = np.zeros((nv, n))
            m_n = y0["m"][0, :n]
            z[:dim] = dx / pa.h[:n]
            z[dim] = dw / y0["w"][0, :n]
            z[dim + 1] = dm / m_n
            z[dim + 2:] = dmv / (c0 * m_n)
            z[:, ~fl] = 0.0
            return solver.whole_vector(z.ravel())

        if r0 is not None:  # from the current iterate
            fields = solver.conserved_fields(pa)
            z = scaled(*(fields[name][:, :n] - y0[name][:, :n] for name in ("x", "w", "m", "mv")))
            g = g_of(z)
            r = sweep(0)
        else:
            z = solver.whole_vector(np.zeros(nv * n))
            g = g_of(z)
            if seed is not None:
                seed()
                g = g_now()
            r0 = max(sweep(0), 1e-300)
            r = r0
            # the first guess: Psi^n extrapolated along the last step (BDF2 history), or at
            # least the positions moved at their transport velocity; kept if it lowers |G|
            if bdf2:
                zp = scaled(*(y0[name][:, :n] - y_nm1[name][:, :n] for name in ("x", "w", "m", "mv")))
            else:
                zero = np.zeros((1, n))
                zp = scaled(dt * pa.v0[:, :n], zero, zero, np.zeros((dim, n)))
            gp = g_of(zp)
            rp = sweep(0)
            if math.isfinite(rp) and float(np.linalg.norm(gp)) < float(np.linalg.norm(g)):
                z, g, r = zp, gp, rp
            else:
                g = g_of(z)
                r = sweep(0)
        budget_total = self.max_iter_nk
        slow = 0
        while r > self.tol * r0 and count[0] < budget_total:
            zn, gn, r_prev = z, g, r
            gnorm = float(np.linalg.norm(gn))

            def matvec(u, zn=zn, gn=gn):
                un = float(np.linalg.norm(u))
                if un == 0.0:
                    return np.zeros_like(u)
                eps = 1e-7 * (1.0 + float(np.linalg.norm(zn))) / un
                return (g_of(zn + eps * u) - gn) / eps

            budget = max(min(self.krylov, budget_total - count[0] - 1), 1)
            a = LinearOperator((z.size, z.size), matvec=matvec, dtype=float)
            du, _ = gmres(a, -gn, rtol=self.eta, atol=0.0, restart=budget, maxiter=1)
            lam = 1.0
            while True:
                z = zn + lam * du
                g = g_of(z)
                r = sweep(0)
                if (r <= r0 * 1e3 and math.isfinite(r) and float(np.linalg.norm(g)) < gnorm) or lam < 0.2 \
                        or count[0] >= budget_total:
                    break
                lam *= 0.5
            if not math.isfinite(r):
                break
            # stagnation far from the tolerance: two Newton steps in a row that did not halve the
            # residual. The step is then redone in halves by the caller; spending the rest of the
            # budget first cost 200 evaluations a step at K_CFL 10 (B/30) for the same outcome
            slow = slow + 1 if r > NK_STAGNATION * r_prev else 0
            if slow >= 2 and r > FINAL_TOL * r0:
                break
        return count[0], r, r0

    # ------------------------------------------------------------------ the physical step
    def physical_step(self, solver, state, dt):
        """One implicit step over dt, halving where needed (:meth:`advance`), with its counters.

        Returns (iterations, failure): failure is the message of a step that diverged even in
        its smallest sub-steps, None otherwise.
        """
        pa = state.particles
        if getattr(solver.work, "res", None) is None or solver.work.res.size < pa.capacity:
            allocate_dual(solver.work, solver.dim, pa.capacity)
        solver.update_primitives(pa)
        solver.pairs = solver.nl  # positions move by up to dt |v|: the whole Verlet list
        n_inner, ok, diverged = self.advance(solver, state, dt, 0)
        c = state.counters
        c["pseudo_iterations"] = c.get("pseudo_iterations", 0.0) + n_inner
        if diverged:
            return n_inner, (f"the dual-time pseudo-iterations diverged (residual not finite), also in "
                             f"sub-steps of dt/{2**DTS_MAX_HALVINGS}: lower time.cfl or dual_time.k_pseudo")
        c["dts_not_converged"] = c.get("dts_not_converged", 0.0) + (0.0 if ok else 1.0)
        return n_inner, None

    def advance(self, solver, state, dt: float, depth: int):
        """The implicit step over dt; one whose iterations end far from converged (residual
        above FINAL_TOL of its first value: its last update is a pseudo-step, not the implicit
        step's solution) is redone from its start as two steps of dt/2, down to
        dt / 2^DTS_MAX_HALVINGS (``dts_substeps`` counts them); so is one whose residual
        became NaN or infinite (diverged), and, with Newton-Krylov in the loop
        (``halve_unconverged``), any step that did not reach the tolerance. Returns (iterations,
        converged, diverged): diverged when even the smallest sub-step did."""
        c = state.counters
        saved = self._save(state) if depth < DTS_MAX_HALVINGS else None
        n_inner, res, ok = self.step(solver, state, dt)
        if saved is None and not math.isfinite(res):
            return n_inner, False, True
        if ok or saved is None or (res <= FINAL_TOL and not self.halve_unconverged):
            if solver.bnd.inlets:
                c["mass_in"] += self.mass_increment(state, dt * float(solver.work.m_in[0, : state.particles.n_real].sum()))
            c["dts_bdf2_steps"] = c.get("dts_bdf2_steps", 0.0) + (1.0 if self._used_bdf2 else 0.0)
            return n_inner, ok, False
        self._restore(state, saved)
        solver.levels.state_changed()
        c["dts_substeps"] = c.get("dts_substeps", 0.0) + 2.0
        n1, ok1, bad1 = self.advance(solver, state, 0.5 * dt, depth + 1)
        if bad1:
            return n_inner + n1, False, True
        n2, ok2, bad2 = self.advance(solver, state, 0.5 * dt, depth + 1)
        return n_inner + n1 + n2, ok1 and ok2, bad2

    @staticmethod
    def _save(state) -> dict:
        """The state a step starts from (particles, BDF2 history), to redo it."""
        pa = state.particles
        n = pa.n_real
        out = {name: getattr(pa, name)[..., :n].copy() for name in _SAVED}
        out["case_state"] = {k: np.array(v, copy=True) for k, v in state.case_state.items() if k.startswith("_dts_prev_")}
        out["counters"] = {k: state.counters[k] for k in ("dts_prev_dt", "dts_prev_valid") if k in state.counters}
        return out

    @staticmethod
    def _restore(state, saved: dict) -> None:
        pa = state.particles
        n = pa.n_real
        for name in _SAVED:
            getattr(pa, name)[..., :n] = saved[name]
        for k in [k for k in state.case_state if k.startswith("_dts_prev_")]:
            del state.case_state[k]
        state.case_state.update(saved["case_state"])
        for k in ("dts_prev_dt", "dts_prev_valid"):
            state.counters.pop(k, None)
        state.counters.update(saved["counters"])

    def summary(self, counters, steps: int) -> dict:
        """Dual time's figures of a run (summary.json)."""
        c = counters
        out = {"pseudo_iterations_per_step": c.get("pseudo_iterations", 0.0) / steps,
               "dts_steps_not_converged": int(c.get("dts_not_converged", 0.0)),
               "dts_substeps": int(c.get("dts_substeps", 0.0)),
               "dts_solver": ("newton_krylov" if self.newton else
                              "pseudo_time+newton_krylov" if self.fallback else "pseudo_time")}
        if self.fallback:
            out["dts_newton_fallbacks"] = int(c.get("dts_newton_fallbacks", 0.0))
        if self.bdf2:
            out["dts_bdf2_steps"] = int(c.get("dts_bdf2_steps", 0.0))
        return out

    def mass_increment(self, state, dt_rate):
        """Mass received over the step from a rate integrated as the update did.

        BDF2 updates m^{n+1} - m^n = (m^n - m^{n-1})/3 + (2/3) dt R_m per particle; summed
        over the fluid, the pair terms cancel and R_m leaves the inlet's rate, so the step
        changes the fluid mass by the history term plus (2/3) dt (inlet rate): counted so,
        the mass balance of an open case closes to round-off if the scheme conserves. The
        history term sums the material particles, whose mass the balance counts (HAPR: not
        the hybrids, blended with the other level).
        """
        if self._used_bdf2:
            return self._hist_dm / 3.0 + 2.0 / 3.0 * dt_rate
        return dt_rate


#: the case-state keys of BDF2's history Psi^{n-1} (stored by particle id: ``_dts_prev_gid``,
#: ``_dts_prev_x``, ``_dts_prev_w``, ``_dts_prev_m``, ``_dts_prev_mv``), checkpointed with the state
HISTORY_PREFIX = "_dts_prev_"


def history_of(case_state) -> dict:
    """BDF2's history entries of a case state (empty without one)."""
    return {k: v for k, v in case_state.items() if k.startswith(HISTORY_PREFIX)}


def history_columns(case_state, gid):
    """The history as per-particle columns of the particles ``gid`` (to travel with them when
    they change rank; a particle without history gets gid -1), None without a history."""
    if HISTORY_PREFIX + "gid" not in case_state:
        return None
    src, found = history_index(case_state[HISTORY_PREFIX + "gid"], gid)
    cols = {HISTORY_PREFIX + "gid": np.where(found, gid, -1)}
    for name in ("x", "w", "m", "mv"):
        cols[HISTORY_PREFIX + name] = case_state[HISTORY_PREFIX + name][:, src]
    return cols


def shift_history(case_state, gid, moved, shift) -> None:
    """Psi^{n-1} of BDF2 (by particle id) shifted with the particles ``moved`` (indices) by
    ``shift`` (their periodic wrap), so that x^n - x^{n-1} stays the motion over a step."""
    src, found = history_index(case_state["_dts_prev_gid"], gid[moved])
    case_state["_dts_prev_x"][:, src[found]] += shift[:, moved[found]]


def allocate_dual(work, dim, cap):
    """DTS scratch: residual per particle and the previous state for BDF2."""
    work.res = np.zeros(cap)
    work.y_prev = {"x": np.zeros((dim, cap)), "w": np.zeros((1, cap)), "m": np.zeros((1, cap)),
                   "mv": np.zeros((dim, cap))}
