r"""2D plane jet impinging on a flat plate (the thesis case: docs/cases.md).

A jet of width B and speed U leaves an inlet at height H = 3B and hits a plate
of half length L = 4B at y = 0 (rotated by ``jet.angle`` about the stagnation
point for an oblique impact). Wall pressure is sampled on probes every dx along
the plate (kernel-Shepard of the fluid pressure), binned and time-averaged from
``jet.average_from``; the time-mean Cp is compared with the free-streamline
theory of :mod:`sphale.cases.jet_theory` (Michell 1890, Milne-Thomson).

Metrics (docs/cases.md): e_cp, cp_fluct, force_ratio (3D: probe_force_ratio), cp0, mass_balance,
disorder; and the plate's load itself, over rho U^2 B: ``plate_force_n`` (into the plate; the momentum balance
gives cos(angle)) and ``plate_force_t`` (along the plate's tangent (cos, sin)(angle); zero on
a free-slip wall), the momentum that the wall pairs take from the fluid (:func:`plate_load`).
``force_ratio`` integrates instead the pressure of the fluid particles sampled at the probes;
the two differ by the wall pairs' acoustic term rho c (u_L - u_R) / 2, which the probes do not
see: 0.5 % of the load on the normal jet at B/20, 5 % on the 30-degree plate
(docs/validation.md, oblique jet).

3D (``case.dim = 3``, normal jets only; the plate is the plane y = 0, the jet along -y):

* ``jet.shape = "plane"``: the plane jet, periodic along z over ``jet.span``; the probes
  form a grid (x every dx, z every dx across the span) and Cp(x) is their span average,
  compared with the same free-streamline theory (e_cp, cp0, force over rho U^2 B span).
* ``jet.shape = "round"``: a round jet of diameter D = ``jet.width`` from an inlet of
  circular cross-section (:class:`~sphale.boundaries.inlet_outlet.InletBox` ``radius``) on a
  square plate of half side ``jet.plate_half_length``; probes on a grid of spacing dx over the
  plate give Cp(r) (rings of width dx), cp0 at the centre (theory: 1) and the pressure
  integral :math:`F = \tfrac12 \rho U^2 \sum_k Cp_k\,\Delta x^2`; the momentum theorem
  gives the normal force :math:`\rho U^2 \pi D^2/4` (the jet leaves along the plate).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Literal, Optional

import numpy as np

from ..boundaries import Boundaries, PeriodicBox, numbered_walls
from ..boundaries.walls import MirrorWall, segment_wall
from ..boundaries.inlet_outlet import InletBox
from ..boundaries.sampling import shepard_at, shepard_over_ranks
from ..config.schema import ConfigError, F, Section
from ..kernels import KAPPA
from ..particles.arrays import INLET
from ..refinement.hapr import material_mask
from .averaging import mass_balance, window_start
from ..loads import wall_loads
from . import jet_theory
from .lattice import lattice, particles_from_pressure

NAME = "jet-plate"
DESCRIPTION = "2D jet impinging on a flat plate vs free-streamline theory (the thesis case)"
SECTION = "jet"


class JetSection(Section):
    """Template jet-plate: a jet impinging on a flat plate (2D; 3D plane or round)."""

    width: float = F(0.03, "m", "jet width", gt=0)
    speed: float = F(10.0, "m/s", "jet speed", gt=0)
    inlet_height: Optional[float] = F(None, "m", "inlet above the plate (unset: 3 width; round jet: 1.5 width)", gt=0)
    plate_half_length: Optional[float] = F(None, "m", "plate half length (unset: 4 width; round jet: 2 width, the half side of its square plate)", gt=0)
    angle: float = F(0.0, "deg", "jet angle from the plate normal", ge=0, lt=80)
    start: Optional[Literal["theory", "soft", "impulsive"]] = F(
        None, "", "initial flow: 'theory' (the free-streamline solution, steady from the first step), "
                  "'soft' (column at rest, inlet ramped over ramp_time), 'impulsive' (a free jet at "
                  "speed U hits the plate); unset: 'theory' for a normal jet, 'soft' for an oblique one")
    ramp_time: Optional[float] = F(None, "s", "soft start: the jet, pre-filled down to the plate and "
                                   "at rest, accelerates smoothly to its speed over this time (unset: "
                                   "3 width/speed; 0 with start unset: impulsive start)", ge=0)
    average_from: Optional[float] = F(None, "s", "time averaging starts here "
                                      "(unset: 10 width/speed; 3D plane jet: 6 width/speed)", ge=0)
    refine_below: Optional[float] = F(None, "m", "HAPR: refine the zone within this height above "
                                      "the plate (the thesis interface H_a) to level 1; unset: no "
                                      "zone from the jet", gt=0)
    shape: Literal["plane", "round"] = F(
        "plane", "", "jet cross-section: 'plane' (a plane jet of width B; in 3D periodic along z over "
                     "span), 'round' (a round jet of diameter width on a square plate; case.dim = 3 only)")
    span: Optional[float] = F(None, "m", "3D plane jet: the periodic extent along z (unset: the smallest "
                              "whole number of dx above the ghost band, at least 6 dx); 2D and round jets: "
                              "must be unset", gt=0)


SCHEMA = JetSection

#: impulsive start (ramp_time = 0): the pre-filled free jet stops this far above the plate (in B)
PREFILL_GAP = 1.0
#: a probe takes a coarser level only where the finer ones have less than this Shepard sum
#: (a wall-truncated full support has about 0.5)
SUPPORT_SHARE = 0.25
#: the plate load is sampled every this many steps (each sample costs a gradient pass); measured on
#: the oblique jet at B/10 over [10, 30] B/U, the mean moves by 1e-4 of the load against every step
PLATE_LOAD_EVERY = 4


#: 3D: resolution derived when discretisation.dx is unset (B/30 in 2D)
DX_3D = 1.0 / 8.0
#: round jet: dx = D / 12 when unset (as the validation's D/12, not D * (1/12), which differs in the
#: last bit)
ROUND_D_OVER_DX = 12
#: unset keys per kind of jet, in B and B/U: (t_end, inlet height, plate half length, averaging
#: start). The 2D jet's validated defaults; the 3D plane jet's validation window against the 2D run
#: ([6, 20] B/U from the free-streamline start, docs/validation.md "3D jets"); the round jet's
#: validated configuration (docs/validation.md "Round jet": cp0 1.042, normal force 0.992 at D/12;
#: at D/8 cp0 is 1.148 and the force 1.046), the inlet at 1.5 D over a square plate of half side
#: 2 D (the wall jet thins as D^2 / (8 r))
JET_DEFAULTS = {"2d": (30.0, 3.0, 4.0, 10.0), "plane_3d": (20.0, 3.0, 4.0, 6.0), "round": (18.0, 1.5, 2.0, 10.0)}
#: 3D plane jet: the default span in dx (more when the ghost band is wider)
SPAN_MIN_DX = 6


def ghost_band(cfg, dx):
    """The ghost band of a uniform run: support radius plus Verlet skin (solver._build)."""
    h = float(cfg.discretisation.h_over_dx) * dx
    return KAPPA * h * (1.0 + float(cfg.neighbours.skin))


def _check_3d(cfg, dx):
    """The [jet] keys that depend on case.dim: ConfigErrors naming the key; the derived span."""
    j, dim = cfg.jet, cfg.case.dim
    upd = {}
    if dim != 3:
        if j.shape == "round":
            raise ConfigError(f"bad value for jet.shape = 'round' with case.dim = {dim}: a round jet is 3D "
                              "(set case.dim = 3)", "jet.shape")
        if j.span is not None:
            raise ConfigError(f"bad value for jet.span = {j.span!r} with case.dim = {dim}: the span is the "
                              "periodic extent of a 3D plane jet (unset it, or set case.dim = 3)", "jet.span")
        return upd
    if j.angle != 0.0:
        raise ConfigError(f"bad value for jet.angle = {j.angle!r} with case.dim = 3: 3D jets are normal to the "
                          "plate (angle 0)", "jet.angle")
    if j.refine_below is not None:
        raise ConfigError("bad value for jet.refine_below with case.dim = 3: HAPR zones of the jet are 2D "
                          "only (unset it)", "jet.refine_below")
    if j.shape == "round":
        if j.span is not None:
            raise ConfigError(f"bad value for jet.span = {j.span!r} with jet.shape = 'round': a round jet has "
                              "no periodic span (unset it)", "jet.span")
        if j.start == "theory":
            raise ConfigError("bad value for jet.start = 'theory' with jet.shape = 'round': the "
                              "free-streamline solution is the plane jet's; use 'soft' or 'impulsive'",
                              "jet.start")
        if j.width < 4.0 * dx * (1.0 - 1e-9):
            raise ConfigError(f"bad value for discretisation.dx = {dx!r}: the round jet needs at least 4 "
                              f"particles across its diameter jet.width = {j.width!r} (dx <= width/4)",
                              "discretisation.dx")
        return upd
    band = ghost_band(cfg, dx)
    if j.span is None:
        upd["jet.span"] = max(SPAN_MIN_DX, int(math.ceil(band / dx - 1e-9))) * dx
        return upd
    ratio = j.span / dx
    if abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ConfigError(f"bad value for jet.span = {j.span!r}: span / dx = {ratio:.9g} must be a whole number "
                          f"(the lattice must tile the periodic span); use span = N dx, dx = {dx!r}", "jet.span")
    if j.span < band * (1.0 - 1e-9):
        raise ConfigError(f"bad value for jet.span = {j.span!r}: shorter than the ghost band {band:.4g} m (support "
                          "radius plus skin: one periodic image per side would truncate the supports); use at "
                          f"least {int(math.ceil(band / dx - 1e-9))} dx", "jet.span")
    return upd


#: the fewest particles across the jet's width a run may have
MIN_ACROSS = 2


def check_jet_dx(cfg, dx):
    """The spacing against the jet's width (shared by the templates that read [jet]): at least
    MIN_ACROSS particles across it."""
    b = float(cfg.jet.width)
    if not dx * MIN_ACROSS <= b * (1.0 + 1e-9):
        raise ConfigError(f"bad value for discretisation.dx = {dx!r}: the jet needs at least {MIN_ACROSS} particles "
                          f"across jet.width = {b!r} (dx <= width/{MIN_ACROSS})", "discretisation.dx")


def resolve(cfg):
    j = cfg.jet
    b, u = j.width, j.speed
    dim = cfg.case.dim
    round_jet = j.shape == "round"
    upd = {}
    if cfg.fluid.c0 is None:
        upd["fluid.c0"] = 10.0 * u
    kind = "2d" if dim != 3 else "round" if round_jet else "plane_3d"
    t_end, inlet, plate, average_from = JET_DEFAULTS[kind]
    if cfg.discretisation.dx is None:
        upd["discretisation.dx"] = b / ROUND_D_OVER_DX if kind == "round" else b * (DX_3D if dim == 3 else 1.0 / 30.0)
    if cfg.time.t_end is None:
        upd["time.t_end"] = t_end * b / u
    if j.inlet_height is None:
        upd["jet.inlet_height"] = inlet * b
    if j.plate_half_length is None:
        upd["jet.plate_half_length"] = plate * b
    if j.average_from is None:
        upd["jet.average_from"] = average_from * b / u
    dx = float(upd.get("discretisation.dx", cfg.discretisation.dx))
    check_jet_dx(cfg, dx)
    upd.update(_check_3d(cfg, dx))
    start = j.start
    if start is None:
        start = "impulsive" if j.ramp_time == 0.0 else ("theory" if j.angle == 0.0 and not round_jet else "soft")
        upd["jet.start"] = start
    if start == "theory" and j.angle != 0.0:
        raise ConfigError(f"bad value for jet.start = 'theory' with jet.angle = {j.angle}: the "
                          "free-streamline solution is the normal jet's; use 'soft' or 'impulsive'", "jet.start")
    if start == "soft" and j.ramp_time == 0.0:
        raise ConfigError("bad value for jet.ramp_time = 0 with jet.start = 'soft': must be > 0", "jet.ramp_time")
    if j.ramp_time is None or start != "soft":
        upd["jet.ramp_time"] = 3.0 * b / u if start == "soft" else 0.0
    if j.refine_below is not None:
        zone = _refine_zone(cfg)
        ref = cfg.refinement.model_dump() if cfg.refinement is not None else {}
        zones = [dict(z) for z in ref.get("zones", ())]
        if not any(_same_zone(z, zone) for z in zones):  # resolving a resolved config adds nothing
            upd["refinement.zones"] = zones + [zone]
            if cfg.refinement is None:
                upd["refinement.levels"] = 1
    cfg = cfg.with_updates(upd) if upd else cfg
    if cfg.refinement is not None and cfg.refinement.interface_motion is None:
        # with the motion correction, the material and hybrid particles next to an interface take
        # it along the band only: the RB jet (H_a = 0.7 B, B/15 -> B/30) mass balance -2.9e-4 and e_cp
        # 0.0077 against -1.6e-3 and 0.0126 with it whole (docs/validation.md, "Material mass")
        cfg = cfg.with_updates({"refinement.interface_motion": "tangential"})
    return cfg


def _refine_zone(cfg):
    """The thesis' refined zone: within ``jet.refine_below`` (H_a) of the plate, level 1."""
    theta = math.radians(cfg.jet.angle)
    normal = (-math.sin(theta), math.cos(theta))
    ha = float(cfg.jet.refine_below)
    return {"shape": "half_space", "level": 1, "point": (ha * normal[0], ha * normal[1]),
            "normal": (-normal[0], -normal[1])}


