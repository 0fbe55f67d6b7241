"""The peak memory a run reports is its own, not its launcher's (machine.peak_rss_mb)."""
import subprocess
import sys

import numpy as np

from sphale.machine import peak_rss_mb

CHILD = "from sphale.machine import peak_rss_mb; import resource; print(peak_rss_mb(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)"


def test_a_child_of_a_large_process_reports_its_own_peak():
    big = np.ones(400 * 2**20 // 8)  # 400 MB resident in this process
    assert peak_rss_mb() > 400
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, check=True).stdout.split()
    own, maxrss = float(out[0]), float(out[1])
    assert own < 150, (own, maxrss)  # an interpreter and sphale.machine
    del big


def test_the_peak_follows_an_allocation():
    before = peak_rss_mb()
    a = np.ones(int(before + 120) * 2**20 // 8)  # past the peak so far
    assert peak_rss_mb() >= before + 100
    del a
