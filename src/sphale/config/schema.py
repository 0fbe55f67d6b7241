"""The case-file schema: frozen pydantic models, one per TOML section.

Every field carries a description and a unit (``json_schema_extra={"unit": ...}``);
``sphale show``, ``defaults.toml`` and the README table are generated from them
(:mod:`sphale.config.docs`).

:class:`Config` has sphale's own sections. A template's section is declared by its module
(``SECTION``, ``SCHEMA``) and added by :func:`config_model`, which the case loader calls
with the templates' sections: this layer knows no template.

Values a template may derive (``fluid.c0``, ``discretisation.dx``, ``time.t_end``,
``output.snapshot_every``, the optional lengths of a template's section) are ``Optional``:
``None`` in the case file means "derived"; after the case module's ``resolve(cfg)`` the
loader requires the first three (:func:`sphale.config.load.finish`).
"""
from __future__ import annotations

import json
import math
import re
import typing
from typing import Annotated, Any, Iterator, Literal, Mapping, Optional, Union

from annotated_types import Ge, Gt, Le, Lt
from pydantic import (BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, create_model, field_validator,
                      model_validator)
from pydantic.fields import FieldInfo


class ConfigError(Exception):
    """A case file, override or resolved value the schema refuses.

    Deliberately not a ``ValueError``: raised inside a pydantic validator it
    propagates as is, with its key, instead of being folded into a ValidationError.
    """

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key
        self.message = message

    def __str__(self):
        return self.message


def F(default: Any = ..., unit: str = "", desc: str = "", **kw) -> Any:
    """A schema field with a unit and a description."""
    return Field(default, description=desc, json_schema_extra={"unit": unit}, **kw)


#: the magnitudes a number of a case file may have (or 0): far beyond any physical scale sphale
#: computes with in SI units, and such that its squares and cubes stay floats (issue 44: 5e-324 as a
#: sound speed made every pressure infinite)
NUMBER_RANGE = (1e-100, 1e100)


def _magnitude(v) -> bool:
    if isinstance(v, float):
        return v == 0.0 or NUMBER_RANGE[0] <= abs(v) <= NUMBER_RANGE[1]
    if isinstance(v, tuple):
        return all(_magnitude(c) for c in v)
    return True


def _close(a, b) -> bool:
    """Two points that are one as far as a wall's geometry goes (closer than 1e-9 of their size:
    a segment that short divides by its length's round-off)."""
    size = max(max((abs(c) for c in tuple(a) + tuple(b)), default=0.0), 1e-300)
    return math.dist(a, b) <= 1e-9 * size if len(a) == len(b) else False


class Section(BaseModel):
    # every number of a case file finite, and within NUMBER_RANGE: no key means anything at nan,
    # inf, 1e-300 or 1e300 (issue 44)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="after")
    @classmethod
    def _in_range(cls, v):
        if not _magnitude(v):
            raise ValueError(f"a number of magnitude between {NUMBER_RANGE[0]:g} and {NUMBER_RANGE[1]:g} (or 0) "
                             "is expected")
        return v


Vec = tuple[float, ...]


# ---------------------------------------------------------------------------
# Core sections
# ---------------------------------------------------------------------------
class CaseSection(Section):
    name: str = F("unnamed", "", "case name: default output folder runs/NAME")
    template: str = F("generic", "", "case module that builds the particles: a built-in case "
                      "or module name (jet-plate, taylor_green, ...), 'generic' (built from the "
                      "[[fluid_blocks]], [[walls]], ... sections), or an importable module path")
    dim: Literal[2, 3] = F(2, "", "space dimension")
    description: str = F("", "", "one line shown by 'sphale cases'")


class FluidSection(Section):
    rho0: float = F(1000.0, "kg/m^3", "reference density", gt=0)
    gamma: float = F(7.0, "", "Tait exponent", gt=1)
    c0: Optional[float] = F(None, "m/s", "artificial sound speed; unset: derived by the template "
                            "(e.g. 10 x jet speed); generic cases must give it", gt=0)
    p0: float = F(0.0, "Pa", "background pressure in the Tait equation")
    gravity: Optional[Vec] = F(None, "m/s^2", "gravity vector, dim components (default zeros)")
    viscosity: float = F(0.0, "m^2/s", "kinematic viscosity nu of the laminar viscous term (Morris et al. "
                         "1997; 0: inviscid, the validated method, no viscous pass); adds the step limit "
                         "dt <= 0.125 h^2/nu; explicit integrators only (not dts)", ge=0)


class DiscretisationSection(Section):
    dx: Optional[float] = F(None, "m", "initial particle spacing; required (a template may derive "
                            "it, e.g. from [taylor_green] n)", gt=0)
    h_over_dx: float = F(2.0, "", "smoothing length over spacing", ge=1.0, le=3.0)
    kernel: Literal["wendland_c2", "cubic_spline"] = F("wendland_c2", "", "smoothing kernel")


class SchemeSection(Section):
    riemann: Literal["acoustic", "exact", "low_dissipation"] = F(
        "acoustic", "", "Riemann solver at each particle pair")
    limiter: Literal["minmod", "vanleer", "vanalbada", "none", "unlimited"] = F(
        "minmod", "", "MUSCL slope limiter ('none': first order, 'unlimited': raw gradients)")
    motion: Literal["lagrangian", "eulerian"] = F("lagrangian", "", "particle motion (ALE frame)")
    corrections: Optional[tuple[Literal["motion", "gradient"], ...]] = F(
        None, "", "corrections applied: subset of 'motion', 'gradient' (unset, as validated: none with "
                  "Runge-Kutta, ['motion'] with dual time up to K_CFL 2, none beyond or with refinement "
                  "zones)")
    eta: float = F(3.0, "", "low-dissipation Riemann factor", ge=0)
    alpha: float = F(-0.05, "", "motion-correction coefficient")

    @model_validator(mode="after")
    def _unique(self):
        if self.corrections is not None and len(set(self.corrections)) != len(self.corrections):
            raise ConfigError(f"bad value for scheme.corrections = {list(self.corrections)!r}: "
                              "each correction at most once", "scheme.corrections")
        return self


class TimeSection(Section):
    integrator: Literal["rk3", "rk4", "euler", "dts"] = F("rk3", "", "time integrator")
    cfl: Optional[float] = F(None, "", "CFL number K_CFL (unset: 0.3 with Runge-Kutta, 1 with dual time, "
                                        "as validated)", gt=0)
    t_end: Optional[float] = F(None, "s", "end time (a template may derive it)", gt=0)
    max_steps: Optional[int] = F(None, "", "stop after this many steps in total (unset: no limit)",
                                 ge=0)
    accept_long_runs: bool = F(False, "", "start a run that the size and cost estimate says takes more than "
                               "a day of wall time without asking (sphale run asks for --yes in a terminal "
                               "and refuses in a batch job otherwise)")