def _same_zone(z, ref):
    return all(np.allclose(z.get(k), v) if isinstance(v, tuple) else z.get(k) == v for k, v in ref.items())


def _geometry(cfg):
    j = cfg.jet
    theta = math.radians(j.angle)
    tangent = np.array([math.cos(theta), math.sin(theta)])
    normal = np.array([-tangent[1], tangent[0]])  # into the fluid (upwards for angle 0)
    if cfg.case.dim == 3:  # normal jets: the plate y = 0
        tangent, normal = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    dx = float(cfg.discretisation.dx)
    h = float(cfg.discretisation.h_over_dx) * dx
    skin = float(cfg.neighbours.skin) * KAPPA * h
    n_rows = int(math.ceil((KAPPA * h + skin) / dx)) + 1  # buffer at least one support radius thick
    return j.width, j.speed, j.inlet_height, j.plate_half_length, tangent, normal, dx, h, n_rows


def _inlet(cfg):
    b, u, height, _, _, _, dx, _, n_rows = _geometry(cfg)
    ramp_t = float(cfg.jet.ramp_time or 0.0)
    top = height + n_rows * dx
    if cfg.case.dim == 3:
        if cfg.jet.shape == "round":
            r = 0.5 * b
            return InletBox(np.array([-r, height, -r]), np.array([r, top, r]), np.array([0.0, -u, 0.0]), ramp_t,
                            radius=r)
        return InletBox(np.array([-0.5 * b, height, 0.0]), np.array([0.5 * b, top, float(cfg.jet.span)]),
                        np.array([0.0, -u, 0.0]), ramp_t)
    return InletBox(np.array([-0.5 * b, height]), np.array([0.5 * b, top]), np.array([0.0, -u]), ramp_t)


