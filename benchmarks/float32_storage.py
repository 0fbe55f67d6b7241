"""Would float32 storage speed up the pair passes? Same state, float64 against float32 arrays.

The compiled loops are generic in the array type: passed float32 arrays they load floats,
compute in double precision (the literals and accumulators are float64) and store floats.
This times the two pair passes (gradients, SPH-ALE fluxes) on one state of a case, both
array types interleaved round by round, on 1 and 2 threads, and prints the medians and the
relative difference of the flux sums. Usage::

    python benchmarks/float32_storage.py [--case taylor-green] [--set taylor_green.n=316]
        [--rounds 7] [--json FILE]

Measured (2026-12-12, 2-core VM, N = 99,856, 7 rounds): float32 storage was *slower*, by
12-14 % in both passes (flux 112.5 -> 127.5 ms, gradients 52.3 -> 60.1 ms on one thread),
for a 1.3e-5 relative change of the flux sums: the loops are bound by arithmetic, not by
memory traffic, and every load pays a conversion. float32 arithmetic would need every
constant and accumulator typed float32, and would then only save where divisions and
square roots dominate.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numba
import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="taylor-green")
    ap.add_argument("--set", nargs="*", default=["taylor_green.n=316"], help="overrides key=value")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    import sphale.api as sph
    from sphale.cases import get_case_module
    from sphale.fluxes import sph_ale as fx
    from sphale.kernels import KAPPA
    from sphale.reconstruction import gradients as gr
    from sphale.solver import Solver

    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
    from reference import interact_gradients_pairs  # the plain gradient pair loop

    over = {}
    for item in args.set:
        k, v = item.split("=", 1)
        over[k] = json.loads(v)
    cfg = sph.load_case(args.case, over)
    s = Solver(cfg, get_case_module(args.case))
    st = s.initial_state()
    for _ in range(2):
        s.step(st, s.stable_dt(st))
    pa = st.particles
    s.update_primitives(pa)
    s.rates(pa, 0)
    wk, bl = s.work, s.blocks

    def arrays(dt):
        c = lambda a: np.ascontiguousarray(a, dtype=dt)  # noqa: E731
        return dict(x=c(pa.x), h=c(pa.h), w=c(pa.w), rho=c(pa.rho), v=c(pa.v), v0=c(pa.v0),
                    grad_rho=c(wk.grad_rho), grad_v=c(wk.grad_v), b=c(wk.b), snb=c(wk.shepard_nb),
                    gbuf=np.zeros((bl.n_rows, gr.gradient_columns(s.dim)), dt),
                    fbuf=np.zeros((bl.n_rows, fx.flux_columns(s.dim)), dt))

    def grad(a):
        interact_gradients_pairs(pa.n_real, s.kid, KAPPA, a["x"], a["h"], a["w"], a["rho"], a["v"],
                                 s.pairs.ptr, s.pairs.idx, bl.start, bl.off, a["gbuf"])

    def flux(a):
        fx.interact_sph_ale_pairs(pa.n_real, s.kid, s.rs_id, s.lim_id, s.grad_corr, KAPPA, a["x"], a["h"], a["w"],
                                   a["rho"], a["v"], a["v0"], pa.kind, a["grad_rho"], a["grad_v"], a["b"], a["snb"],
                                   s.pairs.ptr, s.pairs.idx, bl.start, bl.off, s.rho0, s.c0, s.gamma, s.p0, s.eta,
                                   a["fbuf"])

    sets = {"float64": arrays(np.float64), "float32": arrays(np.float32)}
    for a in sets.values():  # compile both specialisations
        grad(a)
        flux(a)
    f64, f32 = sets["float64"]["fbuf"], sets["float32"]["fbuf"]
    rel = float(np.abs(f32 - f64).max() / np.abs(f64).max())
    times: dict = {}
    for _ in range(args.rounds):
        for th in (1, 2):
            numba.set_num_threads(th)
            for tag, a in sets.items():
                for fn in (grad, flux):
                    ts = []
                    for _ in range(3):
                        t0 = time.perf_counter()
                        fn(a)
                        ts.append(time.perf_counter() - t0)
                    times.setdefault(f"{fn.__name__}/{tag}/{th}", []).append(min(ts))
    med = {k: float(np.median(v)) for k, v in times.items()}
    print(f"{args.case}: N = {pa.n_real}, flux sums float32 vs float64: max relative difference {rel:.2e}")
    print("pass        threads  float64 ms  float32 ms  ratio")
    for fn in ("grad", "flux"):
        for th in (1, 2):
            a, b = med[f"{fn}/float64/{th}"], med[f"{fn}/float32/{th}"]
            print(f"{fn:10s}  {th:7d}  {a * 1e3:10.2f}  {b * 1e3:10.2f}  {b / a:5.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"case": args.case, "n_particles": int(pa.n_real), "rounds": args.rounds,
                       "flux_rel_diff": rel, "median_seconds": med,
                       "threading_layer": str(numba.threading_layer())}, f, indent=1)


if __name__ == "__main__":
    main()
