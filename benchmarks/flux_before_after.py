"""Gradient and flux passes: the reference gather loops against the pair-symmetric loops.

Both forms are at hand (``_interact_gradients`` / ``_interact_sph_ale_reference`` of
tests/reference.py on a full list, the solver's gradient pass / ``interact_sph_ale_pairs`` on its
half list), so one process times them on the same state, round by round and thread count by
thread count, under the same machine load::

    python benchmarks/flux_before_after.py [N_SIDE ...] [--threads 1,2] [--rounds 7] [--json FILE]

The "before" gather loops run on the per-step close-pair list that the solver used to build
(``close_pairs`` with the same margin), the "after" loops on the half Verlet list (skin pairs
rejected by a distance test). ns per pair = wall x threads / (ordered pairs in the support).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numba
import numpy as np

import sphale.api as sph
from sphale._numba import pnjit, prange
from sphale.bench import _median, machine_speedup
from sphale.boundaries.ghosts import update_ghost_gradients
from sphale.cases import get_case_module
from sphale.fluxes.sph_ale import interact_sph_ale_pairs, update_sph_ale_rates
from sphale.kernels import KAPPA
from sphale.neighbours import full_list
from sphale.neighbours import NeighbourList
from sphale.neighbours.cell_list import _count_in_support, count_interactions
from sphale.solver import Solver

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from reference import _interact_gradients, _interact_sph_ale_reference  # noqa: E402  the gather loops


@pnjit
def _fill_close(x, h, n_query, ptr, idx, kappa, margin, ptr2, idx2):
    for i in prange(n_query):
        c = ptr2[i]
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            r2 = 0.0
            for a in range(x.shape[0]):
                d = x[a, i] - x[a, j]
                r2 += d * d
            rc = kappa * 0.5 * (h[i] + h[j]) + margin
            if r2 < rc * rc:
                idx2[c] = j
                c += 1


def close_pairs(nl, x, h, kappa, margin):
    """The per-step close-pair sub-list of a full list, as the solver built it before (two passes)."""
    n = nl.n_query
    counts = np.zeros(n, dtype=np.int64)
    _count_in_support(x, h, n, nl.ptr, nl.idx, kappa, margin, False, counts)
    ptr2 = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr2[1:])
    idx2 = np.empty(int(ptr2[-1]), dtype=np.int32)
    _fill_close(x, h, n, nl.ptr, nl.idx, kappa, margin, ptr2, idx2)
    return NeighbourList(ptr2, idx2, n, nl.n_total, margin)


def measure(n_side, threads, rounds, case="taylor-green"):
    cfg = sph.load_case(case, {"taylor_green.n": n_side, "time.t_end": 1e3})
    s = Solver(cfg, get_case_module(cfg.case.template))
    st = s.initial_state()
    pa = st.particles
    dt = s.stable_dt(st)
    s.step(st, dt)
    s.update_primitives(pa)
    s.select_pairs(pa)
    n, cap, dim = pa.n_real, pa.capacity, pa.dim
    n_int = count_interactions(s.pairs, pa.x, pa.h, KAPPA)
    full = full_list(s.pairs)
    vmax = float(np.sqrt((pa.v0[:, :n] ** 2).sum(axis=0)).max())
    margin = min(2.2 * dt * (vmax + s.dv0_max) + 1e-9 * s.h0, s.skin)
    wk = s.work
    k = wk.k
    bl = s.blocks
    gr, gv, b, sh, det = (np.zeros((dim, cap)), np.zeros((dim, dim, cap)), np.zeros((dim, cap)), np.zeros(cap),
                          np.zeros(cap))
    dw, dm, dmv, dmin = np.zeros(cap), np.zeros(cap), np.zeros((dim, cap)), np.zeros(cap)
    state = {}

    def close():
        state["cl"] = close_pairs(full, pa.x, pa.h, KAPPA, margin)

    def grad_before():
        cl = state["cl"]
        _interact_gradients(n, s.kid, pa.x, pa.h, pa.w, pa.rho, pa.v, cl.ptr, cl.idx, s.det_min, gr, gv, b, sh, det)
        update_ghost_gradients(n, pa.n_ghost, pa.src, pa.ga, pa.kind, pa.rho, s.gravity, s.rho0, s.c0, s.gamma,
                                gr, gv)

    def flux_before():
        cl = state["cl"]
        _interact_sph_ale_reference(n, s.kid, s.rs_id, s.lim_id, pa.x, pa.h, pa.w, pa.rho, pa.v, pa.v0, pa.kind,
                                    wk.grad_rho, wk.grad_v, cl.ptr, cl.idx, s.rho0, s.c0, s.gamma, s.p0, s.eta,
                                    s.gravity, dw, dm, dmv, dmin)

    def grad_after():
        s.gradients(pa)

    def flux_after():
        buf = wk.buffer(bl.n_rows, dim + 3)
        interact_sph_ale_pairs(n, s.kid, s.rs_id, s.lim_id, s.grad_corr, KAPPA, pa.x, pa.h, pa.w, pa.rho, pa.v,
                                pa.v0, pa.kind, wk.grad_rho, wk.grad_v, wk.b, wk.shepard_nb, s.pairs.ptr,
                                s.pairs.idx, bl.start, bl.off, s.rho0, s.c0, s.gamma, s.p0, s.eta, buf)
        update_sph_ale_rates(n, pa.kind, pa.w, pa.rho, pa.v0, s.gravity, bl.start, bl.off, bl.first, buf,
                              k["w"][0, 0], k["m"][0, 0], k["mv"][0], wk.m_in[0], k["x"][0])

    passes = {"close_list": close, "grad_before": grad_before, "flux_before": flux_before,
              "grad_after": grad_after, "flux_after": flux_after}
    close()
    for f in passes.values():
        f()
    times = {(p, t): ([], []) for p in passes for t in threads}
    for _ in range(rounds):
        for t in threads:
            numba.set_num_threads(t)
            for p, f in passes.items():
                w0, c0 = time.perf_counter(), time.process_time()
                f()
                times[(p, t)][0].append(time.perf_counter() - w0)
                times[(p, t)][1].append(time.process_time() - c0)
    probe = machine_speedup(threads)
    rows = []
    for (p, t), (walls, cpus) in times.items():
        w, c = _median(walls), _median(cpus)
        rows.append({"pass": p, "n_particles": n, "threads": t, "wall_ms": 1e3 * w, "cpu_ms": 1e3 * c,
                     "ns_per_pair_wall_x_threads": 1e9 * w * t / n_int, "ns_per_pair_cpu": 1e9 * c / n_int,
                     "interactions": n_int, "machine_speedup": probe[t], "load": os.getloadavg()[0]})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sizes", nargs="*", type=int, default=[100, 316])
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    threads = [int(t) for t in a.threads.split(",")]
    out = []
    for n_side in a.sizes:
        rows = measure(n_side, threads, a.rounds)
        out += rows
        print(f"N = {rows[0]['n_particles']}, {rows[0]['interactions'] / rows[0]['n_particles']:.1f} pairs per "
              f"particle, load {rows[0]['load']:.2f}, machine probe 1->2 speed-up "
              f"{rows[-1]['machine_speedup']:.2f}")
        print(f"  {'pass':<12} {'thr':>3} {'wall ms':>9} {'cpu ms':>9} {'ns/pair (wall x thr)':>21} "
              f"{'ns/pair (cpu)':>14}")
        for r in rows:
            print(f"  {r['pass']:<12} {r['threads']:>3} {r['wall_ms']:>9.2f} {r['cpu_ms']:>9.2f} "
                  f"{r['ns_per_pair_wall_x_threads']:>21.1f} {r['ns_per_pair_cpu']:>14.1f}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
