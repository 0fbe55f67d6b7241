"""The generic template: a case built only from the generic sections of the case file.

``[[fluid_blocks]]`` boxes of fluid (optionally hydrostatic under gravity),
``[[walls]]`` (segment, box tank, plane: mirror walls, free-slip, or no-slip in the viscous term; arc,
polyline: 2D local-mirror walls, free-slip, fixed or moving), ``[[inlets]]``, ``[[outlets]]``,
``[domain]`` and ``[periodic]``. ``fluid.c0``, ``discretisation.dx`` and
``time.t_end`` must be given.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..boundaries import Boundaries, MirrorWall, PeriodicBox
from ..boundaries.walls import box_walls, segment_wall
from ..boundaries.curved import WallMotion, arc_wall, polyline_wall
from ..boundaries.surfaces import SurfaceMotion, cylinder_wall, sphere_wall, surface_file_walls
from ..boundaries.inlet_outlet import InletBox
from ..config.schema import CURVED_SHAPES, SURFACE_SHAPES, ConfigError
from ..kernels import KAPPA
from ..particles.arrays import FLUID, INLET, ParticleArrays
from ..physics.eos import tait_p
from .lattice import WHOLE_TOL, cell_lattice

NAME = "generic"
DESCRIPTION = "a case built from [[fluid_blocks]], [[walls]], [[inlets]], [[outlets]], [domain], [periodic]"


def resolve(cfg):
    for key, val in (("fluid.c0", cfg.fluid.c0), ("discretisation.dx", cfg.discretisation.dx),
                     ("time.t_end", cfg.time.t_end)):
        if val is None:
            raise ConfigError(f"missing value for {key}: a case built from the generic sections must set it", key)
    if not cfg.fluid_blocks and not cfg.inlets:
        raise ConfigError("no fluid: give at least one [[fluid_blocks]] or [[inlets]] section", "fluid_blocks")
    check_geometry(cfg)
    return cfg


def estimate(cfg):
    """The blocks' and inlets' particles, their ghosts and HAPR's levels (:func:`sphale.estimate.count_generic`)."""
    from ..estimate import count_generic

    return count_generic(cfg)


def check_geometry(cfg) -> None:
    """Refuse, before any computation, fluid blocks that cannot be what the user meant: thinner
    than dx (their one row would lie outside them), overlapping another block (coincident
    particles), outside a box tank or across its walls, or behind a plane wall (whose normal
    must point into the fluid) or across it."""
    dx = float(cfg.discretisation.dx)
    dim = int(cfg.case.dim)
    eps = 1e-9 * max(dx, 1e-300)
    boxes = [(np.asarray(b.min, float), np.asarray(b.max, float)) for b in cfg.fluid_blocks]
    for i, (lo, hi) in enumerate(boxes):
        if lo.size != dim or hi.size != dim:
            continue  # the vector-length check names it
        thin = np.flatnonzero(np.rint((hi - lo) / dx) < 1)
        if thin.size:
            k = int(thin[0])
            raise ConfigError(f"bad value for fluid_blocks.{i}: the block is {hi[k] - lo[k]:.6g} m across along "
                              f"axis {k}, less than discretisation.dx = {dx:g} (its particles would lie outside "
                              "it); make dx smaller or the block larger", f"fluid_blocks.{i}")
        for j in range(i):
            lo_j, hi_j = boxes[j]
            if np.all(np.minimum(hi, hi_j) - np.maximum(lo, lo_j) > eps):
                raise ConfigError(f"bad value for fluid_blocks.{i}: it overlaps fluid_blocks.{j} (the overlap "
                                  "would hold two particles at each lattice site); make the blocks meet "
                                  "without overlapping", f"fluid_blocks.{i}")
    for k, w in enumerate(cfg.walls):
        if w.shape == "box":
            a, b = np.asarray(w.min, float), np.asarray(w.max, float)
            for i, (lo, hi) in enumerate(boxes):
                inside = np.all(lo >= a - eps) and np.all(hi <= b + eps)
                apart = np.any(hi <= a + eps) or np.any(lo >= b - eps)
                if not inside:
                    where = "outside" if apart else "across the walls of"
                    raise ConfigError(f"bad value for fluid_blocks.{i}: the block {lo.tolist()} to {hi.tolist()} "
                                      f"lies {where} the tank walls.{k} ({a.tolist()} to {b.tolist()}); move it "
                                      "inside the tank", f"fluid_blocks.{i}")
        elif w.shape == "plane":
            pt = np.asarray(w.point, float)
            nrm = np.asarray(w.normal, float)
            for i, (lo, hi) in enumerate(boxes):
                corners = np.stack(np.meshgrid(*[[lo[a], hi[a]] for a in range(dim)], indexing="ij")).reshape(dim, -1)
                d = nrm @ (corners - pt[:, None]) / np.linalg.norm(nrm)
                if d.max() <= eps:
                    raise ConfigError(f"bad value for walls.{k}.normal = {nrm.tolist()}: fluid_blocks.{i} lies "
                                      "behind the plane; the normal must point into the fluid (flip its sign)",
                                      f"walls.{k}.normal")
                if d.min() < -eps:
                    raise ConfigError(f"bad value for fluid_blocks.{i}: the block crosses the plane wall walls.{k}; "
                                      "keep it on the side its normal points to", f"fluid_blocks.{i}")


