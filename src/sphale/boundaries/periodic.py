"""Periodic boxes (their images are ghosts: ``ghosts.make_ghosts``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PeriodicBox:
    lo: np.ndarray
    hi: np.ndarray
    axes: tuple  # bool per axis

    @property
    def length(self):
        return self.hi - self.lo

    def wrap(self, x):
        """Wrap positions into the box along the periodic axes (in place)."""
        for k, per in enumerate(self.axes):
            if per:
                x[k] = self.lo[k] + np.mod(x[k] - self.lo[k], self.length[k])