def estimate(cfg):
    """The run's particles before any is made (:mod:`sphale.estimate`): the jet's column and its
    wall jets at the steady state, B (H + L) per unit span (the free-streamline flow's area over
    [-L, L] x [0, H], within 1 % at B/10 and B/120), A (H + L) for the round jet's volume (A its
    cross-section); a soft or impulsive start from its column, filled by the inflow U A over
    time.t_end; the inlet buffer's rows; the plate's mirrors of the fluid within the ghost band
    (the wall jet's thickness B/2, D^2 / (8 r) for the round jet) and the 3D plane jet's periodic
    images; make_particles allocates 8 times its particles; HAPR's level below jet.refine_below."""
    from .. import estimate as est

    b, u, height, half, tangent, normal, dx, _, n_rows = _geometry(cfg)
    dim = int(cfg.case.dim)
    band = est.ghost_band(cfg)
    start = cfg.jet.start
    keys = ("discretisation.dx", "jet.width", "jet.inlet_height", "jet.plate_half_length")
    if start != "theory":
        keys += ("time.t_end", "jet.speed")
    # particles per row of the jet's cross-section (ratios to dx: a scale-free count)
    if dim == 3 and cfg.jet.shape == "round":
        row = 0.25 * math.pi * (b / dx) * (b / dx)
        depth = 1.0
    else:
        depth = float(cfg.jet.span) / dx if dim == 3 else 1.0
        row = b / dx * depth
        if dim == 3:
            keys += ("jet.span",)
    steady = row * (height + half) / dx
    column = height if start != "impulsive" else max(height - PREFILL_GAP * b, 0.0)
    initial = steady if start == "theory" else row * column / dx
    inflow = row * u / dx
    t_end = est.run_time(cfg)
    ramp = float(cfg.jet.ramp_time or 0.0) if start == "soft" else 0.0
    peak, mean = est.growth(initial, inflow, t_end, steady, ramp)
    inlet = n_rows * row
    # the plate's mirrors: the fluid within the ghost band of the plate, the column's foot and the
    # share of the wall jets formed by the end (none before the inflow has filled the column)
    column_n = row * height / dx
    formed = min(max((peak - column_n) / (steady - column_n), 0.0), 1.0) if steady > column_n else 1.0
    foot = row * min(band, height) / dx
    if dim == 3 and cfg.jet.shape == "round":
        m = 200
        s = (np.arange(m) + 0.5) / m * 2.0 * half - half
        gx, gz = np.meshgrid(s, s, indexing="ij")
        r = np.maximum(np.hypot(gx, gz), 0.5 * b)
        thick = np.minimum(b * b / (8.0 * r), height)
        cell = 2.0 * half / m / dx
        wall_jet = float((np.minimum(thick, band) / dx).sum()) * cell * cell
    else:
        wall_jet = 2.0 * half / dx * min(band, 0.5 * b) / dx * depth
    ghosts = max(foot, formed * wall_jet) if peak > row * (height - min(band, height)) / dx \
        or start != "impulsive" else 0.0
    if dim == 3 and cfg.jet.shape == "plane":  # the periodic images along z, and their mirrors
        share = min(2.0 * band / float(cfg.jet.span), 2.0)
        ghosts = share * (peak + inlet) + (1.0 + share) * ghosts
    # the share of a support the jet fills (its pairs: the cost): a column of width B (the round
    # jet's of diameter D) and the wall jets with their mirrors (B thick; the round jet's 2 D^2/(8 r))
    support = KAPPA * float(cfg.discretisation.h_over_dx) * dx
    if dim == 3 and cfg.jet.shape == "round":
        col = column_n
        table_t = np.geomspace(1e-3, 1e3, 49)
        table_f = np.array([est.slab_fill(t, 1.0, 3) for t in table_t])
        jet_fill = np.interp(np.log(np.maximum(2.0 * thick / support, 1e-3)), np.log(table_t), table_f)
        wj_fill = float((jet_fill * thick).sum() / max(float(thick.sum()), 1e-300))
        fill = (col * est.rod_fill(b, support) + max(peak - col, 0.0) * wj_fill) / max(peak, 1e-300)
    else:
        fill = est.slab_fill(b, support, dim)
    count = est.Count(material=peak, inlet=inlet, ghosts=ghosts, mean=mean, initial=initial + inlet,
                      capacity=8.0 * (initial + inlet), keys=keys, loads=True, fill=fill, speed=u)
    if cfg.refinement is not None and cfg.refinement.zones:
        frame = np.stack([tangent, normal], axis=1)
        pieces = [((-0.5 * b, 0.5 * b), (0.5 * b, height)), ((-half, 0.0), (half, 0.5 * b))]
        finest = dx / 2 ** int(cfg.refinement.levels)
        x, w = est.sample_pieces(pieces, finest, 2, frame=frame)
        count = est.refine_count(cfg, count, x, w, float(w.sum()))
        fills = [est.slab_fill(b, support / 2**lv, dim) for lv in range(len(count.by_level))]
        total = sum(count.by_level)
        count.fill = sum(f * n for f, n in zip(fills, count.by_level)) / total if total > 0 else fill
    return count


