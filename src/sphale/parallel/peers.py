r"""What HAPR's refinement and de-refinement need from the other ranks (``Hapr.peers``).

Between two steps (where the outlets act) :meth:`sphale.refinement.hapr.Hapr.adapt` takes
decisions that a single process takes over the whole flow: a daughter's mother (by gid) may
live on another rank, so may the daughters of a mother, the mothers whose new cells hold a
stale daughter, and the donors a new daughter's fields are interpolated from. Each question is
answered here exactly (the answer one process would find), collectively:

* :meth:`Peers.resolve`: values of particles known by gid (a mother's distance to the zone, "has
  a daughter") from whichever rank holds them: the requests are allgathered, each rank answers
  those it holds, and the answers are summed (a gid lives on one rank: x + 0 = x exactly);
* :meth:`Peers.near`: the records (any fields) of other ranks' particles within a radius of the
  bounding box of this rank's query points: the donors of the daughters it creates, the new
  mothers next to its stale daughters;
* :meth:`Peers.rank_among`: the rank of each key (a new mother's gid) among every rank's keys,
  so that daughters get the ids one process gives them (sorted by mother gid).

The requests are the particles near rank boundaries or at the refinement front: small beside the
halo, whose exchange at every build is the larger cost.
"""
from __future__ import annotations

import numpy as np

from .halo import ncomp, pack, unpack


class Peers:
    """The collective look-ups of a distributed HAPR run (module docstring); ``comm``: a
    :class:`sphale.parallel.comm.Comm`."""

    def __init__(self, comm):
        self.comm = comm

    def any(self, flag: bool) -> bool:
        return self.comm.any(bool(flag))

    def resolve(self, want, have, values=None, ncomp_values: int = 0):
        """For each gid in ``want`` (this rank's questions): whether some rank holds it in its
        ``have`` (gids, unique on each rank), and ``ncomp_values`` float values of it from
        ``values(k)`` (k: indices into that rank's ``have``; an array (ncomp_values, len(k))).
        Returns (found (m,) bool, vals (ncomp_values, m))."""
        comm = self.comm
        want = np.ascontiguousarray(want, dtype=np.int64)
        have = np.asarray(have, dtype=np.int64)
        asks = comm.allgather(want)
        every = np.concatenate(asks)
        start = sum(a.size for a in asks[: comm.rank])
        if every.size == 0:  # nobody asks: no reduction (every rank sees the same)
            return np.zeros(0, dtype=bool), np.zeros((ncomp_values, 0))
        ans = np.zeros((ncomp_values + 1, every.size))
        if have.size:
            order = np.argsort(have, kind="stable")
            sh = have[order]
            pos = np.searchsorted(sh, every).clip(0, sh.size - 1)
            hit = sh[pos] == every
            if hit.any():
                ans[0, hit] = 1.0
                if ncomp_values:
                    ans[1:, hit] = values(order[pos[hit]])
        tot = comm.sum_array(ans)[:, start: start + want.size]
        return tot[0] > 0.0, tot[1:]

    def near(self, query_x, send_x, arrays: dict, radius: float) -> dict:
        """The ``arrays`` (name -> (..., n_send) array of this rank's candidates at ``send_x``)
        of every other rank's candidates within ``radius`` of the bounding box of this rank's
        ``query_x``, concatenated in rank order (name -> (..., n_received))."""
        comm = self.comm
        dim = query_x.shape[0]
        box = np.concatenate([query_x.min(axis=1, initial=np.inf), query_x.max(axis=1, initial=-np.inf)])
        boxes = comm.allgather(box)
        sends = {}
        counts = np.zeros(comm.size, dtype=np.int64)
        for q in range(comm.size):
            lo, hi = boxes[q][:dim], boxes[q][dim:]
            if q == comm.rank or send_x.shape[1] == 0 or not np.all(lo <= hi):
                continue
            idx = np.flatnonzero(np.all((send_x >= lo[:, None] - radius) & (send_x <= hi[:, None] + radius), axis=0))
            if idx.size:
                sends[q] = pack(arrays, idx)
                counts[q] = idx.size
        got = comm.alltoall_counts(counts)
        per = sum(ncomp(a) for a in arrays.values())
        msgs = comm.exchange(sends, {r: int(c) * per for r, c in enumerate(got) if c}, tag=41)
        total = int(got.sum())
        out = {k: np.zeros(a.shape[:-1] + (total,), dtype=a.dtype) for k, a in arrays.items()}
        a = 0
        for r in range(comm.size):
            if got[r]:
                unpack(out, msgs[r], a, int(got[r]))
                a += int(got[r])
        return out

    def rank_among(self, keys):
        """(the rank of each of this rank's ``keys`` among all ranks' keys sorted, their count)."""
        every = np.sort(np.concatenate(self.comm.allgather(np.asarray(keys, dtype=np.int64))))
        return np.searchsorted(every, keys), int(every.size)
