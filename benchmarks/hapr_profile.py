"""Share of the step time that HAPR adds: interpolation, (de-)refinement, gathers, lists.

Times the refinement's functions inside the steps of a refined jet (wrapping them with
timers, no change to the numerics) and prints each one's share of the step:

    python benchmarks/hapr_profile.py [--threads 1] [--dx 0.002] [--steps 300] [--refine-below 0.051]
                                      [--per-level] [--inlet-height 0.36] [--interpolation mls2] [--motion]
                                      [--uniform]

Each line gives the calls too; the last line the step's wall time per simulated millisecond, which
``--uniform`` (the same jet, uniform at the fine spacing dx/2, no zone: run it for twice the steps)
gives for the run the refinement replaces.
"""
import argparse
import time

import numba

import sphale.api as sph
import sphale.neighbours.cell_list  # noqa: F401
import sphale.refinement.hapr as hapr
import sphale.refinement.levels as levels_mod
import sphale.solver as solver_mod
from sphale.simulation import Simulation

TIMES: dict = {}
CALLS: dict = {}


def timed(owner, name, label):
    fn = getattr(owner, name)

    def wrapper(*a, **k):
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            TIMES[label] = TIMES.get(label, 0.0) + time.perf_counter() - t0
            CALLS[label] = CALLS.get(label, 0) + 1

    setattr(owner, name, wrapper)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--dx", type=float, default=0.002, help="coarse spacing (m); B = 0.03 m")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--refine-below", type=float, default=0.051, help="H_a (m)")
    ap.add_argument("--per-level", action="store_true", help="refinement.time_stepping = per_level")
    ap.add_argument("--inlet-height", type=float, default=None, help="jet.inlet_height (m): 0.36 for the tall jet")
    ap.add_argument("--interpolation", choices=["mls", "mls2", "shepard"], default=None,
                    help="refinement.interpolation (default: the case's)")
    ap.add_argument("--motion", action="store_true",
                    help="scheme.corrections = [\"motion\"] (the RH validation runs; the guards' correction timed)")
    ap.add_argument("--uniform", action="store_true", help="the same jet uniform at dx/2, no zone (the reference)")
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    timed(hapr.Hapr, "refresh", "interpolation (refresh)")
    timed(hapr.Hapr, "adapt", "refine / de-refine (adapt)")
    timed(hapr.Hapr, "prepare", "cross-level gathers (prepare)")
    timed(hapr.Hapr, "assign_roles", "roles")
    timed(hapr.Hapr, "regularise_dormant", "dormant mothers' shift")
    timed(hapr.Hapr, "correct_guard_motion", "guards' motion correction")
    timed(levels_mod, "build_level_neighbours", "per-level neighbour lists")
    timed(levels_mod, "level_cell_order", "per-level cell sort")
    timed(solver_mod.Solver, "step", "step (total)")
    over = {"output.vtk": False, "time.t_end": 1.0}
    if args.uniform:
        over["discretisation.dx"] = args.dx / 2
    else:
        over.update({"discretisation.dx": args.dx, "jet.refine_below": args.refine_below})
        if args.per_level:
            over["refinement.time_stepping"] = "per_level"
        if args.interpolation:
            over["refinement.interpolation"] = args.interpolation
    if args.inlet_height:
        over["jet.inlet_height"] = args.inlet_height
    if args.motion:
        over["scheme.corrections"] = ["motion"]
    cfg = sph.load_case("jet-plate", over)
    sim = Simulation(cfg)
    solver = sim.solver_cls(cfg, sim.case_module)
    state = solver.initial_state()
    for _ in range(20):  # compiled, first touches
        solver.step(state, solver.stable_dt(state))
    TIMES.clear()
    CALLS.clear()
    t0 = state.t
    for _ in range(args.steps):
        solver.step(state, solver.stable_dt(state))
    total = TIMES["step (total)"]
    for k, v in sorted(TIMES.items(), key=lambda kv: -kv[1]):
        print(f"{k:32s} {v:8.3f} s  {100 * v / total:5.1f} %  {CALLS[k]:6d} calls")
    if solver.levels.refined:
        print(solver.levels.hapr.census(state.particles))
    print(f"step wall time per simulated ms: {total / ((state.t - t0) * 1e3):.4f} s")


if __name__ == "__main__":
    main()