def jet_area(cfg):
    """The jet's cross-section A: B (per unit span, 2D), B span (3D plane), pi D^2 / 4 (round)."""
    b = float(cfg.jet.width)
    if cfg.case.dim != 3:
        return b
    return b * float(cfg.jet.span) if cfg.jet.shape == "plane" else 0.25 * math.pi * b * b


def make_particles(cfg):
    """The inlet buffer and the jet.

    Theory start (``jet.start = "theory"``, normal jet): the lattice points inside the
    free-streamline flow, with its velocity and Bernoulli pressure
    (:func:`~sphale.cases.jet_theory.flow_field`): the run starts from the steady state
    it should converge to, with no start-up transient to wait out. Soft start: the column
    fills the gap down to the plate, at rest, and the inlet accelerates it smoothly over
    ``jet.ramp_time``: no water hammer, no particle pushed through the plate by an impact,
    but the inlet outruns the column while it accelerates (a compression under the inlet).
    Impulsive start: a free jet at speed U whose front lands on the plate at
    t = PREFILL_GAP B / U.
    """
    if cfg.case.dim == 3:
        return _make_particles_3d(cfg)
    b, u, height, half, tangent, normal, dx, _, _ = _geometry(cfg)
    inlet = _inlet(cfg)
    xb = inlet.rows(dx)
    soft = inlet.ramp_time > 0.0
    if cfg.jet.start == "theory":
        xc = lattice([-half, 0.0], [half, height], dx)
        xc = xc[:, jet_theory.inside(xc[0], xc[1], b) & (xc[1] < height)]
        vx, vy, cp = jet_theory.flow_field(xc[0], xc[1], b, u)
        vc = np.stack([vx, vy])
        pc = cfg.fluid.p0 + 0.5 * cfg.fluid.rho0 * u * u * cp
    else:
        # oblique plate: fill down to the plate line (half a spacing above it)
        xc = lattice([-0.5 * b, 0.0 if soft else PREFILL_GAP * b], [0.5 * b, height], dx)
        keep = xc[1] < height
        if soft:
            keep &= normal @ xc >= 0.5 * dx * 0.999
        xc = xc[:, keep]
        vc = np.zeros_like(xc)
        vc[1] = 0.0 if soft else -u
        pc = np.full(xc.shape[1], cfg.fluid.p0)
    vb = np.zeros_like(xb)
    vb[1] = 0.0 if soft else -u  # the buffer starts at rest only when ramped
    x = np.concatenate([xc, xb], axis=1)
    v = np.concatenate([vc, vb], axis=1)
    p = np.concatenate([pc, np.full(xb.shape[1], cfg.fluid.p0)])
    pa = particles_from_pressure(cfg, x, v, p, capacity=8 * x.shape[1])
    pa.kind[xc.shape[1] : pa.n_real] = INLET
    return pa


