"""The run loop with the fake solver: outputs, cadence, blow-up, interrupt, resume bit for bit."""
import json
import signal
import time

import meshio
import numpy as np
import pytest

import fake_solver
import sphale.api as sph
from conftest import sphale
from sphale.io.hdf5 import read_checkpoint
from sphale.io.vtk import read_pvd

FAKE = fake_solver.Solver


def run(out, overrides=(), **kw):
    cfg = sph.load_case("fake", list(overrides))
    return sph.run(cfg, out_dir=out, solver_cls=FAKE, **kw)


def same_state(a, b):
    """Two checkpoints hold exactly the same state (every array bit for bit)."""
    ca, cb = read_checkpoint(a / "checkpoint.h5"), read_checkpoint(b / "checkpoint.h5")
    assert ca.t == cb.t and ca.step == cb.step
    assert ca.particles.keys() == cb.particles.keys()
    for k in ca.particles:
        assert ca.particles[k].dtype == cb.particles[k].dtype, k
        assert np.array_equal(ca.particles[k], cb.particles[k]), k
    for k in ca.case_state:
        assert np.array_equal(ca.case_state[k], cb.case_state[k]), k
    assert ca.counters == cb.counters
    return ca


def test_outputs_and_cadence(tmp_path, fake_env):
    seen = []
    res = run(tmp_path, progress=seen.append)
    # ends exactly at t_end, every output present
    assert res.summary["t"] == 0.1 and res.summary["status"] == "completed"
    for name in ("config.toml", "summary.json", "checkpoint.h5", "snapshots.pvd", "fake.csv"):
        assert (tmp_path / name).is_file(), name
    assert not list(tmp_path.glob(".*.tmp")) and not list(tmp_path.glob("*.tmp"))
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("wall_seconds", "steps", "particle_steps_per_s", "n_particles", "threads",
                "threading_layer", "cpu_model", "versions", "fake_energy"):
        assert key in summary, key
    assert summary["versions"]["numba"] and summary["cpu_model"]
    # snapshots: t = 0, then every 0.02 s of simulated time, the last at t_end
    entries = read_pvd(tmp_path / "snapshots.pvd")
    times = [t for t, _ in entries]
    assert times[0] == 0.0 and times[-1] == 0.1 and times == sorted(times)
    assert len(times) == 6
    for k, t in enumerate(times[1:-1], start=1):
        assert k * 0.02 <= t + 1e-12 < (k + 1) * 0.02
    mesh = meshio.read(tmp_path / entries[-1][1])
    n = res.fields["x"].shape[1]
    assert mesh.points.shape == (n, 3) and np.all(mesh.points[:, 2] == 0)
    assert np.array_equal(mesh.points[:, :2].T, res.fields["x"])
    for name in ("pressure", "density", "velocity", "volume", "kind", "level", "gid"):
        assert mesh.point_data[name].shape[0] == n, name
    assert mesh.point_data["velocity"].shape == (n, 3)
    # progress callback: simulated time, particle count, the live metric
    assert seen and seen[-1].t == 0.1 and seen[-1].n_particles == n
    assert seen[-1].metric[0] == "E"
    # Result.fields: arrays of the real particles
    for name in ("x", "v", "p", "rho", "w", "kind", "gid"):
        assert res.fields[name].shape[-1] == n
    # config.toml is the resolved configuration
    assert sph.Config.from_toml((tmp_path / "config.toml").read_text()) == res.config


def test_max_steps_then_resume_is_bit_for_bit(tmp_path, fake_env):
    full, part = tmp_path / "full", tmp_path / "part"
    ref = run(full, ["output.checkpoint_every_steps=3"])
    n_steps = ref.summary["steps"]
    assert n_steps > 8
    first = run(part, ["time.max_steps=5", "output.checkpoint_every_steps=3"])
    assert first.summary["status"] == "max_steps" and first.summary["steps"] == 5
    res = sph.resume(part, solver_cls=FAKE)
    assert res.summary["status"] == "completed" and res.summary["steps"] == n_steps
    ck = same_state(full, part)
    for k in ck.particles:
        if k in ref.fields:
            assert np.array_equal(ref.fields[k], res.fields[k]), k
    # the same series, plus the snapshot written where max_steps stopped the first leg
    ref_t = [t for t, _ in read_pvd(full / "snapshots.pvd")]
    part_t = [t for t, _ in read_pvd(part / "snapshots.pvd")]
    assert sorted(set(part_t) - set(ref_t)) == [first.summary["t"]] and set(ref_t) <= set(part_t)


def test_resume_overrides_are_limited(tmp_path, fake_env):
    run(tmp_path, ["time.max_steps=2"])
    with pytest.raises(sph.ConfigError, match="cannot change discretisation.dx"):
        sph.resume(tmp_path, ["discretisation.dx=0.05"], solver_cls=FAKE)
    res = sph.resume(tmp_path, ["time.t_end=0.05"], solver_cls=FAKE)
    assert res.summary["t"] == 0.05