class DualTimeSection(Section):
    max_iter: Optional[int] = F(None, "", "dual time: maximum residual evaluations per step and solver (unset: 50 "
                                          "for the pseudo-time iterations, max(50, 20 K_CFL) for Newton-Krylov)",
                                ge=1)
    min_iter: int = F(2, "", "dual time: minimum pseudo-time iterations per step", ge=0)
    tol: Optional[float] = F(None, "", "dual time: relative residual tolerance (unset: 0.01 for the pseudo-time "
                                       "iterations, 0.05 for Newton-Krylov alone, as validated)", gt=0)
    k_pseudo: float = F(1.0, "", "dual time: pseudo-time CFL factor", gt=0)
    fixed_iterations: Optional[int] = F(None, "", "dual time: exactly this many iterations "
                                        "(unset: iterate to tol)", ge=1)
    physical: Literal["bdf1", "bdf2"] = F("bdf2", "", "dual time: physical-time discretisation")
    atol: float = F(0.0, "", "dual time: absolute residual floor (scaled residual, 0: none)", ge=0)
    predictor: bool = F(True, "", "dual time: start the iterations from the explicit Euler "
                                  "predictor Psi^n + dt R(Psi^n) instead of Psi^n (at K_CFL <= 1 "
                                  "only: beyond, that explicit step is unstable)")
    stall: float = F(0.9, "", "dual time: stop iterating when, after 10 and below 0.1 of the first residual, 5 iterations reduced it "
                              "by less than this factor (0: never; the step counts as not converged)",
                     ge=0, lt=1)
    solver: Literal["auto", "pseudo_time", "newton_krylov"] = F(
        "auto", "", "dual time: the implicit step solved by pseudo-time iterations ('pseudo_time'), by inexact "
                    "Newton with matrix-free GMRES ('newton_krylov', SciPy), or 'auto': pseudo-time up to K_CFL 2 "
                    "with Newton-Krylov finishing a step they do not converge, Newton-Krylov alone above (as validated)")
    krylov: int = F(10, "", "dual time, newton_krylov: GMRES iterations (residual evaluations) per Newton step", ge=1)
    eta: float = F(0.1, "", "dual time, newton_krylov: GMRES relative tolerance of each Newton step", gt=0, lt=1)
    motion: Literal["frozen", "iterated"] = F(
        "frozen", "", "dual time: the motion correction of the first iterate kept over the step "
                      "(frozen), or recomputed at every pseudo-iteration (iterated, as in the thesis)")

    @model_validator(mode="after")
    def _order(self):
        if self.solver == "newton_krylov" and self.fixed_iterations is not None:
            raise ConfigError("bad value for dual_time.fixed_iterations: a fixed count of pseudo-time iterations "
                              "needs dual_time.solver = 'pseudo_time' (or 'auto')", "dual_time.fixed_iterations")
        if self.max_iter is not None and self.min_iter > self.max_iter:
            raise ConfigError(f"bad value for dual_time.min_iter = {self.min_iter}: must be "
                              f"<= dual_time.max_iter = {self.max_iter}", "dual_time.min_iter")
        return self


class NeighboursSection(Section):
    skin: float = F(0.15, "", "Verlet skin, fraction of the kernel support radius", ge=0)


class OutputSection(Section):
    snapshot_every: Optional[float] = F(None, "s", "snapshot interval in simulated time "
                                        "(unset: t_end/20); the last snapshot is at the end", gt=0)
    vtk: bool = F(True, "", "write snapshots/*.vtu and snapshots.pvd")
    checkpoint_every_steps: int = F(200, "", "checkpoint every this many steps (0: off)", ge=0)
    checkpoint_every_seconds: float = F(60.0, "s (wall)", "checkpoint at least this often in "
                                        "wall-clock time (0: off)", ge=0)
    probe_every: Optional[float] = F(None, "s", "sampling interval of probes.csv, gauges.csv and "
                                     "history.csv in simulated time (unset: every step)", gt=0)
    log_every: float = F(60.0, "s (wall)", "when the terminal is not one (a batch job, output redirected to a "
                         "file), a progress line on stderr this often in wall-clock time, in place of the live "
                         "bar (0: none)", ge=0)


# ---------------------------------------------------------------------------
# Geometry (generic template)
# ---------------------------------------------------------------------------
class FluidBlock(Section):
    shape: Literal["box"] = F("box", "", "block shape")
    min: Vec = F(..., "m", "lower corner, dim components")
    max: Vec = F(..., "m", "upper corner, dim components")
    velocity: Optional[Vec] = F(None, "m/s", "initial velocity (default zeros)")
    hydrostatic: bool = F(False, "", "initial pressure from gravity, free surface at the block top")


class SegmentWall(Section):
    shape: Literal["segment"] = F("segment", "", "2D mirror wall of any orientation, "
                                  "fluid on either side")
    start: Vec = F(..., "m", "segment start (2D)")
    end: Vec = F(..., "m", "segment end (2D)")
    slip: Literal["free", "no_slip"] = F("free", "", "wall condition of the viscous term: 'free' (free-slip "
                                         "mirror) or 'no_slip' (ghosts carry -v in the viscous term: a wall "
                                         "at rest; needs fluid.viscosity > 0)")
    name: Optional[str] = F(None, "", "wall group name (letters, digits, '_'; walls sharing a name form one "
                            "group): its load goes to forces.csv as NAME_fx, NAME_fy, NAME_torque (3D: NAME_fz and "
                            "NAME_tx, NAME_ty, NAME_tz)")
    torque_point: Optional[Vec] = F(None, "m", "point the group's torque is taken about (unset: the "
                                    "rotation centre of a moving wall, else the origin)")


class BoxWall(Section):
    shape: Literal["box"] = F("box", "", "closed tank, fluid inside")
    min: Vec = F(..., "m", "lower corner")
    max: Vec = F(..., "m", "upper corner")
    slip: Literal["free", "no_slip"] = F("free", "", "wall condition of the viscous term: 'free' (free-slip "
                                         "mirror) or 'no_slip' (ghosts carry -v in the viscous term: a wall "
                                         "at rest; needs fluid.viscosity > 0)")
    name: Optional[str] = F(None, "", "wall group name (letters, digits, '_'; walls sharing a name form one "
                            "group): its load goes to forces.csv as NAME_fx, NAME_fy, NAME_torque (3D: NAME_fz and "
                            "NAME_tx, NAME_ty, NAME_tz)")
    torque_point: Optional[Vec] = F(None, "m", "point the group's torque is taken about (unset: the "
                                    "rotation centre of a moving wall, else the origin)")


class PlaneWall(Section):
    shape: Literal["plane"] = F("plane", "", "infinite plane wall")
    point: Vec = F(..., "m", "a point of the plane")
    normal: Vec = F(..., "", "normal pointing into the fluid")
    slip: Literal["free", "no_slip"] = F("free", "", "wall condition of the viscous term: 'free' (free-slip "
                                         "mirror) or 'no_slip' (ghosts carry -v in the viscous term: a wall "
                                         "at rest; needs fluid.viscosity > 0)")
    name: Optional[str] = F(None, "", "wall group name (letters, digits, '_'; walls sharing a name form one "
                            "group): its load goes to forces.csv as NAME_fx, NAME_fy, NAME_torque (3D: NAME_fz and "
                            "NAME_tx, NAME_ty, NAME_tz)")
    torque_point: Optional[Vec] = F(None, "m", "point the group's torque is taken about (unset: the "
                                    "rotation centre of a moving wall, else the origin)")


MOTION_DOC = ("rigid motion of the body: the geometry is given at t = 0, its rotation centre "
              "translates at 'velocity' and the body turns about it at 'omega', both ramped over 'ramp_time'")


class _RigidMotion(Section):
    """The rigid-motion keys of a curved wall (arc, polyline)."""

    velocity: Optional[Vec] = F(None, "m/s", "translation velocity (unset: at rest); " + MOTION_DOC)
    omega: float = F(0.0, "rad/s", "angular velocity about 'center_of_rotation' (counter-clockwise > 0)")
    ramp_time: float = F(0.0, "s", "velocity and omega ramped smoothly from 0 over this time (0: "
                         "impulsive)", ge=0)
    velocity_table: Optional[tuple[tuple[float, float, float, float], ...]] = F(
        None, "s, m/s, m/s, rad/s", "the motion as a table in time instead of velocity / omega / ramp_time: "
        "rows [t, vx, vy, omega], t from 0 increasing; linear between rows, the last row held after it")


