"""The one place compiled loops get their decorators and threading settings.

Threading layer: **OpenMP with a passive wait policy** where the machine has it
(GNU libgomp), ``workqueue`` otherwise. Measured on the shared 2-core VM, jet-plate at
dx = B/30 (6,462 particles, 2 threads), median step: OpenMP passive 20.3-20.8 ms,
workqueue 29.4-30.0 ms (idle machine); with another process holding a core, OpenMP
passive 37.0 ms, workqueue 40.0 ms, OpenMP with its default spinning wait 50.1 ms
(mean 68.7 ms: the spinning threads take the core the other process needs, which is
the collapse measured earlier). Workqueue wakes its threads for every parallel loop,
which at this size costs about a third of the step. ``OMP_WAIT_POLICY`` only acts if
set before libgomp loads (the first parallel loop), so it is set here.

Override with ``NUMBA_THREADING_LAYER`` (``workqueue``, ``omp``, ``tbb``) and
``OMP_WAIT_POLICY``. GNU OpenMP is not fork-safe: a forked child (not fork + exec, as
subprocess does) must not run parallel loops after the parent has.
"""
import os

import numba
from numba import njit as _njit
from numba import prange  # noqa: F401  (re-exported)

if "NUMBA_THREADING_LAYER" not in os.environ:
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]
    numba.config.THREADING_LAYER = "default"

FASTMATH = os.environ.get("SPHALE_FASTMATH", "0") == "1"


def njit(*args, **kwargs):
    """``numba.njit`` with cache=True and the project's fastmath flag."""
    kwargs.setdefault("cache", True)
    kwargs.setdefault("fastmath", FASTMATH)
    if args and callable(args[0]) and len(args) == 1 and not kwargs.get("_called"):
        return _njit(cache=kwargs["cache"], fastmath=kwargs["fastmath"])(args[0])
    return _njit(*args, **kwargs)


def pnjit(fn=None, **kwargs):
    """``njit(parallel=True)``: for ``prange`` gather loops over particles."""
    kwargs.setdefault("parallel", True)
    if fn is None:
        return lambda f: njit(**kwargs)(f)
    return njit(**kwargs)(fn)
