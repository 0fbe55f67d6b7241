"""A distributed run's faults (2 ranks): a rank killed with SIGKILL, a rank that raises. Every rank
stops within seconds, the message names the rank (and the reason), the last checkpoint is intact.
Skipped where mpi4py or mpiexec is missing (install: pip install -e '.[mpi]')."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sphale.io.hdf5 import read_checkpoint

HERE = Path(__file__).resolve().parent
MPIEXEC = shutil.which("mpiexec", path=str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", ""))
try:
    import mpi4py  # noqa: F401
    HAVE_MPI = MPIEXEC is not None
except ImportError:
    HAVE_MPI = False
needs_mpi = pytest.mark.skipif(not HAVE_MPI, reason="mpi4py / mpiexec not installed (pip install -e '.[mpi]')")
watchdog = pytest.mark.skipif(not (sys.platform.startswith("linux") and hasattr(os, "pidfd_open")),
                              reason="the watchdog needs Linux's pidfds")

#: the jet at B/10 to 0.05 s (some 2,800 steps: still running when the test stops it), a checkpoint
#: every 10 steps
JET = ["jet-plate", "--set", "discretisation.dx=0.003", "time.t_end=0.05", "output.vtk=false",
       "output.checkpoint_every_steps=10", "output.log_every=0"]


def _start(out, *cmd):
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    # its own process group: whatever happens, killed whole at the end (ranks spin in MPICH's wait)
    return subprocess.Popen([MPIEXEC, "-n", "2", *cmd], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, start_new_session=True)


def _finish(p, timeout):
    """(stdout, stderr, seconds to exit) of the launcher ``p``; killed whole past ``timeout``."""
    t0 = time.monotonic()
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        raise AssertionError(f"still running {timeout} s on:\n{err[-3000:]}") from None
    return out, err, time.monotonic() - t0


def _alive(pid) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is gone
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _wait_for_checkpoint(p, out, step, timeout=300):
    deadline = time.monotonic() + timeout
    while True:
        if p.poll() is not None:
            raise AssertionError(f"the run ended (code {p.returncode}):\n{p.communicate()[1][-3000:]}")
        if time.monotonic() > deadline:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
            raise AssertionError(f"no checkpoint at step {step} in {timeout} s")
        try:
            if (out / "ranks.json").is_file() and read_checkpoint(out / "checkpoint.h5").step >= step:
                return json.loads((out / "ranks.json").read_text())
        except Exception:  # not there yet
            pass
        time.sleep(0.05)


@needs_mpi
@watchdog
@pytest.mark.parametrize("victim", [1, 0])
def test_a_rank_killed_is_named_and_every_rank_stops(tmp_path, victim):
    """SIGKILL to one rank mid-run (as the out-of-memory killer would): MPICH's mpiexec names only a
    pid (and not always the killed one); the watchdog names the rank and the checkpoint left."""
    out = tmp_path / "run"
    p = _start(out, sys.executable, "-m", "sphale", "run", *JET, "--out", str(out), "--quiet")
    try:
        table = _wait_for_checkpoint(p, out, 20)
        pids = [r["pid"] for r in table["ranks"]]
        assert [r["rank"] for r in table["ranks"]] == [0, 1] and table["watchdog_pid"]
        os.kill(pids[victim], signal.SIGKILL)
        _, err, seconds = _finish(p, 30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
    assert p.returncode != 0
    print(f"rank {victim} killed: mpiexec exited {seconds:.2f} s later")
    assert seconds < 30, seconds
    deadline = time.monotonic() + 10  # (the watchdog writes its message, then exits)
    while any(map(_alive, pids + [table["watchdog_pid"]])) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(map(_alive, pids + [table["watchdog_pid"]])), "a process left behind"
    assert f"rank {victim} (pid {pids[victim]} on " in err and "stopped without a word" in err, err[-3000:]
    ck = read_checkpoint(out / "checkpoint.h5")
    assert ck.step >= 20
    assert f"the last checkpoint (step {ck.step}, t = {ck.t:.6g} s) is intact: sphale resume {out}" in err, err


@needs_mpi
def test_a_rank_that_raises_stops_every_rank_with_its_reason(tmp_path):
    """Rank 1's case hook raises at step 25: rank 1 says so (the rank, the error, the checkpoint of
    step 20 left) and MPI_Abort stops rank 0 at once; the watchdog stays silent."""
    out = tmp_path / "run"
    p = _start(out, sys.executable, str(HERE / "failing_rank.py"), "1", "25", "run", *JET, "--out", str(out),
               "--quiet")
    try:
        _, err, _ = _finish(p, 300)
        ended = time.time()
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
    assert p.returncode == 1, err[-3000:]
    table = json.loads((out / "ranks.json").read_text())
    pids = [r["pid"] for r in table["ranks"]] + [table["watchdog_pid"]]
    deadline = time.monotonic() + 10
    while any(map(_alive, pids)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(map(_alive, pids)), "a process left behind"
    assert "error: rank 1 stopped: RuntimeError: injected failure at step 25" in err, err[-3000:]
    assert f"stopping every rank; the last checkpoint (step 20, t = " in err and f"sphale resume {out}" in err
    assert "rank 1: Traceback" in err and "without a word" not in err
    ck = read_checkpoint(out / "checkpoint.h5")
    assert ck.step == 20
    raised = float(err.split("failing_rank.py: raising at ", 1)[1].split()[0])
    print(f"every rank stopped {ended - raised:.2f} s after rank 1 raised")
    assert ended - raised < 10, ended - raised  # every rank stopped within seconds


@needs_mpi
def test_a_blowup_is_said_once_and_whole_by_rank_0(tmp_path):
    """A blow-up is every rank's: rank 0 says it, with the likely cause of the whole flow (the one
    process's advice), and writes summary.json before its Abort stops the others (the others'
    Abort cut its message short, and each rank said the cause of its own share: c0 >= 47.5 of
    one half of the column against 70.7, measured before the fix)."""
    args = ["run", "dam-break", "--set", "fluid.c0=3", "discretisation.dx=0.05", "output.vtk=false"]
    one = subprocess.run([sys.executable, "-m", "sphale", *args, "--out", str(tmp_path / "one")],
                         capture_output=True, text=True, timeout=300)
    assert one.returncode == 3, one.stderr
    p = _start(tmp_path / "two", sys.executable, "-m", "sphale", *args, "--out", str(tmp_path / "two"))
    _, err, _ = _finish(p, 300)
    assert p.returncode == 3, err
    assert err.count("error: blow-up") == 1, err
    cause = [ln for ln in one.stderr.splitlines() if "likely cause" in ln]
    assert cause and "set fluid.c0 >= 70.7" in cause[0], one.stderr
    assert [ln for ln in err.splitlines() if "likely cause" in ln] == cause, err
    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("one", "two"))
    assert b["status"] == "blow-up" and b["likely_causes"] == a["likely_causes"]


# ---------------------------------------------------------------------- the watchdog in-process
def _sleepers(n):
    return [subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]) for _ in range(n)]


@watchdog
def test_watchdog_names_the_rank_lost_and_kills_the_others(tmp_path, capfd):
    """Three 'ranks' (sleeping children), rank 1 killed: the watchdog waits the grace for the
    launcher, kills ranks 0 and 2 itself (a launcher that does not), names rank 1."""
    import socket
    import threading

    from sphale.parallel import watchdog as wd

    procs = _sleepers(3)
    try:
        a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
        th = threading.Thread(target=wd.watch, args=([p.pid for p in procs], "here", str(tmp_path), a),
                              kwargs={"grace": 0.5})
        th.start()
        time.sleep(0.2)
        procs[1].kill()
        th.join(20)
        assert not th.is_alive()
        assert all(p.wait(5) == -signal.SIGKILL for p in procs)
    finally:
        for p in procs:
            p.kill()
            p.wait()
    err = capfd.readouterr().err
    assert f"error: rank 1 (pid {procs[1].pid} on here) stopped without a word" in err, err
    assert "(ranks 0, 2 killed here)" in err and f"no checkpoint to resume from in {tmp_path}" in err


@watchdog
def test_watchdog_is_silent_when_a_run_is_over(tmp_path, capfd):
    """A rank that said its run is over (returned, or raised and said why) and exits: nothing said,
    the watchdog ends when every rank is gone."""
    import socket
    import threading

    from sphale.parallel import watchdog as wd

    procs = _sleepers(2)
    try:
        a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
        th = threading.Thread(target=wd.watch, args=([p.pid for p in procs], "here", str(tmp_path), a))
        th.start()
        b.send(b"over 1")
        procs[1].kill()
        time.sleep(0.2)
        assert th.is_alive()  # rank 0 still runs
        procs[0].kill()
        th.join(20)
        assert not th.is_alive()
    finally:
        for p in procs:
            p.kill()
            p.wait()
    assert capfd.readouterr().err == ""


@watchdog
def test_an_mpi_error_names_the_peer_lost(tmp_path, monkeypatch, capsys):
    """A rank whose MPI call fails because a peer is gone says which (the CLI's path for an
    exception of mpi4py's): the peer's rank and pid, then every rank is stopped."""
    import sphale.cli as cli
    import sphale.parallel.comm as comm
    from sphale.parallel import watchdog as wd

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    machine = wd._machine()
    monkeypatch.setattr(wd, "_TABLE", [{"rank": 0, "pid": os.getpid(), "host": "here", "machine": machine},
                                       {"rank": 1, "pid": dead.pid, "host": "here", "machine": machine}])
    monkeypatch.setattr(wd, "_RANK", 0)

    class World:
        rank, size = 0, 2

    monkeypatch.setattr(comm, "_WORLD", World())
    MPIError = type("Exception", (RuntimeError,), {"__module__": "mpi4py.MPI"})

    def command(args, solver_cls):
        e = MPIError("Other MPI error")
        e.add_note("the last checkpoint (step 40, t = 0.001 s) is intact: sphale resume DIR")
        raise e

    monkeypatch.setitem(cli._COMMANDS, "cases", command)
    assert cli._main(cli._parser().parse_args(["cases"]), None) == cli.EXIT_ERROR
    err = capsys.readouterr().err
    assert err.startswith(f"error: rank 1 (pid {dead.pid} on here) stopped without a word"), err
    assert "rank 0 lost it in an MPI call (Other MPI error)" in err
    assert "stopping every rank; the last checkpoint (step 40, t = 0.001 s) is intact" in err


@needs_mpi
def test_a_refusal_is_said_once(tmp_path):
    """A misspelt key under mpiexec: refused by every rank before the run starts, said by rank 0
    only (the launcher's rank: no communicator yet), exit code 2."""
    p = _start(tmp_path, sys.executable, "-m", "sphale", "run", "jet-plate", "--set", "jet.sped=1",
               "--out", str(tmp_path / "r"))
    _, err, _ = _finish(p, 120)
    assert p.returncode == 2
    assert err.count("error: unknown key 'jet.sped' (from --set); did you mean 'jet.speed'?") == 1, err
