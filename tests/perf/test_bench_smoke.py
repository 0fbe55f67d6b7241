"""``sphale bench --smoke``: the benchmark suite runs end to end and writes its records and plot.

Timings are not checked (the suite measures, the tests do not); the records must hold every
key of the issue's schema with finite values for the Taylor-Green rows.
"""
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numba

from sphale.bench import KEYS

ROOT = Path(__file__).resolve().parents[2]


def test_bench_smoke_writes_records_and_plot(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, "-m", "sphale.cli", "bench", "--smoke", "--json", str(out)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    records = json.loads(out.read_text())
    assert (tmp_path / "bench_cost_vs_n.png").stat().st_size > 1000
    cases = {r["case"] for r in records}
    assert {"taylor-green/residual", "taylor-green/rk3", "taylor-green-3d/residual", "taylor-green-3d/rk3",
            "jet-plate/time-to-solution", "jet-plate-hapr/time-to-solution", "dam-break/rk3",
            "jet-plate-3d-round/time-to-solution"} <= cases
    hapr = next(r for r in records if r["case"] == "jet-plate-hapr/time-to-solution")
    assert len(hapr["n_particles_by_level"]) == 2 and hapr["n_guards"] > 0
    for r in records:
        assert set(KEYS) <= set(r), r
        assert r["wall_seconds"] > 0 and r["n_particles"] > 0 and r["steps"] >= 1
        if r["case"].startswith(("taylor-green", "dam-break")):
            assert r["threads"] in (1, 2)
            assert r["cpu_model"] and r["llvm_cpu"]  # the CPU the figures belong to
            # the measured length below which per-particle passes ran on one thread
            assert r["serial_below"] == 0 if r["threads"] == 1 else r["serial_below"] >= 1000
            for k in ("particle_steps_per_s", "peak_rss_mb") + (("pair_interactions_per_s",)
                                                                if r["case"].startswith("taylor-green") else ()):
                assert math.isfinite(r[k]) and r[k] > 0, (k, r)
    if numba.config.NUMBA_NUM_THREADS >= 2:
        assert re.search(r"1 -> 2 threads speed-up \d+\.\d\d ", proc.stdout)
    else:  # one thread here: said, not left out
        assert "speed-up not measured: threads [1] only" in proc.stdout
