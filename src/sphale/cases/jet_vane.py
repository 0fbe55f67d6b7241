r"""2D plane jet turned by a circular-arc vane (issue 14; docs/cases.md, jet-vane).

A jet of width B and speed U leaves an inlet at height ``vane.nozzle_height`` above the vane's
entry point (the origin) and travels along -y, no gravity. The vane is the arc of radius R
centred at (R, 0) from 180 degrees to 180 + theta (fluid on its concave side), tangent to the
jet at its entry, preceded by a straight lead-in along x = 0 from y = ``vane.lead_in`` down to the
entry: the jet's edge x = 0 runs along it onto the arc and the jet leaves at the arc's tip turned
by theta, along e = (sin theta, -cos theta). Without the lead-in the jet's pressure rise ahead of
the arc (about rho U^2 B / R at the wall) pushes its edge over the arc's leading edge, and the
water that spills there runs down the vane's back (measured at B/10, R = 4B: 273 particles put
back through the wall, the force along the jet 11 % low). The vane is the wall group ``vane`` (a local-mirror
arc wall, boundaries/curved.py); it may recede along the jet axis (-y) at ``vane.speed`` V.

Momentum theorem (a free jet at ambient pressure, no gravity, steady in the vane's frame, which
receives the mass flux rho B (U - V) at the relative speed U - V): the force of the fluid on
the vane is

.. math:: F = \rho (U - V)^2 B\, (-\sin\theta,\; -(1 - \cos\theta)) ,

along the jet (-y) :math:`\rho (U - V)^2 B (1 - \cos\theta)`, across it (-x)
:math:`\rho (U - V)^2 B \sin\theta`. The vane's load is the momentum its ghost pairs take from
the fluid (:func:`sphale.loads.wall_loads`), sampled every LOAD_EVERY steps from
``jet.average_from`` and averaged; summary.json gives the means (N per m), their ratios to the
momentum-theorem values (``force_along_ratio``, ``force_across_ratio``), the mass balance over
the window (as jet-plate's) and the wall crossings. forces.csv has the load as a time series.

The fluid is removed past the plane normal to the outgoing jet's velocity in the lab frame,
EXIT_LENGTH B beyond the vane's tip at t = 0 (more for a receding vane, by its travel; and beyond
the incoming jet, which the plane must not cut), and far below and left of the vane.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from ..boundaries import Boundaries
from ..boundaries.curved import ARC, SEGMENT, CurvedWall, WallMotion, arc_wall
from ..boundaries.inlet_outlet import InletBox
from ..config.schema import ConfigError, F, Section
from ..kernels import KAPPA
from ..loads import wall_groups, wall_loads
from ..particles.arrays import INLET
from .averaging import mass_balance, window_start
from .jet_plate import check_jet_dx, window_warning
from .lattice import lattice, particles_from_pressure

NAME = "jet-vane"
DESCRIPTION = "2D jet turned by a circular-arc vane (fixed or receding) vs the momentum theorem"
SECTION = "vane"
EXTRA_SECTIONS = ("jet",)


class VaneSection(Section):
    """Template jet-vane: the circular-arc vane that turns the [jet]."""

    angle: float = F(165.0, "deg", "turning angle theta of the circular-arc vane (the jet leaves it at theta "
                     "from its incoming direction)", gt=0, le=175)
    radius: Optional[float] = F(None, "m", "vane radius (unset: 4 jet.width; the wall pressure of the turning "
                                "jet is about rho U^2 B / R)", gt=0)
    speed: float = F(0.0, "m/s", "vane speed V, receding along the jet axis (0: fixed; below jet.speed)", ge=0)
    nozzle_height: Optional[float] = F(None, "m", "jet inlet above the vane's entry point at t = 0 (unset: "
                                       "lead_in + 2 jet.width)", gt=0)
    lead_in: Optional[float] = F(None, "m", "straight part of the vane along the jet above the arc, tangent to "
                                 "it (unset: 2 jet.width, about how far up the jet the arc's pressure rise "
                                 "reaches; 0: the bare arc, whose leading edge the jet's "
                                 "upstream pressure spills over)", ge=0)
    lead_out: Optional[float] = F(None, "m", "straight part of the vane beyond the arc's tip, tangent to it (unset: "
                                  "2 jet.width; 0: the bare arc, which the jet leaves turned by less than angle: "
                                  "docs/cases.md)", ge=0)


SCHEMA = VaneSection

#: the vane load is sampled every this many steps (each sample costs a gradient pass)
LOAD_EVERY = 4
#: the outgoing jet is removed this far beyond the vane's tip (in B)
EXIT_LENGTH = 2.0
#: the default lead-in (in B): the arc's pressure rise reaches about 2 B up the jet (theta = 165,
#: B/10: 840 Pa at 2 B above the entry, 3.8 kPa at B, 14 kPa at the entry, q = 50 kPa); with a
#: lead-in of B it met the free jet, whose edge it pushed outward across the lead-in's line
#: (the put-backs at its top end) and the force along was 1 point lower (0.949 against 0.959;
#: 3 B: 0.960)
LEAD_IN = 2.0


def resolve(cfg):
    j, vn = cfg.jet, cfg.vane
    b, u = j.width, j.speed
    upd = {}
    if j.angle != 0.0:
        raise ConfigError(f"bad value for jet.angle = {j.angle!r}: the jet-vane's jet enters along -y (the vane "
                          "sets the turning: vane.angle)", "jet.angle")
    if j.refine_below is not None or cfg.refinement is not None:
        raise ConfigError("bad value for jet.refine_below: jet-vane has no refinement (curved walls do not support "
                          "it yet)", "jet.refine_below")
    for key in ("inlet_height", "plate_half_length"):
        if getattr(j, key) is not None:
            raise ConfigError(f"bad value for jet.{key}: jet-plate's key, not read by jet-vane (the inlet's height "
                              "above the vane is vane.nozzle_height); unset it", f"jet.{key}")
    if vn.speed >= u:
        raise ConfigError(f"bad value for vane.speed = {vn.speed!r}: the vane must recede slower than the jet "
                          f"(jet.speed = {u!r})", "vane.speed")
    if vn.radius is None:
        upd["vane.radius"] = 4.0 * b
    elif vn.radius <= b:
        raise ConfigError(f"bad value for vane.radius = {vn.radius!r}: must exceed jet.width = {b!r} (the jet "
                          "lies inside the arc)", "vane.radius")
    for key in ("lead_in", "lead_out"):
        v = getattr(vn, key)
        if v is not None and 0.0 < v < 1e-3 * b:
            raise ConfigError(f"bad value for vane.{key} = {v!r}: a wall part shorter than 0.001 jet.width = {b!r} "
                              "(0 leaves it out)", f"vane.{key}")
    lead = _lead_in(cfg)
    if vn.lead_in is None:
        upd["vane.lead_in"] = lead
    if vn.lead_out is None:
        upd["vane.lead_out"] = 2.0 * b
    if vn.nozzle_height is None:
        upd["vane.nozzle_height"] = lead + 2.0 * b
    elif vn.nozzle_height <= lead:
        raise ConfigError(f"bad value for vane.nozzle_height = {vn.nozzle_height!r}: the inlet must lie above "
                          f"the lead-in (vane.lead_in = {lead!r})", "vane.nozzle_height")
    if cfg.fluid.c0 is None:
        upd["fluid.c0"] = 10.0 * u
    if cfg.discretisation.dx is None:
        upd["discretisation.dx"] = b / 15.0
    check_jet_dx(cfg, float(upd.get("discretisation.dx", cfg.discretisation.dx)))
    # the flow is steady in the vane's frame, where the jet comes at U - V: its start-up lasts
    # a time in B / (U - V). With the fixed vane's [15, 35] B/U a vane receding at U/3 was still
    # loading up through the window (B/10: the force along 0.87, 0.91, 0.93, 0.94 of the theory
    # over its four quarters, mean 0.91; the fixed vane's 0.95)
    t_rel = b / (u - vn.speed)
    if cfg.time.t_end is None:
        upd["time.t_end"] = 35.0 * t_rel
    if j.average_from is None:
        upd["jet.average_from"] = 15.0 * t_rel
    if j.start is None or j.start != "impulsive":
        if j.start not in (None, "impulsive"):
            raise ConfigError(f"bad value for jet.start = {j.start!r}: the jet-vane starts impulsively (a free "
                              "jet at U down to the vane's entry, which it meets tangentially)", "jet.start")
        upd["jet.start"] = "impulsive"
    if j.ramp_time is None or j.ramp_time != 0.0:
        upd["jet.ramp_time"] = 0.0
    return cfg.with_updates(upd) if upd else cfg


def _geometry(cfg):
    j, vn = cfg.jet, cfg.vane
    dx = float(cfg.discretisation.dx)
    h = float(cfg.discretisation.h_over_dx) * dx
    skin = float(cfg.neighbours.skin) * KAPPA * h
    n_rows = int(math.ceil((KAPPA * h + skin) / dx)) + 1
    theta = math.radians(vn.angle)
    return j.width, j.speed, float(vn.nozzle_height), float(vn.radius), theta, float(vn.speed), dx, n_rows


def _lead_in(cfg):
    return float(cfg.vane.lead_in if cfg.vane.lead_in is not None else LEAD_IN * cfg.jet.width)


def _lead_out(cfg):
    return float(cfg.vane.lead_out if cfg.vane.lead_out is not None else 2.0 * cfg.jet.width)


def _inlet(cfg):
    b, u, height, _, _, _, dx, n_rows = _geometry(cfg)
    return InletBox(np.array([0.0, height]), np.array([b, height + n_rows * dx]), np.array([0.0, -u]), 0.0)


def vane_wall(cfg):
    b, u, height, r, theta, v, dx, _ = _geometry(cfg)
    motion = WallMotion(np.array([0.0, -v]), 0.0, np.array([r, 0.0]), 0.0) if v > 0.0 else None
    arc = arc_wall((r, 0.0), r, 180.0, 180.0 + math.degrees(theta), "inside", "vane", motion)
    lead, out = _lead_in(cfg), _lead_out(cfg)
    # one chain: the lead-in segment (0, lead) -> (0, 0), the arc, the lead-out along the tip's tangent
    # (fluid on the left of each: +x on the lead-in, the arc's centre side, the lead-out's)
    ptype, prm = [ARC], [arc.prm[0]]
    if lead > 0.0:
        ptype.insert(0, SEGMENT)
        prm.insert(0, np.array([0.0, lead, 0.0, 0.0, 0.0]))
    if out > 0.0:
        tip, e = _tip(cfg)
        end = tip + out * e
        ptype.append(SEGMENT)
        prm.append(np.array([tip[0], tip[1], end[0], end[1], 0.0]))
    return CurvedWall(np.array(ptype, np.int64), np.array(prm), np.ones(len(ptype)), False, "vane", motion)


def _tip(cfg):
    """The arc's tip at t = 0 and its tangent (the direction the jet leaves along, vane frame)."""
    r, theta = float(cfg.vane.radius), math.radians(cfg.vane.angle)
    return np.array([r - r * math.cos(theta), -r * math.sin(theta)]), np.array([math.sin(theta), -math.cos(theta)])


