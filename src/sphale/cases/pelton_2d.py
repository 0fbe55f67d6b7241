r"""2D analogue of a Pelton wheel: a plane jet drives a runner of circular-arc buckets (issue 14;
docs/cases.md, pelton-2d).

The runner turns counter-clockwise at omega about the origin (its axis). A plane jet of width B
and speed U travels along +x with its axis on y = -R, tangent to the pitch circle of radius R at
its lowest point: the buckets there move along the jet at V = omega R. Each bucket is a circular
arc of radius r that turns the jet by theta (``runner.angle``), wetted on its concave side, with a
straight lead-out along the tip's tangent (and an optional lead-in); at the bottom the arc starts
parallel to the jet, ``runner.clearance`` beyond its edge: below it, curling towards the axis
(``runner.turn = "inward"``, the default) or the mirror image across the jet's axis ("outward").
By default (``runner.thickness = 0``) a bucket is that one face, open at both ends, its back
transparent to the water (no ghost, no put-back behind it: a 2D stand-in for the notch of a real
bucket); a positive thickness makes it a closed body (the back offset by the thickness, rounded
caps), the water on both sides. Bucket k is bucket 0 turned by 2 pi k / N; all are the wall group
``runner`` (curved walls, local mirror, rotating with the runner: boundaries/curved.py), whose
torque about the axis is sampled every LOAD_EVERY steps (:func:`sphale.loads.wall_loads`) over the
averaging window, a whole number of bucket periods 2 pi / (N omega) ending at ``time.t_end``.

Sign conventions: x along the jet, y up, the runner's axis at the origin; torque positive
counter-clockwise, the sense the runner turns in, so a driving jet gives a positive torque and
power P = T omega > 0 (per metre of span).

Theory (a wheel that catches the whole jet): the mass flux rho U B enters the buckets at the
relative speed U - V and leaves them turned by theta at U - V (no loss, at the pitch radius); the
power is :math:`P = \rho U B\, V (U - V)(1 - \cos\theta)` and over the jet's kinetic-energy flux
:math:`\tfrac12\rho U^3 B`

.. math:: \eta = 2\,\frac{V}{U}\Big(1 - \frac{V}{U}\Big)(1 - \cos\theta),

at most :math:`(1 - \cos\theta)/2` at V/U = 1/2 (0.983 at 165 degrees). summary.json has the
measured ``efficiency``, ``efficiency_theory`` (the line above at this run's V/U),
``efficiency_bound`` (its maximum over V/U) and ``efficiency_ideal``, the lossless efficiency of
this geometry, whose water leaves at the lead-out's end, off the pitch circle
(:func:`ideal_efficiency`).

The fluid is removed outside a box around the swept circle and behind the inlet. Warnings (and
the status ``completed_with_warnings``): a mean torque that does not drive the runner, an
efficiency above both the classic bound and the geometry's lossless one, and a jet that passes the
runner uncaught (the mass flux beyond the runner along the jet's line, moving at over 0.8 U, over
5 % of the jet's).
"""
from __future__ import annotations

import math
from typing import Literal, Optional

import numpy as np

from ..boundaries import Boundaries
from ..boundaries.curved import ARC, OPEN_END, SEGMENT, CurvedWall, WallMotion
from ..boundaries.inlet_outlet import InletBox
from ..config.schema import ConfigError, F, Section
from ..kernels import KAPPA
from ..loads import wall_groups, wall_loads
from ..particles.arrays import FLUID, INLET
from .averaging import mass_balance, window_start
from .jet_plate import check_jet_dx, window_warning
from .lattice import lattice, particles_from_pressure

NAME = "pelton-2d"
DESCRIPTION = "2D Pelton-wheel analogue: a plane jet drives a runner of circular-arc buckets (torque, efficiency)"
SECTION = "runner"
EXTRA_SECTIONS = ("jet",)


#: the shortest wall part (lead-in, lead-out, thickness) other than none, in jet widths: shorter ones
#: are a point (their segments divide by their length)
MIN_LENGTH_OVER_B = 1e-3
#: the most buckets a runner may have (their walls are built one by one)
MAX_BUCKETS = 360
#: a bucket's lengths (radius, thickness, clearance, lead-in, lead-out, nozzle gap) at most this many
#: pitch radii: beyond, the buckets would reach past the runner's axis
MAX_LENGTH_OVER_R = 10.0


