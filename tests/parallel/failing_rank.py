"""Run under mpiexec by test_mpi.py: ``sphale`` with the jet's case hook raising on one rank.

    mpiexec -n 2 python failing_rank.py RANK STEP run jet-plate --out DIR ...

The case module's ``on_step`` (called at the end of every step, on every rank) raises a
RuntimeError on rank RANK once the step count reaches STEP; the rest is the command line's.
"""
import sys
import time

import sphale.cases.jet_plate as jet_plate
from sphale.cli import main
from sphale.parallel.comm import world

rank, step = int(sys.argv[1]), int(sys.argv[2])
on_step = jet_plate.on_step


def failing(state, solver):
    on_step(state, solver)
    if world().rank == rank and state.step >= step:
        print(f"failing_rank.py: raising at {time.time():.3f}", file=sys.stderr, flush=True)
        raise RuntimeError(f"injected failure at step {state.step}")


jet_plate.on_step = failing
sys.exit(main(sys.argv[3:]))