class ArcWall(_RigidMotion):
    shape: Literal["arc"] = F("arc", "", "2D circular arc, local-mirror free-slip wall, fluid on one side")
    center: Vec = F(..., "m", "arc centre (2D)")
    radius: float = F(..., "m", "arc radius", gt=0)
    start_angle: float = F(..., "deg", "angle of the arc's start from the x axis")
    end_angle: float = F(..., "deg", "angle of the arc's end (counter-clockwise from start when larger; at "
                         "most 360 degrees from it)")
    side: Literal["inside", "outside"] = F("inside", "", "fluid on the concave side (inside the circle) or "
                                           "the convex one")
    name: Optional[str] = F(None, "", "wall group name (letters, digits, '_'; walls sharing a name form one "
                            "group): its load goes to forces.csv as NAME_fx, NAME_fy, NAME_torque (3D: NAME_fz and "
                            "NAME_tx, NAME_ty, NAME_tz)")
    torque_point: Optional[Vec] = F(None, "m", "point the group's torque is taken about (unset: the "
                                    "rotation centre of a moving wall, else the origin)")
    center_of_rotation: Optional[Vec] = F(None, "m", "rotation centre at t = 0 (unset: the arc's centre)")


class PolylineWall(_RigidMotion):
    shape: Literal["polyline"] = F("polyline", "", "2D chain of segments, local-mirror free-slip wall, "
                                   "fluid on one side (closed when the last point repeats the first)")
    points: tuple[Vec, ...] = F(..., "m", "the vertices in order, at least two, 2D")
    side: Literal["left", "right"] = F("left", "", "fluid on the left or right of the direction of travel "
                                       "(from the first point to the last)")
    name: Optional[str] = F(None, "", "wall group name (letters, digits, '_'; walls sharing a name form one "
                            "group): its load goes to forces.csv as NAME_fx, NAME_fy, NAME_torque (3D: NAME_fz and "
                            "NAME_tx, NAME_ty, NAME_tz)")
    torque_point: Optional[Vec] = F(None, "m", "point the group's torque is taken about (unset: the "
                                    "rotation centre of a moving wall, else the origin)")
    center_of_rotation: Optional[Vec] = F(None, "m", "rotation centre at t = 0 (unset: the first point)")


class _NamedGroup(Section):
    """The wall-group and rigid-motion keys of the 3D surfaces (sphere, cylinder, mesh)."""

    velocity: Optional[Vec] = F(None, "m/s", "translation velocity (unset: at rest); rigid motion of the body: "
                                "the geometry is given at t = 0, its rotation centre translates at 'velocity' and "
                                "the body turns about 'rotation_axis' through it at 'omega', both ramped over "
                                "'ramp_time'")
    omega: float = F(0.0, "rad/s", "angular velocity about 'rotation_axis' (right-handed)")
    rotation_axis: Vec = F((0.0, 0.0, 1.0), "", "axis of the rotation (3D, non-zero)")
    center_of_rotation: Optional[Vec] = F(None, "m", "a point of the rotation axis at t = 0 (unset: a sphere's "
                                          "centre, a cylinder's point, the origin for a mesh)")
    ramp_time: float = F(0.0, "s", "velocity and omega ramped smoothly from 0 over this time (0: impulsive)", ge=0)

    name: Optional[str] = F(None, "", "wall group name (letters, digits, '_'; walls sharing a name form one "
                            "group): its load goes to forces.csv as NAME_fx, NAME_fy, NAME_torque (3D: NAME_fz and "
                            "NAME_tx, NAME_ty, NAME_tz)")
    torque_point: Optional[Vec] = F(None, "m", "point the group's torque is taken about (unset: the "
                                    "rotation centre of a moving wall, else the origin)")


class SphereWall(_NamedGroup):
    shape: Literal["sphere"] = F("sphere", "", "3D sphere, local-mirror free-slip wall, fixed")
    center: Vec = F(..., "m", "sphere centre (3D)")
    radius: float = F(..., "m", "sphere radius", gt=0)
    side: Literal["inside", "outside"] = F("inside", "", "fluid inside the sphere (a tank) or outside (a body)")


class CylinderWall(_NamedGroup):
    shape: Literal["cylinder"] = F("cylinder", "", "3D circular cylinder, infinite along its axis, local-mirror "
                                   "free-slip wall, fixed (close it with plane walls)")
    point: Vec = F(..., "m", "a point of the axis (3D)")
    axis: Vec = F(..., "", "axis direction (3D, non-zero)")
    radius: float = F(..., "m", "cylinder radius", gt=0)
    side: Literal["inside", "outside"] = F("inside", "", "fluid inside the cylinder (a pipe, a round tank) or "
                                           "outside (a pillar)")


class MeshWall(_NamedGroup):
    shape: Literal["mesh"] = F("mesh", "", "3D triangulated surface from a file (STL, OBJ or any surface meshio "
                               "reads), local-mirror free-slip wall, fixed")
    file: str = F(..., "", "the surface file; a relative path is taken from the case file's folder")
    side: Literal["inside", "outside"] = F("outside", "", "fluid outside the solid the triangles' right-hand "
                                           "normals point out of (STL's convention), or inside it (a tank)")
    scale: float = F(1.0, "", "factor on the file's coordinates (e.g. 0.001 for millimetres)", gt=0)
    offset: Vec = F((0.0, 0.0, 0.0), "m", "shift added after scaling")


Wall = Annotated[Union[SegmentWall, BoxWall, PlaneWall, ArcWall, PolylineWall, SphereWall, CylinderWall, MeshWall],
                 Field(discriminator="shape")]
WALL_SHAPES = {"segment": SegmentWall, "box": BoxWall, "plane": PlaneWall, "arc": ArcWall,
               "polyline": PolylineWall, "sphere": SphereWall, "cylinder": CylinderWall, "mesh": MeshWall}
CURVED_SHAPES = ("arc", "polyline")
SURFACE_SHAPES = ("sphere", "cylinder", "mesh")


class Inlet(Section):
    shape: Literal["box"] = F("box", "", "inlet buffer shape")
    min: Vec = F(..., "m", "lower corner of the buffer")
    max: Vec = F(..., "m", "upper corner of the buffer")
    velocity: Vec = F(..., "m/s", "imposed velocity, aligned with one axis")


class Outlet(Section):
    shape: Literal["box"] = F("box", "", "outlet shape: particles inside are removed (at the next neighbour rebuild)")
    min: Vec = F(..., "m", "lower corner")
    max: Vec = F(..., "m", "upper corner")


class DomainSection(Section):
    min: Vec = F(..., "m", "lower corner: particles leaving the domain are removed")
    max: Vec = F(..., "m", "upper corner")


class PeriodicSection(Section):
    min: Vec = F(..., "m", "lower corner of the periodic box")
    max: Vec = F(..., "m", "upper corner of the periodic box")
    axes: tuple[bool, ...] = F(..., "", "periodic or not, per axis")


# ---------------------------------------------------------------------------
# Measuring points (any template): probes.csv, gauges.csv (sphale.measure)
# ---------------------------------------------------------------------------
#: a probe or gauge name: a CSV column prefix that every tool reads as one word
MEASURE_NAME = r"^[A-Za-z_][A-Za-z0-9_]*$"


