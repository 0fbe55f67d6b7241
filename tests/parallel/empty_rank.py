"""Run under mpiexec -n 2 by test_mpi.py: a rank left without particles (every particle moved to
rank 0) steps on, then gets particles back at the next build; rank 0 prints one JSON list."""
import json

import numpy as np

from sphale.cases import get_case_module
from sphale.cases.loading import load_case
from sphale.parallel.comm import world
from sphale.parallel.solver import DistributedSolver

comm = world()
cfg = load_case("taylor-green", {"taylor_green.n": 20, "output.vtk": False})
solver = DistributedSolver(cfg, get_case_module("taylor-green"), comm)
state = solver.initial_state()
m0 = comm.sum_array(np.array([state.particles.m[: state.particles.n_real].sum()]))[0]
solver.dec.cut[0] = 10.0  # the first cut beyond the box: everything on rank 0
solver.rebuild(state)
emptied = state.particles.n_real
for _ in range(3):
    solver.step(state, solver.stable_dt(state))
solver.dec.cut[0] = 0.5
solver.rebuild(state)
for _ in range(3):
    solver.step(state, solver.stable_dt(state))
pa = state.particles
n, m = comm.sum_array(np.array([pa.n_real, pa.m[: pa.n_real].sum()]))
rows = comm.gather({"rank": comm.rank, "emptied": emptied, "now": pa.n_real, "total": n, "mass_ratio": m / m0})
if comm.rank == 0:
    print(json.dumps(rows))