def estimate(cfg):
    """The run's particles before any is made (:mod:`sphale.estimate`): the free jet from the inlet
    down to the vane's entry and the inlet buffer, filled at U B over time.t_end up to the steady
    jet, B wide along its whole path (the inlet height, the vane's travel, the lead-in, the arc, the
    lead-out and the exit length); the vane's mirrors of the fluid within the ghost band of it;
    make_particles allocates 16 times its particles."""
    from .. import estimate as est

    b, u, height, r, theta, v, dx, n_rows = _geometry(cfg)
    t_end = est.run_time(cfg)
    row = b / dx  # particles across the jet
    initial = row * height / dx
    inlet = n_rows * row
    wetted = _lead_in(cfg) + r * theta + _lead_out(cfg)
    path = height + v * t_end + wetted + EXIT_LENGTH * b
    peak, mean = est.growth(initial, row * u / dx, t_end, row * path / dx)
    ghosts = wetted / dx * min(est.ghost_band(cfg), b) / dx
    return est.Count(material=peak, inlet=inlet, ghosts=ghosts, mean=mean, initial=initial + inlet,
                     capacity=16.0 * (initial + inlet), loads=True, speed=u,
                     keys=("discretisation.dx", "jet.width", "time.t_end", "jet.speed", "vane.radius",
                           "vane.nozzle_height"))


