"""Where a step's time goes: each compiled pass the solver calls, timed around its call.

    .venv/bin/python benchmarks/step_profile.py CASE [--steps 300] [--threads 1,2] [--set KEY=VALUE ...]
                                                [--json FILE]

``CASE``: a built-in case name or a case file (``benchmarks/cases/dam_break_pysph.toml``,
``jet-plate --set discretisation.dx=0.001``). The case runs 20 steps to settle, then for each
thread count (in the order given; ``1,2,1,2`` repeats them) 5 untimed steps and ``--steps``
timed ones. Every compiled loop that ``sphale.solver`` calls by name (and the dual-time
pseudo-step) is wrapped by a timer; "python, between" is the step's wall time less the sum of
the timed calls: the orchestration in Python, the NumPy work (outlets, inlets, wall safety
net) and the case's sampling. A pass's time at 2 threads that is not half its time at 1 says
where the step loses its threads. Run it on a quiet machine: another job on a core of a
2-core machine makes every 2-thread figure meaningless.
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import time

import numba

import sphale.api as sph
import sphale.solver as solver_module
import sphale.time.dual as dual_module
from sphale.bench import cpu_model
from sphale.cases import get_case_module
from sphale.config.load import parse_overrides
from sphale.solver import Solver

#: NumPy / Python helpers of the solver timed as passes too (not compiled, but named)
PYTHON_PASSES = ("make_ghosts", "build_neighbours", "cell_order", "plan_blocks", "apply_outlets", "apply_inlets",
                 "enforce_walls")


def ready_solver(case, over):
    """(solver, state) of a case with its overrides, built and with its primitives: ready to step."""
    cfg = sph.load_case(case, over)
    solver = Solver(cfg, get_case_module(cfg.case.template))
    state = solver.initial_state()
    solver.rebuild(state)
    solver.update_primitives(state.particles)
    return solver, state


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    over = parse_overrides(args.set)  # as `sphale run --set` reads them
    solver, state = ready_solver(args.case, over)

    acc = collections.defaultdict(float)
    calls = collections.Counter()

    def wrap(module, name):
        f = getattr(module, name)

        def timed(*a, **k):
            t = time.perf_counter()
            out = f(*a, **k)
            acc[name] += time.perf_counter() - t
            calls[name] += 1
            return out

        setattr(module, name, timed)

    for name in dir(solver_module):
        obj = getattr(solver_module, name)
        if type(obj).__name__ in ("CPUDispatcher", "SizedLoop") or name in PYTHON_PASSES:
            wrap(solver_module, name)
    wrap(dual_module, "_pseudo_step")  # the only loop of time/dual.py called from Python

    dt = solver.stable_dt(state)
    for _ in range(20):
        solver.step(state, dt)
    rows = []
    print(f"{args.case} {over or ''} on {cpu_model()}, threading layer {numba.threading_layer()}")
    for th in (int(t) for t in args.threads.split(",")):
        numba.set_num_threads(th)
        for _ in range(5):
            solver.step(state, dt)
        acc.clear()
        calls.clear()
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(args.steps):
            solver.step(state, dt)
        wall = (time.perf_counter() - w0) / args.steps
        cpu = (time.process_time() - c0) / args.steps
        pa = state.particles
        pairs = solver.nl.n_pairs  # stored entries of the half list (skin included): a pass's ns per pair
        print(f"\nthreads {th}: N = {pa.n_real} (+{pa.n_ghost} ghosts), {pairs} stored pairs, step "
              f"{1e3 * wall:.3f} ms wall, {1e3 * cpu:.3f} ms CPU")
        passes = {}
        for name, v in sorted(acc.items(), key=lambda kv: -kv[1]):
            passes[name] = {"ms_per_step": 1e3 * v / args.steps, "calls_per_step": calls[name] / args.steps}
            print(f"  {name:34s} {1e3 * v / args.steps:8.3f} ms/step {calls[name] / args.steps:6.2f} calls/step "
                  f"{1e6 * v / max(calls[name], 1):8.1f} us/call {1e9 * v / max(calls[name], 1) / max(pairs, 1):7.2f} "
                  "ns/pair")
        between = wall - sum(acc.values()) / args.steps
        print(f"  {'(python, between)':34s} {1e3 * between:8.3f} ms/step")
        rows.append({"threads": th, "n_particles": pa.n_real, "n_ghosts": pa.n_ghost, "pairs": pairs,
                     "step_ms": 1e3 * wall,
                     "cpu_ms": 1e3 * cpu, "passes": passes, "python_between_ms": 1e3 * between})
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"case": args.case, "overrides": over, "cpu_model": cpu_model(),
                       "threading_layer": numba.threading_layer(), "load_average": os.getloadavg()[0],
                       "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