class RunnerSection(Section):
    """Template pelton-2d: the wheel of circular-arc buckets that the [jet] drives."""

    buckets: int = F(12, "", "number of buckets on the runner (evenly spaced)", ge=1, le=MAX_BUCKETS)
    pitch_radius: Optional[float] = F(None, "m", "pitch radius R of the runner: the jet's axis is tangent to the "
                                      "circle of radius R about the runner's axis; V = omega R (unset: 10 "
                                      "jet.width)", gt=0)
    speed_ratio: Optional[float] = F(None, "", "V/U, the bucket speed at the pitch circle over the jet speed, in "
                                     "(0, 1); omega = speed_ratio jet.speed / pitch_radius (unset: 0.5, or from "
                                     "omega; not both)")
    omega: Optional[float] = F(None, "rad/s", "angular speed of the runner, counter-clockwise, instead of "
                               "speed_ratio (not both)", gt=0)
    angle: float = F(165.0, "deg", "turning angle theta of each bucket's circular arc (relative to the bucket)",
                     gt=90, le=175)
    turn: Literal["inward", "outward"] = F("inward", "", "which way the buckets turn the jet: 'inward' (towards "
                                           "the axis: the arc starts clearance outside the jet's outer edge and "
                                           "the water leaves towards the axis) or 'outward' (away from the axis: "
                                           "the buckets reach out to about R + 2 bucket_radius and their outer "
                                           "arms enter the jet back first)")
    bucket_radius: Optional[float] = F(None, "m", "radius of each bucket's arc (unset: 3 jet.width; it must "
                                       "exceed jet.width)", gt=0)
    thickness: Optional[float] = F(None, "m", "0: each bucket one wetted face, its back transparent to the water "
                                   "(a 2D stand-in for a Pelton bucket's notch); > 0: a closed body this thick, "
                                   "the water on both sides (not validated: the runs tried blew up, "
                                   "docs/cases.md) (unset: 0)", ge=0)
    clearance: Optional[float] = F(None, "m", "a bucket at the bottom has its lead-in this far beyond the jet's "
                                   "edge (outside it for turn = 'inward'), parallel to the jet: the buckets before "
                                   "and after the bottom still reach across the whole jet (unset: 1 jet.width)",
                                   ge=0)
    lead_in: Optional[float] = F(None, "m", "straight part of each bucket ahead of its arc, parallel to the jet "
                                 "when the bucket is at the bottom (unset: 0, the bare arc: a lead-in lying below "
                                 "the jet pulls it down onto itself; docs/cases.md)", ge=0)
    lead_out: Optional[float] = F(None, "m", "straight part beyond each arc's tip, tangent to it (unset: "
                                  "1 jet.width)", ge=0)
    nozzle_gap: Optional[float] = F(None, "m", "the jet's inlet ends this far upstream of the circle the "
                                    "buckets sweep (unset: 1 jet.width)", gt=0)
    average_periods: int = F(2, "", "the torque is averaged over this many bucket periods 2 pi / (buckets "
                             "omega), ending at time.t_end", ge=1)


SCHEMA = RunnerSection

#: the runner's torque is sampled every this many steps (each sample costs a gradient pass)
LOAD_EVERY = 4
#: the uncaught-jet check: share of the jet's mass flux beyond the runner above which it warns
BYPASS_WARN = 0.05
#: the share of the fluid behind the buckets' faces is sampled every BACK_EVERY torque samples
BACK_EVERY = 10
#: the averaging starts this many bucket periods P after the jet reaches the pitch point (measured at V/U = 0.5,
#: the jet there at 0.7 P: the mean torque over [P, 2P] was 0.83 of that over [3P, 4P], over [2P, 3P] 0.98)
START_PERIODS = 2
#: the removal box lies this far (in B) outside the swept circle
BOX_MARGIN = 2.0


