"""The threading helpers of ``sphale._numba``: short loops on one thread, the rest on all."""
import numba
import numpy as np
import pytest

from sphale import _numba
from sphale._numba import SERIAL_RANGE, SizedLoop, pnjit, prange, serial_below


@pnjit(size_arg="n", cache=False)
def _threads_seen(n, out):
    for i in prange(n):
        out[i] = numba.get_num_threads()


@pnjit(size_arg="n", cache=False)
def _fails(n, out):
    for i in prange(n):
        out[i] = 1.0
    raise ValueError("from the loop")


def test_sized_loop_is_a_wrapper_of_the_parallel_dispatcher():
    assert isinstance(_threads_seen, SizedLoop)
    assert _threads_seen.__name__ == "_threads_seen"
    assert _threads_seen.dispatcher.targetoptions.get("parallel")


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
def test_short_loops_run_on_one_thread_long_ones_on_all():
    old = numba.get_num_threads()
    numba.set_num_threads(2)
    try:
        below = serial_below(2)
        short = np.zeros(below - 1)
        _threads_seen(short.size, short)
        assert np.all(short == 1)
        assert numba.get_num_threads() == 2  # restored after the call
        long = np.zeros(below)
        _threads_seen(long.size, long)
        assert np.all(long == 2)
    finally:
        numba.set_num_threads(old)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
def test_thread_count_is_restored_when_the_loop_raises():
    old = numba.get_num_threads()
    numba.set_num_threads(2)
    try:
        with pytest.raises(ValueError, match="from the loop"):
            _fails(10, np.zeros(10))
        assert numba.get_num_threads() == 2
    finally:
        numba.set_num_threads(old)


def test_the_serial_threshold_comes_from_the_region_cost(monkeypatch):
    """Measured once per thread count: the cost of waking the threads over what one thread of
    two saves per element (70 us, the Intel VM's, gives its tuned 10,000), within bounds; none
    on one thread; ``SPHALE_SERIAL_BELOW`` fixes it."""
    lo, hi = SERIAL_RANGE
    for cost, want in ((70e-6, 10_000), (21e-6, 3_000), (0.0, lo), (1.0, hi)):
        monkeypatch.setattr(_numba, "_SERIAL_BELOW", {})
        monkeypatch.setattr(_numba, "region_cost", lambda t, c=cost: c)
        assert serial_below(2) == pytest.approx(want, abs=1), cost
    calls = []
    monkeypatch.setattr(_numba, "region_cost", lambda t: calls.append(t) or 70e-6)
    monkeypatch.setattr(_numba, "_SERIAL_BELOW", {})
    serial_below(2)
    serial_below(2)
    assert calls == [2]  # once per process and thread count
    assert serial_below(1) == 0
    monkeypatch.setattr(_numba, "_SERIAL_ENV", "1234")
    monkeypatch.setattr(_numba, "_SERIAL_BELOW", {})
    assert serial_below(2) == 1234


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
def test_the_region_cost_is_measured_on_the_threads_asked():
    old = numba.get_num_threads()
    try:
        # the least of three medians: on a machine busier than its cores (the suite's workers and
        # another job) one median can be a scheduler's time slice, about 10 ms
        cost = min(_numba.region_cost(2, calls=21) for _ in range(3))
        assert cost < 0.01  # an empty region: microseconds, not tens of milliseconds
        assert numba.get_num_threads() == old
    finally:
        numba.set_num_threads(old)
