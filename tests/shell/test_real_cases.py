"""Small real cases through the command line (the numerics, not the fake solver)."""
import json
import subprocess
import sys

import meshio
import numpy as np
import pytest

import sphale.cases as reg
from conftest import ROOT, env, sphale
from sphale.io.hdf5 import read_checkpoint
from sphale.io.vtk import read_pvd

needs = {name: pytest.mark.skipif(name not in reg.BUILTIN, reason=f"case {name} not written yet")
         for name in ("taylor-green", "jet-plate")}
needs_generic = pytest.mark.skipif(not (ROOT / "src/sphale/cases/generic.py").exists(),
                                   reason="generic template not written yet")

TG = ["--set", "taylor_green.n=10", "time.t_end=0.03", "output.snapshot_every=0.01"]


def check_snapshots(out):
    entries = read_pvd(out / "snapshots.pvd")
    assert entries[0][0] == 0.0
    n = read_checkpoint(out / "checkpoint.h5").particles["x"].shape[1]
    for _, f in entries:
        mesh = meshio.read(out / f)
        assert mesh.points.shape == (n, 3)
        assert np.isfinite(mesh.point_data["pressure"]).all()
    return entries


@pytest.mark.parametrize("name", sorted(reg.BUILTIN))
def test_show_every_builtin_case(name):
    r = sphale("show", name)
    assert r.returncode == 0, r.stderr
    assert "dx = " in r.stdout and "c0 = " in r.stdout and "t_end = " in r.stdout


@pytest.mark.parametrize("name", sorted(reg.BUILTIN))
def test_every_builtin_case_runs_two_steps(name, tmp_path):
    r = sphale("run", name, "--out", tmp_path, "--quiet", "--set", "time.max_steps=2",
               "output.vtk=false")
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] == 2 and summary["status"] == "max_steps"
    assert not (tmp_path / "snapshots").exists()
    ck = read_checkpoint(tmp_path / "checkpoint.h5")
    assert ck.step == 2 and ck.case_name == name


@needs["taylor-green"]
def test_taylor_green_interrupted_and_resumed_is_identical(tmp_path):
    full, part = tmp_path / "full", tmp_path / "part"
    r = sphale("run", "taylor-green", "--out", full, "--quiet", *TG)
    assert r.returncode == 0, r.stderr
    summary = json.loads((full / "summary.json").read_text())
    assert summary["t"] == 0.03 and summary["status"] == "completed"
    entries = check_snapshots(full)
    assert entries[-1][0] == 0.03
    r = sphale("run", "taylor-green", "--out", part, "--quiet", *TG, "time.max_steps=2")
    assert r.returncode == 0, r.stderr
    r = sphale("resume", part, "--quiet")
    assert r.returncode == 0, r.stderr
    a, b = read_checkpoint(full / "checkpoint.h5"), read_checkpoint(part / "checkpoint.h5")
    assert a.step == b.step and a.t == b.t
    for k in a.particles:
        assert np.array_equal(a.particles[k], b.particles[k]), k
    assert a.counters == b.counters


@needs_generic
def test_user_toml_water_column(tmp_path):
    out = tmp_path / "wc"
    r = sphale("run", ROOT / "examples/water_column.toml", "--out", out, "--quiet",
               "--set", "time.max_steps=5", "output.snapshot_every=1e-4")
    assert r.returncode == 0, r.stderr
    entries = check_snapshots(out)
    assert len(entries) >= 2
    mesh = meshio.read(out / entries[-1][1])
    assert mesh.points[:, 1].min() >= 0.0 and mesh.points[:, 0].max() <= 1.0


@needs["jet-plate"]
def test_example_sweep_jet_speed(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "examples/sweep_jet_speed.py"), "--speeds",
                        "5", "10", "--dx", "0.01", "--t-end", "4e-4", "--average-from", "0"],
                       cwd=tmp_path, env=env(), capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 3 and lines[0].split()[:3] == ["U", "[m/s]", "cp0"]
    for line, speed in zip(lines[1:], (5, 10)):
        cols = line.split()
        assert float(cols[0]) == speed and np.isfinite(float(cols[1]))