# ---------------------------------------------------------------------- configuration
def resolve(cfg):
    j, rn = cfg.jet, cfg.runner
    b, u = j.width, j.speed
    upd = {}
    if j.angle != 0.0:
        raise ConfigError(f"bad value for jet.angle = {j.angle!r}: the pelton-2d jet is tangent to the pitch "
                          "circle (along +x)", "jet.angle")
    if j.refine_below is not None or cfg.refinement is not None:
        raise ConfigError("bad value for jet.refine_below: pelton-2d has no refinement (curved walls do not "
                          "support it)", "jet.refine_below")
    for key in ("inlet_height", "plate_half_length", "span"):
        if getattr(j, key) is not None:
            raise ConfigError(f"bad value for jet.{key}: not read by pelton-2d; unset it", f"jet.{key}")
    if j.shape != "plane":
        raise ConfigError(f"bad value for jet.shape = {j.shape!r}: pelton-2d has a plane jet", "jet.shape")
    if cfg.case.dim != 2:
        raise ConfigError(f"bad value for case.dim = {cfg.case.dim!r}: pelton-2d is 2D", "case.dim")
    if j.start not in (None, "impulsive"):
        raise ConfigError(f"bad value for jet.start = {j.start!r}: pelton-2d starts impulsively (a free jet at "
                          "U up to the circle the buckets sweep)", "jet.start")
    if j.ramp_time not in (None, 0.0):
        raise ConfigError(f"bad value for jet.ramp_time = {j.ramp_time!r}: pelton-2d starts impulsively (the "
                          "runner's motion takes the inlets' ramp; 0)", "jet.ramp_time")
    upd["jet.start"] = "impulsive"
    upd["jet.ramp_time"] = 0.0
    radius = 10.0 * b if rn.pitch_radius is None else float(rn.pitch_radius)
    if rn.pitch_radius is None:
        upd["runner.pitch_radius"] = radius
    if radius <= b:
        raise ConfigError(f"bad value for runner.pitch_radius = {radius!r}: must exceed jet.width = {b!r}",
                          "runner.pitch_radius")
    if rn.speed_ratio is not None and rn.omega is not None:
        raise ConfigError("bad value for runner.omega: give runner.speed_ratio or runner.omega, not both",
                          "runner.omega")
    if rn.omega is not None:
        ratio = float(rn.omega) * radius / u
        if not 0.0 < ratio < 1.0:
            raise ConfigError(f"bad value for runner.omega = {rn.omega!r}: omega pitch_radius / jet.speed = "
                              f"{ratio:.4g} must lie in (0, 1) (the buckets slower than the jet)", "runner.omega")
        upd["runner.speed_ratio"] = ratio
    else:
        ratio = 0.5 if rn.speed_ratio is None else float(rn.speed_ratio)
        if not 0.0 < ratio < 1.0:
            raise ConfigError(f"bad value for runner.speed_ratio = {ratio!r}: V/U must lie in (0, 1) (the buckets "
                              "slower than the jet)", "runner.speed_ratio")
        upd["runner.speed_ratio"] = ratio
        upd["runner.omega"] = ratio * u / radius
    for key in ("bucket_radius", "thickness", "clearance", "lead_in", "lead_out", "nozzle_gap"):
        v = getattr(rn, key)
        if v is not None and v > MAX_LENGTH_OVER_R * radius:
            raise ConfigError(f"bad value for runner.{key} = {v!r}: more than {MAX_LENGTH_OVER_R:g} pitch radii "
                              f"(runner.pitch_radius = {radius!r}): the buckets would reach past the runner's axis",
                              f"runner.{key}")
        if key in ("thickness", "lead_in", "lead_out") and v is not None and 0.0 < v < MIN_LENGTH_OVER_B * b:
            raise ConfigError(f"bad value for runner.{key} = {v!r}: a wall part shorter than {MIN_LENGTH_OVER_B:g} "
                              f"jet.width = {b!r} (0 leaves it out)", f"runner.{key}")
    r = 3.0 * b if rn.bucket_radius is None else float(rn.bucket_radius)
    if rn.bucket_radius is None:
        upd["runner.bucket_radius"] = r
    elif r <= b:
        raise ConfigError(f"bad value for runner.bucket_radius = {r!r}: must exceed jet.width = {b!r} (the jet "
                          "turns inside the arc)", "runner.bucket_radius")
    for key, dflt in (("lead_in", 0.0), ("lead_out", b), ("nozzle_gap", b), ("clearance", b)):
        if getattr(rn, key) is None:
            upd[f"runner.{key}"] = dflt
    if cfg.fluid.c0 is None:
        upd["fluid.c0"] = 10.0 * u
    dx = b / 10.0 if cfg.discretisation.dx is None else float(cfg.discretisation.dx)
    if cfg.discretisation.dx is None:
        upd["discretisation.dx"] = dx
    check_jet_dx(cfg, dx)
    if rn.thickness is None:
        upd["runner.thickness"] = 0.0
    out = cfg.with_updates(upd)
    with np.errstate(all="ignore"):  # an overflow is refused by the loader (sphale.cases.loading)
        out = _check_geometry(out)
    return out


