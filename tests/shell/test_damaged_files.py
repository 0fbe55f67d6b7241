"""Damaged files said, not raised: checkpoints that are empty, truncated, foreign or of a newer
format are refused with the file named; the previous checkpoint is kept beside the last one and a
resume falls back to it with a warning, to the uninterrupted run's state bit for bit."""
import json
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

import fake_solver
import sphale.api as sph
from conftest import sphale
from sphale.io.hdf5 import CheckpointError, read_checkpoint
from sphale.particles.arrays import FLUID
from sphale.report import blowup_causes
from sphale.terminal import duration

FAKE = fake_solver.Solver
EVERY = ["output.checkpoint_every_steps=3"]


def run(out, overrides=(), **kw):
    return sph.run(sph.load_case("fake", list(overrides)), out_dir=out, solver_cls=FAKE, **kw)


def test_the_previous_checkpoint_is_kept(tmp_path, fake_env):
    run(tmp_path, ["time.max_steps=8", *EVERY])
    last, prev = read_checkpoint(tmp_path / "checkpoint.h5"), read_checkpoint(tmp_path / "checkpoint.prev.h5")
    assert (prev.step, last.step) == (6, 8)


@pytest.mark.parametrize("damage", ["empty", "truncated", "foreign", "newer"])
def test_a_damaged_checkpoint_is_refused_with_its_name(tmp_path, fake_env, damage):
    run(tmp_path, ["time.max_steps=2"])
    path = tmp_path / "checkpoint.h5"
    (tmp_path / "checkpoint.prev.h5").unlink(missing_ok=True)  # nothing to fall back to
    data = path.read_bytes()
    if damage == "empty":
        path.write_bytes(b"")
    elif damage == "truncated":
        path.write_bytes(data[: len(data) // 3])
    elif damage == "foreign":
        path.unlink()
        with h5py.File(path, "w") as f:
            f.create_dataset("x", data=np.arange(3))
    else:
        with h5py.File(path, "r+") as f:
            f.attrs["format"] = 99
    expect = {"empty": "empty", "truncated": "not a readable HDF5", "foreign": "not a sphale checkpoint",
              "newer": "newer sphale"}[damage]
    with pytest.raises(CheckpointError, match=expect) as err:
        sph.resume(tmp_path, solver_cls=FAKE)
    assert str(path) in str(err.value)
    # the command line: exit 2, the file named, no traceback
    p = sphale("resume", tmp_path, fake=True)
    assert p.returncode == 2 and str(path) in p.stderr and "Traceback" not in p.stderr


def test_resume_falls_back_to_the_previous_checkpoint(tmp_path, fake_env):
    full, part = tmp_path / "full", tmp_path / "part"
    ref = run(full, EVERY)
    run(part, ["time.max_steps=5", *EVERY])  # checkpoints at steps 3 and 5
    ck = part / "checkpoint.h5"
    ck.write_bytes(ck.read_bytes()[:1000])  # a copy cut short
    res = sph.resume(part, ["time.max_steps=none"], solver_cls=FAKE)
    assert res.summary["status"] == "completed_with_warnings"
    assert any("previous checkpoint checkpoint.prev.h5 (step 3" in w for w in res.summary["warnings"])
    assert (part / "checkpoint.damaged.h5").is_file()
    a, b = read_checkpoint(full / "checkpoint.h5"), read_checkpoint(part / "checkpoint.h5")
    assert a.step == b.step == ref.summary["steps"]
    for k in a.particles:
        assert np.array_equal(a.particles[k], b.particles[k]), k
    assert json.loads((part / "summary.json").read_text())["status"] == "completed_with_warnings"


def test_both_checkpoints_damaged_is_refused(tmp_path, fake_env):
    run(tmp_path, ["time.max_steps=5", *EVERY])
    for name in ("checkpoint.h5", "checkpoint.prev.h5"):
        (tmp_path / name).write_bytes(b"")
    with pytest.raises(CheckpointError, match="and the previous one"):
        sph.resume(tmp_path, solver_cls=FAKE)


@pytest.mark.parametrize("seconds, text", [(5, "00:00:05"), (3 * 3600 + 61, "03:01:01"),
                                           (38 * 86400 + 4 * 3600 + 48 * 60, "38 d 04:48:00")])
def test_durations_keep_their_days(seconds, text):
    assert duration(seconds) == text


def _state(speeds, crossings=0.0, speed0=0.0, p=None):
    n = len(speeds)
    v = np.zeros((2, n))
    v[0] = speeds
    pa = SimpleNamespace(n_real=n, kind=np.full(n, FLUID), v=v, p=np.zeros(n) if p is None else p)
    return SimpleNamespace(particles=pa, counters={"wall_crossings": crossings, "speed0": speed0})


@pytest.mark.parametrize("seed", range(5))
def test_blowup_causes_name_the_sound_speed_when_the_flow_is_too_fast(seed):
    """Random flows: Mach above 0.1 (for 95 % of the particles, a few blown-up ones aside) names
    fluid.c0 with a value that brings the flow to Mach 0.1; below it, no such cause."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(0.5, 20.0)
    speeds = rng.uniform(0.0, u, 400)
    speeds[:5] = 1e3 * u  # the particles that blew up
    u95 = float(np.percentile(speeds, 95))
    slow_c0 = rng.uniform(1.0, 8.0) * u95  # Mach 0.125 to 1
    (cause,) = blowup_causes(_state(speeds), 1000.0, slow_c0)
    assert "fluid.c0" in cause and f"fluid.c0 >= {10 * u95:.3g}" in cause
    assert blowup_causes(_state(speeds), 1000.0, rng.uniform(10.5, 40.0) * u95) == []


@pytest.mark.parametrize("seed", range(3))
def test_blowup_causes_name_the_sound_speed_for_a_tall_column_at_rest(seed):
    """Water at rest: a hydrostatic head g H counts as the speed sqrt(2 g H) (the dam break's
    front), so a column too tall for its c0 names fluid.c0 too."""
    rng = np.random.default_rng(seed)
    rho0, g, height = 1000.0, 9.81, rng.uniform(0.1, 5.0)
    p = rho0 * g * height * rng.uniform(0.0, 1.0, 300)
    u_head = np.sqrt(2.0 * np.percentile(p, 95) / rho0)
    (cause,) = blowup_causes(_state(np.zeros(300), p=p), rho0, 3.0 * u_head)
    assert "pressure" in cause and f"fluid.c0 >= {10 * u_head:.3g}" in cause
    assert blowup_causes(_state(np.zeros(300), p=p), rho0, 12.0 * u_head) == []


def test_blowup_causes_name_wall_crossings():
    (cause,) = blowup_causes(_state(np.ones(10), crossings=7.0), 1000.0, 100.0)
    assert cause.startswith("7 fluid particles had crossed a wall") and "wall_crossings.csv" in cause
