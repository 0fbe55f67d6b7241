"""Compile time against run time of the two flux loops (the solver's largest compiled functions).

    .venv/bin/python benchmarks/flux_compile.py [N_SIDE] [--rounds 7] [--json FILE]

Removes the cached machine code of ``sphale/fluxes/sph_ale.py`` from ``NUMBA_CACHE_DIR``
(every other module's stays), sets up a Taylor-Green state of N_SIDE^2 particles (default 100),
then times the first call of ``interact_sph_ale_pairs`` (its compilation; the call with the
gradient correction reuses the same machine code) and of ``interact_sph_ale_batched``, then
the median of ``--rounds`` further calls of each. Set ``NUMBA_CACHE_DIR`` to an absolute path;
run it once first so that the other modules' loops are in the cache, and on a quiet machine.

It is the yardstick of any change to what the flux loops inline (``@njit(inline="always")``
helpers in ``fluxes/sph_ale.py``): see benchmarks/README.md, thirteenth session.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import time


def _drop_flux_cache():
    cache = os.environ.get("NUMBA_CACHE_DIR")
    if not cache or not os.path.isabs(cache):
        sys.exit("flux_compile: set NUMBA_CACHE_DIR to an absolute path (its sph_ale entries are removed)")
    for f in glob.glob(os.path.join(cache, "**", "sph_ale.*"), recursive=True):
        os.remove(f)


def measure(n_side: int, rounds: int) -> dict:
    import numpy as np

    import sphale.api as sph
    from sphale.machine import cpu_model
    from sphale.cases import get_case_module
    from sphale.fluxes.sph_ale import interact_sph_ale_batched, interact_sph_ale_pairs
    from sphale.kernels import KAPPA
    from sphale.solver import Solver

    cfg = sph.load_case("taylor-green", {"taylor_green.n": n_side, "time.t_end": 1e3})
    s = Solver(cfg, get_case_module(cfg.case.template))
    pa = s.initial_state().particles
    s.update_primitives(pa)
    s.select_pairs(pa)
    s.gradients(pa)
    wk, bl, n = s.work, s.blocks, pa.n_real
    buf = wk.buffer(bl.n_rows, pa.dim + 3)

    def pairs(grad_corr):
        interact_sph_ale_pairs(n, s.kid, s.rs_id, s.lim_id, grad_corr, KAPPA, pa.x, pa.h, pa.w, pa.rho, pa.v,
                                pa.v0, pa.kind, wk.grad_rho, wk.grad_v, wk.b, wk.shepard_nb, s.pairs.ptr,
                                s.pairs.idx, bl.start, bl.off, s.rho0, s.c0, s.gamma, s.p0, s.eta, buf)

    def batched():
        interact_sph_ale_batched(n, s.kid, s.low_dissipation, KAPPA, pa.x, pa.h, pa.w, pa.rho, pa.v, pa.v0,
                                  pa.kind, wk.grad_rho, wk.grad_v, s.pairs.ptr, s.pairs.idx, bl.start, bl.off,
                                  s.rho0, s.c0, s.p0, s.eta, buf)

    loops = {"pairs": lambda: pairs(False), "pairs_grad_corr": lambda: pairs(True), "batched": batched}
    rec = {"n_particles": int(n), "cpu_model": cpu_model(), "rounds": rounds}
    for name, f in loops.items():
        t0 = time.perf_counter()
        f()
        rec[f"first_call_s_{name}"] = time.perf_counter() - t0
    times = {name: [] for name in loops}
    for _ in range(rounds):
        for name, f in loops.items():  # interleaved: a change of machine load hits all three
            t0 = time.perf_counter()
            f()
            times[name].append(time.perf_counter() - t0)
    for name in loops:
        rec[f"call_ms_{name}"] = 1e3 * float(np.median(times[name]))
    return rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n_side", nargs="?", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    _drop_flux_cache()
    rec = measure(a.n_side, a.rounds)
    print(f"N = {rec['n_particles']} ({rec['cpu_model']})")
    for name in ("pairs", "pairs_grad_corr", "batched"):
        print(f"  {name:<16} first call {rec['first_call_s_' + name]:7.2f} s   "
              f"median call {rec['call_ms_' + name]:8.3f} ms")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rec, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