def _check_geometry(cfg):
    """Refusals that need the derived geometry, then the time window."""
    j, rn = cfg.jet, cfg.runner
    b, u = j.width, j.speed
    r_in = float(rn.pitch_radius) - 0.5 * b
    walls = bucket_walls(cfg)
    # no two buckets may overlap: a point of one body's outline inside its neighbour
    if rn.buckets > 1:
        p0, p1 = _outline_points(walls[0]), _outline_points(walls[1])
        gap = float(np.sqrt(((p0[:, :, None] - p1[:, None, :]) ** 2).sum(axis=0)).min())
        inside = walls[0].closed and ((walls[0].nearest(p1)[4] < 0.0).any() or (walls[1].nearest(p0)[4] < 0.0).any())
        if inside or gap < 2.0 * float(cfg.discretisation.dx):
            raise ConfigError(f"bad value for runner.buckets = {rn.buckets}: neighbouring buckets overlap (arc "
                              f"radius {rn.bucket_radius:.4g} m, lead-in {rn.lead_in:.4g}, lead-out "
                              f"{rn.lead_out:.4g} and thickness {rn.thickness:.4g} m on a pitch radius of "
                              f"{rn.pitch_radius:.4g} m; closest {gap:.3g} m, under 2 dx): fewer buckets or a larger "
                              "runner.pitch_radius", "runner.buckets")
    # the jet must meet the buckets: their faces must reach into the jet's radii [R - B/2, R + B/2] about the axis
    radii = np.hypot(*_outline_points(walls[0]))
    if radii.min() >= r_in + b or radii.max() <= r_in:
        raise ConfigError(f"bad value for runner.clearance = {rn.clearance!r}: the buckets (from {radii.min():.4g} to "
                          f"{radii.max():.4g} m from the axis) do not reach into the jet (from {r_in:.4g} to "
                          f"{r_in + b:.4g} m): the jet misses the wheel; a smaller clearance or a larger "
                          "runner.bucket_radius", "runner.clearance")
    period = bucket_period(cfg)
    upd = {}
    reach = arrival_time(cfg)
    t0 = j.average_from
    if t0 is None:
        t0 = reach + START_PERIODS * period
        upd["jet.average_from"] = t0
    t_end = cfg.time.t_end
    if t_end is None:
        upd["time.t_end"] = t0 + rn.average_periods * period
    elif t_end <= float(rn.nozzle_gap) / u:
        raise ConfigError(f"bad value for time.t_end = {t_end!r}: the jet from the inlet (runner.nozzle_gap "
                          f"upstream of the swept circle) reaches the circle the buckets sweep at "
                          f"{float(rn.nozzle_gap) / u:.4g} s only: the run ends before the jet reaches the wheel",
                          "time.t_end")
    elif t_end <= t0:
        raise ConfigError(f"bad value for time.t_end = {t_end!r}: must exceed jet.average_from = {t0:.4g}",
                          "time.t_end")
    return cfg.with_updates(upd) if upd else cfg


def notes(cfg):
    rn = cfg.runner
    out = [f"runner: {rn.buckets} buckets, R = {rn.pitch_radius:.4g} m, V/U = {rn.speed_ratio:.4g}, omega = "
           f"{rn.omega:.5g} rad/s, bucket period {bucket_period(cfg):.4g} s"]
    reach = arrival_time(cfg)
    if float(cfg.jet.average_from) < reach:
        out.append(f"jet.average_from = {cfg.jet.average_from:.4g} s is before the jet reaches the runner's pitch "
                   f"point ({reach:.4g} s): the mean torque includes the start")
    t_avg = float(cfg.time.t_end) - float(cfg.jet.average_from)
    n_per = t_avg / bucket_period(cfg)
    if abs(n_per - round(n_per)) > 0.05:
        out.append(f"the averaging window [{cfg.jet.average_from:.4g}, {cfg.time.t_end:.4g}] s holds {n_per:.3g} "
                   "bucket periods, not a whole number: the mean torque carries part of a period's ripple")
    return out


# ---------------------------------------------------------------------- geometry
def arrival_time(cfg):
    """When the jet's front, from the inlet, reaches the pitch point (0, -R)."""
    b = cfg.jet.width
    r_in = float(cfg.runner.pitch_radius) - 0.5 * b
    return (float(cfg.runner.nozzle_gap) + math.sqrt(swept_radius(cfg) ** 2 - r_in**2)) / cfg.jet.speed


def bucket_period(cfg):
    return 2.0 * math.pi / (cfg.runner.buckets * float(cfg.runner.omega))