class Probe(Section):
    name: str = F(..., "", "probe name (letters, digits, '_'): columns NAME_p, NAME_vx, NAME_vy "
                  "(NAME_vz in 3D) of probes.csv")
    point: Vec = F(..., "m", "probe position, dim components (inside the tank or domain)")


class Gauge(Section):
    name: str = F(..., "", "gauge name (letters, digits, '_'): column NAME_level of gauges.csv")
    start: Vec = F(..., "m", "segment start: the level is measured from here (e.g. a point of the bed)")
    end: Vec = F(..., "m", "segment end (beyond the highest surface expected, e.g. above it)")


# ---------------------------------------------------------------------------
# Refinement (HAPR)
# ---------------------------------------------------------------------------
ZONE_FIELDS = {"half_space": ("point", "normal"), "box": ("min", "max"), "sphere": ("center", "radius")}


class RefinementZone(Section):
    shape: Literal["half_space", "box", "sphere"] = F(
        "box", "", "zone shape: 'half_space' (point, normal: the side the normal points to is "
                   "refined), 'box' (min, max) or 'sphere' (center, radius; a disc in 2D)")
    level: int = F(1, "", "refinement level inside the zone (spacing dx/2^level)", ge=1, le=4)
    point: Optional[Vec] = F(None, "m", "half_space: a point of the interface")
    normal: Optional[Vec] = F(None, "", "half_space: normal pointing into the refined side")
    min: Optional[Vec] = F(None, "m", "box: lower corner")
    max: Optional[Vec] = F(None, "m", "box: upper corner")
    center: Optional[Vec] = F(None, "m", "sphere: centre")
    radius: Optional[float] = F(None, "m", "sphere: radius", gt=0)


class RefinementSection(Section):
    levels: int = F(1, "", "refined levels above the coarse one: level l has spacing dx/2^l and "
                    "smoothing length h/2^l", ge=1, le=4)
    guard_width: float = F(1.0, "", "guard band width, in support radii of the level whose "
                           "supports it completes", ge=1.0)
    hybrid_width: float = F(1.0, "", "width of the band just outside a zone where daughters are "
                            "hybrids (their own SPH update blended with the interpolated fields), in "
                            "support radii of the fine level (0: plain APR, guards only)", ge=0)
    interpolation: Optional[Literal["mls", "mls2", "shepard"]] = F(
        None, "", "guard fields from the other level: first-order moving least squares (Shepard "
                  "where its moment matrix is ill-conditioned), second-order (quadratic) moving least "
                  "squares (first-order where its Lebesgue constant exceeds 3), or Shepard (unset, as "
                  "validated: 'mls2' for taylor-green, whose vortices it keeps, 'mls' for every other "
                  "template)")
    shift_dormant: bool = F(True, "", "shift the dormant mothers down their level's particle-concentration "
                            "gradient once a step (scheme.alpha c0 dt h b, as the motion correction), so "
                            "that they leave a zone as a tiling of the fluid")
    guard_motion: bool = F(True, "", "with the motion correction (scheme.corrections), correct the guards' "
                           "Lagrangian motion too: v0 = v_interp + alpha c0 h b_t, b over their level's "
                           "particles, b_t its part along the band, so that a guard band stays a tiling of "
                           "its level")
    interface_motion: Optional[Literal["free", "tangential"]] = F(
        None, "", "with the guards' motion corrected (refinement.guard_motion), the correction of the "
                  "material and hybrid particles within a support of an interface: whole (free) or along "
                  "the band only (tangential; unset, as validated: 'tangential' for jet-plate, 'free' for "
                  "every other template)")
    time_stepping: Literal["global", "per_level"] = F(
        "global", "", "one time step for every level, from the finest (global), or each level at "
                      "its own CFL step, a finer level sub-cycled twice per coarser step with its "
                      "guards interpolated in time (per_level; explicit Runge-Kutta only)")
    zones: tuple[RefinementZone, ...] = F(
        (), "", "[[refinement.zones]]: the refined zones (nested zones for several levels)")