def hydrostatic_pressure(cfg, x, top):
    r"""Exact hydrostatic Tait pressure below a free surface at ``top`` (a point of the surface plane).

    Integrating :math:`dp/\rho(p) = g\cdot dx` with the Tait enthalpy
    :math:`\int dp/\rho = \frac{c_0^2}{\gamma-1}\left((\rho/\rho_0)^{\gamma-1} - 1\right)` gives
    :math:`\rho = \rho_0 \left(1 + (\gamma-1)\, g\cdot(x - x_s)/c_0^2\right)^{1/(\gamma-1)}`.
    """
    fl = cfg.fluid
    g = np.asarray(fl.gravity, float)
    depth_term = np.einsum("k,kn->n", g, x - np.asarray(top, float)[:, None])  # g.(x - x_s) >= 0 below
    rho = fl.rho0 * np.maximum(1.0 + (fl.gamma - 1.0) * depth_term / fl.c0**2, 1e-12) ** (1.0 / (fl.gamma - 1.0))
    return tait_p(rho, fl.rho0, fl.c0, fl.gamma, fl.p0), rho


def block_spacing(cfg, block):
    """Particles per axis and the spacing that fills the block exactly: n_k = L_k / dx rounded
    (at least 1), spacing L_k / n_k. A block that is not a whole number of dx keeps its volume
    (and its water) with a spacing slightly off dx, which :func:`notes` reports."""
    dx = float(cfg.discretisation.dx)
    size = np.asarray(block.max, float) - np.asarray(block.min, float)
    n = np.maximum(np.floor(size / dx + 0.5), 1).astype(np.int64)
    return n, size / n


def notes(cfg) -> list[str]:
    """What the template adjusted in the user's geometry (printed at the start of a run, kept in
    summary.json ``notes``)."""
    dx = float(cfg.discretisation.dx)
    out = []
    for i, b in enumerate(cfg.fluid_blocks):
        n, s = block_spacing(cfg, b)
        off = np.flatnonzero(np.abs(s - dx) > WHOLE_TOL * dx)
        if off.size:
            axes = ", ".join(f"axis {k}: {n[k]} particles at {s[k]:.6g} m" for k in off)
            out.append(f"fluid_blocks.{i} is not a whole number of dx = {dx:g} across; filled exactly "
                       f"({axes}), so that it holds all its volume")
    if any(w.shape in SURFACE_SHAPES for w in cfg.walls):
        out += _surface_notes(cfg)
    return out


def _surface_notes(cfg) -> list[str]:
    """The 3D surfaces: the blocks' particles left out on their solid side, and a closed mesh whose
    triangles face into the solid (the opposite of STL's convention: ``side`` then means the other
    side of the surface)."""
    dx = float(cfg.discretisation.dx)
    out = []
    surfaces = []
    for i, w, sws in _surfaces_of(cfg):
        surfaces += sws
        vol = sws[0].enclosed_volume
        if vol is not None and vol < 0.0:
            out.append(f"walls.{i} ({w.file}): the closed surface's triangles face into it (enclosed volume "
                       f"{vol:.4g} m^3 by their winding): side = '{w.side}' puts the fluid "
                       f"{'outside' if w.side == 'inside' else 'inside'} the closed surface; if that is not "
                       f"meant, set side = '{'outside' if w.side == 'inside' else 'inside'}'")
    for i, b in enumerate(cfg.fluid_blocks):
        x = block_particles(cfg, b)[0]
        kept = _on_fluid_side((x,), surfaces, 0.25 * dx)[0].shape[1]
        if kept < x.shape[1]:
            out.append(f"fluid_blocks.{i}: {x.shape[1] - kept} of its {x.shape[1]} particles lie behind a surface "
                       f"wall or within dx/4 of it and were left out")
    return out


