"""The one place compiled loops get their decorators and threading settings.

Threading layer: ``workqueue`` by default. On a loaded 2-core machine the OpenMP
layer was measured tens of times slower with 2 threads when another process held
a core; workqueue degrades gracefully. Override with NUMBA_THREADING_LAYER.
"""
import os

import numba
from numba import njit as _njit
from numba import prange  # noqa: F401  (re-exported)

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"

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
