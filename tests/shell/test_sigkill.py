"""A run killed with SIGKILL (a machine losing power) resumes to the run that never stopped, bit
for bit: a refined jet and a moving vane, each killed three times at random moments.

Each case runs once without a stop (in this process, every checkpoint it writes kept in memory),
then through ``sphale run`` / ``sphale resume`` subprocesses killed with SIGKILL: the run is killed
a random time after its checkpoint at a random step (seeded), resumed, the resumed run killed in
its turn, three kills in all, and the last resume runs to the end. At each kill the checkpoint
left on disk is the uninterrupted run's at its step (every particle array, counter and case
array) and every CSV file is a prefix of the uninterrupted run's (rows sampled after that
checkpoint included, a torn last line allowed); at the end every file of the folder is the
uninterrupted run's byte for byte (summary.json less its machine figures, the checkpoint's
arrays), and no temporary file is left.
"""
import json
import os
import random
import signal
import time

import numpy as np
import pytest

import sphale.api as sph
import sphale.io.hdf5 as hdf5
from conftest import sphale
from sphale.io.hdf5 import read_checkpoint
from sphale.report import MACHINE_FIELDS as MACHINE  # summary entries of the machine, not the flow

B = 0.03
#: checkpoint cadence of the killed runs (steps); kills land after checkpoints at random steps
EVERY = 10
COMMON = {"discretisation.dx": B / 10, "jet.average_from": 0.001, "output.checkpoint_every_steps": EVERY,
          "output.checkpoint_every_seconds": 0.0, "output.log_every": 0.0}
CASES = {
    # B/10 refined to B/20 within 1.7 B of the plate: rows refined as they enter the zone
    "refined-jet": ("jet-plate", {**COMMON, "jet.refine_below": 1.7 * B, "time.t_end": 0.0025,
                                  "output.snapshot_every": 0.0005}),
    # the 165-degree vane receding at U/3 (its walls' meshes at every snapshot), forces.csv
    "moving-vane": ("jet-vane", {**COMMON, "vane.angle": 165.0, "vane.speed": 10.0 / 3, "time.t_end": 0.004,
                                 "output.snapshot_every": 0.0005}),
}
SEEDS = {"refined-jet": 44, "moving-vane": 4401}
#: files compared otherwise than byte for byte (the checkpoints: arrays; the figure: not at all)
NOT_BYTES = {"summary.json", "checkpoint.h5", "checkpoint.prev.h5", "cp.png"}


def _sets(over):
    out = []
    for k, v in over.items():
        out.append(f"{k}={json.dumps(v) if isinstance(v, str) else v!r}")
    return out


