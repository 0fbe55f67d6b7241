"""The size and cost estimate against measured runs (issue 44): the memory in the validation tier, the
wall time in ``make validate-full`` (tests marked long).

The jet at a coarse dx to its end, the round jet at a coarse dx and a short t_end, and a refined jet
(jet.refine_below), each ``sphale run --threads 1`` in its own process after a one-step warm-up (the
compiled loops in Numba's cache): the estimated peak memory within 20 % of the measured RSS and the
estimated wall time within a factor 1.5 of the measured one. The machine is shared, so the rates are
measured right before each run, here and now (:func:`sphale.estimate.calibrate`: Taylor-Green's RK3
step at 36 particles and at about 10,000 in 2D and 3D, about 30 s), and the run reads them
(``SPHALE_CALIBRATION``), as it would read ``sphale bench``'s (with one calibration for a whole
series, the runs 15 minutes later were up to 2.3 x faster than estimated as the machine's load fell
from 4.5 to 2.8: benchmarks/results/2026-12-25_estimate_accuracy.json). Measured figures: benchmarks/results/2026-12-25_estimate_accuracy.json
(``python benchmarks/estimate_accuracy.py``). About 6 minutes.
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


def _mean_calibration(a: dict, b: dict, path: Path) -> Path:
    """The rates of two calibrations averaged (the machine's speed before and after a run)."""
    out = dict(a)
    out["step_s"] = 0.5 * (a["step_s"] + b["step_s"])
    out["rk3"] = [{**ra, "rate": 0.5 * (ra["rate"] + rb["rate"])} for ra, rb in zip(a["rk3"], b["rk3"])]
    path.write_text(json.dumps(out))
    return path


@pytest.mark.slow
@pytest.mark.parametrize("name", list(RUNS))
def test_memory_estimate_against_the_run(name, tmp_path, monkeypatch):
    """The validation tier: the memory within 20 % (and the step count within 1 %)."""
    _measure(name, tmp_path, monkeypatch, wall=False)


@pytest.mark.slow
@pytest.mark.long
@pytest.mark.parametrize("name", list(RUNS))
def test_wall_estimate_against_the_run(name, tmp_path, monkeypatch):
    """The wall time within a factor 1.5: not in the CI tier (make validate-full). On a shared
    machine the calibration's Taylor-Green rate moved by 2 x within minutes while the jet's own
    runs did not: the jet at B/10 and the refined jet read 0.63 and 0.66 on a quiet machine."""
    _measure(name, tmp_path, monkeypatch, wall=True)


def _measure(name, tmp_path, monkeypatch, wall: bool):
    from sphale.cases.loading import load_case

    over = RUNS[name]
    # the warm-up: every compiled loop of the run in Numba's cache (the averaging window's sampling
    # and plate load too), so that the measured run compiles nothing
    warm = [o for o in over if not o.startswith("time.t_end")] + ["time.max_steps=8", "jet.average_from=0"]
    r = sphale("run", "jet-plate", "--threads", "1", "--out", tmp_path / "warm", "--set", *warm)
    assert r.returncode == 0, r.stderr
    # the machine's rates right before and right after the run: its load moves them by 2x within
    # minutes; the run's own estimate (summary.json) reads the first
    before = est.calibrate(tmp_path / "before.json", threads=1)
    r = sphale("run", "jet-plate", "--threads", "1", "--out", tmp_path / "run", "--set", *over,
               extra_env={"SPHALE_CALIBRATION": str(tmp_path / "before.json")})
    assert r.returncode == 0, r.stderr
    after = est.calibrate(tmp_path / "after.json", threads=1)
    monkeypatch.setenv("SPHALE_CALIBRATION", str(_mean_calibration(before, after, tmp_path / "mean.json")))
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    e = est.estimate(load_case("jet-plate", over), threads=1)
    mem = e.bytes / est.MB / s["peak_rss_mb"]
    ratio = e.wall_s / s["wall_seconds"]
    print(f"{name}: memory {e.bytes / est.MB:.0f} / {s['peak_rss_mb']:.0f} MB = {mem:.3f}, wall {e.wall_s:.1f} / "
          f"{s['wall_seconds']:.1f} s = {ratio:.3f} (the run's own estimate, rates before it: "
          f"{s['estimate']['wall_s'] / s['wall_seconds']:.3f}), particles {e.particles:.0f} / {s['n_particles']}, "
          f"steps {e.steps:.0f} / {s['steps']}; 2D rate {before['rk3'][0]['rate']:.3g} before, "
          f"{after['rk3'][0]['rate']:.3g} after")
    assert e.steps == pytest.approx(s["steps"], rel=0.01)
    assert 0.8 < mem < 1.2
    if wall:
        assert 1 / 1.5 < ratio < 1.5
