"""Distributed (MPI) scaling of the RK3 step: Taylor-Green 2D, particles per rank fixed (weak)
or total fixed (strong). ``sphale bench --mpi weak|strong`` runs it for each rank count; one
point by hand:

    mpiexec -n R python -m sphale.bench_mpi --per-rank 50000 [--steps 30] [--threads 1]
    mpiexec -n R python -m sphale.bench_mpi --total 100000

Each invocation is one point (R ranks): it builds the initial state, takes ``--warm`` steps
untimed, then times ``--steps`` steps between two barriers and prints one JSON line (rank 0):
ranks, threads, particles, seconds per step, particle-steps/s, particle-steps/s per rank, the
halo's size against the owned particles (mean over ranks), and the bytes one residual evaluation
sends (both halo messages, all ranks), the seconds per step of each message phase (halo
build, migration, the state and gradient exchanges) and of each pass of the step (gradients,
fluxes, ghosts, halo exchange, stage combinations, primitives, builds, rebuild test, time step;
the slowest rank's). Weak-scaling
efficiency = particle-steps/s per rank of R ranks over that of one rank (same particles per rank). ``--record FILE`` appends the line.
Without mpiexec it is the one-process run (the serial solver, no mpi4py).
"""
from __future__ import annotations

import argparse
import json
import math
import time

import numba
import numpy as np

from .bench import cpu_model
from .cases import get_case_module
from .cases.loading import load_case
from .parallel.comm import world
from .solver import Solver


#: the solver's passes timed per step (``pass_seconds_per_step``; "fluxes" is the rest of a
#: residual evaluation: the flux pass and its per-particle updates; "rebuild" includes the halo
#: build, "halo_build", which is also given alone; "halo_state" and "halo_gradients": the two
#: per-evaluation exchanges, waiting for the other ranks included)
PASSES = ("rates", "gradients", "sync_ghosts", "exchange_halo", "_combine", "update_primitives", "rebuild",
          "needs_rebuild", "stable_dt")


def _time_passes(solver) -> dict:
    """Wrap the solver's passes with wall-clock accumulators (seconds, by pass name)."""
    acc = dict.fromkeys([p for p in PASSES if p != "exchange_halo"], 0.0)
    acc.update({"halo_build": 0.0, "halo_state": 0.0, "halo_gradients": 0.0})

    def wrap(name):
        fn = getattr(solver, name)

        def timed(*a, **k):
            key = f"halo_{a[1]}" if name == "exchange_halo" else name  # (pa, what)
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                acc[key] += time.perf_counter() - t0
        setattr(solver, name, timed)

    for name in PASSES:
        wrap(name)
    return acc


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--per-rank", type=int, help="particles per rank (weak scaling)")
    g.add_argument("--total", type=int, help="particles in all (strong scaling)")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--warm", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--record", default=None)
    args = ap.parse_args(argv)
    numba.set_num_threads(args.threads)
    comm = world()
    ranks = 1 if comm is None else comm.size
    total = args.per_rank * ranks if args.per_rank else args.total
    n_side = int(round(math.sqrt(total)))
    cfg = load_case("taylor-green", {"taylor_green.n": n_side, "output.vtk": False})
    case = get_case_module(cfg.case.template)
    if comm is None:
        solver = Solver(cfg, case)
    else:
        from .parallel.solver import DistributedSolver

        solver = DistributedSolver(cfg, case, comm)
    state = solver.initial_state()
    for _ in range(args.warm):
        solver.step(state, solver.stable_dt(state))
    passes = _time_passes(solver)
    if comm is not None:
        solver.halo.seconds = dict.fromkeys(solver.halo.seconds, 0.0)
        comm.barrier()
    t0 = time.perf_counter()
    for _ in range(args.steps):
        solver.step(state, solver.stable_dt(state))
    if comm is not None:
        comm.barrier()
    wall = time.perf_counter() - t0
    pa = state.particles
    n_all = pa.n_real if comm is None else solver.n_global
    halo = pa.n_halo / max(pa.n_real, 1)
    sent = 0.0
    phases = {}
    names = sorted(passes)
    per_pass = np.array([passes[k] for k in names]) / args.steps
    if comm is not None:
        per_pass = comm.max_array(per_pass)
    # the flux pass and the rest of a residual evaluation: its time less the passes inside it
    per_pass = dict(zip(names, per_pass.tolist()))
    per_pass["rates"] -= (per_pass["gradients"] + per_pass["sync_ghosts"] + per_pass["halo_state"]
                          + per_pass["halo_gradients"])
    per_pass["fluxes"] = per_pass.pop("rates")
    if comm is not None:
        names = sorted(solver.halo.seconds)
        worst = comm.max_array(np.array([solver.halo.seconds[k] for k in names]))
        phases = {k: float(v) / args.steps for k, v in zip(names, worst)}
        halo = float(comm.sum_array(np.array([halo]))[0]) / ranks
        # both messages of one evaluation, as the last exchanges sent them, all ranks
        sent = float(comm.sum_array(np.array([float(sum(solver.halo.bytes.values()))]))[0])
    rec = {"benchmark": "mpi_scaling", "mode": "weak" if args.per_rank else "strong", "ranks": ranks,
           "threads": args.threads, "particles": int(n_all), "particles_per_rank": n_all / ranks,
           "steps": args.steps, "seconds_per_step": wall / args.steps,
           "particle_steps_per_s": n_all * args.steps / wall,
           "particle_steps_per_s_per_rank": n_all * args.steps / wall / ranks,
           "halo_over_owned": halo, "halo_bytes_per_evaluation": sent,
           "message_seconds_per_step": phases, "pass_seconds_per_step": per_pass, "cpu": cpu_model()}
    if comm is None or comm.rank == 0:
        line = json.dumps(rec)
        print(line)
        if args.record:
            with open(args.record, "a") as f:
                f.write(line + "\n")


if __name__ == "__main__":
    main()
