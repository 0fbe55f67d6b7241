r"""Halos: the particles of other ranks that this rank's particles interact with.

A rank stores, after its own real particles ``[0, n_real)`` and their ghosts (periodic images,
wall mirrors), the **halo**: copies of the real particles *and ghosts* of other ranks whose
reference positions lie within the support radius plus the skin of its box. They sit at the end
of the ghost block, ``[n_real + n_ghost - n_halo, n_real + n_ghost)``, so that every pair loop
treats them as it treats a ghost: a neighbour of the real particles, with no rates of its own;
and the ghosts of other ranks' particles (a wall mirror or a periodic image across a rank
boundary) arrive as made by their owner, which alone knows their source.

Why one support radius plus the skin is enough: a neighbour j of a particle i owned here is
within r_list = kappa h + skin of it at the last build (the Verlet list), and i was inside
the bounding box of this rank's particles then (what a rank sends another: its entries within
r_list of the other's bounding box, exchanged at each build). What halos need beyond their
positions and states, their gradients (MUSCL's second pass reads grad_j), comes from their
owner, which has every neighbour of j: two messages per residual evaluation,

1. ``state``: x, v, v0, w, rho, p, after the stage's primitives and ghosts (before the
   gradient pass);
2. ``gradients``: grad rho, grad v, and v0 again (the motion correction and the wall-approach
   limit change it in the gradient pass), b and the Shepard sums with the kernel-gradient
   correction (before the flux pass).

The send lists are made at each neighbour build (``build``: the whole records) and reused,
in the same order, by the two per-stage exchanges (non-blocking point-to-point messages to
the ranks that share a halo).
"""
from __future__ import annotations

import time

import numpy as np

#: the fields of a halo record at a build (integer fields travel as float64: exact below 2^53)
BUILD_FIELDS = ("x", "x_ref", "v", "v0", "w", "m", "mv", "rho", "p", "h", "kind", "level", "role", "gid")


def ncomp(arr) -> int:
    """Components per particle of a (..., cap) field."""
    return int(np.prod(arr.shape[:-1], dtype=np.int64))


def pack(arrays: dict, idx) -> np.ndarray:
    """The columns ``idx`` of every array (name -> (..., cap) array) as one float64 message:
    the arrays one after the other, each (components, n) row-major."""
    return np.concatenate([arr[..., idx].reshape(ncomp(arr), idx.size).astype(np.float64).ravel()
                           for arr in arrays.values()])


def unpack(arrays: dict, flat, a: int, c: int) -> None:
    """Write a message of :func:`pack` (c particles) into the columns [a, a + c) of the arrays
    (cast to each array's type)."""
    off = 0
    for arr in arrays.values():
        k = ncomp(arr) * c
        arr[..., a: a + c] = flat[off: off + k].reshape(arr.shape[:-1] + (c,))
        off += k


class Halo:
    """Send lists and receive slots of one rank (module docstring)."""

    def __init__(self, comm):
        self.comm = comm
        self.send: dict[int, np.ndarray] = {}
        self.recv: dict[int, tuple[int, int]] = {}  # rank -> (first slot, count)
        self.n_halo = 0
        self.reals = np.zeros(0, np.int64)  # the halo slots holding real particles of their rank (not ghosts)
        self.seconds = {"build": 0.0, "state": 0.0, "gradients": 0.0, "donors": 0.0}  # wall time in each message phase
        self.bytes = {"state": 0, "gradients": 0, "donors": 0}  # bytes this rank sent in the last exchange of each phase

    def build(self, pa, r_halo: float) -> None:
        """New halo after the owned particles' ghosts are made (``pa.n_halo`` must be 0):
        select, send and append (module docstring)."""
        t0 = time.perf_counter()
        comm = self.comm
        me = comm.rank
        n_own = pa.n_real + pa.n_ghost  # the reals and the ghosts this rank made
        pos = pa.x_ref[:, :n_own]
        # where each rank's particles are now: their bounding box (not the rank's box: between
        # migrations, which only a build at a step's start makes, dual time's builds inside a
        # step find particles that have drifted out of their box)
        ref = pa.x_ref[:, : pa.n_real]
        box = np.concatenate([ref.min(axis=1, initial=np.inf), ref.max(axis=1, initial=-np.inf)])
        boxes = comm.allgather(box)
        self.send = {}
        counts = np.zeros(comm.size, dtype=np.int64)
        for q in range(comm.size):
            if q == me:
                continue
            lo, hi = boxes[q][: pa.dim], boxes[q][pa.dim:]
            idx = np.flatnonzero(np.all((pos >= lo[:, None] - r_halo) & (pos <= hi[:, None] + r_halo), axis=0))
            if idx.size:
                self.send[q] = idx
                counts[q] = idx.size
        got = comm.alltoall_counts(counts)
        order = [r for r in range(comm.size) if got[r] > 0]
        n_recv = int(got.sum())
        pa.ensure_capacity(n_own + n_recv)
        self.recv = {}
        first = n_own
        for r in order:
            self.recv[r] = (first, int(got[r]))
            first += int(got[r])
        arrays = {f: getattr(pa, f) for f in BUILD_FIELDS}  # after ensure_capacity: the arrays that stay
        real = np.zeros(pa.capacity)  # 1 for a real particle of its rank (HAPR's donors are reals only)
        real[: pa.n_real] = 1.0
        arrays["real"] = real
        per = sum(ncomp(arr) for arr in arrays.values())
        got = comm.exchange({q: pack(arrays, idx) for q, idx in self.send.items()},
                            {r: c * per for r, (_, c) in self.recv.items()}, tag=11)
        for r, (a, c) in self.recv.items():
            unpack(arrays, got[r], a, c)
        self.reals = n_own + np.flatnonzero(real[n_own: n_own + n_recv] > 0.0).astype(np.int64)
        pa.src[n_own: n_own + n_recv] = -1  # no source here: filled by messages
        pa.n_ghost += n_recv
        pa.n_halo = n_recv
        self.n_halo = n_recv
        self.seconds["build"] += time.perf_counter() - t0

    def refresh(self, arrays: dict, phase: str, tag: int) -> None:
        """Send the named arrays (name -> (..., cap) array) at the send lists, receive into the
        halo slots: the per-stage exchanges (``phase``: "state" or "gradients") and a build's
        extras ("build")."""
        t0 = time.perf_counter()
        sends = {q: pack(arrays, idx) for q, idx in self.send.items()}
        per = sum(ncomp(arr) for arr in arrays.values())
        got = self.comm.exchange(sends, {r: c * per for r, (_, c) in self.recv.items()}, tag=tag)
        for r, (a, c) in self.recv.items():
            unpack(arrays, got[r], a, c)
        self.bytes[phase] = 8 * sum(m.size for m in sends.values())
        self.seconds[phase] += time.perf_counter() - t0
