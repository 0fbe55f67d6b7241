"""Budget of the material mass and momentum of a refined periodic Taylor-Green box, by phase
of the step (issue 39: "HAPR that holds in any flow").

The solver's hooks are wrapped (monkeypatched here, src/ unchanged) and the material sums
(report.conservation's: kind FLUID, role SPH) are taken around each call:

* ``adapt``        Hierarchy.adapt (creation and removal of daughters)
* ``roles:*``      Hierarchy.order (assign_roles at a rebuild), split by transition
                   ``L<level> <old class>-><new class>`` (M material, H hybrid, G guard, D dormant)
* ``after_build``  Hierarchy.after_build (guards / dormant refreshed)
* ``before_rates`` Hierarchy.before_rates (guards interpolated, hybrids blended)
* ``rk``           the Runge-Kutta combinations (Solver._combine), telescoping to the step's update
* ``end_step``     Hierarchy.end_step (dormant shifted, every target refreshed)
* ``other``        what the step changed outside these (should be 0)

and the ``rk`` term is split by the classes of the pairs that carry it: every stage's flux pass
is redone over the neighbour list filtered to one pair class (same gradients, same v0), weighted
dt b_s as the final combination weighs it (``flux:L<l> M-M`` must be round-off: antisymmetric).

Units: mass / M0, momentum / (M0 U), U the initial peak speed (report.conservation's).

    PYTHONPATH=src NUMBA_CACHE_DIR=build/numba-cache python validation/hapr_budget.py \
        --n 24 --t-end 1.0 --zone off --zone centre --json validation/results/hapr_budget_n24.json
"""
from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

import numpy as np

import sphale.api as sph
import sphale.solver as solver_mod
from sphale import report
from sphale.cases import get_case_module
from sphale.neighbours import NeighbourList, plan_blocks
from sphale.particles.arrays import DORMANT, FLUID, GUARD, HYBRID, SPH

ZONES = {"off": ([0.13, 0.21], [0.58, 0.66]), "centre": ([0.275, 0.275], [0.725, 0.725])}
CLS = "MHGDI"  # material, hybrid, guard, dormant, other (inlet: none here)


def classes(pa, n):
    """Class index per real particle: 0 M, 1 H, 2 G, 3 D, 4 other."""
    kind, role = pa.kind[:n], pa.role[:n]
    c = np.full(n, 4, dtype=np.int8)
    c[(kind == FLUID) & (role == SPH)] = 0
    c[(kind == FLUID) & (role == HYBRID)] = 1
    c[kind == GUARD] = 2
    c[kind == DORMANT] = 3
    return c


def material_sums(pa):
    mat = report.material(pa)
    return np.concatenate([[pa.real("m")[mat].sum()], pa.real("mv")[:, mat].sum(axis=1)])