def make_particles(cfg):
    """The inlet buffer and the free jet at U from the inlet down to the vane's entry (y = 0)."""
    b, u, height, _, _, _, dx, _ = _geometry(cfg)
    inlet = _inlet(cfg)
    xb = inlet.rows(dx)
    xc = lattice([0.0, 0.0], [b, height], dx)
    x = np.concatenate([xc, xb], axis=1)
    v = np.zeros_like(x)
    v[1] = -u
    p = np.full(x.shape[1], cfg.fluid.p0)
    pa = particles_from_pressure(cfg, x, v, p, capacity=16 * x.shape[1])
    pa.kind[xc.shape[1]: pa.n_real] = INLET
    return pa


def _exit(cfg):
    """(the vane's end at t = 0, the outgoing jet's unit velocity direction in the lab frame)."""
    b, u, height, r, theta, v, dx, _ = _geometry(cfg)
    tip, e = _tip(cfg)
    tip = tip + _lead_out(cfg) * e
    rel = (u - v) * np.array([math.sin(theta), -math.cos(theta)])
    lab = rel + np.array([0.0, -v])
    return tip, lab / np.linalg.norm(lab)


def boundaries(cfg):
    b, u, height, r, theta, v, dx, n_rows = _geometry(cfg)
    tip, e = _exit(cfg)
    travel = v * float(cfg.time.t_end)
    top = height + n_rows * dx + b
    # the outgoing jet's removal plane: EXIT_LENGTH B beyond the tip, and beyond the incoming jet
    # and its inlet (x in [0, B], y up to top), which it must not cut (theta near 180 degrees)
    corners = np.array([[0.0, b, 0.0, b], [0.0, 0.0, top, top]])
    length = max(EXIT_LENGTH * b + travel, float((e @ corners).max() - e @ tip) + b)
    removal = [
        (tip + length * e, e),  # the outgoing jet
        (np.array([0.0, -(r + 2.0 * b + travel)]), np.array([0.0, -1.0])),  # far below the vane
        (np.array([0.0, top]), np.array([0.0, 1.0])),  # above the inlet
        (np.array([-2.0 * b, 0.0]), np.array([-1.0, 0.0])),  # left of the jet
    ]
    return Boundaries(curved=[vane_wall(cfg)], inlets=[_inlet(cfg)], half_spaces=removal)