def _chain(cfg):
    """Bucket 0 (at the bottom, its entry at (0, -(R - B/2))) as a closed clockwise chain with the
    fluid outside (on the right of the travel: sign -1 everywhere): (ptype, prm)."""
    rn, b = cfg.runner, cfg.jet.width
    a = float(rn.pitch_radius) - 0.5 * b - float(rn.clearance)
    r, th, t = float(rn.bucket_radius), math.radians(rn.angle), float(rn.thickness)
    lin, lout = float(rn.lead_in), float(rn.lead_out)
    c = np.array([0.0, -a - r])
    phi = 0.5 * math.pi - th  # the tip's angle on the arc's circle
    tip = c + r * np.array([math.cos(phi), math.sin(phi)])
    e = np.array([math.sin(phi), -math.cos(phi)])  # clockwise tangent at the tip: the jet leaves along e
    back = np.array([-e[1], e[0]])  # left of e: into the bucket's body
    end = tip + lout * e
    ptype, prm = [], []

    def seg(p, q):
        ptype.append(SEGMENT)
        prm.append([p[0], p[1], q[0], q[1], 0.0])

    def cap(p, out, ahead):
        """Half circle of diameter t from p (its centre p - t/2 out) round the side ``ahead`` to the
        other face: counter-clockwise, the fluid outside (no sharp edge to cut the jet with)."""
        m = p - 0.5 * t * out
        ptype.append(ARC)
        prm.append([m[0], m[1], 0.5 * t, math.atan2(out[1], out[0]), math.pi])

    entry, entry_b = np.array([0.0, -a]), np.array([0.0, -a + t])
    start, start_b = np.array([-lin, -a]), np.array([-lin, -a + t])
    if lin > 0.0:
        seg(start, entry)
    ptype.append(ARC)
    prm.append([c[0], c[1], r, 0.5 * math.pi, -th])
    if lout > 0.0:
        seg(tip, end)
    if t > 0.0:  # the back (thickness 0: one face, open at both ends, its back transparent)
        cap(end, -back, e)  # the rounded cap at the lead-out's end
        if lout > 0.0:
            seg(end + t * back, tip + t * back)
        ptype.append(ARC)
        prm.append([c[0], c[1], r + t, phi, th])
        if lin > 0.0:
            seg(entry_b, start_b)
            cap(start_b, np.array([0.0, 1.0]), np.array([-1.0, 0.0]))
        else:
            cap(entry_b, np.array([0.0, 1.0]), np.array([-1.0, 0.0]))
    ptype, prm = np.array(ptype, np.int64), np.array(prm, float)
    if rn.turn == "inward":
        # mirrored across the jet's axis y = -R: the wetted face starts on the jet's outer edge and turns
        # the jet towards the axis (the mirror swaps the fluid's side of the travel: sign +1, _signs)
        big_r = float(rn.pitch_radius)
        for k in range(ptype.size):
            if ptype[k] == SEGMENT:
                prm[k, 1] = -2.0 * big_r - prm[k, 1]
                prm[k, 3] = -2.0 * big_r - prm[k, 3]
            else:
                prm[k, 1] = -2.0 * big_r - prm[k, 1]
                prm[k, 3] = -prm[k, 3]
                prm[k, 4] = -prm[k, 4]
    return ptype, prm


def _signs(cfg, m):
    """The fluid's side of each primitive: right of the travel (-1) as built, left (+1) once mirrored."""
    return np.full(m, 1.0 if cfg.runner.turn == "inward" else -1.0)


def _rotated(ptype, prm, alpha):
    ca, sa = math.cos(alpha), math.sin(alpha)
    out = prm.copy()
    for k in range(ptype.size):
        if ptype[k] == SEGMENT:
            for i in (0, 2):
                x, y = prm[k, i], prm[k, i + 1]
                out[k, i], out[k, i + 1] = ca * x - sa * y, sa * x + ca * y
        else:
            x, y = prm[k, 0], prm[k, 1]
            out[k, 0], out[k, 1] = ca * x - sa * y, sa * x + ca * y
            out[k, 3] = prm[k, 3] + alpha
    return out


def runner_motion(cfg):
    return WallMotion(np.zeros(2), float(cfg.runner.omega), np.zeros(2), float(cfg.jet.ramp_time or 0.0))


def bucket_walls(cfg):
    """The N buckets at t = 0 (bucket k turned by 2 pi k / N from the bottom), the group ``runner``."""
    ptype, prm = _chain(cfg)
    n = int(cfg.runner.buckets)
    motion = runner_motion(cfg)
    sign = _signs(cfg, ptype.size)
    solid = float(cfg.runner.thickness) > 0.0
    return [CurvedWall(ptype, _rotated(ptype, prm, 2.0 * math.pi * k / n), sign, solid, "runner", motion,
                       solid, np.zeros(2)) for k in range(n)]


