"""Run under mpiexec -n 3 by test_mpi.py: Peers' collective look-ups against the answers found
with every rank's data in hand (allgathered). Rank 0 prints one JSON line of the checks."""
import json

import numpy as np

from sphale.parallel.comm import world
from sphale.parallel.peers import Peers

comm = world()
peers = Peers(comm)
me, size = comm.rank, comm.size
rng = np.random.default_rng(10 + me)
# each rank holds 50 particles (gids me*100 .. me*100+49) at random points of its own slab
have = me * 100 + np.arange(50)
x = np.vstack([me + rng.random(50), rng.random(50)])
val = np.vstack([have * 0.5, -have * 1.0])
want = rng.choice(np.arange(size * 100), 40, replace=False)  # some held by nobody (the 50..99)
checks = {}

found, got = peers.resolve(want, have, lambda k: val[:, k], 2)
all_have = np.concatenate(comm.allgather(have))
checks["resolve_found"] = bool(np.array_equal(found, np.isin(want, all_have)))
checks["resolve_values"] = bool(np.array_equal(got[0][found], want[found] * 0.5)
                                and np.array_equal(got[1][found], -want[found] * 1.0))
checks["resolve_absent_zero"] = bool(not got[:, ~found].any())

q = np.vstack([me + 0.1 + 0.1 * rng.random(5), 0.5 + 0.1 * rng.random(5)])  # queries in this slab
r = 0.3
out = peers.near(q, x, {"x": x, "gid": have}, r)
xs, gs = comm.allgather(x), comm.allgather(have)
lo, hi = q.min(axis=1) - r, q.max(axis=1) + r
expect = np.concatenate([gs[k][np.all((xs[k] >= lo[:, None]) & (xs[k] <= hi[:, None]), axis=0)]
                         for k in range(size) if k != me])
checks["near_records"] = bool(np.array_equal(out["gid"], expect) and out["gid"].dtype == have.dtype)
checks["near_some"] = bool(out["gid"].size > 0) if me > 0 else True  # the slab below reaches up
checks["near_positions"] = bool(all(np.array_equal(out["x"][:, out["gid"] == g][:, 0],
                                                   np.concatenate(xs, axis=1)[:, np.concatenate(gs) == g][:, 0])
                                    for g in out["gid"]))
checks["near_empty_query"] = bool(peers.near(np.zeros((2, 0)), x, {"gid": have}, r)["gid"].size == 0)

keys = rng.choice(1000, 7, replace=False) * size + me  # distinct across ranks
rank, total = peers.rank_among(keys)
every = np.sort(np.concatenate(comm.allgather(keys)))
checks["rank_among"] = bool(total == every.size and np.array_equal(every[rank], keys))
checks["any"] = bool(peers.any(me == size - 1) and not peers.any(False))

rows = comm.gather(checks)
if me == 0:
    print(json.dumps(rows))
