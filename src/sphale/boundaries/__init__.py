"""Boundaries of a case: walls (``walls``), periodic boxes (``periodic``), their ghost particles
(``ghosts``), curved and moving 2D walls (``curved``), 3D surfaces (``surfaces``), inlets and outlets (``inlet_outlet``) and wall-pressure probes (``sampling``)."""
from __future__ import annotations

from dataclasses import dataclass, field

from .periodic import PeriodicBox
from .walls import MirrorWall


@dataclass
class Boundaries:
    """Everything that bounds a case: periodic box, walls, inlets, outlets, domain box."""

    periodic: PeriodicBox | None = None
    walls: list = field(default_factory=list)  # MirrorWall
    curved: list = field(default_factory=list)  # CurvedWall (2D arcs, polylines; .curved), SurfaceWall (3D; .surfaces)
    inlets: list = field(default_factory=list)
    outlets: list = field(default_factory=list)  # (lo, hi) boxes: particles inside are removed
    half_spaces: list = field(default_factory=list)  # (point, normal): particles with (x-point).normal > 0 removed
    domain: tuple | None = None  # (lo, hi): particles outside are removed


def numbered_walls(bnd) -> list:
    """The walls of ``bnd`` in the order of their numbers (forces.csv's groups, wall_crossings.csv's
    ``wall``, the meshes' ``wall`` cell data): plane and segment walls, then the curved groups."""
    return list(bnd.walls) + list(getattr(bnd, "curved", ()))


__all__ = ["Boundaries", "MirrorWall", "PeriodicBox", "numbered_walls"]