def block_particles(cfg, block):
    """Positions, velocities, densities, pressures and the particle volume of one fluid block."""
    fl = cfg.fluid
    n, s = block_spacing(cfg, block)
    x = cell_lattice(np.asarray(block.min, float), n, s)
    v = np.repeat(np.asarray(block.velocity, float)[:, None], x.shape[1], axis=1)
    g = np.asarray(fl.gravity, float)
    if block.hydrostatic and np.any(g != 0):
        # free surface: the block face opposite to gravity
        top = np.where(g < 0, block.max, np.where(g > 0, block.min, block.max))
        p, rho = hydrostatic_pressure(cfg, x, top)
    else:
        rho = np.full(x.shape[1], fl.rho0)
        p = np.full(x.shape[1], fl.p0)
    return x, v, rho, p, float(np.prod(s))


def inlet_boxes(cfg):
    return [InletBox(np.asarray(i.min, float), np.asarray(i.max, float), np.asarray(i.velocity, float))
            for i in cfg.inlets]


def make_particles(cfg):
    dx = float(cfg.discretisation.dx)
    h = float(cfg.discretisation.h_over_dx) * dx
    dim = int(cfg.case.dim)
    parts = [block_particles(cfg, b) for b in cfg.fluid_blocks]
    surfaces = [sw for _, _, sws in _surfaces_of(cfg) for sw in sws]
    if surfaces:  # the blocks' particles on the fluid side of every surface, a quarter spacing off it
        parts = [_on_fluid_side(p, surfaces, 0.25 * dx) for p in parts]
        if parts and not sum(p[0].shape[1] for p in parts):
            raise ConfigError("bad value for fluid_blocks: every particle of the blocks lies behind a surface wall "
                              "(or within dx/4 of it): check the walls' side and the blocks", "fluid_blocks")
    n = sum(p[0].shape[1] for p in parts)
    pa = ParticleArrays.empty(dim, int(1.5 * n) + 256)
    for x, v, rho, p, w in parts:
        pa.add(x, v, w, rho, p, h, kind=FLUID)
    for inlet in inlet_boxes(cfg):
        xb = inlet.rows(dx)
        vb = np.repeat(inlet.velocity[:, None], xb.shape[1], axis=1)
        pa.add(xb, vb, dx**dim, cfg.fluid.rho0, cfg.fluid.p0, h, kind=INLET)
    return pa


def _surfaces_of(cfg) -> list:
    """(index, [[walls]] entry, its SurfaceWalls) of every sphere, cylinder and mesh entry."""
    reach = _reach(cfg)
    return [(i, w, surface_walls(w, reach, i)) for i, w in enumerate(cfg.walls) if w.shape in SURFACE_SHAPES]


def _reach(cfg) -> float:
    """A mesh's search cells: the ghost band of level 0 (the support radius and the skin), with room."""
    return 1.5 * KAPPA * cfg.discretisation.h_over_dx * cfg.discretisation.dx * (1.0 + cfg.neighbours.skin)


def _on_fluid_side(part, surfaces, d_min):
    """A block's (x, v, rho, p, w) without the particles within ``d_min`` of a surface wall or
    behind it."""
    x = part[0]
    keep = np.ones(x.shape[1], dtype=bool)
    for sw in surfaces:
        keep &= sw.nearest(x)[sw.ROWS["d"]] >= d_min
    return tuple(a[..., keep] if isinstance(a, np.ndarray) and a.shape[-1:] == keep.shape else a for a in part)


def wall_motion(w):
    """The WallMotion of an arc or polyline [[walls]] entry (None when it does not move)."""
    vel = np.zeros(2) if w.velocity is None else np.asarray(w.velocity, float)
    table = None if w.velocity_table is None else np.asarray(w.velocity_table, float)
    if not vel.any() and w.omega == 0.0 and (table is None or not table[:, 1:].any()):
        return None
    if w.center_of_rotation is not None:
        c = np.asarray(w.center_of_rotation, float)
    else:
        c = np.asarray(w.center if w.shape == "arc" else w.points[0], float)
    return WallMotion(vel, float(w.omega), c, float(w.ramp_time), table)