def _outline_points(wall, per_length=None):
    """Points densely along a body's outline (segments sampled too), for the overlap check."""
    pts = []
    for k in range(wall.ptype.size):
        p = wall.prm[k]
        s = np.linspace(0.0, 1.0, 101)
        if wall.ptype[k] == SEGMENT:
            pts.append(np.stack([p[0] + s * (p[2] - p[0]), p[1] + s * (p[3] - p[1])]))
        else:
            a = p[3] + p[4] * s
            pts.append(np.stack([p[0] + p[2] * np.cos(a), p[1] + p[2] * np.sin(a)]))
    return np.concatenate(pts, axis=1)


def swept_radius(cfg):
    """The largest distance of a bucket from the runner's axis."""
    ptype, prm = _chain(cfg)
    w = CurvedWall(ptype, prm, _signs(cfg, ptype.size), float(cfg.runner.thickness) > 0.0)
    return float(np.hypot(*_outline_points(w)).max())


def _jet_geometry(cfg):
    b, u = cfg.jet.width, cfg.jet.speed
    big_r = float(cfg.runner.pitch_radius)
    dx = float(cfg.discretisation.dx)
    h = float(cfg.discretisation.h_over_dx) * dx
    skin = float(cfg.neighbours.skin) * KAPPA * h
    n_rows = int(math.ceil((KAPPA * h + skin) / dx)) + 1
    r_out = swept_radius(cfg)
    x_s = -math.sqrt(r_out**2 - (big_r - 0.5 * b) ** 2)  # the jet's inner edge meets the swept circle
    x_n = x_s - float(cfg.runner.nozzle_gap)  # the inlet's downstream face
    return b, u, big_r, dx, n_rows, r_out, x_s, x_n


def _inlet(cfg):
    b, u, big_r, dx, n_rows, _, _, x_n = _jet_geometry(cfg)
    return InletBox(np.array([x_n - n_rows * dx, -big_r - 0.5 * b]), np.array([x_n, -big_r + 0.5 * b]),
                    np.array([u, 0.0]), 0.0)


def estimate(cfg):
    """The run's particles before any is made (:mod:`sphale.estimate`): the free jet from the inlet
    to the swept circle and the inlet buffer, plus the inflow U B over time.t_end (the water the
    buckets turn stays in the removal box for most of a run: the default run ends with 0.85 of it);
    the buckets' mirrors of the water within the ghost band of their faces (about half of it within
    a jet width); make_particles allocates 40 times its particles."""
    from .. import estimate as est

    b, u, big_r, dx, n_rows, r_out, x_s, x_n = _jet_geometry(cfg)
    t_end = est.run_time(cfg)
    row = b / dx  # particles across the jet
    initial = row * max(x_s - x_n, 0.0) / dx
    inlet = n_rows * row
    peak, mean = est.growth(initial, row * u / dx, t_end, math.inf)
    ghosts = 0.5 * peak * min(est.ghost_band(cfg) / b, 1.0)
    return est.Count(material=peak, inlet=inlet, ghosts=ghosts, mean=mean, initial=initial + inlet,
                     capacity=40.0 * (initial + inlet), loads=True, speed=u,
                     keys=("discretisation.dx", "jet.width", "time.t_end", "jet.speed"))


def make_particles(cfg):
    """The inlet buffer and the free jet at U from the inlet to the swept circle."""
    b, u, big_r, dx, _, _, x_s, x_n = _jet_geometry(cfg)
    inlet = _inlet(cfg)
    xb = inlet.rows(dx)
    xc = lattice([x_n, -big_r - 0.5 * b], [x_s, -big_r + 0.5 * b], dx)
    x = np.concatenate([xc, xb], axis=1)
    v = np.zeros_like(x)
    v[0] = u
    p = np.full(x.shape[1], cfg.fluid.p0)
    pa = particles_from_pressure(cfg, x, v, p, capacity=40 * x.shape[1])
    pa.kind[xc.shape[1]: pa.n_real] = INLET
    return pa


def boundaries(cfg):
    b, u, big_r, dx, n_rows, r_out, x_s, x_n = _jet_geometry(cfg)
    edge = r_out + BOX_MARGIN * b
    removal = [
        (np.array([edge, 0.0]), np.array([1.0, 0.0])),
        (np.array([0.0, edge]), np.array([0.0, 1.0])),
        (np.array([0.0, -edge]), np.array([0.0, -1.0])),
        (np.array([min(-edge, x_n - n_rows * dx - b), 0.0]), np.array([-1.0, 0.0])),
    ]
    return Boundaries(curved=bucket_walls(cfg), inlets=[_inlet(cfg)], half_spaces=removal)


