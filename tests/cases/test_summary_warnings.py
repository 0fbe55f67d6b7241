"""No figure that means nothing (issue 44): a run whose averaging window never opens says so (a
warning, ``completed_with_warnings``, on the terminal and in summary.json) and its progress bar
shows no NaN; the 3D jet's probes' integral is not called ``force_ratio`` (tests/cases/test_jet_3d.py);
a probe never wet is said (tests/cases/test_measure_cases.py); any NaN figure is a warning naming
its key (tests/unit/test_report.py)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import json
import math

import pytest

import sphale.api as sph


def sphale(*args, extra_env=None, timeout=3600):
    """``sphale`` in a subprocess (this checkout's package first on the path)."""
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root / "src")] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env.update(extra_env or {})
    return subprocess.run([sys.executable, "-m", "sphale", *map(str, args)], env=env, stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("case,over", [
    ("jet-vane", {"discretisation.dx": 0.005, "time.t_end": 0.02}),  # the run, at B/6
    ("jet-plate", {"discretisation.dx": 0.006, "time.t_end": 0.01}),  # t_end before average_from (0.03)
])
def test_a_window_that_never_opens_is_a_warning(case, over):
    seen = []
    res = sph.run(sph.load_case(case, {**over, "output.vtk": False}), progress=seen.append)
    s = res.summary
    assert s["n_samples"] == 0
    assert s["status"] == "completed_with_warnings"
    assert any("averaging window never opened" in w and "jet.average_from" in w for w in s["warnings"]), s
    metrics = [p.metric for p in seen if p.metric is not None]
    assert metrics and all(math.isfinite(v) for _, v in metrics), metrics[:3]


def test_the_terminal_says_the_window_never_opened(tmp_path):
    r = sphale("run", "jet-vane", "--threads", "1", "--set", "discretisation.dx=0.005", "time.t_end=0.02",
               "output.vtk=false", "--out", tmp_path / "vane")
    assert r.returncode == 0, r.stderr
    assert "warning" in r.stderr and "averaging window never opened" in r.stderr
    assert "F_along nan" not in r.stderr
    s = json.loads((tmp_path / "vane" / "summary.json").read_text())
    assert s["status"] == "completed_with_warnings"