def curved_wall(w):
    """The CurvedWall of an arc or polyline [[walls]] entry."""
    motion = wall_motion(w)
    if w.shape == "arc":
        return arc_wall(w.center, w.radius, w.start_angle, w.end_angle, w.side, w.name, motion)
    return polyline_wall(w.points, w.side, w.name, motion)


def surface_walls(w, reach, i):
    """The SurfaceWalls of the sphere, cylinder or mesh entry ``walls.i`` (a mesh: one per patch;
    ``reach``: its search cells, at least the ghost band); a mesh file that cannot be read is
    refused naming the key."""
    motion = None
    vel = np.zeros(3) if w.velocity is None else np.asarray(w.velocity, float)
    if vel.any() or w.omega != 0.0:
        c = w.center_of_rotation if w.center_of_rotation is not None else \
            w.center if w.shape == "sphere" else w.point if w.shape == "cylinder" else (0.0, 0.0, 0.0)
        ax = np.asarray(w.rotation_axis, float)
        motion = SurfaceMotion(vel, float(w.omega), ax / np.linalg.norm(ax), np.asarray(c, float), float(w.ramp_time))
    if w.shape == "sphere":
        return [sphere_wall(w.center, w.radius, w.side, w.name, motion)]
    if w.shape == "cylinder":
        return [cylinder_wall(w.point, w.axis, w.radius, w.side, w.name, motion)]
    try:
        return surface_file_walls(w.file, reach, w.side, w.name, w.scale, w.offset, motion)
    except Exception as e:  # meshio's own errors name the format, the file, the line
        raise ConfigError(f"bad value for walls.{i}.file = {w.file!r}: {e}", f"walls.{i}.file") from None


def _plain_walls(w):
    """The MirrorWalls of a segment, box or plane [[walls]] entry."""
    no_slip = w.slip == "no_slip"
    if w.shape == "segment":
        return segment_wall(w.start, w.end, no_slip=no_slip, name=w.name)
    if w.shape == "box":
        return box_walls(w.min, w.max, no_slip=no_slip, name=w.name)
    nrm = np.asarray(w.normal, float)
    return [MirrorWall(np.asarray(w.point, float), nrm / np.linalg.norm(nrm), no_slip=no_slip, name=w.name)]


def boundaries(cfg):
    walls = []
    curved = []
    reach = _reach(cfg)
    for i, w in enumerate(cfg.walls):
        tp = None if w.torque_point is None else np.asarray(w.torque_point, float)
        if w.shape in CURVED_SHAPES:
            curved.append(dataclasses.replace(curved_wall(w), torque_point=tp))
            continue
        if w.shape in SURFACE_SHAPES:
            curved += [dataclasses.replace(sw, torque_point=tp) for sw in surface_walls(w, reach, i)]
            continue
        if tp is not None:
            walls += [dataclasses.replace(wl, torque_point=tp) for wl in _plain_walls(w)]
        else:
            walls += _plain_walls(w)
    periodic = None
    if cfg.periodic is not None:
        periodic = PeriodicBox(np.asarray(cfg.periodic.min, float), np.asarray(cfg.periodic.max, float),
                               tuple(cfg.periodic.axes))
    domain = None
    if cfg.domain is not None:
        domain = (np.asarray(cfg.domain.min, float), np.asarray(cfg.domain.max, float))
    outlets = [(np.asarray(o.min, float), np.asarray(o.max, float)) for o in cfg.outlets]
    return Boundaries(periodic=periodic, walls=walls, curved=curved, inlets=inlet_boxes(cfg), outlets=outlets,
                      domain=domain)


def summary(state, solver):
    pa = state.particles
    n = pa.n_real
    speed = np.sqrt((pa.v[:, :n] ** 2).sum(axis=0))
    return {"max_speed": float(speed.max(initial=0.0)), "wall_crossings": int(state.counters.get("wall_crossings", 0)),
            "particles_removed": int(state.counters.get("n_removed", 0))}


def live_metric(state, solver):
    pa = state.particles
    return ("max |v|", float(np.sqrt((pa.v[:, : pa.n_real] ** 2).sum(axis=0)).max(initial=0.0)))