def test_in_memory_run_writes_nothing(tmp_path, fake_env, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = run(None)
    assert res.out_dir is None and res.summary["t"] == 0.1
    assert list(tmp_path.iterdir()) == []


def test_blowup_nan_stops_with_exit_3_and_keeps_checkpoint(tmp_path):
    out = tmp_path / "run"
    r = sphale("run", "fake", "--out", out, "--set", "output.checkpoint_every_steps=4", "--quiet",
               fake=True, extra_env={"SPHALE_FAKE_BLOWUP_AT": 7})
    assert r.returncode == 3, r.stderr
    assert "Traceback" not in r.stderr
    assert "blow-up at step 7" in r.stderr and "NaN" in r.stderr and "gid" in r.stderr
    assert "last good checkpoint kept" in r.stderr and "(step 4," in r.stderr
    ck = read_checkpoint(out / "checkpoint.h5")
    assert ck.step == 4 and np.isfinite(ck.particles["rho"]).all()
    assert json.loads((out / "summary.json").read_text())["status"] == "blow-up"
    assert (out / "snapshots" / "blowup.vtu").is_file()


def test_failed_step_status_is_a_blowup(tmp_path, fake_env):
    fake_env.setenv("SPHALE_FAKE_FAIL_AT", "3")
    with pytest.raises(sph.BlowUp, match="fake failure at step 3") as e:
        run(tmp_path)
    assert e.value.step == 3 and read_checkpoint(tmp_path / "checkpoint.h5").step == 0


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_writes_checkpoint_and_resume_is_bit_for_bit(tmp_path, sig, code):
    full, cut = tmp_path / "full", tmp_path / "cut"
    sets = ["--set", "output.checkpoint_every_steps=0", "output.checkpoint_every_seconds=0",
            "time.t_end=0.2"]
    r = sphale("run", "fake", "--out", full, "--quiet", *sets, fake=True)
    assert r.returncode == 0, r.stderr
    n_steps = read_checkpoint(full / "checkpoint.h5").step
    proc = sphale("run", "fake", "--out", cut, "--quiet", *sets, fake=True, popen=True,
                  extra_env={"SPHALE_FAKE_SLEEP": 0.05})
    deadline = time.monotonic() + 60
    while not (cut / "snapshots" / "snap_00001.vtu").exists():  # a few steps in
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.02)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert "checkpoint written, resume with: sphale resume" in err and str(cut) in err
    assert "Traceback" not in err
    ck = read_checkpoint(cut / "checkpoint.h5")
    assert 0 < ck.step < n_steps
    assert json.loads((cut / "summary.json").read_text())["status"] == "interrupted"
    r = sphale("resume", cut, "--quiet", fake=True)
    assert r.returncode == 0, r.stderr
    same_state(full, cut)
    assert read_pvd(full / "snapshots.pvd") == read_pvd(cut / "snapshots.pvd")


def test_plot_calls_the_case_plot(tmp_path, fake_env):
    run(tmp_path, ["time.max_steps=1"])
    r = sphale("plot", tmp_path, fake=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "fake_plot.txt").read_text() == "plotted\n"
    r = sphale("plot", tmp_path / "nothing", fake=True)
    assert r.returncode == 2 and "not a run folder" in r.stderr


def test_progress_bar_and_quiet(tmp_path):
    r = sphale("run", "fake", "--out", tmp_path / "a", fake=True)
    assert r.returncode == 0, r.stderr
    assert "particles" in r.stderr and "done" in r.stderr and "E " in r.stderr
    r = sphale("run", "fake", "--out", tmp_path / "b", "--quiet", "--threads", "1", fake=True)
    assert r.returncode == 0 and r.stderr == ""
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["threads"] == 1


def test_progress_lines_when_stderr_is_not_a_terminal(tmp_path):
    """A batch job's log gets a progress line every output.log_every wall seconds (the live bar
    would print nothing before the end), the last one at t_end; log_every = 0 gives none."""
    import re

    line = re.compile(r"^\S+: +(\d+\.\d) %  step (\d+)  wall \d\d:\d\d:\d\d  t \S+/0\.1 s  ETA ")
    r = sphale("run", "fake", "--out", tmp_path / "a", "--set", "output.log_every=0.1", fake=True,
               extra_env={"SPHALE_FAKE_SLEEP": 0.02})
    assert r.returncode == 0, r.stderr
    found = [m for m in map(line.match, r.stderr.splitlines()) if m]
    assert len(found) >= 3, r.stderr
    done = [float(m.group(1)) for m in found]
    steps = [int(m.group(2)) for m in found]
    assert done == sorted(done) and steps == sorted(steps) and steps[0] < steps[-1]
    assert done[-1] == 100.0 and 0.0 < done[0] < 100.0
    r = sphale("run", "fake", "--out", tmp_path / "b", "--set", "output.log_every=0", fake=True)
    assert r.returncode == 0, r.stderr
    assert not any(map(line.match, r.stderr.splitlines())), r.stderr