def _make_particles_3d(cfg):
    """3D: the plane jet (the 2D start extruded along z over the span) or the round jet (a column
    of the inlet's disc rows, every dx, below the inlet section: at rest for the soft start, at U
    from PREFILL_GAP D above the plate for the impulsive one), and the inlet buffer."""
    b, u, height, half, _, _, dx, _, _ = _geometry(cfg)
    inlet = _inlet(cfg)
    xb = inlet.rows(dx)
    soft = inlet.ramp_time > 0.0
    if cfg.jet.shape == "round":
        row = inlet.cross_section(dx)
        y0 = 0.0 if soft else PREFILL_GAP * b
        ys = y0 + dx * (np.arange(max(int(round((height - y0) / dx)), 0)) + 0.5)
        xc = np.concatenate([row + np.array([[0.0], [y], [0.0]]) for y in ys], axis=1)
        vc = np.zeros_like(xc)
        vc[1] = 0.0 if soft else -u
        pc = np.full(xc.shape[1], cfg.fluid.p0)
    elif cfg.jet.start == "theory":
        xc = lattice([-half, 0.0, 0.0], [half, height, float(cfg.jet.span)], dx)
        xc = xc[:, jet_theory.inside(xc[0], xc[1], b) & (xc[1] < height)]
        vx, vy, cp = jet_theory.flow_field(xc[0], xc[1], b, u)
        vc = np.stack([vx, vy, np.zeros_like(vx)])
        pc = cfg.fluid.p0 + 0.5 * cfg.fluid.rho0 * u * u * cp
    else:
        xc = lattice([-0.5 * b, 0.0 if soft else PREFILL_GAP * b, 0.0], [0.5 * b, height, float(cfg.jet.span)], dx)
        xc = xc[:, xc[1] < height]
        vc = np.zeros_like(xc)
        vc[1] = 0.0 if soft else -u
        pc = np.full(xc.shape[1], cfg.fluid.p0)
    vb = np.zeros_like(xb)
    vb[1] = 0.0 if soft else -u
    x = np.concatenate([xc, xb], axis=1)
    v = np.concatenate([vc, vb], axis=1)
    p = np.concatenate([pc, np.full(xb.shape[1], cfg.fluid.p0)])
    pa = particles_from_pressure(cfg, x, v, p, capacity=8 * x.shape[1])
    n = pa.n_real
    pa.kind[xc.shape[1]:n] = INLET
    vol = inlet.particle_volume(dx)  # the disc rows' s^2 dx (dx^3 for the plane jet)
    pa.w[:n] = vol
    pa.m[:n] = pa.rho[:n] * vol
    pa.mv[:, :n] = pa.m[:n] * pa.v[:, :n]
    return pa


def boundaries(cfg):
    if cfg.case.dim == 3:
        return _boundaries_3d(cfg)
    b, _, height, half, tangent, normal, dx, _, n_rows = _geometry(cfg)
    plate = segment_wall(-half * tangent, half * tangent, fluid_side=(0.0, height))
    top = height + n_rows * dx + b
    removal = [
        (half * tangent, tangent),  # past the plate ends
        (-half * tangent, -tangent),
        (np.array([0.0, top]), np.array([0.0, 1.0])),  # splash above the inlet
        (-b * normal, -normal),  # far below the plate (never, unless it leaks)
    ]
    return Boundaries(walls=plate, inlets=[_inlet(cfg)], half_spaces=removal)


def _boundaries_3d(cfg):
    """The plate y = 0 (a mirror plane; the fluid beyond its edges is removed), removal above the
    inlet and below the plate; the plane jet periodic along z over [0, span], the round jet's
    square plate bounded along z too."""
    b, _, height, half, _, _, dx, _, n_rows = _geometry(cfg)
    ex, ey, ez = np.eye(3)
    plate = [MirrorWall(np.zeros(3), ey.copy())]
    top = height + n_rows * dx + b
    removal = [(half * ex, ex.copy()), (-half * ex, -ex), (top * ey, ey.copy()), (-b * ey, -ey)]
    periodic = None
    if cfg.jet.shape == "round":
        removal += [(half * ez, ez.copy()), (-half * ez, -ez)]
    else:
        span = float(cfg.jet.span)
        periodic = PeriodicBox(np.array([-half, -b, 0.0]), np.array([half, top, span]), (False, False, True))
    return Boundaries(periodic=periodic, walls=plate, inlets=[_inlet(cfg)], half_spaces=removal)


# ---------------------------------------------------------------------- sampling
def _probes(cfg):
    """Probe abscissae s along the plate (every dx, one at 0) and the probe points (dim, n).

    2D: the points s t. 3D plane jet: the grid (s_a, 0, (k + 1/2) dx), k < span/dx, a-major
    (its span average is the profile at s_a). Round jet: the grid (s_a, 0, s_b) over the square
    plate, a-major; the returned s is then the probes' radius sqrt(x^2 + z^2)."""
    _, _, _, half, tangent, _, dx, _, _ = _geometry(cfg)
    m = int(math.floor(half / dx + 1e-9))
    s = dx * np.arange(-m, m + 1)
    if cfg.case.dim != 3:
        return s, tangent[:, None] * s[None, :]
    zs = s if cfg.jet.shape == "round" else dx * (np.arange(int(round(float(cfg.jet.span) / dx))) + 0.5)
    gx, gz = np.meshgrid(s, zs, indexing="ij")
    pts = np.stack([gx.ravel(), np.zeros(gx.size), gz.ravel()])
    if cfg.jet.shape == "round":
        return np.hypot(pts[0], pts[2]), pts
    return s, pts


def _n_profile(cfg):
    """Entries of the sampled Cp (the case state's cp_sum): one per probe, the span average per x
    for the 3D plane jet."""
    s, pts = _probes(cfg)
    return s.size if cfg.case.dim != 3 or cfg.jet.shape == "plane" else pts.shape[1]


#: the files write_outputs makes (a new run in the same folder removes them first)
OUTPUTS = ("plate_cp.csv", "cp.png")


def init_case_state(state, solver):
    m = _n_profile(solver.cfg)
    z = np.zeros
    return {"cp_sum": z(m), "cp_sq": z(m), "n_samples": z(1), "force": z(2), "disorder": z(2),
            "window": z(4),  # window: t, fluid mass, mass_in, mass_out at the start of averaging
            "plate": z(4)}  # plate load: samples, sum F_n, sum F_n^2, sum F_t (over rho U^2 B)




def _sample_cp_3d(state, solver):
    """3D: instantaneous Cp at the plate probes (kernel-Shepard of the fluid within a support
    radius of the plate); the plane jet's candidates with their periodic images along z (shifted
    by +-span), its result averaged over the span (one value per x)."""
    cfg = solver.cfg
    pa = state.particles
    n = pa.n_real
    s, probes = _probes(cfg)
    _, _, _, _, _, _, dx, h, _ = _geometry(cfg)
    near = np.flatnonzero(material_mask(pa) & (pa.x[1, :n] < KAPPA * h * 1.01))
    x, w, p, hh = pa.x[:, near], pa.w[near], pa.p[near], pa.h[near]
    plane = cfg.jet.shape == "plane"
    if plane:
        span = float(cfg.jet.span)
        reach = KAPPA * float(hh.max(initial=h))
        imgs = [x]
        sel = [np.arange(near.size)]
        for shift in (span, -span):
            k = np.flatnonzero(np.abs(x[2] + shift - 0.5 * span) <= 0.5 * span + reach)
            xi = x[:, k].copy()
            xi[2] += shift
            imgs.append(xi)
            sel.append(k)
        sel = np.concatenate(sel)
        x = np.ascontiguousarray(np.concatenate(imgs, axis=1))
        w, p, hh = w[sel], p[sel], hh[sel]
    val, _ = _shepard(solver, probes, x, w, p, hh, np.arange(x.shape[1]))
    q = 0.5 * cfg.fluid.rho0 * cfg.jet.speed**2
    cp = np.nan_to_num((val - cfg.fluid.p0) / q, nan=0.0)
    return cp.reshape(s.size, -1).mean(axis=1) if plane else cp


