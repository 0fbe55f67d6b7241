"""What one pair of the flux pass costs, split by the kind of pair (issue 15).

    .venv/bin/python benchmarks/pair_cost.py CASE [--set KEY=VALUE ...] [--calls 50] [--rounds 3]

The case is built and stepped 20 times; then the batched flux pass (``interact_sph_ale_batched``,
the solver's own call) is timed, on the threads Numba has (set ``NUMBA_NUM_THREADS``), over
sub-lists of the solver's half list, each with its own blocks:

* ``all``: the solver's list (what a step pays);
* ``real-real``: only the pairs whose partner is a real particle;
* ``real-ghost``: only the pairs whose partner is a ghost (walls, periodic images);
* ``all, one block``: the whole list as one block (no block windows);
* ``all, after a gradient pass``: each call after the solver's gradient pass (untimed), as in a stage;
* ``the solver's, after a step``: each call after a whole RK step (untimed): the pass as a run finds
  its caches.

For each: ms per call (median of ``--rounds`` rounds of ``--calls`` calls), stored pairs, pairs
inside the support, and ns per stored and per in-support pair. A pair class that costs more per
pair than the other says where a small case's extra cost per pair comes from.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np
from numba import njit

from sphale.config.load import parse_overrides
from sphale.fluxes.sph_ale import flux_columns, interact_sph_ale_batched
from sphale.kernels import KAPPA
from sphale.neighbours import NeighbourList, plan_blocks

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from step_profile import ready_solver  # noqa: E402


@njit(cache=True)
def _select(ptr, idx, n_real, which, out_ptr, out_idx):
    """The entries of a half list whose partner is real (which = 1), a ghost (2) or any (0)."""
    c = 0
    for i in range(n_real):
        out_ptr[i] = c
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            if which == 0 or (which == 1 and j < n_real) or (which == 2 and j >= n_real):
                out_idx[c] = j
                c += 1
    out_ptr[n_real] = c
    return c


@njit(cache=True)
def _in_support(ptr, idx, n_real, x, h, kappa):
    c = 0
    for i in range(n_real):
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            r2 = 0.0
            for a in range(x.shape[0]):
                d = x[a, j] - x[a, i]
                r2 += d * d
            rc = kappa * 0.5 * (h[i] + h[j])
            if r2 < rc * rc:
                c += 1
    return c


def sub_list(nl, n, which):
    ptr = np.empty(n + 1, dtype=nl.ptr.dtype)
    idx = np.empty(int(nl.ptr[n]), dtype=nl.idx.dtype)
    m = _select(nl.ptr, nl.idx, n, which, ptr, idx)
    return NeighbourList(ptr, idx[:m].copy(), n, nl.n_total, nl.skin, True)


def time_pass(solver, pa, sub, bl, calls, rounds, before=None, own=False):
    """Median over rounds of the mean time of one flux call; ``before``: run ahead of each call,
    untimed (what a step runs between two flux passes)."""
    wk = solver.work

    def call():
        s_, b_ = (solver.pairs, solver.blocks) if own else (sub, bl)
        buf = wk.buffer(b_.n_rows, flux_columns(solver.dim))
        interact_sph_ale_batched(pa.n_real, solver.kid, solver.low_dissipation, KAPPA, pa.x, pa.h, pa.w, pa.rho,
                                  pa.v, pa.v0, pa.kind, wk.grad_rho, wk.grad_v, s_.ptr, s_.idx, b_.start, b_.off,
                                  solver.rho0, solver.c0, solver.p0, solver.eta, buf)

    call()
    per = []
    for _ in range(rounds):
        tot = 0.0
        for _ in range(calls):
            if before is not None:
                before()
            t = time.perf_counter()
            call()
            tot += time.perf_counter() - t
        per.append(tot / calls)
    return statistics.median(per)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--calls", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    solver, state = ready_solver(args.case, parse_overrides(args.set))
    if not solver.batched:
        print("the case's numerics do not use the batched flux loop", file=sys.stderr)
        return 2
    for _ in range(20):
        solver.step(state, solver.stable_dt(state))
    pa = state.particles
    n = pa.n_real
    solver.rebuild(state)
    solver.update_primitives(pa)
    solver.sync_ghosts(pa)
    solver.gradients(pa)
    nl = solver.pairs
    rows = []
    step = lambda: solver.step(state, solver.stable_dt(state))  # noqa: E731
    variants = (("all", 0, False, None), ("real-real", 1, False, None), ("real-ghost", 2, False, None),
                ("all, one block", 0, True, None), ("all, after a gradient pass", 0, False, lambda: solver.gradients(pa)),
                ("the solver's, after a step", -1, False, step))
    for label, which, one_block, before in variants:
        if which < 0:  # the solver's own list and blocks, whatever a step rebuilt
            sec = time_pass(solver, pa, None, None, args.calls, args.rounds, before, own=True)
            sub = solver.pairs
            bl = solver.blocks
        else:
            sub = sub_list(nl, n, which)
            bl = plan_blocks(sub, max_blocks=1) if one_block else plan_blocks(sub)
            sec = time_pass(solver, pa, sub, bl, args.calls, args.rounds, before)
        inside = _in_support(sub.ptr, sub.idx, n, pa.x, pa.h, KAPPA)
        rows.append({"pairs": label, "ms": 1e3 * sec, "stored": int(sub.n_pairs), "in_support": int(inside),
                     "blocks": int(bl.start.size - 1), "ns_per_stored": 1e9 * sec / max(sub.n_pairs, 1),
                     "ns_per_in_support": 1e9 * sec / max(inside, 1)})
    print(f"{args.case} {' '.join(args.set)}: {n} particles, {pa.n_ghost} ghosts")
    print(f"{'pairs':>28} {'ms/call':>8} {'stored':>9} {'in supp.':>9} {'blocks':>6} {'ns/stored':>9} {'ns/in-supp':>10}")
    for r in rows:
        print(f"{r['pairs']:>28} {r['ms']:8.3f} {r['stored']:9d} {r['in_support']:9d} {r['blocks']:6d} "
              f"{r['ns_per_stored']:9.1f} {r['ns_per_in_support']:10.1f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"case": args.case, "set": args.set, "n_particles": int(n), "n_ghosts": int(pa.n_ghost),
                       "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