# ---------------------------------------------------------------------- sampling
def init_case_state(state, solver):
    z = np.zeros
    return {"load": z(6),  # samples, sum fx, sum fy, sum fx^2, sum fy^2, sum torque
            "window": z(5)}  # t, fluid mass, mass_in, mass_out at the start of averaging, started




def _reference(cfg):
    """rho (U - V)^2 B: the vane's momentum-flux scale."""
    return cfg.fluid.rho0 * (cfg.jet.speed - cfg.vane.speed) ** 2 * cfg.jet.width


def on_step(state, solver):
    cfg = solver.cfg
    if state.t < cfg.jet.average_from:
        return
    cs = state.case_state
    if cs["window"][4] == 0.0:
        cs["window"][:] = (*window_start(state, solver.allreduce), 1.0)
    if state.step % LOAD_EVERY == 0:
        groups = [g for g in wall_groups(solver.bnd) if g[0] == "vane"]
        fx, fy, tz = wall_loads(state, solver, groups)[0]
        cs["load"] += (1.0, fx, fy, fx * fx, fy * fy, tz)


def summary(state, solver):
    cfg = solver.cfg
    cs = state.case_state
    c = state.counters
    ld = cs["load"]
    out = {"n_samples": int(ld[0]), "wall_crossings": int(c.get("wall_crossings", 0)),
           "particles_removed": int(c.get("n_removed", 0))}
    if ld[0] == 0:
        out["warnings"] = [window_warning(state, cfg)]
        return out
    theta = math.radians(cfg.vane.angle)
    ref = _reference(cfg)
    ns = ld[0]
    fx, fy = ld[1] / ns, ld[2] / ns
    t0 = cs["window"][0]
    out.update({
        "force_x": float(fx), "force_y": float(fy), "torque": float(ld[5] / ns),
        "force_along": float(-fy), "force_across": float(-fx),
        "force_along_theory": float(ref * (1.0 - math.cos(theta))),
        "force_across_theory": float(ref * math.sin(theta)),
        "force_along_ratio": float(-fy / (ref * (1.0 - math.cos(theta)))),
        "force_across_ratio": float(-fx / (ref * math.sin(theta))),
        "force_along_fluct": float(math.sqrt(max(ld[4] / ns - fy * fy, 0.0)) / (ref * (1.0 - math.cos(theta)))),
        "mass_balance": mass_balance(state, cs["window"]),
        "average_window_s": [float(t0), float(state.t)],
    })
    return out


def live_metric(state, solver):
    cs = state.case_state
    ld = cs["load"]
    if ld[0] == 0:  # no load sample yet: when the averaging starts
        return ("averaging from t =", float(solver.cfg.jet.average_from))
    cfg = solver.cfg
    theta = math.radians(cfg.vane.angle)
    return ("F_along/theory", float(-ld[2] / ld[0] / (_reference(cfg) * (1.0 - math.cos(theta)))))
