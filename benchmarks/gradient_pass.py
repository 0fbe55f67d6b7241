"""The gradient pair pass: the solver's batched loop against the scalar one, on a settled case.

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/gradient_pass.py CASE [KEY=VALUE ...]

The case is built and stepped 20 times; both loops then fill their own buffer from the same state
(checked equal bit for bit), and are timed alternately, 5 rounds of calls each (about 2e6 pairs a
round): the median ms a call of each and their ratio (batched / scalar).
"""
import statistics
import sys
import time

import numpy as np

from sphale.config.load import parse_overrides
from sphale.kernels import KAPPA
from sphale.reconstruction.gradients import gradient_columns, interact_gradients_batched

sys.path.insert(0, __file__.rsplit("/", 1)[0])
sys.path.insert(0, __file__.rsplit("/", 1)[0] + "/../tests")
from reference import interact_gradients_pairs  # noqa: E402  the plain pair loop
from step_profile import ready_solver  # noqa: E402


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    case, over = argv[0], parse_overrides(argv[1:])
    sv, st = ready_solver(case, over)
    for _ in range(20):
        sv.step(st, sv.stable_dt(st))
    pa = st.particles
    sv.rebuild(st)
    sv.update_primitives(pa)
    sv.sync_ghosts(pa)
    bl, nl = sv.blocks, sv.pairs
    bufs = {name: np.zeros((bl.n_rows, gradient_columns(sv.dim))) for name in ("scalar", "batched")}
    loops = {"scalar": interact_gradients_pairs, "batched": interact_gradients_batched}

    def call(name):
        loops[name](pa.n_real, sv.kid, KAPPA, pa.x, pa.h, pa.w, pa.rho, pa.v, nl.ptr, nl.idx, bl.start, bl.off,
                    bufs[name])

    for name in loops:
        call(name)
    if not np.array_equal(bufs["scalar"], bufs["batched"]):
        print("the two loops differ", file=sys.stderr)
        return 1
    calls = int(max(5, 2e6 / max(nl.n_pairs, 1)))
    times = {name: [] for name in loops}
    for _ in range(5):
        for name in loops:
            t = time.perf_counter()
            for _ in range(calls):
                call(name)
            times[name].append((time.perf_counter() - t) / calls)
    a, b = (statistics.median(times[k]) for k in ("scalar", "batched"))
    print(f"{case} {' '.join(argv[1:])}: N {pa.n_real} (+{pa.n_ghost} ghosts), {nl.n_pairs} stored pairs: "
          f"scalar {1e3 * a:.3f} ms, batched {1e3 * b:.3f} ms a call, batched / scalar {b / a:.3f} (bit for bit equal)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