class Budget:
    def __init__(self, solver, state, reflux=False):
        self.reflux = reflux  # prototype of the fix (module docstring): the defects given back
        self.pending = None  # reflux: the material change of the last adapt + roles, to give back
        self.s = solver
        self.state = state
        self.acc = defaultdict(lambda: np.zeros(1 + solver.dim))
        self.counts = defaultdict(int)
        self.flux_check = np.zeros(1 + solver.dim)  # sum over pair classes minus the material rate sum
        lv = solver.levels
        self._wrap_adapt(lv)
        self._wrap(lv, "after_build", "after_build")
        if reflux:
            self._wrap_ledger(lv)
        self._wrap(lv, "before_rates", "before_rates")
        self._wrap(lv, "end_step", "end_step")
        self._wrap(solver, "_combine", "rk")
        self._wrap_order(lv)
        self._wrap_rates(solver)

    def _wrap(self, obj, name, key):
        orig = getattr(obj, name)
        st = self.state

        def wrapped(*a, **k):
            before = material_sums(st.particles)
            out = orig(*a, **k)
            self.acc[key] += material_sums(st.particles) - before
            return out

        setattr(obj, name, wrapped)

    def _band(self, pa):
        """Material particles with a non-material partner (guard, hybrid) in the current list."""
        nl = self.s.nl
        n = pa.n_real
        c = classes(pa, n)
        src = pa.src[: pa.n_total].copy()
        src[:n] = np.arange(n)
        rows = np.repeat(np.arange(nl.n_query), np.diff(nl.ptr[: nl.n_query + 1]))
        j = src[nl.idx[: nl.ptr[nl.n_query]]]
        ci, cj = c[rows], c[j]
        sel = ((ci == 0) & (cj != 0)) | ((ci != 0) & (cj == 0))
        band = np.zeros(n, bool)
        band[rows[sel & (ci == 0)]] = True
        band[j[sel & (cj == 0)]] = True
        return np.flatnonzero(band)

    def _give_back(self, pa, d, dmv_out=None, dm_out=None, dw_out=None):
        """-d (mass, momentum) spread over the band's material particles by mass, their velocity and
        density kept for the mass part (the volume follows: w += dm / rho); into the rates (dm_out,
        dmv_out, dw_out) or, without them, the state."""
        band = self._band(pa)
        if band.size == 0:
            return np.zeros_like(d)
        share = pa.m[band] / pa.m[band].sum()
        v = pa.mv[:, band] / pa.m[band]
        dm = -d[0] * share
        dmv = dm * v + (-d[1:, None] - (dm * v).sum(axis=1, keepdims=True)) * share
        if dm_out is None:
            pa.w[band] += dm / pa.rho[band]
            pa.m[band] += dm
            pa.mv[:, band] += dmv
        else:
            dw_out[band] += dm / pa.rho[band]
            dm_out[band] += dm
            dmv_out[:, band] += dmv
        return -d

    def _wrap_ledger(self, lv):
        orig = lv.after_build

        def wrapped(pa):
            out = orig(pa)
            if self.pending is not None and np.any(self.pending):
                self.acc["reflux:roles+adapt"] += self._give_back(pa, self.pending)
                self.s.update_primitives(pa)
            self.pending = None
            return out

        lv.after_build = wrapped

    def _wrap_adapt(self, lv):
        """Hierarchy.adapt, its material change split by what left: material particles removed
        (``adapt:L<l> M removed``; created daughters are guards, never material)."""
        orig = lv.adapt

        def wrapped(pa, counters):
            n = pa.n_real
            gid0, c0 = pa.gid[:n].copy(), classes(pa, n)
            m0, mv0, lv0 = pa.m[:n].copy(), pa.mv[:, :n].copy(), pa.level[:n].copy()
            before = material_sums(pa)
            out = orig(pa, counters)
            self.acc["adapt"] += material_sums(pa) - before
            if self.reflux:
                self.pending = (0.0 if self.pending is None else self.pending) + material_sums(pa) - before
            gone = ~np.isin(gid0, pa.gid[: pa.n_real]) & (c0 == 0)
            for l in np.unique(lv0[gone]):
                sel = gone & (lv0 == l)
                key = f"adapt:L{l} M removed"
                self.acc[key] -= np.concatenate([[m0[sel].sum()], mv0[:, sel].sum(axis=1)])
                self.counts[key] += int(sel.sum())
            return out

        lv.adapt = wrapped

    def _wrap_order(self, lv):
        orig = lv.order

        def wrapped(pa, roles=True):
            n = pa.n_real
            c0 = classes(pa, n)
            before = material_sums(pa)
            out = orig(pa, roles)
            c1 = classes(pa, n)
            self.acc["roles"] += material_sums(pa) - before
            if self.reflux:
                self.pending = (0.0 if self.pending is None else self.pending) + material_sums(pa) - before
            ch = np.flatnonzero((c0 != c1) & ((c0 == 0) | (c1 == 0)))
            for i in ch:
                key = f"roles:L{pa.level[i]} {CLS[c0[i]]}->{CLS[c1[i]]}"
                sign = 1.0 if c1[i] == 0 else -1.0
                self.acc[key] += sign * np.concatenate([[pa.m[i]], pa.mv[:, i]])
                self.counts[key] += 1
            return out

        lv.order = wrapped

    def _wrap_rates(self, s):
        orig = s.rates

        def wrapped(pa, stage):
            orig(pa, stage)
            self._split_flux(pa, stage)

        s.rates = wrapped

    def _split_flux(self, pa, stage):
        """The stage's material rates redone per pair class (module docstring)."""
        s = self.s
        wk = s.work
        nl = s.pairs
        n = pa.n_real
        cls_real = classes(pa, n)
        n_tot = pa.n_total
        src = pa.src[:n_tot].copy()
        src[:n] = np.arange(n)
        cls_all = cls_real[src]
        lev_all = pa.level[:n_tot][src]
        rows = np.repeat(np.arange(nl.n_query), np.diff(nl.ptr[: nl.n_query + 1]))
        idx = nl.idx[: nl.ptr[nl.n_query]]
        ci, cj = cls_all[rows], cls_all[idx]
        lo_c, hi_c = np.minimum(ci, cj), np.maximum(ci, cj)
        key_id = (lev_all[rows].astype(np.int64) * 5 + lo_c) * 5 + hi_c
        t0, dt = s.step_clock
        weight = dt * float(s.tableau.b[stage])
        mat = cls_real == 0
        k_mat = np.concatenate([[wk.k["m"][stage, 0, :n][mat].sum()], wk.k["mv"][stage][:, :n][:, mat].sum(axis=1)])
        total = np.zeros(1 + s.dim)
        cap = pa.capacity
        dw, dm, dm_in = np.zeros(cap), np.zeros(cap), np.zeros(cap)
        dmv, dx = np.zeros((s.dim, cap)), np.zeros((s.dim, cap))
        for kid in np.unique(key_id):
            sel = key_id == kid
            lo_ci, hi_ci = (kid // 5) % 5, kid % 5
            if lo_ci != 0:  # no material particle in these pairs
                continue
            cnt = np.bincount(rows[sel], minlength=nl.n_query)
            ptr = np.zeros(nl.ptr.size, dtype=nl.ptr.dtype)
            ptr[1: nl.n_query + 1] = np.cumsum(cnt)
            ptr[nl.n_query + 1:] = ptr[nl.n_query]
            sub = NeighbourList(ptr, np.ascontiguousarray(idx[sel]), nl.n_query, nl.n_total, nl.skin, nl.half)
            bl = plan_blocks(sub)
            buf = wk.buffer(bl.n_rows, solver_mod.flux_columns(s.dim))
            if s.batched:
                solver_mod.interact_sph_ale_batched(
                    n, s.kid, s.low_dissipation, solver_mod.KAPPA, pa.x, pa.h, pa.w, pa.rho, pa.v, pa.v0, pa.kind,
                    wk.grad_rho, wk.grad_v, sub.ptr, sub.idx, bl.start, bl.off, s.rho0, s.c0, s.p0, s.eta, buf)
            else:
                solver_mod.interact_sph_ale_pairs(
                    n, s.kid, s.rs_id, s.lim_id, s.grad_corr, solver_mod.KAPPA, pa.x, pa.h, pa.w, pa.rho, pa.v,
                    pa.v0, pa.kind, wk.grad_rho, wk.grad_v, wk.b, wk.shepard_nb, sub.ptr, sub.idx, bl.start, bl.off,
                    s.rho0, s.c0, s.gamma, s.p0, s.eta, buf)
            solver_mod.update_sph_ale_rates(n, pa.kind, pa.w, pa.rho, pa.v0, s.gravity, bl.start, bl.off, bl.first,
                                            buf, dw, dm, dmv, dm_in, dx)
            part = np.concatenate([[dm[:n][mat].sum()], dmv[:, :n][:, mat].sum(axis=1)])
            total += part
            self.acc[f"flux:L{kid // 25} {CLS[lo_ci]}-{CLS[hi_ci]}"] += weight * part
        self.flux_check += weight * (total - k_mat)
        if self.reflux:  # the stage's defect of the interface fluxes (everything but M-M) given back
            kmv = wk.k["mv"][stage]
            self.acc["reflux:flux"] += weight * self._give_back(pa, k_mat, kmv, wk.k["m"][stage, 0],
                                                                  wk.k["w"][stage, 0])


def run(n, zone, t_end, cfl=None, reflux=False):
    zmin, zmax = ZONES[zone]
    over = {"taylor_green.n": n, "time.t_end": t_end,
            "refinement.zones": [{"shape": "box", "min": zmin, "max": zmax}]}
    if cfl is not None:
        over["time.cfl"] = cfl
    cfg = sph.load_case("taylor-green", over)
    case = get_case_module(cfg.case.template)
    solver = solver_mod.Solver(cfg, case)
    state = solver.initial_state()
    bud = Budget(solver, state, reflux)
    start = material_sums(state.particles)
    m0 = float(state.counters["mass0"])
    u0 = float(state.counters["speed0"])
    clock = time.time()
    while state.t < t_end * (1 - 1e-12):
        dt = min(float(solver.stable_dt(state)), t_end - state.t)
        before = material_sums(state.particles)
        acc_before = sum((v for k, v in bud.acc.items() if ":" not in k), np.zeros(1 + solver.dim))
        solver.step(state, dt)
        d_step = material_sums(state.particles) - before
        d_phases = sum((v for k, v in bud.acc.items() if ":" not in k), np.zeros(1 + solver.dim)) - acc_before
        bud.acc["other"] += d_step - d_phases
        msg = solver.diagnose(state)
        if msg:
            raise RuntimeError(msg)
    wall = time.time() - clock
    end = material_sums(state.particles)
    scale = np.array([m0] + [m0 * u0] * solver.dim)
    summ = solver.summary(state)
    cons = report.conservation(state)
    res = {"n": n, "zone": zone, "reflux": reflux, "zone_min": zmin, "zone_max": zmax, "t_end": t_end, "steps": state.step,
           "wall_s": wall, "kinetic_energy_ratio": summ.get("kinetic_energy_ratio"),
           "momentum_drift": cons["momentum_drift"], "mass_drift": cons["mass_drift"],
           "refinements": summ.get("refinements"), "derefinements": summ.get("derefinements"),
           "total": ((end - start) / scale).tolist(),
           "flux_split_check": (bud.flux_check / scale).tolist(),
           "phases": {k: (v / scale).tolist() for k, v in sorted(bud.acc.items())},
           "counts": dict(bud.counts)}
    return res


def table(res):
    lines = [f"{'REFLUX prototype: ' if res.get('reflux') else ''}n = {res['n']}, zone {res['zone']} {res['zone_min']}-{res['zone_max']}, t_end = {res['t_end']}, "
             f"{res['steps']} steps, {res['wall_s']:.0f} s; KE ratio {res['kinetic_energy_ratio']:.4f}, "
             f"momentum_drift {res['momentum_drift']:.3g}, mass_drift {res['mass_drift']:.3g}", "",
             "| phase | count | d mass / M0 | d Px / (M0 U) | d Py / (M0 U) |", "|---|---|---|---|---|"]
    for k, v in res["phases"].items():
        lines.append(f"| {k} | {res['counts'].get(k, '')} | {v[0]:+.3e} | {v[1]:+.3e} | {v[2]:+.3e} |")
    for lv in sorted({k.split(":L")[1][0] for k in res["phases"] if ":L" in k}):
        net = np.sum([v for k, v in res["phases"].items() if f":L{lv} " in k], axis=0)
        lines.append(f"| net level {lv} (its flux + roles rows) | | {net[0]:+.3e} | {net[1]:+.3e} | {net[2]:+.3e} |")
    t = res["total"]
    lines.append(f"| **total (end - start)** | | {t[0]:+.3e} | {t[1]:+.3e} | {t[2]:+.3e} |")
    c = res["flux_split_check"]
    lines.append(f"| (flux split - rk rates, check) | | {c[0]:+.1e} | {c[1]:+.1e} | {c[2]:+.1e} |")
    return "\n".join(lines)


def channels(res):
    """The per-channel summary of a run (the results file's first tables)."""
    r = res
    ph = {k: np.array(v) for k, v in r["phases"].items()}
    def s(pred):
        return sum((v for k, v in ph.items() if pred(k)), np.zeros(3))
    rows = [("flux L0 M-G (coarse material <- its guards, one-sided)", s(lambda k: k == "flux:L0 M-G")),
            ("flux L1 M-H (fine material -> hybrids)", s(lambda k: k == "flux:L1 M-H")),
            ("= flux channel (RK, every non-M-M pair)", s(lambda k: k.startswith("flux:") and not k.endswith("M-M"))),
            ("roles L0 (G->M, M->G)", s(lambda k: k.startswith("roles:L0"))),
            ("roles L1 (H->M, M->H)", s(lambda k: k.startswith("roles:L1"))),
            ("= roles channel (rebuilds)", ph.get("roles", np.zeros(3))),
            ("adapt (material daughters removed)", ph.get("adapt", np.zeros(3))),
            ("interpolation hooks (after_build, before_rates, end_step)", s(lambda k: k in ("after_build", "before_rates", "end_step")))]
    if r.get("reflux"):
        rows.append(("reflux prototype: given back (flux + roles/adapt)", s(lambda k: k.startswith("reflux:"))))
    rows.append(("**total (end - start)**", np.array(r["total"])))
    tag = "REFLUX prototype, " if r.get("reflux") else ""
    lines = [f"{tag}n = {r['n']}, zone {r['zone']}: KE ratio {r['kinetic_energy_ratio']:.4f}, momentum_drift "
             f"{r['momentum_drift']:.3g}, mass_drift {r['mass_drift']:.3g}", "",
             "| channel | d mass / M0 | d Px / (M0 U) | d Py / (M0 U) |", "|---|---|---|---|"]
    for name, v in rows:
        lines.append(f"| {name} | {v[0]:+.2e} | {v[1]:+.2e} | {v[2]:+.2e} |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=[24])
    ap.add_argument("--zone", action="append", choices=sorted(ZONES))
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--json")
    ap.add_argument("--reflux", action="store_true",
                    help="prototype of the fix: give the interface-flux defect (each stage) and the material "
                         "change of adapt + roles (each rebuild) back to the interface band's material particles")
    ap.add_argument("--from-json", help="print the tables of a saved run instead of running")
    ap.add_argument("--channels", action="store_true", help="with --from-json: the per-channel summaries only")
    a = ap.parse_args()
    if a.from_json:
        for r in json.load(open(a.from_json)):
            print(channels(r) if a.channels else table(r), "\n")
        return
    out = []
    for n in a.n:
        for z in a.zone or ["off", "centre"]:
            r = run(n, z, a.t_end, reflux=a.reflux)
            print(table(r), "\n\n" + channels(r), "\n", flush=True)
            out.append(r)
            if a.json:
                with open(a.json, "w") as f:
                    json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
