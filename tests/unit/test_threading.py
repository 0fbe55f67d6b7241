"""The threading helpers of ``sphale._numba``: short loops on one thread, the rest on all."""
import numba
import numpy as np
import pytest

from sphale._numba import SERIAL_BELOW, SizedLoop, pnjit, prange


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
        short = np.zeros(SERIAL_BELOW - 1)
        _threads_seen(short.size, short)
        assert np.all(short == 1)
        assert numba.get_num_threads() == 2  # restored after the call
        long = np.zeros(SERIAL_BELOW)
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
