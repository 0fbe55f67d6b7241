"""Per-particle scratch arrays of a solver (struct of arrays, grown with the particle capacity)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Work:
    """Per-particle scratch arrays (grown with the particle capacity, never inside a step)."""

    grad_rho: np.ndarray
    grad_v: np.ndarray
    b: np.ndarray
    shepard: np.ndarray
    det_m: np.ndarray
    y0: dict
    k: dict
    m_in: np.ndarray  # per stage: fluid mass rate received from inlet buffer particles
    shepard_nb: np.ndarray = None  # Shepard sum without the self term (kernel-gradient correction)
    pair_buf: np.ndarray = None  # block buffers of the pair-symmetric loops (flat, grown when needed)
    dv0: np.ndarray = None  # motion correction of the transport velocity (kept for dual time)

    @classmethod
    def allocate(cls, dim, cap, stages):
        f = np.zeros
        return cls(
            grad_rho=f((dim, cap)), grad_v=f((dim, dim, cap)), b=f((dim, cap)), shepard=f(cap), det_m=f(cap),
            y0={"x": f((dim, cap)), "w": f((1, cap)), "m": f((1, cap)), "mv": f((dim, cap))},
            k={"x": f((stages, dim, cap)), "w": f((stages, 1, cap)), "m": f((stages, 1, cap)),
               "mv": f((stages, dim, cap))},
            m_in=f((stages, cap)), shepard_nb=f(cap), pair_buf=np.zeros(0), dv0=f((dim, cap)),
        )

    def grow(self, cap):
        """Enlarge every per-particle array to ``cap`` particles in place, contents kept.

        The same object, and the same dicts, with longer arrays: a holder of this Work (dual
        time, inside a step whose neighbour refresh added ghosts) sees the new arrays.
        """
        def bigger(a):
            out = np.zeros(a.shape[:-1] + (cap,), dtype=a.dtype)
            out[..., : a.shape[-1]] = a
            return out

        for name, val in vars(self).items():
            if name == "pair_buf" or val is None:
                continue
            if isinstance(val, dict):
                for key in val:
                    val[key] = bigger(val[key])
            elif isinstance(val, np.ndarray) and val.shape[-1] < cap:
                setattr(self, name, bigger(val))

    def buffer(self, rows, cols):
        """A (rows, cols) view of the pair buffer, grown (x1.25) only when too small."""
        need = rows * cols
        if self.pair_buf.size < need:
            self.pair_buf = None
            self.pair_buf = np.empty(int(need * 1.25) + 64)
        return self.pair_buf[:need].reshape(rows, cols)