# ---------------------------------------------------------------------------
# The whole configuration
# ---------------------------------------------------------------------------
class Config(Section):
    """A validated, frozen case configuration (``cfg.fluid.rho0``, ``cfg.time.t_end``)."""

    case: CaseSection = CaseSection()
    fluid: FluidSection = FluidSection()
    discretisation: DiscretisationSection = DiscretisationSection()
    scheme: SchemeSection = SchemeSection()
    time: TimeSection = TimeSection()
    dual_time: DualTimeSection = DualTimeSection()
    neighbours: NeighboursSection = NeighboursSection()
    output: OutputSection = OutputSection()
    fluid_blocks: tuple[FluidBlock, ...] = F((), "", "[[fluid_blocks]]: boxes filled with fluid")
    walls: tuple[Wall, ...] = F((), "", "[[walls]]: segment | box | plane | arc | polyline")
    inlets: tuple[Inlet, ...] = F((), "", "[[inlets]]: boxes with imposed inflow")
    outlets: tuple[Outlet, ...] = F((), "", "[[outlets]]: boxes removing particles")
    domain: Optional[DomainSection] = F(None, "", "[domain]: particles leaving it are removed")
    periodic: Optional[PeriodicSection] = F(None, "", "[periodic]: periodic box")
    refinement: Optional[RefinementSection] = F(None, "", "[refinement]: HAPR adaptive particle "
                                                "refinement (absent: one resolution)")
    probes: tuple[Probe, ...] = F((), "", "[[probes]]: points where p and v are sampled (probes.csv)")
    gauges: tuple[Gauge, ...] = F((), "", "[[gauges]]: segments along which the free-surface level "
                                  "is measured (gauges.csv)")

    # -- defaults that depend on dim --------------------------------------
    @model_validator(mode="before")
    @classmethod
    def _dim_defaults(cls, data):
        if not isinstance(data, dict):
            return data
        case = data.get("case")
        dim = case.get("dim", 2) if isinstance(case, dict) else getattr(case, "dim", 2)
        if isinstance(dim, bool) or not isinstance(dim, (int, float)) or dim not in (2, 3):
            return data  # field validation reports it
        dim = int(dim)  # (2.0: the field's validation says whether it takes it)
        data = dict(data)
        fluid = data.get("fluid", {})
        if isinstance(fluid, dict) and fluid.get("gravity") is None:
            data["fluid"] = {**fluid, "gravity": [0.0] * dim}
        blocks = data.get("fluid_blocks")
        if isinstance(blocks, (list, tuple)):
            data["fluid_blocks"] = [
                {**b, "velocity": [0.0] * dim} if isinstance(b, dict) and b.get("velocity") is None
                else b for b in blocks]
        return data

    # -- checks across fields: lengths against dim, min < max, ... ----------
    @model_validator(mode="after")
    def _geometry(self):
        dim = self.case.dim

        def vec(key, v, n=dim):
            if len(v) != n:
                raise ConfigError(f"bad value for {key} = {list(v)!r}: needs {n} components "
                                  f"(case.dim = {dim})", key)
            if not all(math.isfinite(c) for c in v):
                raise ConfigError(f"bad value for {key} = {list(v)!r}: components must be finite",
                                  key)

        def box(key, lo, hi):
            vec(f"{key}.min", lo)
            vec(f"{key}.max", hi)
            if not all(a < b for a, b in zip(lo, hi)):
                raise ConfigError(f"bad value for {key}: min {list(lo)} must be below max "
                                  f"{list(hi)} in every component", f"{key}.min")

        vec("fluid.gravity", self.fluid.gravity)
        for i, b in enumerate(self.fluid_blocks):
            box(f"fluid_blocks.{i}", b.min, b.max)
            vec(f"fluid_blocks.{i}.velocity", b.velocity)
        for i, w in enumerate(self.walls):
            key = f"walls.{i}"
            if isinstance(w, SegmentWall):
                if dim != 2:
                    raise ConfigError(f"bad value for {key}.shape = 'segment': segment walls are "
                                      "2D only; use 'plane' or 'box' in 3D", f"{key}.shape")
                vec(f"{key}.start", w.start)
                vec(f"{key}.end", w.end)
                if _close(w.start, w.end):
                    raise ConfigError(f"bad value for {key}: start and end coincide", f"{key}.end")
            elif isinstance(w, BoxWall):
                box(key, w.min, w.max)
            elif isinstance(w, (ArcWall, PolylineWall)):
                self._check_curved(key, w, vec)
            elif isinstance(w, (SphereWall, CylinderWall, MeshWall)):
                self._check_surface(key, w, vec)
            else:
                vec(f"{key}.point", w.point)
                vec(f"{key}.normal", w.normal)
                if not any(w.normal):
                    raise ConfigError(f"bad value for {key}.normal: must be non-zero",
                                      f"{key}.normal")
        for i, w in enumerate(self.walls):
            if w.name is not None:
                if not re.match(MEASURE_NAME, w.name):
                    raise ConfigError(f"bad value for walls.{i}.name = {w.name!r}: letters, digits and '_' only, "
                                      "not starting with a digit (a CSV column prefix)", f"walls.{i}.name")
            if w.torque_point is not None:
                vec(f"walls.{i}.torque_point", w.torque_point)
        for i, inlet in enumerate(self.inlets):
            box(f"inlets.{i}", inlet.min, inlet.max)
            vec(f"inlets.{i}.velocity", inlet.velocity)
            if sum(1 for c in inlet.velocity if c != 0.0) != 1:
                raise ConfigError(f"bad value for inlets.{i}.velocity = {list(inlet.velocity)!r}: "
                                  "must be aligned with one axis (exactly one non-zero component)",
                                  f"inlets.{i}.velocity")
        for i, o in enumerate(self.outlets):
            box(f"outlets.{i}", o.min, o.max)
        if self.domain is not None:
            box("domain", self.domain.min, self.domain.max)
        if self.periodic is not None:
            box("periodic", self.periodic.min, self.periodic.max)
            if len(self.periodic.axes) != dim:
                raise ConfigError(f"bad value for periodic.axes = {list(self.periodic.axes)!r}: "
                                  f"needs {dim} booleans (case.dim = {dim})", "periodic.axes")
        if self.refinement is not None:
            self._check_zones(vec, box)
        self._check_viscosity()
        return self

    def _check_curved(self, key, w, vec):
        """Arc and polyline walls: 2D, a proper arc or chain, motion vectors of 2 components."""
        if self.case.dim != 2:
            raise ConfigError(f"bad value for {key}.shape = '{w.shape}': arc and polyline walls are 2D only",
                              f"{key}.shape")
        if isinstance(w, ArcWall):
            vec(f"{key}.center", w.center)
            for k in ("start_angle", "end_angle"):
                if not math.isfinite(getattr(w, k)):
                    raise ConfigError(f"bad value for {key}.{k} = {getattr(w, k)!r}: must be finite", f"{key}.{k}")
            span = w.end_angle - w.start_angle
            if span == 0.0 or abs(span) > 360.0:
                raise ConfigError(f"bad value for {key}.end_angle = {w.end_angle!r}: the arc must span more than 0 "
                                  f"and at most 360 degrees from start_angle = {w.start_angle!r}", f"{key}.end_angle")
        else:
            if len(w.points) < 2:
                raise ConfigError(f"bad value for {key}.points: a polyline needs at least two points",
                                  f"{key}.points")
            for j, p in enumerate(w.points):
                vec(f"{key}.points.{j}", p)
            for j in range(1, len(w.points)):
                if _close(w.points[j], w.points[j - 1]):
                    raise ConfigError(f"bad value for {key}.points: points {j - 1} and {j} coincide",
                                      f"{key}.points")
        if w.velocity is not None:
            vec(f"{key}.velocity", w.velocity)
        if w.center_of_rotation is not None:
            vec(f"{key}.center_of_rotation", w.center_of_rotation)
        if not math.isfinite(w.omega):
            raise ConfigError(f"bad value for {key}.omega = {w.omega!r}: must be finite", f"{key}.omega")
        if w.velocity_table is not None:
            tab = w.velocity_table
            k = f"{key}.velocity_table"
            if w.velocity is not None or w.omega != 0.0 or w.ramp_time != 0.0:
                raise ConfigError(f"bad value for {k}: give the motion either as a table or by velocity / omega / "
                                  "ramp_time, not both", k)
            if not tab or not all(math.isfinite(x) for row in tab for x in row):
                raise ConfigError(f"bad value for {k}: at least one row [t, vx, vy, omega], all finite", k)
            ts = [row[0] for row in tab]
            if ts[0] != 0.0 or any(b <= a for a, b in zip(ts, ts[1:])):
                raise ConfigError(f"bad value for {k}: the times (first column) must start at 0 and increase, "
                                  f"got {ts}", k)
        if any(getattr(v, "slip", "free") == "no_slip" for v in self.walls):
            raise ConfigError(f"bad value for {key}.shape = '{w.shape}' with a no-slip wall in the case: curved "
                              "walls are free-slip and cannot be combined with slip = 'no_slip' yet", f"{key}.shape")

    def _check_surface(self, key, w, vec):
        """Sphere, cylinder and mesh walls: 3D, free-slip, proper vectors (the file is read, and
        refused with its reason, when the case is built)."""
        if self.case.dim != 3:
            raise ConfigError(f"bad value for {key}.shape = '{w.shape}': sphere, cylinder and mesh walls are 3D only "
                              f"and case.dim = {self.case.dim} (in 2D: 'arc' and 'polyline')", f"{key}.shape")
        if isinstance(w, SphereWall):
            vec(f"{key}.center", w.center)
        elif isinstance(w, CylinderWall):
            vec(f"{key}.point", w.point)
            vec(f"{key}.axis", w.axis)
            if not any(w.axis):
                raise ConfigError(f"bad value for {key}.axis: must be non-zero", f"{key}.axis")
        else:
            vec(f"{key}.offset", w.offset)
            if not w.file.strip():
                raise ConfigError(f"bad value for {key}.file: empty", f"{key}.file")
        if w.velocity is not None:
            vec(f"{key}.velocity", w.velocity)
        if w.center_of_rotation is not None:
            vec(f"{key}.center_of_rotation", w.center_of_rotation)
        vec(f"{key}.rotation_axis", w.rotation_axis)
        if not any(w.rotation_axis):
            raise ConfigError(f"bad value for {key}.rotation_axis: must be non-zero", f"{key}.rotation_axis")
        if not math.isfinite(w.omega):
            raise ConfigError(f"bad value for {key}.omega = {w.omega!r}: must be finite", f"{key}.omega")
        if any(getattr(v, "slip", "free") == "no_slip" for v in self.walls):
            raise ConfigError(f"bad value for {key}.shape = '{w.shape}' with a no-slip wall in the case: surface "
                              "walls are free-slip and cannot be combined with slip = 'no_slip' yet", f"{key}.shape")

    def _check_viscosity(self):
        """fluid.viscosity > 0 with the explicit integrators only; a no-slip wall only with a
        viscosity (without one, the wall condition would change nothing)."""
        nu = self.fluid.viscosity
        if nu > 0.0 and self.time.integrator == "dts":
            raise ConfigError(f"bad value for fluid.viscosity = {nu:g} with time.integrator = 'dts': the "
                              "viscous term runs with the explicit integrators only (the dual-time pseudo-step "
                              "has no viscous limit); use 'rk3', 'rk4' or 'euler'", "fluid.viscosity")
        if nu == 0.0:
            for i, w in enumerate(self.walls):
                if getattr(w, "slip", "free") == "no_slip":
                    raise ConfigError(f"bad value for walls.{i}.slip = 'no_slip' with fluid.viscosity = 0: "
                                      "the wall condition acts through the viscous term only (an inviscid "
                                      "wall is free-slip); set fluid.viscosity > 0 or slip = 'free'",
                                      f"walls.{i}.slip")

    def _check_zones(self, vec, box):
        ref = self.refinement
        for i, z in enumerate(ref.zones):
            key = f"refinement.zones.{i}"
            need = ZONE_FIELDS[z.shape]
            for name in need:
                if getattr(z, name) is None:
                    raise ConfigError(f"missing key '{key}.{name}': a '{z.shape}' zone needs "
                                      f"{' and '.join(need)}", f"{key}.{name}")
            extra = [n for names in ZONE_FIELDS.values() for n in names
                     if n not in need and getattr(z, n) is not None]
            if extra:
                raise ConfigError(f"unexpected key '{key}.{extra[0]}' for a '{z.shape}' zone "
                                  f"(it takes {' and '.join(need)})", f"{key}.{extra[0]}")
            if z.shape == "half_space":
                vec(f"{key}.point", z.point)
                vec(f"{key}.normal", z.normal)
                if not any(z.normal):
                    raise ConfigError(f"bad value for {key}.normal: must be non-zero", f"{key}.normal")
            elif z.shape == "box":
                box(key, z.min, z.max)
            else:
                vec(f"{key}.center", z.center)
            if z.level > ref.levels:
                raise ConfigError(f"bad value for {key}.level = {z.level}: above refinement.levels "
                                  f"= {ref.levels}", f"{key}.level")
        present = {z.level for z in ref.zones}
        missing = [lv for lv in range(1, ref.levels + 1) if lv not in present]
        if ref.zones and missing:
            raise ConfigError(f"bad value for refinement.levels = {ref.levels}: no zone of level "
                              f"{missing[0]} (each level needs a zone, nested in the zones of the "
                              "level below)", "refinement.levels")

    @model_validator(mode="after")
    def _measuring_points(self):
        """Probe and gauge names unique and CSV-safe, their points of dim components and inside
        the region the case defines: every box tank's inside (one of them), the fluid side of
        every plane wall, the domain and the periodic box."""
        import re

        dim = self.case.dim
        seen: dict[str, str] = {}
        items = [("probes", i, m, ("point",)) for i, m in enumerate(self.probes)]
        items += [("gauges", i, m, ("start", "end")) for i, m in enumerate(self.gauges)]
        boxes = [(k, w.min, w.max) for k, w in enumerate(self.walls) if isinstance(w, BoxWall)]
        planes = [(k, w.point, w.normal) for k, w in enumerate(self.walls) if isinstance(w, PlaneWall)]
        regions = [("domain", s.min, s.max) for s in (self.domain,) if s is not None]
        if self.periodic is not None:
            regions.append(("periodic", self.periodic.min, self.periodic.max))
        for sec, i, m, pts in items:
            key = f"{sec}.{i}"
            if not re.match(MEASURE_NAME, m.name) or m.name == "t":
                raise ConfigError(f"bad value for {key}.name = {m.name!r}: a name is letters, digits and '_', "
                                  "not starting with a digit, and not 't' (it heads CSV columns)", f"{key}.name")
            if m.name in seen:
                raise ConfigError(f"bad value for {key}.name = {m.name!r}: {seen[m.name]} has that name already "
                                  "(probe and gauge names must be unique)", f"{key}.name")
            seen[m.name] = key
            for f in pts:
                v = getattr(m, f)
                fk = f"{key}.{f}"
                if len(v) != dim or not all(math.isfinite(c) for c in v):
                    raise ConfigError(f"bad value for {fk} = {list(v)!r}: needs {dim} finite components "
                                      f"(case.dim = {dim})", fk)
                if any(len(lo) != dim or len(hi) != dim for _, lo, hi in boxes + regions):
                    continue  # the geometry check names the bad vector
                tol = [1e-9 * max(abs(c), 1.0) for c in v]  # a point on a wall is inside
                inside = [k for k, lo, hi in boxes
                          if all(lo[a] - tol[a] <= v[a] <= hi[a] + tol[a] for a in range(dim))]
                if boxes and not inside:
                    k, lo, hi = boxes[0]
                    raise ConfigError(f"bad value for {fk} = {list(v)!r}: outside the tank walls.{k} "
                                      f"({list(lo)} to {list(hi)})", fk)
                for name, lo, hi in regions:
                    if not all(lo[a] - tol[a] <= v[a] <= hi[a] + tol[a] for a in range(dim)):
                        raise ConfigError(f"bad value for {fk} = {list(v)!r}: outside [{name}] ({list(lo)} to "
                                          f"{list(hi)})", fk)
                for k, pt, nrm in planes:
                    if len(pt) != dim or len(nrm) != dim or not any(nrm):
                        continue
                    d = sum((v[a] - pt[a]) * nrm[a] for a in range(dim)) / math.sqrt(sum(c * c for c in nrm))
                    if d < -1e-9 * max(1.0, *map(abs, v)):
                        raise ConfigError(f"bad value for {fk} = {list(v)!r}: behind the plane wall walls.{k} "
                                          "(its normal points into the fluid)", fk)
            if sec == "gauges" and tuple(m.start) == tuple(m.end):
                raise ConfigError(f"bad value for {key}: start and end coincide", f"{key}.end")
        return self

    # -- API ---------------------------------------------------------------
    # the configuration before the template's derivations, and the loader's function that derives
    # them (both set by the loader on what it resolved)
    _base: Any = PrivateAttr(default=None)
    _derive: Any = PrivateAttr(default=None)

    def __eq__(self, other):  # the values only, not what they were derived from
        if not isinstance(other, BaseModel):
            return NotImplemented
        return type(self) is type(other) and self.__dict__ == other.__dict__

    def __hash__(self):
        return super().__hash__()

    def with_updates(self, updates: dict) -> "Config":
        """A validated copy with dotted keys replaced: ``cfg.with_updates({"fluid.c0": 100.0})``.

        The copy has this configuration's sections (its model). On a configuration the loader
        resolved (``sphale.api.load_case``), the updates apply to what the case file and
        overrides gave and the template derives again, as ``--set`` would: a new speed also
        gets the sound speed and the averaging window the template derives from it. Elsewhere
        (inside a template's ``resolve``, a configuration read back from a run) the keys are
        replaced as they are."""
        if self._base is not None and self._derive is not None:
            return self._derive(self._base.with_updates(updates))
        data = self.model_dump()
        for key, value in updates.items():
            set_dotted(data, key, value)
        return validate(data, model=type(self))

    def derived_from(self, base: "Config", derive) -> "Config":
        """This configuration, remembering ``base`` as what it was derived from and ``derive``
        (``base -> configuration``) as how (the loader)."""
        out = self.model_copy()
        out._base = base
        out._derive = derive
        return out

    def to_dict(self) -> dict:
        """Plain nested dict, ``None`` values left out (TOML has no null)."""
        return _drop_none(self.model_dump(mode="python"))

    def to_toml(self) -> str:
        """The configuration as TOML text (round-trips through :meth:`from_toml`)."""
        return dump_toml(self.to_dict())

    @classmethod
    def from_toml(cls, text: str) -> "Config":
        """A configuration of this model's sections from TOML text."""
        import tomllib

        return validate(tomllib.loads(text), model=cls)

    def flat(self) -> dict[str, Any]:
        """Dotted key -> value for every field (``fluid_blocks.0.min`` for array tables)."""
        return {k: v for k, v, _ in walk(self)}


