"""The pair-count floor of a refined run's cost: the tall jet, uniform B/30 against HAPR per-level.

The SPH core's work is the pairs within the support. This counts them per unit of simulated
time (a level's pairs once per step of its own: the fine level sub-cycles twice per coarse
step), with the list entries and the material particles, and times the two pair passes (flux,
gradients) per list and per interaction, so that a refined run's wall time can be set against
what its pairs allow:

    python benchmarks/hapr_pairs.py [--threads 1] [--reps 15]

Both cases run 20 steps from the free-streamline start first. Run it on a quiet machine for
the timings; the counts do not depend on it.
"""
import argparse
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from step_profile import ready_solver  # noqa: E402

from sphale.config.load import parse_overrides  # noqa: E402
from sphale.fluxes.sph_ale import flux_columns, interact_sph_ale_batched  # noqa: E402
from sphale.kernels import KAPPA  # noqa: E402
from sphale.neighbours.cell_list import count_interactions  # noqa: E402
from sphale.reconstruction.gradients import gradient_columns, interact_gradients_batched  # noqa: E402
from sphale.refinement.hapr import material_mask  # noqa: E402

CASES = {
    "uniform B/30": ["discretisation.dx=0.001", "jet.inlet_height=0.36"],
    "HAPR B/15 -> B/30, per-level": ["discretisation.dx=0.002", "jet.refine_below=0.051", "jet.inlet_height=0.36",
                                     'refinement.time_stepping="per_level"'],
}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--reps", type=int, default=15)
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    totals = {}
    for name, sets in CASES.items():
        solver, state = ready_solver("jet-plate", parse_overrides(sets))
        for _ in range(20):
            solver.step(state, solver.stable_dt(state))
        pa = state.particles
        wk = solver.work
        solver.rates(pa, 0)  # gradients and primitives of the current state
        if not solver.levels.refined:
            plans, steps = {"all": (solver.nl, solver.blocks_all)}, {"all": 2}  # two B/30 steps per coarse step
        else:
            plans = {f"level {l}": p for l, p in solver.levels.level_plans.items()}
            steps = {f"level {l}": 2 ** l for l in solver.levels.level_plans}
        material = int(material_mask(pa, inlet=True).sum())  # every level's, as summary.json's n_particles
        ent = inter = 0
        for lab, (pairs, bl) in plans.items():
            buf = wk.buffer(bl.n_rows, max(flux_columns(solver.dim), gradient_columns(solver.dim)))
            tf, tg = [], []
            for _ in range(args.reps):
                t0 = time.perf_counter()
                interact_sph_ale_batched(pa.n_real, solver.kid, solver.low_dissipation, KAPPA, pa.x, pa.h, pa.w, pa.rho,
                                         pa.v, pa.v0, pa.kind, wk.grad_rho, wk.grad_v, pairs.ptr, pairs.idx, bl.start,
                                         bl.off, solver.rho0, solver.c0, solver.p0, solver.eta, buf)
                t1 = time.perf_counter()
                interact_gradients_batched(pa.n_real, solver.kid, KAPPA, pa.x, pa.h, pa.w, pa.rho, pa.v, pairs.ptr,
                                           pairs.idx, bl.start, bl.off, buf)
                tg.append(time.perf_counter() - t1)
                tf.append(t1 - t0)
            n_in = count_interactions(pairs, pa.x, pa.h, KAPPA)
            ent += steps[lab] * pairs.idx.size
            inter += steps[lab] * n_in
            f, g = float(np.median(tf)), float(np.median(tg))
            print(f"{name}, {lab}: {pairs.idx.size} list entries, {n_in} interactions, x{steps[lab]} per coarse step; "
                  f"flux {1e3 * f:.2f} ms ({1e9 * f / n_in:.1f} ns an interaction), "
                  f"gradients {1e3 * g:.2f} ms ({1e9 * g / n_in:.1f} ns)")
        totals[name] = (ent, inter, material)
        print(f"{name}: per coarse step {ent} list entries, {inter} interactions; {material} material particles")
    (e0, i0, m0), (e1, i1, m1) = totals.values()
    print(f"refined / uniform: interactions {i1 / i0:.3f} x, list entries {e1 / e0:.3f} x, material particles "
          f"{m1 / m0:.3f} x: the wall time a refinement costing nothing of its own would take")


if __name__ == "__main__":
    main()
