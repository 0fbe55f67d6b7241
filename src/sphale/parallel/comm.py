"""The MPI communicator of a distributed run (mpi4py), found from the launcher's environment.

``mpiexec -n N sphale run ...`` starts N copies of sphale; each finds its rank here. One rank
(no launcher, or ``-n 1``) never imports mpi4py: the serial code path is today's, unchanged.
Under a launcher with several ranks and no mpi4py, :func:`world` raises a clear error instead
of letting N independent serial runs write into the same folder.
"""
from __future__ import annotations

import os

import numpy as np

from ..config.schema import ConfigError

#: environment variables by which the common launchers give each process its world size
#: (MPICH and Intel MPI hydra, Open MPI)
_SIZE_VARS = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE")


def launched_size() -> int:
    """The world size the launcher announced (1 without a launcher)."""
    for name in _SIZE_VARS:
        v = os.environ.get(name)
        if v and v.isdigit():
            return int(v)
    return 1


#: and its rank (MPICH / Intel MPI hydra, Open MPI, PMIx launchers)
_RANK_VARS = ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK")


def launched_rank() -> int:
    """This process's rank as the launcher announced it (0 without a launcher): known before
    mpi4py is imported, e.g. for a refusal of the case that every rank makes alike."""
    for name in _RANK_VARS:
        v = os.environ.get(name)
        if v and v.isdigit():
            return int(v)
    return 0


class Comm:
    """The few collective and point-to-point operations a distributed step needs.

    ``rank``, ``size``; reductions of scalars and small arrays (``max``, ``min``, ``sum``,
    ``any``); ``allgather`` of Python objects; ``exchange`` of numpy buffers with a set of
    neighbour ranks by non-blocking point-to-point messages.
    """

    def __init__(self, mpi_comm):
        from mpi4py import MPI

        self._mpi = MPI
        self.c = mpi_comm
        self.rank = int(mpi_comm.Get_rank())
        self.size = int(mpi_comm.Get_size())

    # -- reductions ------------------------------------------------------------
    def max(self, value: float) -> float:
        return float(self.c.allreduce(float(value), op=self._mpi.MAX))

    def min(self, value: float) -> float:
        return float(self.c.allreduce(float(value), op=self._mpi.MIN))

    def any(self, flag: bool) -> bool:
        return bool(self.c.allreduce(1 if flag else 0, op=self._mpi.MAX))

    def sum_array(self, a) -> np.ndarray:
        """Element-wise sum over the ranks of a float64 array (every rank the same shape)."""
        a = np.ascontiguousarray(a, dtype=np.float64)
        out = np.empty_like(a)
        self.c.Allreduce(a, out, op=self._mpi.SUM)
        return out

    def max_array(self, a) -> np.ndarray:
        a = np.ascontiguousarray(a, dtype=np.float64)
        out = np.empty_like(a)
        self.c.Allreduce(a, out, op=self._mpi.MAX)
        return out

    def allgather_array(self, a) -> tuple:
        """The float64 1-D arrays of every rank joined in rank order, on every rank, and the
        ranks' lengths (Allgatherv)."""
        a = np.ascontiguousarray(a, dtype=np.float64)
        counts = np.empty(self.size, dtype=np.int64)
        self.c.Allgather(np.array([a.size], dtype=np.int64), counts)
        out = np.empty(int(counts.sum()))
        self.c.Allgatherv(a, [out, counts.tolist()])
        return out, counts

    def allgather(self, obj) -> list:
        return self.c.allgather(obj)

    def gather(self, obj, root: int = 0):
        return self.c.gather(obj, root=root)

    def barrier(self) -> None:
        self.c.Barrier()

    # -- point to point --------------------------------------------------------
    def exchange(self, sends: dict, recv_sizes: dict, dtype=np.float64, tag: int = 7) -> dict:
        """Send ``sends[q]`` (1-D arrays) to each rank q and receive ``recv_sizes[r]`` items of
        ``dtype`` from each rank r, all at once (Isend / Irecv, then wait for all)."""
        reqs = []
        out = {}
        for r, n in recv_sizes.items():
            buf = np.empty(int(n), dtype=dtype)
            out[r] = buf
            reqs.append(self.c.Irecv(buf, source=r, tag=tag))
        for q, a in sends.items():
            reqs.append(self.c.Isend(np.ascontiguousarray(a, dtype=dtype), dest=q, tag=tag))
        self._mpi.Request.Waitall(reqs)
        return out

    def alltoall_counts(self, counts) -> np.ndarray:
        """counts[q] = items this rank sends to q -> the items each rank sends to this one."""
        send = np.ascontiguousarray(counts, dtype=np.int64)
        recv = np.empty_like(send)
        self.c.Alltoall(send, recv)
        return recv


_WORLD: Comm | None = None


def world() -> Comm | None:
    """The world communicator of a run under an MPI launcher with more than one rank, else None."""
    global _WORLD
    if _WORLD is not None:
        return _WORLD
    n = launched_size()
    pmix = "PMIX_RANK" in os.environ  # a PMIx launcher (srun --mpi=pmix, prterun): the size from MPI itself
    if n <= 1 and not pmix:
        return None
    try:
        from mpi4py import MPI
    except ImportError:
        if n <= 1:
            return None
        raise ConfigError(f"sphale was started by an MPI launcher with {n} ranks, but mpi4py is not installed "
                          "here: install the extra with  pip install -e '.[mpi]'  (mpi4py and MPICH), or run "
                          "without mpiexec", "mpiexec") from None
    comm = MPI.COMM_WORLD
    if comm.Get_size() <= 1:
        return None
    _WORLD = Comm(comm)
    return _WORLD
