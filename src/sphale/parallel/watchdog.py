"""A distributed run's faults: which rank is which process, and a rank that stops without a word.

A rank that raises says so itself (``sphale.cli``: ``rank R stopped: ...`` and its traceback,
then ``MPI_Abort``, which stops every rank). A rank killed by a signal (SIGKILL, the kernel's
out-of-memory killer, a crash in compiled code) says nothing: MPICH's ``mpiexec`` stops the
other ranks within a second but names only a process ("BAD TERMINATION ... PID 12345"; not
always the one that was killed, measured). So, at the start of a distributed run (:func:`start`,
collective):

* rank 0 writes ``ranks.json`` into the run folder: each rank's ``pid`` and ``host`` (and the
  watchdog's pid), which turns the launcher's PID into a rank;
* on Linux, when every rank runs on rank 0's machine, rank 0 starts a watchdog: a small process
  detached from the launcher's process group (this file run as a script; the launcher's clean-up
  does not reach it) that holds a pidfd of every rank. Each rank tells it when its run is over (:func:`over`:
  it returned, or raised and says why itself). A rank that exits before any rank's run is over
  stopped without a word: the watchdog waits up to ``GRACE`` seconds for the launcher to stop
  the others, kills those left (so that none waits forever for the lost one), then prints on
  its stderr, rank 0's, which the launcher forwards::

      error: rank 1 (pid 12345 on host) stopped without a word (killed by a signal, out of memory,
             or a crash): every rank is stopped; the last checkpoint (step 40, t = 0.00036 s) is
             intact: sphale resume DIR

A rank whose MPI call fails because a peer is gone (mpi4py raises) may get there first: it looks
for the lost peer itself (:func:`lost_peers`), says the same, and tells the watchdog, which then
stays silent. Ranks on other machines are not watched (their pids mean nothing here): there
``ranks.json`` names the rank of the pid and host the launcher prints.
"""
from __future__ import annotations

import json
import os
import select
import signal
import socket
import sys
import time

#: seconds the watchdog leaves the launcher to stop the other ranks before it kills them
GRACE = 5.0

RANKS_FILE = "ranks.json"

_SOCKET = None  # this rank's socket to the watchdog (None: no watchdog)
_ADDRESS = None
_TABLE: list[dict] = []  # every rank's rank, pid, host and machine (start)
_RANK = -1


def _machine() -> list:
    """What makes two processes' pids comparable: the host, its boot and the pid namespace."""
    try:
        with open("/proc/sys/kernel/random/boot_id") as f:
            boot = f.read().strip()
        ns = os.stat("/proc/self/ns/pid").st_ino
    except OSError:
        boot, ns = None, None
    return [socket.gethostname(), boot, ns]


def start(comm, out_dir) -> list[dict]:
    """Collective, at the start of a distributed run: every rank's pid and host (rank 0 writes
    them to ``out_dir``/ranks.json with the watchdog's pid), and the watchdog where it can watch
    every rank. The ranks' table (rank, pid, host)."""
    global _SOCKET, _ADDRESS, _TABLE, _RANK
    me = {"rank": comm.rank, "pid": os.getpid(), "host": socket.gethostname(), "machine": _machine()}
    table = comm.allgather(me)
    ranks = [{k: r[k] for k in ("rank", "pid", "host")} for r in table]
    address = None
    if comm.rank == 0:
        same = me["machine"][1] is not None and all(r["machine"] == me["machine"] for r in table)
        dog = None
        if same and hasattr(os, "pidfd_open") and sys.platform.startswith("linux"):
            try:
                address, dog = _spawn([r["pid"] for r in table], me["host"], out_dir)
            except OSError:  # no watchdog: the run goes on without
                address = None
        if out_dir is not None:
            path = os.path.join(out_dir, RANKS_FILE)
            try:
                with open(path + ".tmp", "w") as f:
                    json.dump({"ranks": ranks, "watchdog_pid": dog}, f, indent=1)
                    f.write("\n")
                os.replace(path + ".tmp", path)
            except OSError:  # (the run folder's own checks say what is wrong with it)
                pass
    address = comm.allgather(address)[0]
    _close()
    _TABLE, _RANK = table, comm.rank
    if address is not None:
        _SOCKET = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        _ADDRESS = address
    return ranks


def _spawn(pids, host, out_dir) -> tuple[str, int]:
    import secrets
    import subprocess

    address = f"\0sphale-watchdog-{os.getpid()}-{secrets.token_hex(6)}"  # Linux's abstract namespace
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        sock.bind(address)
        spec = {"pids": pids, "host": host, "out_dir": None if out_dir is None else os.path.abspath(out_dir),
                "fd": sock.fileno()}
        proc = subprocess.Popen([sys.executable, os.path.abspath(__file__), json.dumps(spec)],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, pass_fds=[sock.fileno()],
                                process_group=0)  # its own process group: the launcher's clean-up spares it
    finally:
        sock.close()
    return address, proc.pid


def over() -> None:
    """This rank's run is over (it returned, or raised and says why itself): the watchdog has
    nothing to say about the ranks' ends from now on."""
    if _SOCKET is not None:
        try:
            _SOCKET.sendto(f"over {_RANK}".encode(), _ADDRESS)
        except OSError:  # the watchdog is gone
            pass
    _close()


