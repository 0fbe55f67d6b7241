"""The short-loop threshold measured on this machine against the fixed 10,000 of before.

    python benchmarks/serial_threshold.py CASE [--rounds 10] [--steps 20] [--set KEY=VALUE ...]

One process, one flow, 2 threads: ``--rounds`` rounds of ``--steps`` steps with the measured
threshold (``sphale._numba.serial_below``) and as many with 10,000, alternated A B B A ...,
so that the machine's drift cancels; prints the median ms per step of each and the median
and range of the ratios of the rounds. The flow is bitwise the same either way: only which
per-particle passes run on one thread changes. Steps at the initial state's dt, no rebuild
(as ``step_profile.py``).
"""
import argparse
import time

import numba
import numpy as np

from sphale import _numba
from sphale.config.load import parse_overrides
from step_profile import ready_solver  # benchmarks/, the script's folder

FIXED = 10_000


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    if numba.config.NUMBA_NUM_THREADS < 2:
        raise SystemExit("needs 2 Numba threads (NUMBA_NUM_THREADS)")
    over = parse_overrides(args.set)  # as `sphale run --set` reads them
    solver, state = ready_solver(args.case, over)
    numba.set_num_threads(2)
    measured = _numba.serial_below(2)
    dt = solver.stable_dt(state)
    for _ in range(10):
        solver.step(state, dt)
    ta, tb = [], []
    for r in range(args.rounds):
        order = ((measured, ta), (FIXED, tb)) if r % 2 == 0 else ((FIXED, tb), (measured, ta))
        for below, acc in order:
            _numba._SERIAL_BELOW[2] = below
            t = time.perf_counter()
            for _ in range(args.steps):
                solver.step(state, dt)
            acc.append(1e3 * (time.perf_counter() - t) / args.steps)
    ta, tb = np.array(ta), np.array(tb)
    q = ta / tb
    print(f"{args.case} {over or ''}: N = {state.particles.n_real}, measured threshold {measured} "
          f"(region cost {1e6 * _numba.region_cost(2):.1f} us): {np.median(ta):.2f} ms/step against "
          f"{np.median(tb):.2f} at {FIXED:,}; ratio median {np.median(q):.3f} [{q.min():.3f}, {q.max():.3f}]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