def _files(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


def _same_state(ck, ref):
    assert (ck.step, ck.t) == (ref.step, ref.t)
    assert ck.particles.keys() == ref.particles.keys()
    for k in ref.particles:
        assert ck.particles[k].dtype == ref.particles[k].dtype, k
        assert np.array_equal(ck.particles[k], ref.particles[k]), (ck.step, k)
    assert ck.counters == ref.counters, ck.step
    assert ck.case_state.keys() == ref.case_state.keys()
    for k in ref.case_state:
        assert np.array_equal(ck.case_state[k], ref.case_state[k]), (ck.step, k)


def _prefix(path, ref_path):
    """The rows of ``path`` are the first rows of ``ref_path`` (a torn last line aside); their count."""
    lines = path.read_text().splitlines(keepends=True)
    ref = ref_path.read_text().splitlines(keepends=True)
    whole = [ln for ln in lines if ln.endswith("\n")]
    assert whole == ref[:len(whole)], path.name
    if len(lines) > len(whole):  # a line cut by the kill: the start of the next row
        assert ref[len(whole)].startswith(lines[-1]), path.name
    return len(whole) - 1


@pytest.fixture
def keep_checkpoints(monkeypatch):
    """step -> Checkpoint of every checkpoint the in-process run writes."""
    kept = {}
    write = hdf5.write_checkpoint

    def keeping(path, *args, **kw):
        write(path, *args, **kw)
        ck = read_checkpoint(path)
        kept[ck.step] = ck

    monkeypatch.setattr(hdf5, "write_checkpoint", keeping)
    return kept


def _kill_after(proc, folder, step, rng):
    """SIGKILL ``proc`` a random time after its checkpoint at ``step`` or later has appeared: within
    about one checkpoint interval (its wall time measured on the way). The checkpoint's step."""
    path = folder / "checkpoint.h5"
    deadline = time.monotonic() + 600

    def inode():
        try:
            return os.stat(path).st_ino
        except FileNotFoundError:
            return None

    seen, changes, last = inode(), [], -1  # (a resumed run's checkpoint of its start: not one of its own)
    while True:
        assert proc.poll() is None, ("the run ended before the kill", proc.communicate())
        assert time.monotonic() < deadline, "no checkpoint at the step in 600 s"
        ino = inode()
        if ino is not None and ino != seen:
            seen = ino
            last = read_checkpoint(path).step
            changes.append(time.monotonic())
            if last >= step and len(changes) > 1:
                break
        time.sleep(0.005)
    interval = changes[-1] - changes[-2]
    time.sleep(rng.uniform(0.0, interval))
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    return last


@pytest.mark.parametrize("name", list(CASES))
def test_sigkill_three_times_then_resume_is_bit_for_bit(tmp_path, keep_checkpoints, name):
    case, over = CASES[name]
    t0 = time.monotonic()
    ref_dir, cut = tmp_path / "ref", tmp_path / "cut"
    ref = sph.run(sph.load_case(case, over), out_dir=ref_dir)
    assert ref.summary["status"] == "completed", ref.summary
    n = ref.summary["steps"]
    assert set(range(0, n, EVERY)) <= set(keep_checkpoints), sorted(keep_checkpoints)
    t_ref = time.monotonic() - t0

    rng = random.Random(SEEDS[name])
    targets = sorted(rng.sample(range(2 * EVERY, n - 4 * EVERY, EVERY), 3))
    args = ["--quiet", "--threads", "1"]
    kills = []
    for k, target in enumerate(targets):
        if k == 0:
            proc = sphale("run", case, "--out", cut, *args, "--set", *_sets(over), popen=True)
        else:
            proc = sphale("resume", cut, *args, popen=True)
        try:
            _kill_after(proc, cut, max(target, kills[-1] + EVERY if kills else 0), rng)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        assert not (cut / "summary.json").exists()  # killed: it never said a word
        ck = read_checkpoint(cut / "checkpoint.h5")
        assert ck.step < n
        _same_state(ck, keep_checkpoints[ck.step])
        rows = {f: _prefix(cut / f, ref_dir / f) for f in _files(cut) if f.endswith(".csv")}
        assert rows["history.csv"] > 0
        kills.append(ck.step)
    assert kills == sorted(set(kills)), kills  # three kills, each later than the one before

    r = sphale("resume", cut, *args)
    assert r.returncode == 0, r.stderr
    assert _files(cut) == _files(ref_dir)  # no temporary file left, nothing missing
    for f in _files(ref_dir):
        if f not in NOT_BYTES:
            assert (cut / f).read_bytes() == (ref_dir / f).read_bytes(), f
    _same_state(read_checkpoint(cut / "checkpoint.h5"), read_checkpoint(ref_dir / "checkpoint.h5"))
    a, b = (json.loads((d / "summary.json").read_text()) for d in (ref_dir, cut))
    assert a["status"] == b["status"] and a["steps"] == b["steps"] == n
    assert {k: v for k, v in a.items() if k not in MACHINE} == {k: v for k, v in b.items() if k not in MACHINE}
    print(f"{name}: {n} steps, killed after the checkpoints of steps {kills}; reference {t_ref:.1f} s, "
          f"all {time.monotonic() - t0:.1f} s")