def _shepard(solver, probes, x, w, phi, h, cand):
    """``shepard_at`` (value, Shepard sum) at the probes; in a distributed run from the sums of
    all ranks (value times Shepard sum, and the Shepard sum, each summed over the ranks)."""
    val, wsum = shepard_at(probes, x, w, phi, h, cand, solver.kid)
    if getattr(solver, "comm", None) is None:
        return val, wsum
    (val,), wsum = shepard_over_ranks([val], wsum, solver.allreduce)
    return val, wsum


def sample_cp(state, solver):
    """Instantaneous Cp on the plate probes (3D: :func:`_sample_cp_3d`)."""
    cfg = solver.cfg
    if cfg.case.dim == 3:
        return _sample_cp_3d(state, solver)
    pa = state.particles
    n = pa.n_real
    _, probes = _probes(cfg)
    _, _, _, _, _, normal, _, h, _ = _geometry(cfg)
    d = normal @ pa.x[:, :n]
    near = material_mask(pa) & (d < KAPPA * h * 1.01)
    levels = np.unique(pa.level[:n][near])
    if getattr(solver, "comm", None) is not None:  # the same levels on every rank (a collective loop)
        levels = np.arange(int(solver.allreduce(float(levels.max(initial=0)), "max")) + 1)
    p = np.full(probes.shape[1], np.nan)
    # each probe from the finest material level present there (refined zones), coarser elsewhere
    for lv in levels[::-1]:
        cand = np.flatnonzero(near & (pa.level[:n] == lv))
        p_l, wsum = _shepard(solver, probes, pa.x, pa.w, pa.p, pa.h, cand)
        take = np.isnan(p) & (wsum > (SUPPORT_SHARE if lv > levels[0] else 0.0))
        p[take] = p_l[take]
    q = 0.5 * cfg.fluid.rho0 * cfg.jet.speed**2
    return np.nan_to_num((p - cfg.fluid.p0) / q, nan=0.0)


# ---------------------------------------------------------------------- plate load
def plate_load(state, solver):
    """Force of the plate on the fluid (vector, N per unit span) at the current state.

    The momentum rate that the fluid-wall pairs give the fluid: the opposite of the fluid's load
    on the case's walls (the plate: :func:`sphale.loads.wall_loads`, the solver's own flux loop
    over the (fluid, wall ghost) entries of its neighbour list, with the ghosts and the MUSCL
    gradients of this state). A wall pair carries no mass flux, so its momentum flux is
    p* grad W alone and the transport velocity (the stages' wall guard) does not enter.
    Sampling does not change the run (tests/cases/test_wall_cases.py).
    """
    groups = [("plate", np.arange(len(numbered_walls(solver.bnd))), np.zeros(solver.dim))]
    return -wall_loads(state, solver, groups)[0, :solver.dim]


def on_step(state, solver):
    cfg = solver.cfg
    if state.t < cfg.jet.average_from:
        return
    cs = state.case_state
    pa = state.particles
    if cs["n_samples"][0] == 0:
        cs["window"][:] = window_start(state, solver.allreduce)
    cp = sample_cp(state, solver)
    cs["cp_sum"] += cp
    cs["cp_sq"] += cp * cp
    cs["n_samples"][0] += 1
    dx = float(cfg.discretisation.dx)
    if cfg.case.dim == 3 and cfg.jet.shape == "round":
        f = float(cp.sum()) * dx * dx * 0.5 / jet_area(cfg)  # force / (rho U^2 A) = int Cp dA / (2A)
    else:
        f = float(cp.sum()) * dx * 0.5 / cfg.jet.width  # force / (rho U^2 B) = int Cp ds / (2B)
    cs["force"] += (f, f * f)
    # disorder: h |b_i| over fluid particles with a full support (Shepard sum close to 1)
    n = pa.n_real
    wk = solver.work
    full = material_mask(pa) & (wk.shepard[:n] > 0.98)
    if getattr(solver, "comm", None) is not None:  # the mean over all ranks' particles
        hb = pa.h[:n][full] * np.sqrt((wk.b[:, :n][:, full] ** 2).sum(axis=0))
        tot, cnt = solver.allreduce(np.array([hb.sum(), float(hb.size)]))
        if cnt > 0:
            cs["disorder"] += (float(tot / cnt), 1.0)
    elif full.any():
        hb = pa.h[:n][full] * np.sqrt((wk.b[:, :n][:, full] ** 2).sum(axis=0))
        cs["disorder"] += (float(hb.mean()), 1.0)
    # the plate load, normal (into the plate) and tangential (along +tangent) components,
    # every PLATE_LOAD_EVERY steps (it costs a gradient pass)
    if state.step % PLATE_LOAD_EVERY == 0:
        _, u, _, _, tangent, normal, _, _, _ = _geometry(cfg)
        f = plate_load(state, solver) / (cfg.fluid.rho0 * u * u * jet_area(cfg))
        fn, ft = float(normal @ f), -float(tangent @ f)
        plate = cs.setdefault("plate", np.zeros(4))  # absent from a checkpoint of an older version
        plate += (1.0, fn, fn * fn, ft)