def _close() -> None:
    global _SOCKET, _ADDRESS
    if _SOCKET is not None:
        _SOCKET.close()
    _SOCKET, _ADDRESS = None, None


def is_mpi_error(e) -> bool:
    """An exception raised by an MPI call (mpi4py's MPI.Exception): a peer lost, most often."""
    return e is not None and type(e).__module__.startswith("mpi4py")


def _gone(pid) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")  # a zombie: exited, not reaped yet
    except (OSError, IndexError):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        except OSError:
            pass
        return False


def lost_peers(wait: float = 2.0) -> list[dict]:
    """The ranks on this machine whose process is gone (looked for up to ``wait`` seconds: the MPI
    error may come before the peer's exit is complete)."""
    me = next((r for r in _TABLE if r["rank"] == _RANK), None)
    if me is None or me["machine"][1] is None:
        return []
    peers = [r for r in _TABLE if r["rank"] != _RANK and r["machine"] == me["machine"]]
    deadline = time.monotonic() + wait
    while True:
        lost = [r for r in peers if _gone(r["pid"])]
        if lost or time.monotonic() >= deadline:
            return lost
        time.sleep(0.05)


def lost_text(lost: list[dict]) -> str:
    """``rank 1 (pid 12345 on host) stopped without a word (...)`` for the ranks ``lost``."""
    who = " and ".join(f"rank {r['rank']} (pid {r['pid']} on {r['host']})" for r in lost)
    return f"{who} stopped without a word (killed by a signal, out of memory, or a crash)"


# ---------------------------------------------------------------------------------- the watchdog
def _last_checkpoint(out_dir) -> str:
    if out_dir is None:
        return "the run writes no checkpoint (no output folder)"
    try:
        import h5py
    except ImportError:
        return f"resume with: sphale resume {out_dir}"
    for name in ("checkpoint.h5", "checkpoint.prev.h5"):
        path = os.path.join(out_dir, name)
        if not os.path.isfile(path):
            continue
        try:
            with h5py.File(path, "r") as f:
                step, t, whole = int(f.attrs["step"]), float(f.attrs["t"]), "particles" in f
        except Exception:  # damaged: the previous one
            continue
        if whole:
            which = "the last checkpoint" if name == "checkpoint.h5" else f"the previous checkpoint {name}"
            return f"{which} (step {step}, t = {t:.6g} s) is intact: sphale resume {out_dir}"
    return f"no checkpoint to resume from in {out_dir}: run again"


def _drain(sock, over_ranks) -> None:
    while True:
        try:
            msg = sock.recv(64).decode(errors="replace").split()
        except BlockingIOError:
            return
        if len(msg) == 2 and msg[0] == "over":
            over_ranks.add(int(msg[1]))


def watch(pids, host, out_dir, sock, grace: float = GRACE) -> None:
    """Watch the ranks ``pids`` (rank = index) until each one's run is over or its process gone
    (module docstring); say which rank stopped without a word, if one did."""
    sock.setblocking(False)
    fds, lost, over_ranks, gone = {}, [], set(), set()
    for rank, pid in enumerate(pids):
        try:
            fds[os.pidfd_open(pid)] = rank
        except ProcessLookupError:  # gone already
            lost.append(rank)
            gone.add(rank)
    everyone = set(range(len(pids)))
    while fds and not lost:
        ready, _, _ = select.select([sock, *fds], [], [])
        _drain(sock, over_ranks)  # (a rank says its run is over before it exits: its message is queued first)
        for fd in ready:
            if fd in fds:
                rank = fds.pop(fd)
                os.close(fd)
                gone.add(rank)
                if not over_ranks:
                    lost.append(rank)
        if over_ranks and over_ranks | gone == everyone:
            break  # every rank's run is over or its process gone: nothing left to watch
    if lost:
        # a rank stopped without a word: the launcher stops the others (MPICH within a second); those
        # still there after the grace are killed here, so that none waits forever for the lost one
        deadline = time.monotonic() + grace
        while fds and time.monotonic() < deadline:
            ready, _, _ = select.select([sock, *fds], [], [], max(deadline - time.monotonic(), 0.0))
            _drain(sock, over_ranks)
            for fd in ready:
                if fd in fds:
                    fds.pop(fd)
                    os.close(fd)
        killed = sorted(fds.values())
        for fd in fds:
            try:
                signal.pidfd_send_signal(fd, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for fd in fds:
            select.select([fd], [], [], 10.0)
        _drain(sock, over_ranks)
        if not over_ranks:  # (a rank that saw the loss in an MPI error has said it)
            here = f" (rank{'s' if len(killed) > 1 else ''} {', '.join(map(str, killed))} killed here)" if killed else ""
            text = lost_text([{"rank": r, "pid": pids[r], "host": host} for r in sorted(lost)])
            try:
                os.write(2, f"error: {text}: every rank is stopped{here}; {_last_checkpoint(out_dir)}\n".encode())
            except OSError:
                pass
    for fd in fds:
        os.close(fd)


def _main(argv) -> int:
    spec = json.loads(argv[1])
    watch(spec["pids"], spec["host"], spec["out_dir"], socket.socket(fileno=int(spec["fd"])))
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv))
