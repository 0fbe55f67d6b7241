"""Per-kernel wall time of one residual evaluation (``Solver.rates``) on 1 and 2 threads.

    .venv/bin/python benchmarks/kernel_scaling.py [--n 316] [--repeat 5]

2D Taylor-Green with its case-file numerics, N = n^2 particles. Each kernel that
``Solver.rates`` calls is timed around its call (median of ``--repeat`` evaluations after a
warm one), so the table shows which pass does or does not scale with the threads. Run it on
a quiet machine: a second job on one of the two cores halves the 2-thread figures.
"""
from __future__ import annotations

import argparse
import time

import numba
import numpy as np

import sphale.api as sph
import sphale.solver as solver_module
from sphale.cases import get_case_module
from sphale.solver import Solver

KERNELS = ["update_ghosts", "interact_gradients_batched", "update_gradients", "update_ghost_gradients",
           "update_motion_correction", "interact_sph_ale_pairs", "update_sph_ale_rates"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=316, help="particles per side (default 316: N ~ 1e5)")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    cfg = sph.load_case("taylor-green", {"taylor_green.n": args.n})
    s = Solver(cfg, get_case_module(cfg.case.template))
    st = s.initial_state()
    s.rebuild(st)
    s.update_primitives(st.particles)
    samples: dict[str, list[float]] = {}

    def timed(name, f):
        def call(*a):
            t = time.perf_counter()
            out = f(*a)
            samples.setdefault(name, []).append(time.perf_counter() - t)
            return out
        return call

    for name in KERNELS:  # the names the solver module calls them by
        setattr(solver_module, name, timed(name, getattr(solver_module, name)))
    rows = {}
    for th in (1, 2):
        numba.set_num_threads(th)
        s.rates(st.particles, 0)  # warm (and compile)
        samples.clear()
        total = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            s.rates(st.particles, 0)
            total.append(time.perf_counter() - t)
        # per evaluation: the median call times the calls per evaluation (ghosts: twice)
        rows[th] = {k: float(np.median(v)) * (len(v) // args.repeat) for k, v in samples.items()}
        rows[th]["residual (total)"] = float(np.median(total))
    n = st.particles.n_real
    print(f"Taylor-Green 2D, N = {n}: ms per residual evaluation")
    print(f"{'kernel':28s} {'1 thread':>10s} {'2 threads':>10s} {'speed-up':>9s}")
    for k in [*KERNELS, "residual (total)"]:
        if k in rows[1]:
            a, b = rows[1][k] * 1e3, rows[2][k] * 1e3
            print(f"{k:28s} {a:10.2f} {b:10.2f} {a / b:9.2f}")


if __name__ == "__main__":
    main()