def _profile(state, solver):
    cs = state.case_state
    ns = max(cs["n_samples"][0], 1.0)
    mean = cs["cp_sum"] / ns
    std = np.sqrt(np.maximum(cs["cp_sq"] / ns - mean**2, 0.0))
    s, _ = _probes(solver.cfg)
    xb = s / solver.cfg.jet.width
    theory = jet_theory.cp_plate(np.abs(xb)) if solver.cfg.jet.angle == 0 else np.full(xb.size, np.nan)
    return xb, mean, std, theory


def _radial_profile(state, solver):
    """Round jet: the time-mean Cp and its standard deviation per probe, and their averages over
    rings r in [(k - 1/2) dx, (k + 1/2) dx): (r_k / D, mean, std, probes per ring; per probe: r / D,
    mean, std)."""
    cs = state.case_state
    ns = max(cs["n_samples"][0], 1.0)
    mean = cs["cp_sum"] / ns
    std = np.sqrt(np.maximum(cs["cp_sq"] / ns - mean**2, 0.0))
    r, _ = _probes(solver.cfg)
    dx = float(solver.cfg.discretisation.dx)
    ring = np.rint(r / dx).astype(np.int64)
    count = np.bincount(ring)
    ok = count > 0
    k = np.flatnonzero(ok)
    rm = np.bincount(ring, mean)[ok] / count[ok]
    rs = np.bincount(ring, std)[ok] / count[ok]
    b = float(solver.cfg.jet.width)
    return (k * dx / b, rm, rs, count[ok]), (r / b, mean, std)


def _summary_round(state, solver, out):
    """The round jet's metrics (module docstring): cp0 at the centre probe, cp_fluct over the
    probes within r <= D, probe_force_ratio from the probes' pressure integral over rho U^2 pi D^2/4
    (not the plate's load, which is plate_force_n: summary)."""
    cs = state.case_state
    ns = cs["n_samples"][0]
    _, (rb, mean, std) = _radial_profile(state, solver)
    fmean = cs["force"][0] / ns
    out.update({
        "cp0": float(mean[np.argmin(rb)]),
        "cp_fluct": float(std[rb <= 1.0 + 1e-9].mean()),
        "probe_force_ratio": float(fmean),
        "probe_force_fluct": float(np.sqrt(max(cs["force"][1] / ns - fmean**2, 0.0))),
    })


def summary(state, solver):
    cfg = solver.cfg
    cs = state.case_state
    c = state.counters
    ns = cs["n_samples"][0]
    out = {"n_samples": int(ns), "wall_crossings": int(c.get("wall_crossings", 0)),
           "particles_removed": int(c.get("n_removed", 0))}
    if ns == 0:
        out["warnings"] = [window_warning(state, cfg)]
        return out
    plate = cs.get("plate")
    if plate is None or plate[0] == 0:
        out["warnings"] = [f"no plate-load sample in the averaging window (it is sampled every {PLATE_LOAD_EVERY} "
                           f"steps; {int(ns)} steps averaged): plate_force_n is left out"]
    if cfg.case.dim == 3:
        return _summary_3d(state, solver, out)
    xb, mean, std, theory = _profile(state, solver)
    near = np.abs(xb) <= 2.0 + 1e-9
    fmean = cs["force"][0] / ns
    t0 = cs["window"][0]
    out.update({
        "cp_fluct": float(std[near].mean()),
        "force_ratio": float(fmean),
        "force_fluct": float(np.sqrt(max(cs["force"][1] / ns - fmean**2, 0.0))),
        "cp0": float(mean[np.argmin(np.abs(xb))]),
        "mass_balance": mass_balance(state, cs["window"]),
        "disorder": float(cs["disorder"][0] / cs["disorder"][1]) if cs["disorder"][1] else None,
        "average_window_s": [float(t0), float(state.t)],
    })
    plate = cs.get("plate")
    if plate is not None and plate[0] > 0:
        pn = plate[1] / plate[0]
        out.update({"plate_force_n": float(pn), "plate_force_t": float(plate[3] / plate[0]),
                    "plate_force_fluct": float(np.sqrt(max(plate[2] / plate[0] - pn**2, 0.0)))})
    if cfg.jet.angle == 0:
        out["e_cp"] = float(np.sqrt(np.mean((mean[near] - theory[near]) ** 2)))
    return out


def window_warning(state, cfg) -> str:
    """The warning of a run whose averaging window never opened (the jet templates'): no metric."""
    t0 = float(cfg.jet.average_from)
    if float(state.t) < t0:
        return (f"the averaging window never opened: the run ended at t = {float(state.t):.4g} s, before "
                f"jet.average_from = {t0:.4g} s; no averaged metric (n_samples = 0): set time.t_end above "
                "jet.average_from, or jet.average_from earlier")
    return (f"no sample in the averaging window [{t0:.4g}, {float(state.t):.4g}] s (n_samples = 0): no averaged "
            "metric; set time.t_end later")


def _summary_3d(state, solver, out):
    """3D: the 2D metrics (the plane jet's from its span-averaged profile; the round jet's from
    :func:`_summary_round`) and the plate's normal force in N with its momentum-theorem value
    rho U^2 A (``normal_force_N``, ``normal_force_theory_N``; ``plate_force_n`` is their ratio),
    ``cp0_theory`` = 1 and ``jet_area_m2`` = A. The probes' pressure integral is
    ``probe_force_ratio`` (``force_ratio`` in 2D): on a 3D plate it is no measure of the load (the
    round jet's measured -1.24 beside plate_force_n = 1.02: the probes' Shepard pressure of the
    wall jet, one particle thick at its edge), so it does not take the name a reader looks for."""
    cfg = solver.cfg
    cs = state.case_state
    ns = cs["n_samples"][0]
    if cfg.jet.shape == "round":
        _summary_round(state, solver, out)
    else:
        xb, mean, std, theory = _profile(state, solver)
        near = np.abs(xb) <= 2.0 + 1e-9
        fmean = cs["force"][0] / ns
        out.update({
            "e_cp": float(np.sqrt(np.mean((mean[near] - theory[near]) ** 2))),
            "cp0": float(mean[np.argmin(np.abs(xb))]),
            "cp_fluct": float(std[near].mean()),
            "probe_force_ratio": float(fmean),
            "probe_force_fluct": float(np.sqrt(max(cs["force"][1] / ns - fmean**2, 0.0))),
        })
    t0 = cs["window"][0]
    area = jet_area(cfg)
    load = cfg.fluid.rho0 * cfg.jet.speed**2 * area
    out.update({
        "mass_balance": mass_balance(state, cs["window"]),
        "disorder": float(cs["disorder"][0] / cs["disorder"][1]) if cs["disorder"][1] else None,
        "average_window_s": [float(t0), float(state.t)],
        "cp0_theory": 1.0,
        "jet_area_m2": float(area),
        "normal_force_theory_N": float(load),
    })
    plate = cs.get("plate")
    if plate is not None and plate[0] > 0:
        pn = plate[1] / plate[0]
        out.update({"plate_force_n": float(pn), "plate_force_t": float(plate[3] / plate[0]),
                    "plate_force_fluct": float(np.sqrt(max(plate[2] / plate[0] - pn**2, 0.0))),
                    "normal_force_N": float(pn * load)})
    return out


