"""The one place compiled loops get their decorators and threading settings.

Threading layer: **OpenMP with a passive wait policy** where the machine has it
(GNU libgomp), ``workqueue`` otherwise. On a 2-core machine, jet-plate at
dx = B/30 (6,462 particles, 2 threads), median step: OpenMP passive 20.3-20.8 ms,
workqueue 29.4-30.0 ms (idle machine); with another process holding a core, OpenMP
passive 37.0 ms, workqueue 40.0 ms, OpenMP with its default spinning wait 50.1 ms
(mean 68.7 ms: the spinning threads take the core the other process needs). Workqueue wakes its threads for every parallel loop,
which at this size costs about a third of the step. ``OMP_WAIT_POLICY`` only acts if
set before libgomp loads (the first parallel loop), so it is set here.

Short loops: a parallel region wakes the other threads, ~70 us on a 2-core machine
(an empty ``prange`` loop: 75 us on 2 threads, 7 us on one), more than a per-particle pass
over a few thousand particles takes; :class:`SizedLoop` runs those on the calling thread,
below a length measured from that cost on the machine at hand (:func:`serial_below`).

Override with ``NUMBA_THREADING_LAYER`` (``workqueue``, ``omp``, ``tbb``) and
``OMP_WAIT_POLICY``. GNU OpenMP is not fork-safe: a forked child (not fork + exec, as
subprocess does) must not run parallel loops after the parent has.
"""
import inspect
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


#: ``SPHALE_SERIAL_BELOW``: a fixed threshold (elements) instead of the measured one
_SERIAL_ENV = os.environ.get("SPHALE_SERIAL_BELOW")

#: per element of a per-particle pass, the time one thread of two saves (s): a pass of n
#: elements is worth its threads when n times this exceeds the cost of a parallel region.
#: Set where a region cost ~70 us and 10,000 was the measured best (the jet
#: at B/30, 6,462 particles, ran faster with its passes serial than at a threshold of 4,000)
SAVED_PER_ELEMENT = 7e-9

#: the measured threshold's bounds (elements): a timing spoiled by a busy machine stays sane
SERIAL_RANGE = (1_000, 50_000)

_SERIAL_BELOW: dict = {}  # threads -> threshold, measured once per process and thread count


def serial_below(threads=None) -> int:
    """The length below which a :class:`SizedLoop` runs on one thread, for ``threads`` threads
    (default: the current count).

    Measured once per process and thread count: the median cost of an empty parallel region
    on those threads less that on one (waking the sleeping threads: 10 to 70 us on the 2-core
    machines measured), over :data:`SAVED_PER_ELEMENT`, within
    :data:`SERIAL_RANGE`. ``SPHALE_SERIAL_BELOW`` fixes it instead. One thread: no threshold
    (0). Which loops run serial never changes a result (every loop is bitwise the same on
    any thread count).
    """
    get, _ = _thread_mask()
    t = int(get()) if threads is None else int(threads)
    if t <= 1:
        return 0
    if t not in _SERIAL_BELOW:
        if _SERIAL_ENV is not None:
            _SERIAL_BELOW[t] = int(_SERIAL_ENV)
        else:
            lo, hi = SERIAL_RANGE
            _SERIAL_BELOW[t] = int(min(max(region_cost(t) / SAVED_PER_ELEMENT, lo), hi))
    return _SERIAL_BELOW[t]


def region_cost(threads, calls=101) -> float:
    """Median seconds an empty parallel region costs on ``threads`` threads more than on one."""
    import time

    import numpy as np

    get, put = _thread_mask()
    old = get()
    out = np.zeros(max(int(threads), 1) * 4)
    med = []
    try:
        for t in (int(threads), 1):
            put(t)
            _empty_region(out)  # the pool started, the dispatcher compiled or loaded
            ts = np.empty(calls)
            for c in range(calls):
                t0 = time.perf_counter()
                _empty_region(out)
                ts[c] = time.perf_counter() - t0
            med.append(float(np.median(ts)))
    finally:
        put(old)
    return max(med[0] - med[1], 0.0)


class SizedLoop:
    """A short parallel loop runs on one thread: waking the others costs more than it saves.

    On a 2-core machine (OpenMP, passive wait: the default here), dam break of
    2,211 particles, per call on 1 / 2 threads: ghost update (~500 ghosts) 24 / 94 us,
    gradient finish 61 / 129 us, stage combination 66 / 136 us: a parallel region costs
    about 70 us of thread wake-up on this machine, and a small RK3 step has about 28 of them.
    The loops of :func:`serial_below` elements and more keep every thread (at N = 1e5 they
    scale); that length is measured on the machine, once per process. Called from Python only
    (the dispatcher is ``.dispatcher``; results are bitwise the same on any thread count, as
    for every loop here).
    """

    def __init__(self, dispatcher, size_arg):
        self.dispatcher = dispatcher
        self.size_arg = size_arg
        self.__name__ = dispatcher.__name__
        self.__doc__ = dispatcher.__doc__
        self.__wrapped__ = dispatcher.py_func

    def __call__(self, *args):
        sa = self.size_arg
        size = args[sa] if isinstance(sa, int) else args[sa[1]] - args[sa[0]]
        get, put = _thread_mask()
        threads = get()
        if threads > 1:
            below = _SERIAL_BELOW.get(threads)
            if below is None:
                below = serial_below(threads)
            if size < below:
                put(1)
                try:
                    return self.dispatcher(*args)
                finally:
                    put(threads)
        return self.dispatcher(*args)

    def __getattr__(self, name):  # signatures, overloads, py_func, ... of the dispatcher
        return getattr(self.dispatcher, name)


_MASK = None


def _thread_mask():
    """(get, set) of Numba's thread mask of the calling thread: the unchecked functions behind
    ``numba.get_num_threads`` / ``set_num_threads`` once the pool runs (3.6 -> 0.5 us a
    call, ~25 calls a step), the public ones before that or if Numba renames them."""
    global _MASK
    if _MASK is not None:
        return _MASK
    from numba.np.ufunc import parallel

    get = getattr(parallel, "_get_num_threads", None)
    put = getattr(parallel, "_set_num_threads", None)
    if not (getattr(parallel, "_is_initialized", False) and callable(get) and callable(put)):
        return numba.get_num_threads, numba.set_num_threads
    _MASK = (get, put)
    return _MASK


def pnjit(fn=None, size_arg=None, **kwargs):
    """``njit(parallel=True)``: for ``prange`` gather loops over particles.

    ``size_arg``: the name of the argument that holds the loop's length, or the names
    (lo, hi) of a loop over [lo, hi); the loop then runs on one thread below
    :func:`serial_below` (:class:`SizedLoop`; Python callers only).
    """
    kwargs.setdefault("parallel", True)

    def wrap(f):
        d = njit(**kwargs)(f)
        if size_arg is None:
            return d
        names = list(inspect.signature(f).parameters)
        if isinstance(size_arg, tuple):
            return SizedLoop(d, tuple(names.index(a) for a in size_arg))
        return SizedLoop(d, names.index(size_arg))

    return wrap if fn is None else wrap(fn)


@_njit(parallel=True, cache=True)
def _empty_region(out):
    """A parallel loop with next to no work: what waking the threads costs (:func:`region_cost`)."""
    for i in prange(out.size):
        out[i] = 0.0