# ---------------------------------------------------------------------- sampling
def init_case_state(state, solver):
    z = np.zeros
    return {"load": z(6),  # samples, sum T dt, sum T^2 dt, sum dt, t of the last sample, sum bypass flux dt
            "window": z(5),  # t, fluid mass, mass_in, mass_out at the start of averaging, started
            "back": z(2)}  # samples, sum of the shares of the fluid behind a bucket face




def _bypass_flux(state, cfg, allreduce=None):
    """Mass flux per m of span of the fluid beyond the runner along the jet's line still moving at over
    0.8 U along the jet: a strip 2 B long past the swept circle, |y + R| < B (``allreduce``: the
    sum over the ranks of a distributed run)."""
    pa = state.particles
    n = pa.n_real
    b, u, big_r = cfg.jet.width, cfg.jet.speed, float(cfg.runner.pitch_radius)
    x_b = math.sqrt(max(swept_radius(cfg) ** 2 - (big_r - 0.5 * b) ** 2, 0.0))
    x, v = pa.x[:, :n], pa.v[:, :n]
    sel = ((pa.kind[:n] == FLUID) & (x[0] > x_b) & (x[0] < x_b + 2.0 * b) & (np.abs(x[1] + big_r) < b)
           & (v[0] > 0.8 * u))
    flux = float((pa.m[:n][sel] * v[0, sel]).sum())
    if allreduce is not None:
        flux = allreduce(flux)
    return flux / (2.0 * b)


def _back_share(state, solver):
    """Share of the fluid particles within a kernel support behind a bucket's face (d in (-2h, 0), the
    nearest point inside the face or at a joint, not beyond an open end): water on the buckets' backs."""
    pa = state.particles
    n = pa.n_real
    fluid = pa.kind[:n] == FLUID
    x = np.ascontiguousarray(pa.x[:, :n][:, fluid])
    reach = KAPPA * solver.allreduce(float(pa.h[:n].max(initial=0.0)), "max")
    behind = np.zeros(x.shape[1], dtype=bool)
    for cw in solver.bnd.curved:
        if x.shape[1]:
            r = cw.nearest(x, float(state.t))
            behind |= (r[4] < 0.0) & (r[4] > -reach) & (r[5] != OPEN_END)
    count, total = solver.allreduce(np.array([float(behind.sum()), float(behind.size)]))
    return float(count / total) if total > 0 else 0.0


def on_step(state, solver):
    cfg = solver.cfg
    if state.t < cfg.jet.average_from:
        return
    cs = state.case_state
    ld = cs["load"]
    if cs["window"][4] == 0.0:
        cs["window"][:] = (*window_start(state, solver.allreduce), 1.0)
        ld[4] = state.t
    if state.step % LOAD_EVERY == 0:
        groups = [g for g in wall_groups(solver.bnd) if g[0] == "runner"]
        tz = float(wall_loads(state, solver, groups)[0][2])
        dt = state.t - ld[4] if ld[0] > 0 else 0.0
        ld += (1.0, tz * dt, tz * tz * dt, dt, 0.0, _bypass_flux(state, cfg, solver.allreduce) * dt)
        ld[4] = state.t
    if state.step % (BACK_EVERY * LOAD_EVERY) == 0:
        cs["back"] += (1.0, _back_share(state, solver))


def exit_point(cfg):
    """(where the water leaves bucket 0 at t = 0, the unit direction it leaves along, body frame): the
    lead-out's end and its tangent, or the arc's tip and its tangent without a lead-out."""
    ptype, prm = _chain(cfg)
    rn, b = cfg.runner, cfg.jet.width
    a = float(rn.pitch_radius) - 0.5 * b - float(rn.clearance)
    r, th = float(rn.bucket_radius), math.radians(rn.angle)
    phi = 0.5 * math.pi - th
    c = np.array([0.0, -a - r])
    tip = c + r * np.array([math.cos(phi), math.sin(phi)])
    e = np.array([math.sin(phi), -math.cos(phi)])
    end = tip + float(rn.lead_out) * e
    if rn.turn == "inward":
        big_r = float(rn.pitch_radius)
        end = np.array([end[0], -2.0 * big_r - end[1]])
        e = np.array([e[0], -e[1]])
    return end, e