def live_metric(state, solver):
    cs = state.case_state
    ns = cs["n_samples"][0]
    if ns == 0:  # before the window: the instantaneous stagnation pressure
        return ("Cp(0)", float(sample_cp(state, solver)[len(cs["cp_sum"]) // 2]))
    return ("mean Cp(0)", float(cs["cp_sum"][len(cs["cp_sum"]) // 2] / ns))


# ---------------------------------------------------------------------- outputs
def write_outputs(state, solver, out_dir):
    out_dir = Path(out_dir)
    if solver.cfg.case.dim == 3 and solver.cfg.jet.shape == "round":
        (rk, rm, rs, cnt), _ = _radial_profile(state, solver)
        with open(out_dir / "plate_cp.csv", "w", newline="") as f:
            wr = csv.writer(f)
            wr.writerow(["r_over_D", "cp_mean", "cp_std", "n_probes"])
            for row in zip(rk, rm, rs, cnt):
                wr.writerow([f"{v:.6g}" for v in row])
        plot(out_dir)
        return
    xb, mean, std, theory = _profile(state, solver)
    with open(out_dir / "plate_cp.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["x_over_B", "cp_mean", "cp_std", "cp_theory"])
        for row in zip(xb, mean, std, theory):
            wr.writerow([f"{v:.6g}" for v in row])
    plot(out_dir)


def read_profile(out_dir):
    data = np.genfromtxt(Path(out_dir) / "plate_cp.csv", delimiter=",", names=True)
    return data["x_over_B"], data["cp_mean"], data["cp_std"], data["cp_theory"]


def _title(out_dir, xb, mean, theory):
    """Case, spacing (refinement) and the metrics computed from the profile itself."""
    import tomllib

    text = "jet-plate"
    cfg_file = Path(out_dir) / "config.toml"
    if cfg_file.exists():
        with open(cfg_file, "rb") as f:
            cfg = tomllib.load(f)
        b = cfg["jet"]["width"]
        dx = cfg["discretisation"]["dx"]
        text += f", dx = B/{b / dx:.3g}"
        if cfg["case"].get("dim", 2) == 3 and cfg["jet"].get("span"):
            text += f", 3D, span {cfg['jet']['span'] / dx:.3g} dx"
        ang = cfg["jet"].get("angle", 0.0)
        if ang:
            text += f", angle {ang:g}°"
        zones = cfg.get("refinement", {}).get("zones", [])
        if zones:
            top = max(z.get("level", 1) for z in zones)
            ha = cfg["jet"].get("refine_below")
            text += f", HAPR to B/{b / dx * 2**top:.3g}" + (f" below {ha / b:.2g} B" if ha else "")
        if cfg["time"].get("integrator", "rk3") == "dts":
            text += f", DTS K_CFL {cfg['time'].get('cfl', 0.3):g}"
    near = np.abs(xb) <= 2.0 + 1e-9
    if np.isfinite(theory[near]).all():
        e_cp = float(np.sqrt(np.mean((mean[near] - theory[near]) ** 2)))
        text += f": e_cp {e_cp:.2g}, Cp(0) {float(mean[np.argmin(np.abs(xb))]):.3f}"
    return text


def plot(out_dir):
    """Redraw cp.png from plate_cp.csv: time-mean Cp with its +-1 std band, and the theory."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if "r_over_D" in (Path(out_dir) / "plate_cp.csv").read_text().splitlines()[0]:
        _plot_round(out_dir, plt)
        return
    xb, mean, std, theory = read_profile(out_dir)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.fill_between(xb, mean - std, mean + std, color="tab:blue", alpha=0.25, label="±1 std (time)")
    ax.plot(xb, mean, color="tab:blue", lw=1.5, label="sphale, time mean")
    if np.isfinite(theory).any():
        xs = np.linspace(xb.min(), xb.max(), 801)
        ax.plot(xs, jet_theory.cp_plate(np.abs(xs)), "k--", lw=1.2, label="free-streamline theory")
    ax.set_xlabel("x / B")
    ax.set_ylabel("Cp = p / (ρ U² / 2)")
    ax.set_xlim(xb.min(), xb.max())
    ax.set_title(_title(out_dir, xb, mean, theory), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(Path(out_dir) / "cp.png", dpi=120)
    plt.close(fig)


def _plot_round(out_dir, plt):
    """cp.png of the round jet: the ring-averaged time-mean Cp(r) with its +-1 std band."""
    data = np.genfromtxt(Path(out_dir) / "plate_cp.csv", delimiter=",", names=True)
    r, mean, std = data["r_over_D"], data["cp_mean"], data["cp_std"]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.fill_between(r, mean - std, mean + std, color="tab:blue", alpha=0.25, label="±1 std (time)")
    ax.plot(r, mean, color="tab:blue", lw=1.5, marker=".", label="sphale, time mean, ring average")
    ax.axhline(1.0, color="k", ls=":", lw=1.0, label="stagnation: Cp = 1")
    ax.set_xlabel("r / D")
    ax.set_ylabel("Cp = p / (ρ U² / 2)")
    ax.set_xlim(0.0, r.max())
    ax.set_title(f"jet-plate, round jet: Cp(0) {float(mean[0]):.3f}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(Path(out_dir) / "cp.png", dpi=120)
    plt.close(fig)
