"""The size and cost estimate against measured runs (issue 44; validation tier).

The jet at a coarse dx to its end, the round jet at a coarse dx and a short t_end, and a refined jet
(jet.refine_below), each ``sphale run --threads 1`` in its own process after a one-step warm-up (the
compiled loops in Numba's cache): the estimated peak memory within 20 % of the measured RSS and the
estimated wall time within a factor 1.5 of the measured one. The machine is shared, so the rates are
measured first, here and now (:func:`sphale.estimate.calibrate`: Taylor-Green's RK3 step at two sizes
per dimension, about 20 s), and the runs read them (``SPHALE_CALIBRATION``), as they would read
``sphale bench``'s. Measured figures: benchmarks/results/2026-12-25_estimate_accuracy.json
(``python benchmarks/estimate_accuracy.py``). About 4 minutes.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sphale import estimate as est

ROUND = ["case.dim=3", 'jet.shape="round"']
RUNS = {
    "jet": ["discretisation.dx=0.003"],  # B/10 to 30 B/U: 5,000 steps
    "round jet": ROUND + ["discretisation.dx=0.00375", "time.t_end=0.01"],  # D/8, 445 steps
    "refined jet": ["discretisation.dx=0.003", "jet.refine_below=0.03", "time.t_end=0.01"],  # 1,112 steps
}


def sphale(*args, extra_env=None, timeout=3600):
    """``sphale`` in a subprocess (this checkout's package first on the path)."""
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root / "src")] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env.update(extra_env or {})
    return subprocess.run([sys.executable, "-m", "sphale", *map(str, args)], env=env, stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    path = tmp_path_factory.mktemp("calibration") / "calibration.json"
    est.calibrate(path, threads=1)
    return path


@pytest.mark.slow
@pytest.mark.parametrize("name", list(RUNS))
def test_estimate_against_the_run(name, calibration, tmp_path):
    over = RUNS[name]
    env = {"SPHALE_CALIBRATION": str(calibration)}
    warm = [o for o in over if not o.startswith("time.t_end")] + ["time.max_steps=1"]
    r = sphale("run", "jet-plate", "--threads", "1", "--out", tmp_path / "warm", "--set", *warm, extra_env=env)
    assert r.returncode == 0, r.stderr
    r = sphale("run", "jet-plate", "--threads", "1", "--out", tmp_path / "run", "--set", *over, extra_env=env)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    e = s["estimate"]
    mem = e["memory_mb"] / s["peak_rss_mb"]
    wall = e["wall_s"] / s["wall_seconds"]
    print(f"{name}: memory {e['memory_mb']} / {s['peak_rss_mb']:.0f} MB = {mem:.3f}, wall {e['wall_s']:.1f} / "
          f"{s['wall_seconds']:.1f} s = {wall:.3f}, particles {e['particles']} / {s['n_particles']}, steps "
          f"{e['steps']} / {s['steps']}")
    assert e["steps"] == pytest.approx(s["steps"], rel=0.01)
    assert 0.8 < mem < 1.2
    assert 1 / 1.5 < wall < 1.5