# ---------------------------------------------------------------------------
# Helpers: walking, dotted keys, validation with readable messages
# ---------------------------------------------------------------------------
def walk(model: BaseModel, prefix: str = "") -> Iterator[tuple[str, Any, FieldInfo]]:
    """(dotted key, value, FieldInfo) for every leaf field of a model instance.

    Absent optional sections are skipped.
    """
    for name, info in type(model).model_fields.items():
        value = getattr(model, name)
        key = f"{prefix}{name}"
        if isinstance(value, BaseModel):
            yield from walk(value, key + ".")
        elif isinstance(value, tuple) and value and all(isinstance(v, BaseModel) for v in value):
            for i, v in enumerate(value):
                yield from walk(v, f"{key}.{i}.")
        elif (value is None or value == ()) and section_type(info.annotation) is not None:
            continue  # absent optional section, empty array of tables
        else:
            yield key, value, info


def unit_of(info: FieldInfo) -> str:
    extra = info.json_schema_extra
    return extra.get("unit", "") if isinstance(extra, dict) else ""


def allowed(info: FieldInfo) -> str:
    """Human form of what a field accepts: values or range."""
    ann = info.annotation
    lits = _literals(ann)
    if lits:
        return "allowed values: " + ", ".join(repr(v) for v in lits)
    lo = hi = None
    lo_open = hi_open = False
    for m in info.metadata:
        if isinstance(m, Gt):
            lo, lo_open = m.gt, True
        elif isinstance(m, Ge):
            lo = m.ge
        elif isinstance(m, Lt):
            hi, hi_open = m.lt, True
        elif isinstance(m, Le):
            hi = m.le
    if lo is not None and hi is not None:
        return f"allowed range {'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
    if lo is not None:
        return f"allowed range {'>' if lo_open else '>='} {lo}"
    if hi is not None:
        return f"allowed range {'<' if hi_open else '<='} {hi}"
    return "expected " + type_name(ann)


