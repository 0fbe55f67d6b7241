r"""Refinement zones of HAPR: shapes, signed distances, the bands around an interface.

A zone is a half space, a box or a sphere (a disc in 2D) with a level. The refined region of
level l is the union of the zones of level >= l,

.. math:: Z_l = \bigcup_{z:\ \mathrm{level}(z) \ge l} z, \qquad
          d_l(x) = \min_{z} d_z(x)

with :math:`d_z` the signed distance to the zone's boundary (negative inside). The min of
signed distances is exact outside the union and a lower bound of the depth inside, which is
what the bands need: a particle is in a band when its distance to the interface is below the
band's width. Around the interface of level l (slides, section 2; docs/method.md, "HAPR"):

* creation zone :math:`C_l = \{d_l < (h_w + g) R_l + \Delta x_{l-1}/2\}`: mothers (level l-1)
  there have daughters (the hybrid and guard bands of the fine level, widened by half a coarse
  spacing so the daughters of the mothers at its edge still cover it);
* inside :math:`Z_l` the daughters are material;
* outside, within :math:`h_w R_l` of the interface, hybrids, with the weight of their own SPH
  update :math:`\chi = 1 - d_l / (h_w R_l)` falling from 1 at the interface to 0; beyond,
  guards (fields from level l-1);
* inside, mothers are guards (fields from level l) down to the depth :math:`g R_{l-1}`,
  dormant below.

Here :math:`R_l = \kappa h_l + s_l` is the support radius plus the Verlet skin of level l,
``g = refinement.guard_width`` and ``h_w = refinement.hybrid_width``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Zone:
    """One refined zone: ``shape`` in half_space | box | sphere, geometry in ``a``, ``b``, ``r``.

    half_space: a = point, b = unit normal into the refined side; box: a = min, b = max;
    sphere: a = centre, r = radius.
    """

    shape: str
    level: int
    a: np.ndarray
    b: np.ndarray | None = None
    r: float = 0.0

    @classmethod
    def from_section(cls, z) -> "Zone":
        """From a ``[[refinement.zones]]`` entry (any object with the schema's attributes)."""
        if z.shape == "half_space":
            n = np.asarray(z.normal, float)
            return cls("half_space", int(z.level), np.asarray(z.point, float), n / np.linalg.norm(n))
        if z.shape == "box":
            return cls("box", int(z.level), np.asarray(z.min, float), np.asarray(z.max, float))
        return cls("sphere", int(z.level), np.asarray(z.center, float), None, float(z.radius))

    def signed_distance(self, x: np.ndarray) -> np.ndarray:
        """Signed distance of the points ``x`` (dim, n) to the zone boundary, negative inside."""
        x = np.asarray(x, float).reshape(self.a.size, -1)
        if self.shape == "half_space":
            return -np.einsum("k,kn->n", self.b, x - self.a[:, None])
        if self.shape == "sphere":
            return np.sqrt(((x - self.a[:, None]) ** 2).sum(axis=0)) - self.r
        # box: exact signed distance
        c = 0.5 * (self.a + self.b)
        half = 0.5 * (self.b - self.a)
        q = np.abs(x - c[:, None]) - half[:, None]
        outside = np.sqrt((np.maximum(q, 0.0) ** 2).sum(axis=0))
        inside = np.minimum(q.max(axis=0), 0.0)
        return outside + inside

    def inner_size(self) -> float:
        """Half the smallest width of the zone (inf for a half space): the deepest point's depth."""
        if self.shape == "half_space":
            return np.inf
        if self.shape == "sphere":
            return self.r
        return float(0.5 * (self.b - self.a).min())

    def sample_points(self) -> np.ndarray:
        """Points of a bounded zone's boundary (box corners, sphere poles): for nesting checks."""
        dim = self.a.size
        if self.shape == "box":
            g = np.meshgrid(*[[self.a[k], self.b[k]] for k in range(dim)], indexing="ij")
            return np.stack([v.ravel() for v in g])
        if self.shape == "sphere":
            e = np.eye(dim)
            return np.concatenate([self.a[:, None] + self.r * e, self.a[:, None] - self.r * e], axis=1)
        raise ValueError("a half space has no bounded boundary")


def level_distance(zones, level: int, x: np.ndarray) -> np.ndarray:
    """d_l(x): signed distance to Z_l, the union of the zones of level >= ``level`` (inf: none)."""
    x = np.asarray(x, float)
    d = np.full(x.shape[1], np.inf)
    for z in zones:
        if z.level >= level:
            np.minimum(d, z.signed_distance(x), out=d)
    return d


def nesting_violation(zones, level: int, margin: float):
    """The first zone of ``level`` not inside Z_{level-1} by ``margin`` (index), or None.

    A level-l zone must lie inside the zones of level l-1 deep enough that the bands of the
    two interfaces do not overlap. Bounded zones are checked at their boundary points; a half
    space inside a union of half spaces must have a parallel normal and lie deeper.
    """
    lower = [z for z in zones if z.level == level - 1]
    for i, z in enumerate(zones):
        if z.level != level:
            continue
        if z.shape == "half_space":
            ok = any(q.shape == "half_space" and np.dot(q.b, z.b) > 1.0 - 1e-9
                     and np.dot(z.a - q.a, q.b) >= margin for q in lower)
        else:
            ok = bool(np.all(level_distance(lower, level - 1, z.sample_points()) <= -margin))
        if not ok:
            return i
    return None
