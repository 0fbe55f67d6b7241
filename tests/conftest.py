"""Makes tests/reference.py importable from every test folder (``from reference import ...``)."""
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

if os.environ.get("PYTEST_XDIST_WORKER"):
    # the workers of `make test` share the cores: one Numba thread each, so that two parallel
    # regions never contend for one core (the tests of thread counts set their own)
    import numba

    numba.set_num_threads(1)