def type_name(ann) -> str:
    origin = typing.get_origin(ann)
    args = typing.get_args(ann)
    if origin is Union:
        names = [type_name(a) for a in args if a is not type(None)]
        return " or ".join(names) + (" (or unset)" if type(None) in args else "")
    if origin is tuple:
        return f"list of {type_name(args[0])}" if args else "list"
    if origin is Literal:
        return " | ".join(repr(a) for a in args)
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return "table"
    return getattr(ann, "__name__", str(ann))


def _literals(ann) -> tuple:
    origin = typing.get_origin(ann)
    if origin is Literal:
        return typing.get_args(ann)
    if origin in (Union, tuple):
        for a in typing.get_args(ann):
            lits = _literals(a)
            if lits:
                return lits
    return ()


def section_type(ann):
    """The BaseModel class of a (possibly Optional / tuple of / union of) section annotation."""
    origin = typing.get_origin(ann)
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    if origin is Annotated:
        return section_type(typing.get_args(ann)[0])
    if origin in (Union, tuple):
        for a in typing.get_args(ann):
            if a is not type(None) and a is not Ellipsis:
                t = section_type(a)
                if t is not None:
                    return t
    return None


def variants(ann) -> list[type[BaseModel]]:
    origin = typing.get_origin(ann)
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return [ann]
    if origin is Annotated:
        return variants(typing.get_args(ann)[0])
    if origin in (Union, tuple):
        out = []
        for a in typing.get_args(ann):
            if a is not type(None) and a is not Ellipsis:
                out += variants(a)
        return out
    return []


def model_at(path: tuple, want: str | None = None, model: type[BaseModel] | None = None) -> type[BaseModel] | None:
    """The model class of the table at a loc path of configuration ``model`` (default:
    :class:`Config`): ``('walls', 0)`` -> the wall variant that has field ``want``, or that the
    union tag in the path names."""
    model = model or Config
    parts = [p for p in path if not isinstance(p, int)]
    i = 0
    while i < len(parts):
        if model is None or parts[i] not in model.model_fields:
            return None
        vs = variants(model.model_fields[parts[i]].annotation)
        i += 1
        if not vs:
            return None
        if len(vs) > 1:
            if i < len(parts) and parts[i] in WALL_SHAPES:
                model = WALL_SHAPES[parts[i]]
                i += 1
                continue
            nxt = parts[i] if i < len(parts) else want
            model = next((v for v in vs if nxt in v.model_fields), vs[0])
        else:
            model = vs[0]
    return model


def field_at(path: tuple, model: type[BaseModel] | None = None) -> tuple[type[BaseModel] | None, FieldInfo | None]:
    """(parent model class, FieldInfo) for a loc path such as ``('walls', 0, 'min')`` of
    configuration ``model`` (default: :class:`Config`)."""
    path = tuple(path)
    while path and isinstance(path[-1], int):
        path = path[:-1]
    if not path:
        return model or Config, None
    parent = model_at(path[:-1], want=str(path[-1]), model=model)
    if parent is None:
        return None, None
    return parent, parent.model_fields.get(path[-1])


def all_keys(model: type[BaseModel] | None = None, prefix: str = "") -> list[str]:
    """Every dotted key of a configuration model (default: :class:`Config`), array tables as
    ``walls.0.start``."""
    if model is None:
        model = Config
    out = []
    for name, info in model.model_fields.items():
        vs = variants(info.annotation)
        if vs:
            sub = f"{prefix}{name}.0." if typing.get_origin(info.annotation) is tuple else f"{prefix}{name}."
            seen = set()
            for v in vs:
                for k in all_keys(v, sub):
                    if k not in seen:
                        seen.add(k)
                        out.append(k)
        else:
            out.append(prefix + name)
    return out


def clean_loc(loc: tuple) -> tuple:
    """Drop discriminated-union tags from a pydantic loc (walls, 0, box, min) -> (walls, 0, min)."""
    out = []
    for i, part in enumerate(loc):
        if (isinstance(part, str) and part in WALL_SHAPES and i >= 2 and loc[0] == "walls"
                and isinstance(loc[i - 1], int)):
            continue
        out.append(part)
    return tuple(out)


def dotted(loc: tuple) -> str:
    return ".".join(str(p) for p in loc)


