"""Particle storage: a struct of arrays with spare capacity.

Layout of every field (scalars ``(capacity,)``, vectors ``(dim, capacity)``)::

    [0, n_real)                 real particles (fluid, inlet buffer, ...)
    [n_real, n_real + n_ghost)  ghosts (periodic images, wall mirrors), rebuilt
                                at each neighbour update; in a distributed run the
                                last ``n_halo`` of them are the halo (other ranks'
                                particles and ghosts, :mod:`sphale.parallel.halo`)
    [n_real + n_ghost, cap)     free

Ghost ``g`` is the affine image of real particle ``src[g]``:
``x_g = A_g x_src + b_g``, ``v_g = A_g v_src`` with ``A_g`` orthogonal
(identity for a periodic image, a reflection for a mirror wall).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Particle kinds: how the compiled loops treat a particle (int8 ``kind``, written to VTU so
# ParaView can filter). Every loop reads it: FLUID particles are integrated by the SPH-ALE
# equations; INLET and GUARD particles are neighbours of their level's fluid but get no rates
# of their own (their fields are imposed or interpolated) and move with their v0; DORMANT ones
# take part in no pair loop at all. This is the one definition: import it from here.
FLUID = 0
INLET = 1  # buffer particle: moves at the imposed velocity, fields imposed
GHOST_PERIODIC = 2
GHOST_WALL = 3
GUARD = 4  # HAPR guard: non-material, fields interpolated from another level
DORMANT = 5  # HAPR dormant mother: carried by the interpolated fine velocity, in no loop

# HAPR roles (int8 ``role``; checkpoints and VTU). A FLUID particle is either material (SPH)
# or a hybrid daughter (non-material: its fields blend its own SPH update and interpolated
# ones); kind GUARD is role GUARD, kind DORMANT role DORMANT; inlet buffers are SPH.
SPH = 0
ROLE_GUARD = 1
HYBRID = 2
ROLE_DORMANT = 3
ROLE_NAMES = {SPH: "sph", ROLE_GUARD: "guard", HYBRID: "hybrid", ROLE_DORMANT: "dormant"}
NO_PARENT = -1

# name -> (components: 0 scalar, 1 vector (dim), 2 matrix (dim*dim)), dtype, stored in checkpoints?)
FIELDS = {
    "x": (1, np.float64, True),  # position
    "x_ref": (1, np.float64, True),  # position at the last neighbour build (the list is a function of it)
    "v": (1, np.float64, True),  # velocity (primitive)
    "v0": (1, np.float64, False),  # transport velocity
    "w": (0, np.float64, True),  # volume omega
    "m": (0, np.float64, True),  # conserved mass  w rho
    "mv": (1, np.float64, True),  # conserved momentum  w rho v
    "rho": (0, np.float64, True),
    "p": (0, np.float64, True),
    "h": (0, np.float64, True),  # smoothing length
    "kind": (0, np.int8, True),
    "level": (0, np.int8, True),  # refinement level (0: coarse)
    "role": (0, np.int8, True),  # HAPR role (SPH, ROLE_GUARD, HYBRID, ROLE_DORMANT)
    "parent": (0, np.int64, True),  # HAPR: gid of the mother (NO_PARENT for level 0)
    "gid": (0, np.int64, True),  # persistent id, survives compaction and sorting
    "src": (0, np.int64, False),  # ghosts: index of the source real particle
    "ga": (2, np.float64, False),  # ghosts: orthogonal matrix A
    "gb": (1, np.float64, False),  # ghosts: offset b
}


@dataclass
class ParticleArrays:
    """Struct-of-arrays particle container (see module docstring)."""

    dim: int
    capacity: int
    n_real: int = 0
    n_ghost: int = 0
    n_halo: int = 0  # the last n_halo ghosts: other ranks' entries (0 on one rank)
    next_gid: int = 0
    data: dict = field(default_factory=dict)

    @classmethod
    def empty(cls, dim: int, capacity: int) -> "ParticleArrays":
        pa = cls(dim=dim, capacity=max(int(capacity), 16))
        for name, (nc, dt, _) in FIELDS.items():
            pa.data[name] = np.zeros(pa._shape(nc, pa.capacity), dtype=dt)
        pa.data["ga"][:] = np.eye(dim)[:, :, None]
        pa.data["parent"][:] = NO_PARENT
        return pa

    def _shape(self, nc, cap):
        return (cap,) if nc == 0 else (self.dim, cap) if nc == 1 else (self.dim, self.dim, cap)

    def __getattr__(self, name):
        # only called for missing attributes: fields added to ``data`` beyond FIELDS
        data = self.__dict__.get("data")
        if data is not None and name in data:
            return data[name]
        raise AttributeError(name)

    @property
    def n_total(self) -> int:
        return self.n_real + self.n_ghost

    def ensure_capacity(self, n: int) -> None:
        """Grow every field geometrically (x1.25 headroom) so that ``n`` particles fit."""
        if n <= self.capacity:
            return
        new_cap = int(max(n * 1.25, self.capacity * 1.5)) + 16
        for name, (nc, dt, _) in FIELDS.items():
            old = self.data[name]
            new = np.zeros(self._shape(nc, new_cap), dtype=dt)
            new[..., : self.capacity] = old
            if name == "ga":
                new[..., self.capacity :] = np.eye(self.dim)[:, :, None]
            elif name == "parent":
                new[self.capacity :] = NO_PARENT
            self.data[name] = new
        self.capacity = new_cap

    def add(self, x, v, w, rho, p, h, kind=FLUID, level=0, role=SPH, parent=NO_PARENT, gid=None) -> np.ndarray:
        """Append real particles (drops the ghosts; rebuilt at the next neighbour update).

        ``gid``: their ids, given by the caller (who then advances ``next_gid``); by default the
        next ones. Returns the indices of the new particles.
        """
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        n_new = x.shape[1]
        self.n_ghost = self.n_halo = 0
        start = self.n_real
        self.ensure_capacity(start + n_new)
        sl = slice(start, start + n_new)
        d = self.data
        d["x"][:, sl] = x
        d["x_ref"][:, sl] = x
        d["v"][:, sl] = np.asarray(v, dtype=np.float64).reshape(self.dim, -1) if np.ndim(v) else v
        d["v0"][:, sl] = d["v"][:, sl]
        d["w"][sl] = w
        d["rho"][sl] = rho
        d["p"][sl] = p
        d["h"][sl] = h
        d["m"][sl] = d["w"][sl] * d["rho"][sl]
        d["mv"][:, sl] = d["m"][sl] * d["v"][:, sl]
        d["kind"][sl] = kind
        d["level"][sl] = level
        d["role"][sl] = role
        d["parent"][sl] = parent
        if gid is None:
            d["gid"][sl] = np.arange(self.next_gid, self.next_gid + n_new)
            self.next_gid += n_new
        else:
            d["gid"][sl] = gid
        self.n_real += n_new
        return np.arange(start, start + n_new)

    def permute(self, order: np.ndarray) -> None:
        """Reorder the real particles: new particle k is old particle ``order[k]``."""
        n = self.n_real
        assert order.shape == (n,)
        self.n_ghost = self.n_halo = 0
        for arr in self.data.values():
            arr[..., :n] = arr[..., order]

    def keep(self, mask: np.ndarray) -> int:
        """Compact the real particles, keeping those where ``mask`` is True (order kept).

        Returns the number removed.
        """
        idx = np.flatnonzero(mask[: self.n_real])
        removed = self.n_real - idx.size
        if removed:
            self.n_ghost = self.n_halo = 0
            for arr in self.data.values():
                arr[..., : idx.size] = arr[..., idx]
            self.n_real = idx.size
        return removed

    def real(self, name: str) -> np.ndarray:
        """View of field ``name`` over the real particles."""
        return self.data[name][..., : self.n_real]

    def to_dict(self) -> dict:
        """Checkpoint payload: stored fields over the real particles, plus counters."""
        out = {name: np.ascontiguousarray(self.data[name][..., : self.n_real])
               for name, (_, _, stored) in FIELDS.items() if stored}
        out["_meta"] = np.array([self.dim, self.n_real, self.next_gid], dtype=np.int64)
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "ParticleArrays":
        dim, n_real, next_gid = (int(v) for v in d["_meta"])
        pa = cls.empty(dim, int(n_real * 1.25) + 16)
        for name, (_, _, stored) in FIELDS.items():
            if stored and name in d:  # a checkpoint from before HAPR has no role / parent
                pa.data[name][..., :n_real] = d[name]
        pa.n_real = n_real
        pa.next_gid = next_gid
        pa.data["v0"][:, :n_real] = pa.data["v"][:, :n_real]
        return pa


def _field_property(name):
    return property(lambda self: self.data[name], doc=f"the ``{name}`` field (``data[{name!r}]``)")


# pa.x, pa.rho, ...: one property per field (the step reads ~200 of them; __getattr__,
# the fallback, costs 4 times as much a read)
for _name in FIELDS:
    setattr(ParticleArrays, _name, _field_property(_name))
del _name