def ideal_efficiency(cfg):
    r"""The lossless efficiency of this runner's geometry: the whole jet caught, the flow steady in the
    runner's frame and at the free jet's pressure where it enters and leaves, so that the rothalpy
    :math:`w^2/2 - \omega^2 r^2/2` of the water is that of the jet, :math:`(U^2 - 2 U V)/2` whatever point
    of the jet line it enters at, and it leaves at the bucket's exit point p (radius r_2) along the exit
    direction e at :math:`w_2 = \sqrt{U^2 - 2UV + \omega^2 r_2^2}`; the torque is the angular-momentum
    flux :math:`\rho U B\,(R U - \omega r_2^2 - w_2\,(p\times e)_z)` (docs/cases.md). None where
    :math:`w_2^2 < 0`: the water cannot climb to the exit against the centrifugal field and falls back
    (inward buckets, V/U above about 1/2). With r_2 = R and e turned by theta from the jet it is
    :math:`2 s (1 - s)(1 - \cos\theta)`."""
    p, e = exit_point(cfg)
    u = float(cfg.jet.speed)
    w, big_r = float(cfg.runner.omega), float(cfg.runner.pitch_radius)
    r2 = float(np.hypot(*p))
    w2sq = u * u - 2.0 * u * w * big_r + (w * r2) ** 2
    if w2sq < 0.0:
        return None
    torque = big_r * u - w * r2 * r2 - math.sqrt(w2sq) * float(p[0] * e[1] - p[1] * e[0])
    return 2.0 * w * torque / (u * u)


def _theory(cfg):
    s = float(cfg.runner.speed_ratio)
    c = math.cos(math.radians(cfg.runner.angle))
    return 2.0 * s * (1.0 - s) * (1.0 - c), 0.5 * (1.0 - c)


def summary(state, solver):
    cfg = solver.cfg
    cs = state.case_state
    c = state.counters
    ld = cs["load"]
    rn, j = cfg.runner, cfg.jet
    theory, bound = _theory(cfg)
    out = {"n_samples": int(ld[0]), "wall_crossings": int(c.get("wall_crossings", 0)),
           "particles_removed": int(c.get("n_removed", 0)), "speed_ratio": float(rn.speed_ratio),
           "omega": float(rn.omega), "buckets": int(rn.buckets), "bucket_period": bucket_period(cfg),
           "efficiency_theory": theory, "efficiency_bound": bound, "efficiency_ideal": ideal_efficiency(cfg)}
    warnings = []
    if ld[3] <= 0.0:
        warnings.append("no torque sample in the averaging window (time.t_end too close to jet.average_from): "
                        + window_warning(state, cfg))
        out["warnings"] = warnings
        return out
    span = ld[3]
    torque = ld[1] / span
    power = torque * float(rn.omega)
    flux_ke = 0.5 * cfg.fluid.rho0 * j.speed**3 * j.width
    eff = power / flux_ke
    t0 = cs["window"][0]
    bypass = ld[5] / span / (cfg.fluid.rho0 * j.speed * j.width)
    out.update({
        "mean_torque": float(torque), "power": float(power), "efficiency": float(eff),
        "efficiency_over_theory": float(eff / theory), "efficiency_over_bound": float(eff / bound),
        "torque_fluct": float(math.sqrt(max(ld[2] / span - torque * torque, 0.0)) / abs(torque)) if torque else None,
        "jet_kinetic_energy_flux": float(flux_ke),
        "jet_bypass_fraction": float(bypass),
        "fluid_behind_buckets": float(cs["back"][1] / cs["back"][0]) if cs["back"][0] else None,
        "mass_balance": mass_balance(state, cs["window"]),
        "average_window_s": [float(t0), float(state.t)],
        "average_periods": float((state.t - t0) / bucket_period(cfg)),
    })
    if torque <= 0.0:
        warnings.append(f"the mean torque on the runner is {torque:.4g} N m/m, not positive: the jet does not "
                        "drive the runner the way it turns (missed buckets, or water on their backs)")
    top = max(bound, out["efficiency_ideal"] or 0.0)
    if eff > top * 1.001:
        warnings.append(f"efficiency {eff:.4f} above the theory's bound (1 - cos theta)/2 = {bound:.4f} and this "
                        f"geometry's lossless efficiency: the torque is wrong")
    if bypass > BYPASS_WARN:
        warnings.append(f"{100 * bypass:.1f} % of the jet's mass flux passes the runner uncaught (beyond the "
                        "swept circle on the jet's line at over 0.8 U): the jet misses the buckets")
    if warnings:
        out["warnings"] = warnings
    return out


def live_metric(state, solver):
    ld = state.case_state["load"]
    if ld[3] <= 0.0:  # no torque sample yet: when the averaging starts
        return ("averaging from t =", float(solver.cfg.jet.average_from))
    cfg = solver.cfg
    eff = ld[1] / ld[3] * float(cfg.runner.omega) / (0.5 * cfg.fluid.rho0 * cfg.jet.speed**3 * cfg.jet.width)
    return ("efficiency", float(eff))