def nearest_key(loc: tuple, model: type[BaseModel] | None = None) -> str | None:
    """Nearest valid key to an unknown one (difflib): siblings first, then the whole
    configuration ``model`` (default: :class:`Config`)."""
    import difflib

    loc = clean_loc(loc)
    name = str(loc[-1])
    parent_path = loc[:-1]
    parent = model_at(parent_path, model=model)
    if parent is not None:
        names = list(parent.model_fields)
        if parent_path and parent_path[0] == "walls":
            names = sorted({n for v in WALL_SHAPES.values() for n in v.model_fields})
        m = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
        if m:
            return dotted(parent_path + (m[0],))
    keys = all_keys(model)
    leaves: dict[str, str] = {}
    for k in keys:
        leaves.setdefault(k.rsplit(".", 1)[-1], k)
    if name in leaves:  # the right key in the wrong section: time.dx -> discretisation.dx
        return leaves[name]
    m = difflib.get_close_matches(dotted(loc), keys, n=1, cutoff=0.6)
    if m:
        return m[0]
    m = difflib.get_close_matches(name, list(leaves), n=1, cutoff=0.75)
    return leaves[m[0]] if m else None


def format_error(err: dict, source_of=None, model: type[BaseModel] | None = None) -> str:
    """One line for one pydantic error dict of configuration ``model`` (default: :class:`Config`)."""
    loc = clean_loc(tuple(err["loc"]))
    key = dotted(loc)
    src = source_of(key) if source_of else ""
    src = f" ({src})" if src else ""
    typ = err["type"]
    if typ == "extra_forbidden":
        near = nearest_key(loc, model)
        if len(loc) == 1:
            what = f"unknown section [{key}]"
            hint = f"; did you mean [{near}]?" if near and "." not in near else (
                f"; did you mean '{near}'?" if near else "")
        else:
            what = f"unknown key '{key}'"
            hint = f"; did you mean '{near}'?" if near else ""
        return f"{what}{src}{hint}"
    if typ == "missing":
        return f"missing required key '{key}'{src}"
    if typ in ("union_tag_invalid", "union_tag_not_found"):
        ctx = err.get("ctx") or {}
        return (f"bad value for {key}.shape{src}: allowed values: "
                f"{ctx.get('expected_tags', ', '.join(map(repr, WALL_SHAPES)))}")
    _, info = field_at(loc, model)  # an element of a list is reported against the list field
    value = err.get("input")
    msg = err.get("msg", "invalid")
    rule = allowed(info) if info is not None else ""
    if typ == "literal_error" and err.get("ctx"):
        return (f"bad value for {key} = {value!r}{src}: allowed values: "
                + err["ctx"]["expected"].replace(" or ", ", "))
    rule = f"; {rule}" if rule else ""
    if msg.startswith("Value error, "):  # a field validator's own words
        msg = msg[len("Value error, "):]
    return f"bad value for {key} = {value!r}{src}: {msg[0].lower() + msg[1:]}{rule}"


# ---------------------------------------------------------------------------
# Templates' sections
# ---------------------------------------------------------------------------
_MODELS: dict[tuple, type[Config]] = {}


def config_model(sections: Mapping[str, type[Section]], base: type[Config] = Config) -> type[Config]:
    """``base`` with an optional section ``[name]`` validated by ``sections[name]`` (a
    :class:`Section` subclass, its fields made with :func:`F`) after its own, in that order:
    the model of the case files whose templates declare these sections (``SECTION``,
    ``SCHEMA``). The same sections give the same model, whose configurations compare equal."""
    key = (base, tuple(sections.items()))
    model = _MODELS.get(key)
    if model is None:
        for name, schema in sections.items():
            if not (isinstance(schema, type) and issubclass(schema, Section)):
                raise TypeError(f"the schema of section [{name}] must be a subclass of sphale.config.schema.Section")
            if not name.isidentifier():
                raise ConfigError(f"bad section name '{name}': must be a Python identifier")
            if name in base.model_fields:
                raise ConfigError(f"section [{name}] is a section of sphale itself: a template cannot redeclare it")
        fields = {name: (Optional[schema], None) for name, schema in sections.items()}
        model = _MODELS[key] = create_model("Config", __base__=base, **fields) if fields else base
    return model


def validate(data: dict, source_of=None, *, model: type[Config] = Config) -> Config:
    """``model.model_validate`` with every error turned into one :class:`ConfigError`; ``model``
    is :class:`Config` or one of :func:`config_model` (the sections the case file may hold)."""
    try:
        return model.model_validate(data)
    except ValidationError as e:
        lines = [format_error(err, source_of, model) for err in e.errors()]
        first = e.errors()[0]
        raise ConfigError("\n".join(lines), dotted(clean_loc(tuple(first["loc"])))) from None
    except ConfigError as e:
        if source_of and e.key:
            src = source_of(e.key)
            if src:
                raise ConfigError(f"{e.message} ({src})", e.key) from None
        raise


def set_dotted(data: dict, key: str, value: Any) -> None:
    """Set ``data[a][b][c] = value`` for ``key = "a.b.c"``; integers index arrays of tables."""
    parts = key.split(".")
    node: Any = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, (list, tuple)):
            if not part.isdigit():
                raise ConfigError(f"bad key '{key}': '{'.'.join(parts[:i])}' is an array of "
                                  f"tables; index it with a number, e.g. "
                                  f"'{'.'.join(parts[:i])}.0.{part}'", key)
            idx = int(part)
            if idx > len(node):
                raise ConfigError(f"bad key '{key}': index {idx} but "
                                  f"'{'.'.join(parts[:i])}' has {len(node)} entries", key)
            if idx == len(node):
                node.append({})
            if last:
                node[idx] = value
            else:
                if not isinstance(node[idx], dict):
                    node[idx] = dict(node[idx]) if hasattr(node[idx], "keys") else {}
                node = node[idx]
            continue
        if not isinstance(node, dict):
            raise ConfigError(f"bad key '{key}': '{'.'.join(parts[:i])}' is a value, not a table",
                              key)
        if last:
            if value is None:
                node.pop(part, None)
            else:
                node[part] = value
        else:
            nxt = node.get(part)
            if nxt is None:
                nxt = [] if parts[i + 1].isdigit() else {}
                node[part] = nxt
            elif isinstance(nxt, tuple):
                nxt = list(nxt)
                node[part] = nxt
            node = nxt


def _drop_none(obj):
    if isinstance(obj, dict):
        return {k: _drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [_drop_none(v) for v in obj]
    return obj


def dump_toml(data: dict) -> str:
    """TOML for a config dict: tables of scalars and short arrays, arrays of tables."""
    lines: list[str] = []
    scalars = {k: v for k, v in data.items() if not isinstance(v, (dict, list, tuple))}
    for k, v in scalars.items():
        lines.append(f"{k} = {toml_value(v)}")
    for name, value in data.items():
        if isinstance(value, dict):
            lines += ["", f"[{name}]"]
            nested = []  # arrays of tables inside the section ([[refinement.zones]]) come last
            for k, v in value.items():
                if isinstance(v, dict):
                    raise TypeError(f"nested table {name}.{k} not supported")
                if isinstance(v, (list, tuple)) and v and all(isinstance(x, dict) for x in v):
                    nested.append((k, v))
                    continue
                lines.append(f"{k} = {toml_value(v)}")
            for k, items in nested:
                for item in items:
                    lines += ["", f"[[{name}.{k}]]"]
                    lines += [f"{kk} = {toml_value(vv)}" for kk, vv in item.items()]
        elif isinstance(value, (list, tuple)) and value and all(isinstance(v, dict) for v in value):
            for item in value:
                lines += ["", f"[[{name}]]"]
                lines += [f"{k} = {toml_value(v)}" for k, v in item.items()]
        elif isinstance(value, (list, tuple)) and value:
            raise TypeError(f"top-level array {name} not supported")
    return "\n".join(lines).lstrip("\n") + "\n"


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)
