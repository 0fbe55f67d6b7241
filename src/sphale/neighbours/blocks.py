"""Helpers of the block plan of the pair-symmetric loops (``cell_list.plan_blocks``): clearing a
block's buffer rows and summing a particle's rows over the blocks that cover it."""
from .._numba import njit


@njit(inline="always")
def zero_rows(buf, lo, hi):
    """Clear the block-buffer rows [lo, hi) before a block's pair sums (both pair passes)."""
    for r in range(lo, hi):
        for a in range(buf.shape[1]):
            buf[r, a] = 0.0


@njit(inline="always")
def block_totals(buf, bstart, boff, bfirst, c, i, tot):
    """Totals of every buffer column for particle i of block c into ``tot``.

    Its buffer rows are summed in increasing block order: a fixed order whatever the
    number of threads. Shared by the gradient and the flux passes.
    """
    nc = tot.shape[0]
    for a in range(nc):
        tot[a] = 0.0
    for cc in range(bfirst[c], c + 1):
        rr = i - bstart[cc]
        if rr < boff[cc + 1] - boff[cc]:
            row = boff[cc] + rr
            for a in range(nc):
                tot[a] += buf[row, a]
