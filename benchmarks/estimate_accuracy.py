"""The size and cost estimate (sphale.estimate) against measured runs: peak memory and wall time.

Each configuration runs as ``sphale run`` in its own subprocess (its peak RSS its own), after a
warm-up run of one step in another subprocess (Numba's cache filled: a compiling run's memory and
time are not what the estimate describes). summary.json holds both: ``estimate`` (what was
expected before anything was allocated) and the measured ``peak_rss_mb``, ``wall_seconds``,
``n_particles``, ``n_ghosts`` and ``steps``.

    python benchmarks/estimate_accuracy.py [--only NAME ...] [--json FILE]

The rates are measured first (sphale.estimate.calibrate, as the test does) and the runs read them
(SPHALE_CALIBRATION); every run has one thread. The records: the calibration, then per run its
name, case, overrides, estimate (with the calibration), estimate_with_constants (the module's
constants, no calibration), measured, memory_ratio (estimated / measured peak RSS), wall_ratio
(estimated / measured wall seconds), wall_ratio_constants, the load average before and after.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

ROUND = ["case.dim=3", 'jet.shape="round"']

#: (name, case, overrides, what it checks): memory runs are short (a few steps at a size where the
#: particles weigh), wall runs go to time.t_end at a coarse spacing
CONFIGS = [
    # the test's runs (tests/cases/test_estimate_accuracy.py)
    ("jet_b10", "jet-plate", ["discretisation.dx=0.003"], "memory, wall"),
    ("round_d8", "jet-plate", ROUND + ["discretisation.dx=0.00375", "time.t_end=0.01"], "memory, wall"),
    ("refined_b10", "jet-plate", ["discretisation.dx=0.003", "jet.refine_below=0.03", "time.t_end=0.01"],
     "memory, wall"),
    ("jet_b120_mem", "jet-plate", ["discretisation.dx=0.00025", "time.max_steps=3", "output.vtk=false"], "memory"),
    # beyond them
    ("jet_b40_mem", "jet-plate", ["discretisation.dx=0.00075", "time.max_steps=10"], "memory"),
    ("jet_b120_soft_mem", "jet-plate", ["discretisation.dx=0.00025", 'jet.start="soft"', "time.max_steps=5"],
     "memory"),
    ("round_d16_mem", "jet-plate", ROUND + ["discretisation.dx=0.001875", "time.t_end=0.002"], "memory"),
    ("refined_b40_mem", "jet-plate", ["discretisation.dx=0.00075", "jet.refine_below=0.03", "time.max_steps=5"],
     "memory"),
    ("tg_n300_mem", "taylor-green", ["taylor_green.n=300", "time.max_steps=3"], "memory"),
    ("tg3d_n40_mem", "taylor-green-3d", ["taylor_green.n=40", "time.max_steps=2"], "memory"),
    ("dam_dx005_mem", "dam-break", ["discretisation.dx=0.005", "time.max_steps=3"], "memory"),
    ("jet_b40_wall", "jet-plate", ["discretisation.dx=0.00075", "time.max_steps=300"], "wall"),
    ("round_d4_wall", "jet-plate", ROUND + ["discretisation.dx=0.0075", "time.t_end=0.02"], "wall"),
    ("tg_n100_wall", "taylor-green", ["taylor_green.n=100", "time.max_steps=300"], "wall"),
    ("tg3d_n20_wall", "taylor-green-3d", ["taylor_green.n=20", "time.max_steps=30"], "wall"),
    ("dam_dx02_wall", "dam-break", ["discretisation.dx=0.02"], "wall"),
]


def _load() -> float:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return float("nan")


def run_one(case: str, overrides: list[str], out: Path, env=None, timeout: float = 3600) -> dict:
    """``sphale run`` in a subprocess; its summary.json."""
    cmd = [sys.executable, "-m", "sphale", "run", case, "--quiet", "--yes", "--threads", "1", "--out", str(out),
           "--set", *overrides]
    subprocess.run(cmd, check=True, timeout=timeout, env=env, stdin=subprocess.DEVNULL,
                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return json.loads((out / "summary.json").read_text())


def measure(name, case, overrides, kind, tmp: Path, env=None) -> dict:
    from sphale.cases.loading import load_case
    from sphale.estimate import calibration_path, estimate

    warm = [o for o in overrides if not o.startswith(("time.max_steps", "time.t_end"))] + ["time.max_steps=1"]
    run_one(case, warm, tmp / f"{name}_warm", env)
    before = _load()
    s = run_one(case, overrides, tmp / name, env)
    est = s.get("estimate", {})
    saved = os.environ.pop("SPHALE_CALIBRATION", None)
    os.environ["SPHALE_CALIBRATION"] = str(tmp / "none.json")  # the module's constants
    try:
        const = estimate(load_case(case, overrides), threads=1).as_dict()
    finally:
        os.environ.pop("SPHALE_CALIBRATION")
        if saved is not None:
            os.environ["SPHALE_CALIBRATION"] = saved
    rec = {"name": name, "case": case, "overrides": overrides, "checks": kind, "estimate": est,
           "estimate_with_constants": const,
           "measured": {k: s.get(k) for k in ("peak_rss_mb", "wall_seconds", "n_particles", "n_ghosts", "steps",
                                              "n_particles_by_level", "n_guards", "n_hybrids", "n_dormant",
                                              "particle_steps_per_s", "threads")},
           "load_average": [before, _load()]}
    if est.get("memory_mb") and s.get("peak_rss_mb"):
        rec["memory_ratio"] = round(est["memory_mb"] / s["peak_rss_mb"], 4)
    if est.get("wall_s") and s.get("wall_seconds"):
        rec["wall_ratio"] = round(est["wall_s"] / s["wall_seconds"], 4)
    if const.get("wall_s") and s.get("wall_seconds"):
        rec["wall_ratio_constants"] = round(const["wall_s"] / s["wall_seconds"], 4)
    return rec


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="+", metavar="NAME", help="these configurations only")
    p.add_argument("--json", metavar="FILE", help="write the records (a JSON list)")
    args = p.parse_args(argv)
    from sphale.machine import cpu_model

    from sphale.estimate import calibrate

    records = []
    with tempfile.TemporaryDirectory(prefix="sphale-estimate-") as tmp:
        cal_path = Path(tmp) / "calibration.json"
        cal = calibrate(cal_path, threads=1)  # this machine's rates now (the test does the same)
        records.append({"name": "calibration", "calibration": cal, "load_average": _load()})
        print(f"calibration: {json.dumps({k: cal[k] for k in ('step_s', 'rk3', 'load_average')})}", flush=True)
        env = dict(os.environ, SPHALE_CALIBRATION=str(cal_path))
        for name, case, ov, kind in CONFIGS:
            if args.only and name not in args.only:
                continue
            t0 = time.monotonic()
            rec = measure(name, case, ov, kind, Path(tmp), env)
            rec["cpu_model"] = cpu_model()
            records.append(rec)
            print(f"{name:18s} memory {rec['estimate'].get('memory_mb')} / {rec['measured']['peak_rss_mb']:.0f} MB "
                  f"= {rec.get('memory_ratio')}, wall {rec['estimate'].get('wall_s')} / "
                  f"{rec['measured']['wall_seconds']:.1f} s = {rec.get('wall_ratio')} (constants: "
                  f"{rec.get('wall_ratio_constants')}), particles "
                  f"{rec['estimate'].get('particles')} / {rec['measured']['n_particles']}, load {rec['load_average']} "
                  f"({time.monotonic() - t0:.0f} s)", flush=True)
            if args.json:
                Path(args.json).write_text(json.dumps(records, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
